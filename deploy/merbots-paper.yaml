# MERBOTS as the paper measured it: the experiment of Table 4 of "Wireless HROV
# Control with Compressed Visual Feedback Using Acoustic and RF Links" (Centelles
# et al., 2020). One operator and one BlueROV joined by one S100 RF link, as in
# deploy/merbots.yaml, with the bit errors in bursts. Table 4 was measured at
# BER 0 and 0.07 %; run it as the paper did, an hour each:
#
#   umci sim deploy/merbots-paper.yaml --profile paper --script paper --duration 3600
#   umci sim deploy/merbots-paper.yaml --profile paper --script paper --duration 3600 --ber 0.0007
#
# (python bench/table4.py prints both beside the paper's figures.) Where Table 4's
# figures come from:
#
# - the cycle, 640 ms (the ROV's inter-arrival time): the paper profile's fixed
#   operator cycle, the original's inter-packet gap for a 16-byte frame;
# - operator->ROV throughput, 0.20 kbit/s: a 16-byte frame a cycle, a 10-byte
#   order PDU (GoTo or image settings) in the 4-byte frame, plus the S100's CR LF;
#   the paper script puts an order in every PDU (docs/simulator.md, "The paper
#   script");
# - ROV->operator throughput, 0.72 kbit/s: a reply a cycle, the 12-byte status and
#   a 40-byte image trunk in a 58-byte frame (60 on the air with the CR LF);
# - delays, 159 and 333 ms: the modem's intrinsic delay (85 ms) and each frame's
#   airtime at 1900 bit/s;
# - jitters, 10 and 12.8 ms: the modem's latency jitter, below, and the ROV's
#   inter-arrival spread, 16 ms, how that jitter drifts from frame to frame;
# - at BER 0.07 %, the losses: the bit errors, below.
#
# Units: distances in metres, times in milliseconds, rates in bits per second,
# sizes in bytes, angles in degrees. Positions are NED (north, east, down) from
# the operator's modem: down is positive depth.

# Every Zenoh key of this run starts with umci/merbots-paper/.
swarm: merbots-paper

modems:
  s100:
    # The built-in s100's latency jitter fitted to Table 4, as in deploy/merbots.yaml:
    # the table's delay jitters (10 ms operator->ROV, 12.8 ms ROV->operator) bracket
    # 11.3 ms, which puts both within 15 %.
    jitter_ms: 11.3
    # A modem's latency drifts from frame to frame rather than jumping: each jitter
    # follows the previous one by 0.5 (docs/simulator.md, "Latency that drifts").
    # The ROV answers each poll it hears, so its inter-arrival spread is that of
    # the difference of two successive latencies at both modems,
    # sqrt(2 (1 - rho) (10^2 + 12.8^2)) with the table's delay jitters: its 16 ms
    # gives rho = 1 - 16^2 / 526.8 = 0.51. Independent jitters (rho 0) give 23 ms.
    jitter_correlation: 0.5
    # The long-run bit error rate: 0 here, 0.07 % with --ber 0.0007.
    ber: 0
    # Its errors come in bursts (a Gilbert-Elliott channel, docs/simulator.md,
    # "Bit errors in bursts"): a burst lasts 2 bits on average, and a bit in it is
    # wrong half the time (a receiver reading noise). The burst length is the one
    # parameter the reference has no value for; 2 bits is fitted to the table's
    # ROV inter-arrival spread at BER 0.07 % (158 ms), which says how often the
    # operator's polls were lost: 5.5 % of them, against 7.5 % with independent
    # errors at that rate.
    bursts: {mean_burst_bits: 2, bad_ber: 0.5}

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
