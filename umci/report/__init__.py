"""``umci report``: the paper's evaluation drawn from a record, simulated or real.

:mod:`~umci.report.load` reads a record into series per kind of key,
:mod:`~umci.report.links` rebuilds the channel's counts from its events (with the
simulator's own code, so a simulated run's record gives ``umci sim --json``'s
``links``), :mod:`~umci.report.numbers` computes the report's figures,
:mod:`~umci.report.figures` draws them, :mod:`~umci.report.page` writes the HTML and
:mod:`~umci.report.folder` puts the whole folder together. The paper's own figures
are in :mod:`~umci.report.paper`.
"""
