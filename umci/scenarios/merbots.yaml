# MERBOTS: the paper's experiment. One operator and one BlueROV joined by one
# S100 RF link (1900 bit/s, 85 ms intrinsic delay, 0.5 to 5 m), the setting of
# "Wireless HROV Control with Compressed Visual Feedback Using Acoustic and RF
# Links" (Centelles et al., 2020).
#
# Units: distances in metres, times in milliseconds, rates in bits per second,
# sizes in bytes, angles in degrees. Positions are NED (north, east, down) from
# the operator's modem: down is positive depth.

# Every Zenoh key of this run starts with umci/merbots/.
swarm: merbots

# The built-in s100 with its jitter fitted to the paper's Table 4. The simulator
# draws each frame's modem latency jitter from a normal distribution; the table's
# delay jitters (10 ms operator->ROV, 12.8 ms ROV->operator) bracket 11.3 ms, which
# puts both within 15 %. (Its ROV inter-arrival spread, 16 ms, would need 8 ms:
# with independent jitter at both modems that spread is 2 x the per-modem jitter,
# so no single value fits all three; docs/simulator.md shows the arithmetic.)
modems:
  s100: {jitter_ms: 11.3}

nodes:
  - name: operator
    address: 0
    role: operator
    description: operator console with the S100 modem at the surface
    pose: {north_m: 0, east_m: 0, down_m: 0}

  - name: bluerov
    address: 1
    role: rov
    description: BlueROV2 with an S100 modem, 2 m off and 1 m deep (2.2 m slant range)
    pose: {north_m: 2, east_m: 0, down_m: 1, yaw_deg: 0}
    # ArduSub (or, with simulated: true, UMCI's simulated BlueROV) on the usual
    # MAVLink port of the BlueROV's companion computer.
    vehicle: {mavlink: "udpin:0.0.0.0:14550", simulated: true}
    camera: {source: sim}     # or a camera index such as 0; 320x240, 1 frame/s

links:
  - name: rf0
    modem: s100
    master: operator          # the operator polls, the ROV answers
    nodes: [operator, bluerov]
