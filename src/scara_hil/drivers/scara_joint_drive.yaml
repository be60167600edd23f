# The SCARA joint drive, described as data: read by the host (scara_hil.can) and by the drive
# emulator (firmware_sim) alike, so the two sides of the wire cannot disagree.
eds: scara_joint_drive.eds       # the object dictionary (CiA 306 EDS), beside this file
mode_of_operation: 10            # 0x6060: cyclic synchronous torque (CST)

# The cyclic exchange the host configures by SDO at start-up (0x1400-0x1A03), every PDO
# synchronous (transmission type 1). Each PDO fits 8 bytes; COB-IDs are the CiA 301 defaults.
# Objects by role (the CiA 402 object that holds it: 0x6040, 0x6071, 0x6041, 0x6064, 0x606C,
# 0x6077, whatever the EDS calls it), so the mapping fits another vendor's EDS as it is.
cyclic:
  rpdo:
    - {number: 1, objects: [controlword, target_torque]}          # 4 bytes
  tpdo:
    - {number: 1, objects: [statusword, position]}                # 6 bytes
    - {number: 2, objects: [velocity, torque]}                    # 6 bytes

# Units on the wire (CiA 402):
#   torque (0x6071, 0x6072, 0x6077): 0.1 % (per mille) of the motor rated torque 0x6076 (mN·m)
#   position (0x6064): encoder increments, 0x608F sub 1 per 0x608F sub 2 revolutions
#   velocity (0x606C): encoder increments per second
