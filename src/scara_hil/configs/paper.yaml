# The experiment of section 4 of Kuc et al., "Intelligent Control for Robot Manipulators by
# Learning" (the paper is not shipped with scara-hil; how it is implemented and where it is
# interpreted: scara-hil's README, "How the paper is implemented, and where it is interpreted"):
# the first two joints of a SCARA tracking q_d1 = (π/6) sin 2πt, q_d2 = −(π/6) sin 2πt with
# period δ = 1 s, sampled at 2.5 ms.
#
# The paper does not describe its arm. The true plant below is the direct-drive two-link arm of
# Kelly, Santibáñez and Loría, "Control of Robot Manipulators in Joint Space", Springer 2005
# (the CICESE arm), used horizontally: no gravity term.

sample_period: 0.0025        # s: the paper's 2.5 ms (400 Hz)
trials: 25                   # one trial = one period of the repetitive motion

robot:                       # the true plant
  link1: {mass: 23.902, length: 0.45, com: 0.091, inertia: 1.266, viscous: 2.288, coulomb: 7.17}
  link2: {mass: 3.880, length: 0.45, com: 0.048, inertia: 0.093, viscous: 0.175, coulomb: 1.734}
  torque_limit: [400.0, 200.0]   # N·m, the paper's actuator limits

nominal:                     # what the controller believes: every mass, inertia and friction 30 % low
  scale: 0.7

disturbance:                 # d = d1 + d2 (eq. 1); not given in the paper, chosen here
  periodic:                  # d1, period δ: N·m per joint, per harmonic of 1 Hz
    cos: [[1.0, 0.0], [0.2, 0.0]]
    sin: [[3.0, 0.5], [0.5, 0.1]]
  bound: 0.1                 # d0: |d2| ≤ 0.1 N·m, a new random value each sample
  seed: 1

trajectory:
  kind: sinusoid
  period: 1.0                # δ, s
  amplitude: [0.5235987755982988, -0.5235987755982988]   # ±π/6 rad

controller:
  kind: learning             # pd | learning (Proposition 1) | adaptive (Proposition 2), or a classic
                             # learning law: ilc-p | ilc-pd | ilc-q | noilc | rc (docs/ilc.md; controller.ilc)
  a: 3.0                     # z = ė + a e
  L: [40.0, 20.0]            # diag(40, 20)
  beta: 0.6                  # Γ = β (I + L) = diag(24.6, 12.6)
  lambda: 0.0                # α = e^(−λδ) = 1 (figures 5 and 6)
  sigma0: 80.0               # N·m, ≥ |τ_d| + d0; only used when λ > 0
  d0_initial: 0.0            # d̄, the nominal disturbance bound
  initial_feedforward: nominal   # τ_o on the first period: the nominal model's τ_d (or zero)
  error_in_rules: delayed    # z(t − δ) as in eqs. (8)-(10), or current: z(t)
  learning_lead: auto        # slot j learns from z(j + 1 + d): d = the rig's command delay (CAN: 1)
  # ε of sat(z/ε) in place of sgn(z), rad/s. Near z = 0 the robust term d̂0 sat(z/ε) (+ γ when
  # λ > 0) is a gain ρ/ε beside Γ, and a sampled loop holds only so much gain: half as much when
  # the drives apply each command one cycle late (CiA 402 CST). auto picks the smallest ε that
  # keeps Γ + ρ/ε within 90 % of that limit for the rig and each joint's nominal inertia
  # (src/scara_hil/control/sampled_loop.py): here 0.10 over CAN, 0.031 direct, and 8.4 / 2.5
  # once λ > 0 adds σ0 = 80 N·m. A smaller ε makes joint 2 (0.1 kg·m²) chatter near 67 Hz, and
  # the learning memory carries it into every following trial; a configured ε below the limit is
  # refused. 0 is the paper's exact sgn.
  boundary_layer: auto
  # Q-filter (Hz): between trials the learned τ_o keeps only the harmonics of 1/δ up to this
  # (zero-phase, exact on one period). The rules (8) add β̄ L z every period, and with the CAN
  # drives' delay what z carries above ~60 Hz is not learnable: without the filter the memory
  # piles it up (joint 2's torque above 20 Hz 0.29 -> 0.40 N·m over 200 trials, RMS error
  # wandering at 2e-4 rad); with it the torque stays at the Coulomb floor and the error at
  # 7e-5 (benchmarks/study_torque_vibration.py). 0: the paper's rules as printed.
  learning_filter_hz: 60
  # Falling learning gains: from trial 26 on, the rules (8)-(10) learn with 25/n of their gains
  # (n the trial), never less than 10 %. At the floor 95 % of joint 2's error does not repeat
  # (d2 and the friction reversals it jitters), and each period the rules write β̄ L z of it
  # into the memories for good: with constant gains they wander and d̂0 climbs to its bound, so
  # the error and the torque above 20 Hz drift up over hundreds of trials. A falling gain
  # averages it out (stochastic approximation, as in stochastic ILC); the floor keeps the
  # learning able to follow a change. Over CAN, trials 181-200 against 21-40: joint 2's HF
  # torque 0.99 (constant gains 1.03), its error 0.94 (1.00), lower than constant gains' on
  # all 8 seeds of d2 (README, "Falling learning gains"). Off when λ > 0 (α < 1 bounds the
  # memories already). 0: the paper's constant gains.
  learning_decay_after: 25
  learning_decay_floor: 0.1
  S: [20, 20, 200, 20, 20, 200, 20, 200, 20, 200]   # eq. (10): θ̂ learns with β̄ S⁻¹ Y_eᵀ z
  bounds:                    # the projection (·)⁺
    feedforward: [400.0, 200.0]   # |τ_o| ≤, N·m
    d0: 1.0                       # 0 ≤ d̂0 ≤, N·m (10× the true d0)
    theta: [0.25, 4.0]            # θ̂ between these multiples of the nominal θ
  adaptation_check:          # where Proposition 2's L̄ > 0 is checked
    error: 0.2               # |e| ≤, rad
    error_rate: 2.0          # |ė| ≤, rad/s

