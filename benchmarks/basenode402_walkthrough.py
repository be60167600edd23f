"""python canopen's BaseNode402 against firmware_sim, step by step, printing what it sees.

    python -m benchmarks.basenode402_walkthrough      (from the repository's root: it uses the tests' master)

The sequence of tests/integration/test_conformance.py (which asserts it): NMT reset and
boot-up, live SDO values before any SYNC, setup_402_state_machine, CST, NMT start, the CiA 402
transitions to Operation Enabled, lock-step cycles (RPDO1 + SYNC) with the TPDO values against
SDO reads of the same objects, and back to Switch On Disabled.
"""
from scara_hil.config import load_experiment
from tests.conftest import PAPER
from tests.integration.test_conformance import CST, BusClock, Rig

OBJECTS = {0x6041: "statusword", 0x6064: "position", 0x606C: "velocity", 0x6077: "torque", 0x6061: "mode",
           0x603F: "error code"}


def main():
    rig = Rig(load_experiment(PAPER))
    try:
        rig.emulator.start()
        master = rig.master()
        node = master.node
        master.reset()
        print(f"NMT reset -> boot-up -> {node.nmt.state}")
        print("SDO before any SYNC: " + ", ".join(f"{name} {node.sdo[i].raw}" for i, name in OBJECTS.items()))
        node.setup_402_state_machine()
        node.op_mode = CST
        print(f"setup_402_state_machine(); op_mode = {node.op_mode} (0x6061 = {node.sdo[0x6061].raw})")
        node.nmt.state = "OPERATIONAL"
        with BusClock(master):
            node.check_statusword()
            print(f"NMT start; state {node.state}")
            for target in ("READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED"):
                node.state = target
                print(f"  -> {node.state} (statusword 0x{node.statusword:04X}, drive: {rig.drive.state.value})")
        for k in range(5):
            report = master.cycle(200)
            print(f"cycle {k}: TPDO statusword 0x{report[0x6041]:04X}, "
                  + ", ".join(f"{OBJECTS[i]} {report[i]}" for i in (0x6064, 0x606C, 0x6077)))
        print("SDO after the last cycle: " + ", ".join(f"{name} {node.sdo[i].raw}" for i, name in OBJECTS.items()))
        with BusClock(master):
            node.state = "SWITCH ON DISABLED"
        print(f"state {node.state}; torque actual value {node.sdo[0x6077].raw}")
    finally:
        rig.close()


if __name__ == "__main__":
    main()
