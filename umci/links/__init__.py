"""Link plugins: one process per device, between a node's GPLI keys and the device."""
