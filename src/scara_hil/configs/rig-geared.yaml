# The paper's experiment on a lab-style rig: vendor drives (drivers/geared_servo_drive.yaml, its
# own EDS, names and default mapping) on geared joints, emulated by firmware_sim over the
# in-process virtual bus. Only the bus section differs from paper.yaml: the host reads each
# drive's units from its own objects and converts to joint units (joint torque = motor torque
# × gear), configures the mapping, and approaches the trajectory's start from where the arm rests.
extends: paper.yaml

bus:
  channel: scara-hil-geared
  defaults:                  # both joints' drives (ros2_canopen bus.yml style: defaults, then per joint)
    drive: ../drivers/geared_servo_drive.yaml
    identity: {vendor_id: 0x2A5, product_code: 0x4740}   # 0x1018 of the GX-40
    sdo:                     # extra writes at start-up, each read back before anything is enabled
      - {index: 0x605A, subindex: 0, value: 2}         # quick stop option: ramp at 0x6087, then disable
      - {index: 0x6087, subindex: 0, value: 200000}    # torque slope, ‰ of rated per second
  joints:
    - {node_id: 5}
    - {node_id: 6}
  emulator:                  # what the emulated GX-40 modules report (a real rig: nothing here)
    rated_torque: [0.5, 0.2]         # N·m motor rated torque (0x6076: 500 and 200 mN·m)
    gear_ratio: [50, 100]            # motor revolutions per joint revolution (0x6091)
    encoder_counts: [4096, 4096]     # increments per motor revolution (0x608F)
    polarity: [1, -1]                # joint 2's motor is mounted reversed (0x607E = 0xC0)
    zero_offset: [-20000, 150000]    # position actual value at each joint's zero (0x607C)
    start_pose: [0.3, -0.4]          # rad: the arm at rest where it was left, off the trajectory
