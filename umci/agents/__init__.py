"""Node agents: the glue between a node's protocol stack, Zenoh, and its devices."""
