# FLEET14: one operator on the support ship and fourteen ROVs, the whole 4-bit
# address space, at a worksite about 250 m away and 30 m deep. Every medium is in
# use: one acoustic trunk from the ship to the worksite, two RF cells there and
# three optical links that reach out from them.
#
#   operator --ac0 (acoustic)--> hub --rf1 (RF)--> iv1 --vlc1 (optical)--> iv2
#                                                 |-> manip, lights, sampler
#                                                 \-> inspector --rf2 (RF)--> mapper1, mapper2,
#                                                                            sonar, spare
#                                                                 \-> scout --vlc2--> survey1
#                                                                                 --vlc3--> survey2
#
# The scout is three hops from the operator, survey1 four and survey2 five. The
# acoustic trunk carries every ROV's traffic: each of its exchanges takes a frame
# of all fourteen each way, so it is the bottleneck, and a ROV behind it reports
# less often than in TWINBOT. `umci config check` on this file prints the resolved
# scenario.
#
# Units: distances in metres, times in milliseconds, rates in bits per second,
# sizes in bytes, angles in degrees. Positions are NED (north, east, down) from
# the ship's acoustic modem: down is positive depth. A position must stay within
# +-327 m of it (GoTo carries each coordinate as an int16 of centimetres).

# The swarm's name: every Zenoh key of this run starts with umci/fleet14/.
swarm: fleet14

# Modems: the built-in ones (s100, s2cr-burst, vlc), unchanged.
modems: {}

