"""The operator console: the fleet on one web page, served from a Zenoh client.

:mod:`~umci.console.fleet` keeps what the page shows (no I/O), and
:mod:`~umci.console.teleop` decides when sticks go out; :mod:`~umci.console.server`
wires them to Zenoh and to the browsers over HTTP and a WebSocket. The page itself
is in ``static/`` (docs/console.md).
"""
