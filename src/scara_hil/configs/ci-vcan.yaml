# The CI stage on a real kernel SocketCAN interface (vcan0), run inside a micro-VM whose
# processor is emulated (qemu TCG: KVM hangs on this machine). There a cycle's bus exchange
# takes ~12 ms of wall time instead of ~0.5 ms, so no wall-clock period near the paper's
# 2.5 ms can be held. The stage therefore runs unpaced (`scara-hil run --no-pacing`) on the
# emulator's sync clock: each SYNC advances the plant exactly one 2.5 ms period, so the
# experiment in robot time is the paper's, whatever the VM's speed. Everything else is
# configs/paper.yaml.
extends: paper.yaml

trials: 8

bus:
  interface: socketcan
  channel: vcan0
  feedback_timeout: 0.1      # s after SYNC: the emulated processor answers in ~10 ms, not 0.1 ms
  emulator:
    clock: sync              # each SYNC advances the plant one period, whatever the VM's speed

safety:
  # Unpaced, overruns do not apply; timeouts in the VM's wall time, ~50x the host's.
  overrun: {consecutive: 0, max_in_window: 0}
  stale: {consecutive: 10, max_in_window: 100}
  heartbeat_timeout: 2.0
  host_heartbeat_ms: 50
  host_heartbeat_timeout: 1.0
  drive_sync_timeout: 1.0
  # No real-time scheduling in the micro-VM: its CPUs are emulated (TCG, ~50x slower), there
  # is no real time to hold, and a periodic thread on SCHED_FIFO whose work takes about its
  # period (the drives' watchdog, the heartbeats) would take a whole vCPU from the host's
  # unpaced loop.
  realtime: {priority: 0, lock_memory: false}
