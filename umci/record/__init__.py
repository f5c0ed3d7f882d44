"""Recording a swarm's keys into MCAP files, and reading them back.

:mod:`~umci.record.mcap_file` writes (one channel per key, chunked, compressed,
rotated) and reads, including a file whose recorder was killed;
:mod:`~umci.record.recorder` is the Zenoh side, whose callbacks only enqueue.
"""
