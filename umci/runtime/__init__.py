"""The real-time runtime: the protocol core and the channel models on the wall clock,
talking over Eclipse Zenoh (DESIGN.md, "Processes and keys")."""
