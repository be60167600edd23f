# The realistic HIL set-up on any machine: the emulated drives in their own process, as on a
# lab rig where they are other computers. `scara-hil run rig-process` starts firmware-sim as a
# child process, runs the same start-up checks as on a real rig (doctor), and stops it at the
# end; if the host dies, the child follows. Its plant runs on its own realtime clock.
#
# The bus is scara-hil's python-can interface `local` (scara_hil/can/local_bus.py): SocketCAN
# frames over an interface-local IPv6 multicast group (ff11::, RFC 4291: nothing leaves the
# machine), on a free port chosen for each run, so two runs never share a bus. python-can's
# udp_multicast works too (interface: udp_multicast), at about twice the cost per frame.
# Everything else is configs/paper.yaml.
extends: paper.yaml

bus:
  interface: local
  channel: "ff11::5ca:4111"
  feedback_timeout: 0.002    # s after SYNC; a cycle's exchange between two processes (README, "Timing")
  emulator:
    spawn: true              # firmware-sim as a child process of scara-hil
    clock: realtime          # the plant moves with the wall clock, as a real arm does; an overrun
                             # then costs the learning (README, "Timing"); sync ties it to the cycles