# Nodes. address is the node's 4-bit address on the wire: 0 is the operator,
# 1..14 the ROVs (15 is broadcast). A ROV that is master of a link must say
# `relay: true`. Every ROV starts within its link's range of that link's master:
# RF 0.5 to 5 m, optical up to 20 m in clear water. Each simulated vehicle listens
# on its own MAVLink port, 14550 + its address.
nodes:
  - name: operator
    address: 0
    role: operator
    description: operator console on the support ship
    pose: {north_m: 0, east_m: 0, down_m: 0}

  # --- on the acoustic trunk, master of the first RF cell (rf1) ---
  - name: hub
    address: 1
    role: rov
    relay: true
    description: holds station under the ship's acoustic link, bridges it to RF
    pose: {north_m: 250, east_m: 0, down_m: 30, yaw_deg: 0}
    vehicle: {mavlink: "udpin:127.0.0.1:14551", simulated: true}
    camera: {source: sim}

  # --- rf1: the hub's cell, up to 5 m around it ---
  - name: iv1
    address: 2
    role: rov
    relay: true
    description: intervention vehicle A, 2.4 m from the hub, optical link to iv2
    pose: {north_m: 252, east_m: 1, down_m: 31, yaw_deg: 90}
    vehicle: {mavlink: "udpin:127.0.0.1:14552", simulated: true}
    camera: {source: sim}

  - name: inspector
    address: 4
    role: rov
    relay: true
    description: inspection vehicle, 3.6 m from the hub, master of the second RF cell
    pose: {north_m: 248, east_m: 3, down_m: 30, yaw_deg: 180}
    vehicle: {mavlink: "udpin:127.0.0.1:14554", simulated: true}
    camera: {source: sim}

  - name: manip
    address: 5
    role: rov
    description: manipulation support, 2.2 m from the hub
    pose: {north_m: 251, east_m: -2, down_m: 30, yaw_deg: 45}
    vehicle: {mavlink: "udpin:127.0.0.1:14555", simulated: true}
    camera: {source: sim}

  - name: lights
    address: 6
    role: rov
    description: lights the worksite, 3.0 m from the hub
    pose: {north_m: 248, east_m: -2, down_m: 29, yaw_deg: 315}
    vehicle: {mavlink: "udpin:127.0.0.1:14556", simulated: true}
    camera: {source: sim}

  - name: sampler
    address: 12
    role: rov
    description: takes samples beside the hub, 2.0 m from it
    pose: {north_m: 250, east_m: -2, down_m: 30, yaw_deg: 270}
    vehicle: {mavlink: "udpin:127.0.0.1:14562", simulated: true}
    camera: {source: sim}

  # --- vlc1: iv1's optical link to its twin ---
  - name: iv2
    address: 3
    role: rov
    description: intervention vehicle B, 3 m from iv1, reached through it
    pose: {north_m: 252, east_m: 4, down_m: 31, yaw_deg: 270}
    vehicle: {mavlink: "udpin:127.0.0.1:14553", simulated: true}
    camera: {source: sim}

  # --- rf2: the inspector's cell, up to 5 m around it ---
  - name: scout
    address: 7
    role: rov
    relay: true
    description: scout, 2.8 m from the inspector, heads the optical chain to the survey pair
    pose: {north_m: 246, east_m: 5, down_m: 30, yaw_deg: 180}
    vehicle: {mavlink: "udpin:127.0.0.1:14557", simulated: true}
    camera: {source: sim}

  - name: mapper1
    address: 8
    role: rov
    description: photogrammetry, 3.2 m from the inspector
    pose: {north_m: 245, east_m: 2, down_m: 30, yaw_deg: 180}
    vehicle: {mavlink: "udpin:127.0.0.1:14558", simulated: true}
    camera: {source: sim}

  - name: mapper2
    address: 9
    role: rov
    description: photogrammetry, 3.3 m from the inspector
    pose: {north_m: 247, east_m: 6, down_m: 31, yaw_deg: 90}
    vehicle: {mavlink: "udpin:127.0.0.1:14559", simulated: true}
    camera: {source: sim}

  - name: sonar
    address: 13
    role: rov
    description: imaging sonar platform, 2.4 m from the inspector
    pose: {north_m: 249, east_m: 5, down_m: 29, yaw_deg: 0}
    vehicle: {mavlink: "udpin:127.0.0.1:14563", simulated: true}
    camera: {source: sim}

  - name: spare
    address: 14
    role: rov
    description: standby vehicle, 3.0 m from the inspector
    pose: {north_m: 246, east_m: 1, down_m: 31, yaw_deg: 0}
    vehicle: {mavlink: "udpin:127.0.0.1:14564", simulated: true}
    camera: {source: sim}

  # --- vlc2 and vlc3: the optical chain away from the worksite ---
  - name: survey1
    address: 10
    role: rov
    relay: true
    description: surveys the pipeline 10 m south of the scout, four hops out
    pose: {north_m: 236, east_m: 5, down_m: 30, yaw_deg: 180}
    vehicle: {mavlink: "udpin:127.0.0.1:14560", simulated: true}
    camera: {source: sim}

  - name: survey2
    address: 11
    role: rov
    description: surveys 12 m further south, five hops out
    pose: {north_m: 224, east_m: 5, down_m: 30, yaw_deg: 180}
    vehicle: {mavlink: "udpin:127.0.0.1:14561", simulated: true}
    camera: {source: sim}

# Links. Each link is one medium joining its nodes; the master (the end nearer the
# operator) polls the others in turn, and they answer only when polled. Masters and
# members form a tree rooted at the operator: every ROV is polled on exactly one
# link.
links:
  - name: ac0
    modem: s2cr-burst          # acoustic, 1620 bit/s, up to 3500 m: 252 m here
    master: operator
    nodes: [operator, hub]

  - name: rf1
    modem: s100                # RF, 1900 bit/s, 0.5 to 5 m
    master: hub
    nodes: [hub, iv1, inspector, manip, lights, sampler]

  - name: vlc1
    modem: vlc                 # blue light, 1 Mbit/s, up to 20 m
    master: iv1
    nodes: [iv1, iv2]

  - name: rf2
    modem: s100
    master: inspector
    nodes: [inspector, scout, mapper1, mapper2, sonar, spare]

  - name: vlc2
    modem: vlc
    master: scout
    nodes: [scout, survey1]

  - name: vlc3
    modem: vlc
    master: survey1
    nodes: [survey1, survey2]
