"""UMCI: remote control of underwater robot teams over very slow wireless links.

The package is layered as described in the project's design: a pure protocol core
(:mod:`umci.stack`, :mod:`umci.codecs`), configuration (:mod:`umci.config`), Zenoh
key expressions (:mod:`umci.keys`) and the ``umci`` command (:mod:`umci.cli`).
"""

__version__ = "0.1.0"
