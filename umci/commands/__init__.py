"""The subcommands of ``umci``: one module each, named for it, each with ``register(subparsers)``.

A module's ``register`` adds its parser and sets ``func`` to a function taking the
parsed arguments and returning the exit status. :mod:`umci.cli` turns a
:class:`umci.errors.UmciError` raised by ``func`` into one line on standard error.
:mod:`umci.commands.common` holds what the real-time ones share (their ``--config`` and
``--connect`` arguments, their client session, logging and stop on a signal).
"""
