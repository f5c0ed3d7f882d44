# TWINBOT: one operator on the support ship and five ROVs at a worksite about
# 150 m away and 27 m deep. The operator reaches the worksite over one acoustic
# link; from there RF and optical links carry traffic on, relayed by the ROVs.
#
#   operator --ac0 (acoustic)--> relay --rf1 (RF)--> iv1 --vlc1 (optical)--> iv2
#                                                 \-> inspector --rf2 (RF)--> scout
#
# iv2 and scout are three hops from the operator. `umci config check` on this
# file prints the resolved scenario: every default filled in and the modems'
# full channel models.
#
# Units: distances in metres, times in milliseconds, rates in bits per second,
# sizes in bytes, angles in degrees. Positions are NED (north, east, down) from
# the ship's acoustic modem: down is positive depth.

# The swarm's name: every Zenoh key of this run starts with umci/twinbot/.
swarm: twinbot

# Modems. The built-in ones (s100, s2cr-burst, s2cr-ack, vlc) need no entry here;
# an entry with the same name changes some of their values, and an entry with
# `base: <built-in>` defines a variant. For example, the S100 reaching 15 m as in
# the original simulator's scenes:
#
#   modems:
#     s100-long: {base: s100, max_range_m: 15}
modems: {}

# Nodes. address is the node's 4-bit address on the wire: 0 is the operator,
# 1..14 the ROVs (15 is broadcast). A ROV that is master of a link (it polls the
# nodes below it and forwards their traffic) must say `relay: true`.
nodes:
  - name: operator
    address: 0
    role: operator
    description: operator console on the support ship
    pose: {north_m: 0, east_m: 0, down_m: 0}

  - name: relay
    address: 1
    role: rov
    relay: true
    description: holds station under the ship's acoustic link, bridges it to RF
    pose: {north_m: 150, east_m: 0, down_m: 27, yaw_deg: 0}
    # The autopilot, over MAVLink. simulated: true makes `umci swarm` start a
    # simulated BlueROV behind this connection; set it to false and point mavlink
    # at the real vehicle (udpin:0.0.0.0:14550, /dev/ttyACM0,115200, ...).
    vehicle: {mavlink: "udpin:127.0.0.1:14551", simulated: true}
    # sim: a simulated camera looking at underwater photographs; or a camera
    # index (0), a video file or a stream URL. Defaults: 320x240 at 1 frame/s.
    camera: {source: sim}

  - name: iv1
    address: 2
    role: rov
    relay: true
    description: intervention vehicle A, optical link to its twin iv2
    pose: {north_m: 152, east_m: 2, down_m: 28, yaw_deg: 90}
    vehicle: {mavlink: "udpin:127.0.0.1:14552", simulated: true}
    camera: {source: sim}

  - name: iv2
    address: 3
    role: rov
    description: intervention vehicle B, reached through iv1
    pose: {north_m: 152, east_m: 4, down_m: 28, yaw_deg: 270}
    vehicle: {mavlink: "udpin:127.0.0.1:14553", simulated: true}
    camera: {source: sim}

  - name: inspector
    address: 4
    role: rov
    relay: true
    description: inspection vehicle, relays for the scout
    pose: {north_m: 148, east_m: 3, down_m: 27, yaw_deg: 180}
    vehicle: {mavlink: "udpin:127.0.0.1:14554", simulated: true}
    camera: {source: sim}

  - name: scout
    address: 5
    role: rov
    description: scout surveying around the worksite
    pose: {north_m: 146, east_m: 5, down_m: 27, yaw_deg: 135}
    vehicle: {mavlink: "udpin:127.0.0.1:14555", simulated: true}
    camera: {source: sim}

# Links. Each link is one medium (one acoustic channel, one RF cell, one optical
# pair) joining its nodes. The master is the end nearer the operator: it polls
# the others in turn (TDMA), and they answer only when polled. The masters and
# members must form a tree rooted at the operator: every ROV is polled on
# exactly one link. The medium is taken from the modem.
links:
  - name: ac0
    modem: s2cr-burst          # acoustic, 1620 bit/s, up to 3500 m
    master: operator
    nodes: [operator, relay]

  - name: rf1
    modem: s100                # RF, 1900 bit/s, 0.5 to 5 m
    master: relay
    nodes: [relay, iv1, inspector]

  - name: vlc1
    modem: vlc                 # blue light, 1 Mbit/s, up to 20 m
    master: iv1
    nodes: [iv1, iv2]

  - name: rf2
    modem: s100
    master: inspector
    nodes: [inspector, scout]
