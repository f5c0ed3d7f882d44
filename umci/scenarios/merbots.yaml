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

# Only the built-in s100 is used, so nothing to declare. Entries here change
# built-in modems or define variants (`base: s100`).
modems: {}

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
