"""The site's land side of security: who may reach the Zenoh router, and what each may do.

:mod:`umci.site.certs` makes a site's certificate authority and one certificate per
process (``umci certs``); :mod:`umci.site.access` turns a scenario into the router's
Zenoh configuration (TLS only, mutual TLS, an access-control list that denies by
default) and each process's client configuration. The frames over the water are
authenticated elsewhere; this package guards the router that every process of a site
meets at (docs/security.md).
"""
