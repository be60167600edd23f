# The CI stage on a real kernel SocketCAN interface (vcan0), run inside a micro-VM whose
# processor is emulated (qemu TCG, no KVM here): Python runs several times slower than on the
# host, so this stage trades the paper's 2.5 ms for a period the VM can hold. Everything else
# is the paper's experiment (configs/paper.yaml).
extends: paper.yaml

sample_period: 0.005         # s (200 Hz): the VM holds it (see README, "The vcan stage")
trials: 8

bus:
  interface: socketcan
  channel: vcan0
  feedback_timeout: 0.003    # s after SYNC: firmware-sim answers from its own process
  emulator:
    clock: sync              # each SYNC advances the plant one period, whatever the VM's speed

safety:
  # The VM's stalls are longer than the host's: policies that measure more than they judge.
  overrun: {consecutive: 20, max_in_window: 100}
  stale: {consecutive: 10, max_in_window: 100}
  window: 200
  heartbeat_timeout: 1.0
  host_heartbeat_ms: 50
  host_heartbeat_timeout: 1.0
  drive_sync_timeout: 1.0