bus:                         # `scara-hil run`: the joint drives over CAN (CANopen, CiA 402)
  interface: virtual         # python-can's in-process bus: the emulated drives start with the run
  channel: scara-hil
  bitrate: 1000000           # bit/s
  defaults:                  # every joint's drive (then joints: what differs, per joint)
    drive: ../drivers/scara_joint_drive.yaml   # EDS, mode of operation, cyclic PDO mapping
    identity: {vendor_id: 0x539, product_code: 0x5CA1}   # 0x1018, checked at start-up
  joints:                    # joint 1, joint 2
    - {node_id: 1}
    - {node_id: 2}
  heartbeat_ms: 100          # drive heartbeat (0x1017)
  options: {}                # extra can.Bus keyword arguments (e.g. {port: 43113} for udp_multicast)
  feedback_timeout: 0.0015   # s: TPDOs later than this after SYNC make the cycle stale
  emulator:                  # firmware_sim's drives
    clock: sync              # each SYNC advances the plant one period (deterministic)
    rated_torque: [100.0, 20.0]          # N·m (0x6076): 0.1 N·m and 0.02 N·m torque steps
    encoder_counts: [1048576, 1048576]   # increments per revolution (0x608F), 2^20

safety:                      # what ends a run in the safe state (zero torque, quick stop, disable)
  # The in-process drives answer each SYNC in the loop's own thread (can/lockstep.py), so a
  # stale cycle here is a fault of the rig, never of the scheduler; with every thread of the
  # run on SCHED_FIFO (realtime, below) this 2-core VM gave a median of 0-1 overruns a trial
  # and at most 9, idle or beside two CPU hogs (30 runs of 25 trials, paper, rig-process,
  # rig-geared: benchmarks/under_load.py, README "Timing"): 40 is four times the worst trial.
  overrun: {consecutive: 8, max_in_window: 40}   # cycles whose work ran past the next release
  stale: {consecutive: 4, max_in_window: 40}     # cycles without complete, timely feedback
  window: 400                # cycles of the "in window" counts (one trial)
  soft_limits:               # inside the mechanical stops: crossing is a fault
    position: [[-2.0, 2.0], [-2.5, 2.5]]   # rad (the trajectory spans ±0.52)
    velocity: [8.0, 8.0]     # rad/s (the trajectory peaks at 3.3)
    tracking_error: 0.5      # rad: PD alone stays below 0.34
  heartbeat_timeout: 0.35    # s without a drive heartbeat (they beat every 0.1 s)
  host_heartbeat_ms: 20      # written to every drive (0x1016): it consumes it and stops when it is gone ...
  host_heartbeat_timeout: 0.25   # ... this late (s); in-process, as drive_sync_timeout below
  host_node_id: 127
  # s without SYNC or RPDO while enabled before the EMULATED drives quick-stop (firmware_sim,
  # 0x6007); an unpaced run also waits up to half of it for a cycle's feedback. Nothing writes it
  # to a real drive: its own SYNC/RPDO watchdog is a vendor object, set with the drive's sdo:
  # (bus.defaults.sdo, configs/rig-socketcan.yaml). In-process, the loop and the emulated drives
  # share one interpreter whose stalls reach 30 ms and, rarely, 100 ms and more on this shared
  # machine (without SCHED_FIFO).
  drive_sync_timeout: 0.25
  # SCHED_FIFO for the loop (and its threads and the emulator's just below it, the log writer
  # 10 below), memory locked: where the OS does not grant it, run says so before arming.
  # priority 0: the ordinary scheduler.
  realtime: {priority: 40, lock_memory: true, gc_freeze: true}

simulation:
  integration_substeps: 4    # RK4 steps per control period
  start_at_rest: false       # start on the trajectory (q_d(0), q̇_d(0))

runs:                        # what `scara-hil experiment` runs: the paper's figures 4–7
  - {name: pd, controller: pd}                      # figure 4
  - {name: learning, controller: learning}          # figures 5 and 6, λ = 0
  - {name: adaptive, controller: adaptive}          # Proposition 2, λ = 0
  # Figure 7: λ > 0. Then γ → σ0 sgn(z) is 80 N·m of switching that 2.5 ms sampling cannot
  # follow (joint 2's inertia is 0.1 kg·m²); the auto boundary layer keeps its gain σ0/ε inside
  # what the sampled loop can hold.
  - {name: alpha-0.98, controller: learning, alpha: 0.98}
  - {name: alpha-0.95, controller: learning, alpha: 0.95}
