# A lab rig: the two joint drives on a real SocketCAN interface. Copy this file, adapt the
# marked values to your rig, and run:   scara-hil run configs/rig-socketcan.yaml
#
# Bring the interface up first (as root), e.g. for 1 Mbit/s:
#   ip link set can0 down
#   ip link set can0 type can bitrate 1000000 restart-ms 100
#   ip link set can0 txqueuelen 1000
#   ip link set can0 up
#
# Everything except `bus` is the paper's experiment (configs/paper.yaml); the robot section is
# the plant the drives move: on a real rig it is only used for the simulation reference.

sample_period: 0.0025
trials: 25

robot:
  link1: {mass: 23.902, length: 0.45, com: 0.091, inertia: 1.266, viscous: 2.288, coulomb: 7.17}
  link2: {mass: 3.880, length: 0.45, com: 0.048, inertia: 0.093, viscous: 0.175, coulomb: 1.734}
  torque_limit: [400.0, 200.0]   # N·m: written to each drive's max torque (0x6072) at start-up

nominal: {scale: 0.7}

disturbance:
  periodic: {cos: [[0.0], [0.0]], sin: [[0.0], [0.0]]}   # a real rig brings its own
  bound: 0.0

trajectory:
  kind: sinusoid
  period: 1.0
  amplitude: [0.5235987755982988, -0.5235987755982988]

controller:
  kind: learning
  a: 3.0
  L: [40.0, 20.0]
  beta: 0.6
  lambda: 0.0
  boundary_layer: auto         # the smallest ε this rig's delay allows (see configs/paper.yaml)
  learning_filter_hz: 60       # Q-filter of the learned torque between trials (see configs/paper.yaml)
  learning_decay_after: 25     # then the learning gains fall as 25/n, to 10 % (see configs/paper.yaml)
  learning_decay_floor: 0.1
  S: [20, 20, 200, 20, 20, 200, 20, 200, 20, 200]
  bounds: {feedforward: [400.0, 200.0], d0: 1.0, theta: [0.25, 4.0]}

safety:
  overrun: {consecutive: 2, max_in_window: 10}
  stale: {consecutive: 2, max_in_window: 10}
  soft_limits: {position: [[-2.0, 2.0], [-2.5, 2.5]], velocity: [8.0, 8.0]}   # <- inside your stops
  heartbeat_timeout: 0.35
  host_heartbeat_ms: 20
  host_heartbeat_timeout: 0.06    # written to each drive's 0x1016: it stops when the host is this late
  drive_sync_timeout: 0.02        # the emulated drives' watchdog only: set your drives' own under bus.defaults.sdo
  realtime: {priority: 80, cpu: 1, lock_memory: true, gc_freeze: true}   # needs CAP_SYS_NICE / rtprio

bus:
  interface: socketcan       # python-can interface
  channel: can0              # <- your interface
  bitrate: 1000000           # must match `ip link ... bitrate` (SocketCAN sets it, not us)
  defaults:                  # every joint's drive; see configs/rig-geared.yaml for a vendor's
    drive: ../drivers/scara_joint_drive.yaml   # <- your drives' description (EDS + PDO map)
    identity:                # <- 0x1018 of your drives: start-up refuses any other
      vendor_id: 0x539
      product_code: 0x5CA1
    # sdo:                   # <- extra writes at start-up, each read back, e.g.
    #   - {index: 0x605A, subindex: 0, value: 2}
    # (your drives' own SYNC/RPDO watchdog: `watchdog: {object: 0x2100, unit: ms}` in their
    #  description, and the host writes safety.drive_sync_timeout there)
  joints:                    # <- node ids of joint 1 and joint 2 (and what differs per joint)
    - {node_id: 1}
    - {node_id: 2}
  heartbeat_ms: 100
  boot_timeout: 5.0          # s: real drives take longer to boot than the emulator
  feedback_timeout: 0.0015   # s after SYNC: later TPDOs make the cycle stale
  emulator:                  # only for `firmware-sim` pointed at this file (e.g. on vcan0)
    clock: realtime
    rated_torque: [100.0, 20.0]
    encoder_counts: [1048576, 1048576]   # <- your encoders' increments per revolution (0x608F)
