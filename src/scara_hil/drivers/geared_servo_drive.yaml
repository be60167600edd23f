# A vendor's geared servo module (fictitious: Example Motion GX-40), described as data the way
# you would describe a lab's drives: its own EDS, its own names for CiA 402 objects, and the
# cyclic mapping to configure. Its units are motor-side; the host reads them from the drive
# (0x6076 rated torque in mN·m, 0x608F encoder, 0x6091 gear, 0x607E polarity, 0x607C zero)
# and converts to joint units. firmware_sim emulates it for configs/rig-geared.yaml.
eds: geared_servo_drive.eds
mode_of_operation: 10            # 0x6060: cyclic synchronous torque (CST)

cyclic:
  roles:                         # this EDS names two CiA 402 objects its own way
    velocity: Actual velocity            # 0x606C
    torque: Actual torque                # 0x6077
  rpdo:                          # the vendor's order: target torque first
    - {number: 1, objects: [Target torque, Controlword], transmission: 1}                  # 4 bytes
  tpdo:
    - {number: 1, objects: [Statusword, Position actual value, Actual torque], transmission: 1}   # 8 bytes
    - {number: 2, objects: [Actual velocity], transmission: 1}                             # 4 bytes
