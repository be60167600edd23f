"""firmware_sim toward any CANopen master: python canopen's BaseNode402 drives an emulated joint
in cyclic synchronous torque mode the way canopen's documentation does (network on the bus,
node = BaseNode402(id, EDS), NMT reset and boot-up, setup_402_state_machine(), op_mode, state).
canopen leaves synchronous RPDOs to the application: the test sends RPDO1 and SYNC itself.

Nothing here waits on a bare sleep: each wait is for an event, with a deadline (canopen's own
waits are given long ones), so a loaded machine makes these tests slower, not flaky.
"""
import collections
import threading
import time
import uuid
from dataclasses import replace

import can
import canopen
import pytest
from canopen.sdo import SdoAbortedError

from firmware_sim import ArmEmulator
from scara_hil.drive import cob_id
from scara_hil.drive.cia402 import State, state_of

CST = "CYCLIC SYNCHRONOUS TORQUE"
SYNC_TIMEOUT = 1.0           # s: the drives' SYNC/RPDO watchdog, long enough for a loaded machine
HOST, CONSUMER_MS = 0x7F, 500          # the host's heartbeat as the drive consumes it (0x1016)
TORQUE = 200                 # per mille of rated torque
DEADLINE = 10.0              # s: the longest any one wait may take


def wait_for(condition, what: str, timeout: float = DEADLINE) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} within {timeout:g} s")
        time.sleep(0.001)


class Master:
    """A CANopen master on its own bus: canopen's Network with the drive as a BaseNode402. It
    keeps every frame the drive sends, in order, and what each TPDO reported."""

    def __init__(self, channel: str, drive):
        self.channel = channel
        self.network = canopen.Network()
        self.network.connect(interface="virtual", channel=channel)
        self.node = canopen.BaseNode402(drive.node_id, str(drive.description.eds))
        self.network.add_node(self.node)
        self.node.sdo.RESPONSE_TIMEOUT = 2.0
        for timeout in ("TIMEOUT_CHECK_TPDO", "TIMEOUT_SWITCH_STATE_SINGLE", "TIMEOUT_SWITCH_OP_MODE"):
            setattr(self.node, timeout, 2.0)
        self.node.TIMEOUT_SWITCH_STATE_FINAL = DEADLINE
        sent_by_drive = cob_id.sent_by(drive.node_id)
        self.frames = []                               # (COB-ID, data) of every frame the drive sent
        self.network.notifier.add_listener(
            lambda msg: msg.arbitration_id in sent_by_drive and self.frames.append((msg.arbitration_id, bytes(msg.data))))
        self.booted = threading.Event()
        # after add_node: canopen's NMT master has taken the boot-up in when this sees it
        self.network.subscribe(cob_id.heartbeat(drive.node_id), self._on_heartbeat)
        self.received = collections.Counter()          # TPDO COB-ID -> how many came
        self.reported = {}                             # object index -> value in the last TPDO
        for tpdo in self.node.tpdo.values():
            tpdo.add_callback(self._on_tpdo)

    def _on_heartbeat(self, can_id, data, timestamp):
        if data[:1] == b"\x00":
            self.booted.set()

    def _on_tpdo(self, tpdo):
        self.reported.update({var.index: var.raw for var in tpdo})
        self.received[tpdo.cob_id] += 1

    def reset(self) -> None:
        """NMT reset node and its boot-up, watched from before the command (none is missed)."""
        self.booted.clear()
        self.node.nmt.state = "RESET"
        assert self.booted.wait(DEADLINE), "no boot-up after NMT reset"
        assert self.node.nmt.state == "PRE-OPERATIONAL"

    def bring_up(self) -> None:
        """As canopen's documentation has it: PDOs read from the drive, CST, NMT start,
        Operation Enabled."""
        self.node.setup_402_state_machine()
        self.node.op_mode = CST
        self.node.nmt.state = "OPERATIONAL"
        with BusClock(self):
            self.node.state = "OPERATION ENABLED"

    def cycle(self, torque: int = 0) -> dict:
        """One lock-step cycle: RPDO1 (the controlword canopen's state machine left in it, and
        the target torque), SYNC, and every enabled TPDO of that SYNC; what they reported."""
        self.node.rpdo[1]["Target torque"].raw = torque
        cobs = [tpdo.cob_id for tpdo in self.node.tpdo.values() if tpdo.enabled]
        before = {cob: self.received[cob] for cob in cobs}
        self.node.rpdo[1].transmit()
        self.network.sync.transmit()
        wait_for(lambda: all(self.received[cob] > before[cob] for cob in cobs), "TPDOs after the SYNC")
        return dict(self.reported)

    def emergency(self, code: int):
        wait_for(lambda: any(e.code == code for e in self.node.emcy.log), f"EMCY 0x{code:04X}")
        return next(e for e in self.node.emcy.log if e.code == code)

    def history(self) -> list[int]:
        """0x1003, the pre-defined error field: newest first."""
        sdo = self.node.sdo[0x1003]
        return [sdo[sub].raw for sub in range(1, sdo[0].raw + 1)]

    def close(self) -> None:
        self.network.disconnect()


class BusClock:
    """RPDO1 then SYNC every period from a thread, while canopen's 402 state machine blocks
    waiting for the next TPDO-reported statusword."""

    def __init__(self, master: Master, period: float = 0.005):
        self.master, self.period = master, period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bus clock", daemon=True)

    def _run(self):
        while not self._stop.wait(self.period):
            self.master.node.rpdo[1].transmit()
            self.master.network.sync.transmit()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(DEADLINE)
        # The drive answers in order: once this SDO answer is in, so are the TPDOs of the last SYNC.
        self.master.node.sdo[0x1000].raw


class Rig:
    """The emulator, not yet started, on a private virtual channel; master() connects a host."""

    def __init__(self, experiment, **options):
        self.channel = f"conformance-{uuid.uuid4().hex[:8]}"
        plant = experiment.with_plant(safety=replace(experiment.safety, drive_sync_timeout=SYNC_TIMEOUT))
        self.bus = can.Bus(interface="virtual", channel=self.channel)
        self.emulator = ArmEmulator(plant, self.bus, clock="sync", **options)
        self.drive = self.emulator.drives[0]           # joint 1, the node the master drives
        self.masters = []

    def master(self) -> Master:
        self.masters.append(Master(self.channel, self.drive))
        return self.masters[-1]

    def close(self):
        for master in self.masters:
            master.close()
        self.emulator.stop()
        self.bus.shutdown()


@pytest.fixture
def rig(paper):
    made = []

    def make(**options) -> Rig:
        made.append(Rig(paper, **options))
        return made[-1]
    yield make
    for r in made:
        r.close()


def test_nothing_is_answered_before_the_boot_up_and_everything_right_after(rig):
    r = rig()
    master, drive = r.master(), r.drive
    dispatched = []                                    # frames the emulator has handled, in order
    r.emulator.network.notifier.add_listener(lambda msg: dispatched.append(msg.arbitration_id))
    master.network.send_message(cob_id.SDO_REQUEST + drive.node_id, b"\x40\x00\x10\x00\x00\x00\x00\x00")  # upload 0x1000
    master.network.send_message(0, bytes([1, drive.node_id]))              # NMT start
    wait_for(lambda: 0 in dispatched, "NMT command handled by the emulator")
    assert drive.nmt_state == "INITIALISING"           # the NMT start was ignored, not applied

    def start_at_once(can_id, data, timestamp):        # the fastest master: start on the boot-up
        if data[:1] == b"\x00":
            master.network.send_message(0, bytes([1, drive.node_id]))
    master.network.subscribe(cob_id.heartbeat(drive.node_id), start_at_once)
    r.emulator.start()
    assert master.booted.wait(DEADLINE)
    assert master.frames[0] == (cob_id.heartbeat(drive.node_id), b"\x00")   # the drive's first frame
    assert master.node.sdo[0x1018][1].raw == 0x539     # the SDO server is live at the boot-up,
    upload_0x1000 = (cob_id.SDO_RESPONSE + drive.node_id, b"\x00\x10")
    assert not any((cob, data[1:3]) == upload_0x1000 for cob, data in master.frames)   # never answered
    wait_for(lambda: drive.nmt_state == "OPERATIONAL", "the master's NMT start")
    master.node.tpdo.read()                            # the drive stays started (boot() did not undo it)
    master.node.rpdo.read()
    assert state_of(master.cycle()[0x6041]) is State.SWITCH_ON_DISABLED     # and SYNC is heard
    assert drive.nmt_state == "OPERATIONAL"


def test_cst_sequence_with_base_node402_and_live_sdo_values(rig):
    r = rig()
    r.emulator.start()
    master, drive = r.master(), r.drive
    node = master.node
    q0, qd0 = r.emulator.physics.state[0], r.emulator.physics.state[2]
    master.reset()
    assert drive.nmt_state == "PRE-OPERATIONAL"
    # Before any SYNC, the encoder as sampled at power-on (the arm moves: qd0 != 0).
    assert node.sdo[0x6064].raw == drive.scaling.position_to_wire(q0)
    assert node.sdo[0x606C].raw == drive.scaling.velocity_to_wire(qd0) != 0

    node.setup_402_state_machine()
    assert 0x6041 in node.tpdo_pointers and 0x6040 in node.rpdo_pointers
    node.op_mode = CST
    assert node.op_mode == CST and node.sdo[0x6061].raw == 10 and drive.mode == 10
    node.nmt.state = "OPERATIONAL"
    wait_for(lambda: drive.nmt_state == "OPERATIONAL", "NMT start")
    with BusClock(master):
        node.check_statusword()
        assert node.state == "SWITCH ON DISABLED"
        for target, state in (("READY TO SWITCH ON", State.READY_TO_SWITCH_ON),
                              ("SWITCHED ON", State.SWITCHED_ON),
                              ("OPERATION ENABLED", State.OPERATION_ENABLED)):
            node.state = target
            assert node.state == target and drive.state is state

    reports = [master.cycle(TORQUE) for _ in range(10)]
    assert all(state_of(rep[0x6041]) is State.OPERATION_ENABLED for rep in reports)
    assert all(rep[0x6077] == TORQUE for rep in reports)                   # applied at its SYNC
    positions, velocities = [rep[0x6064] for rep in reports], [rep[0x606C] for rep in reports]
    assert all(a < b for a, b in zip(positions, positions[1:]))            # the joint turns
    assert len(set(velocities)) == len(velocities)
    last = reports[-1]
    for index in (0x6041, 0x6064, 0x606C, 0x6077):                         # SDO reads what the TPDOs said
        assert node.sdo[index].raw == last[index], hex(index)
    assert node.sdo[0x6061].raw == 10 and node.sdo[0x603F].raw == 0

    with BusClock(master):
        node.state = "SWITCH ON DISABLED"
        assert node.state == "SWITCH ON DISABLED" and drive.state is State.SWITCH_ON_DISABLED
    assert drive.applied_torque == 0 and node.sdo[0x6077].raw == 0


def enabled(rig):
    """The emulator started and its drive brought up to Operation Enabled by a master."""
    r = rig()
    r.emulator.start()
    master = r.master()
    master.reset()
    master.bring_up()
    return r, master


def test_a_lost_sync_is_an_emcy_and_a_restarted_host_reads_why(rig):
    r, master = enabled(rig)
    for _ in range(3):
        master.cycle(TORQUE)
    stopped = time.monotonic()                         # no SYNC, no RPDO from here on
    emcy = master.emergency(0x8250)                    # RPDO timeout
    assert time.monotonic() - stopped > SYNC_TIMEOUT / 2       # the watchdog's timeout, not at once
    assert emcy.register & 0x11 == 0x11                # generic and communication error
    sdo = master.node.sdo
    assert sdo[0x603F].raw == 0x8250 and master.history() == [0x8250] and sdo[0x1001].raw & 0x11 == 0x11
    wait_for(lambda: state_of(sdo[0x6041].raw) is State.SWITCH_ON_DISABLED, "the quick stop (0x6007 = 3) to end")
    assert r.drive.applied_torque == 0
    master.close()

    again = r.master()                                 # the host restarted: why did the drive stop?
    assert again.node.sdo[0x603F].raw == 0x8250 and again.history() == [0x8250]
    again.reset()                                      # still there after an NMT reset
    assert again.node.sdo[0x603F].raw == 0x8250 and again.history() == [0x8250]
    again.node.sdo[0x1003][0].raw = 0                  # CiA 301: writing 0 clears the history
    assert again.history() == []
    with pytest.raises(SdoAbortedError) as refused:
        again.node.sdo[0x1003][0].raw = 1
    assert refused.value.code == 0x06090030


def test_a_lost_host_heartbeat_is_an_emcy_and_the_history_lists_the_newest_first(rig):
    r = rig()
    r.emulator.start()
    master = r.master()
    node = master.node
    master.reset()
    node.sdo[0x1016][1].raw = HOST << 16 | CONSUMER_MS
    beat = master.network.send_periodic(cob_id.heartbeat(HOST), [0x05], 0.02)
    master.bring_up()
    with BusClock(master):                             # SYNC and RPDOs go on: only the heartbeat stops
        beat.stop()
        emcy = master.emergency(0x8130)                # heartbeat error
        wait_for(lambda: node.state == "SWITCH ON DISABLED", "the quick stop to end")
    assert emcy.register & 0x11 == 0x11
    assert node.sdo[0x603F].raw == 0x8130 and master.history() == [0x8130]

    beat = master.network.send_periodic(cob_id.heartbeat(HOST), [0x05], 0.02)    # the host is back
    with BusClock(master):
        node.state = "OPERATION ENABLED"
    master.emergency(0x8250)                           # and now the SYNC stops
    assert node.sdo[0x603F].raw == 0x8250 and master.history() == [0x8250, 0x8130]
    beat.stop()


def test_an_unsupported_mode_of_operation_is_refused(rig):
    r = rig()
    r.emulator.start()
    master = r.master()
    node = master.node
    master.reset()
    node.setup_402_state_machine()
    node.op_mode = CST
    assert node.sdo[0x6502].raw == 0x200               # CST alone is advertised ...
    with pytest.raises(TypeError):
        node.op_mode = "PROFILED POSITION"             # ... so canopen refuses the rest itself
    with pytest.raises(SdoAbortedError) as refused:    # a plain SDO write is refused by the drive
        node.sdo[0x6060].raw = 1
    assert refused.value.code == 0x06090030
    assert node.op_mode == CST and node.sdo[0x6060].raw == 10


def test_a_remap_in_pre_operational_is_honoured_after_a_restart(rig):
    r = rig()
    r.emulator.start()
    master, drive = r.master(), r.drive
    node = master.node
    master.reset()
    master.bring_up()
    assert set(master.cycle(TORQUE)) == {0x6041, 0x6064, 0x606C, 0x6077}     # the default mapping
    with BusClock(master):
        node.state = "SWITCH ON DISABLED"
    node.nmt.state = "PRE-OPERATIONAL"
    wait_for(lambda: drive.nmt_state == "PRE-OPERATIONAL", "NMT pre-operational")

    node.tpdo.read()
    for number, names in ((1, ["Statusword", "Modes of operation display", "Error code"]),
                          (2, ["Position actual value", "Velocity actual value"]),
                          (3, ["Torque actual value"])):
        node.tpdo[number].clear()
        for name in names:
            node.tpdo[number].add_variable(name)
        node.tpdo[number].trans_type = 1
        node.tpdo[number].enabled = True
    node.tpdo.save()
    node.setup_402_state_machine()                     # read back from the drive
    assert [[var.index for var in node.tpdo[n]] for n in (1, 2, 3)] == [[0x6041, 0x6061, 0x603F],
                                                                       [0x6064, 0x606C], [0x6077]]
    assert node.tpdo[3].cob_id == 0x380 + drive.node_id           # CiA 301's predefined COB-ID
    node.nmt.state = "OPERATIONAL"
    with BusClock(master):
        node.state = "OPERATION ENABLED"
    frames_before = len(master.frames)
    reported = master.cycle(TORQUE)
    sizes = {cob: len(data) for cob, data in master.frames[frames_before:]}
    assert sizes == {0x180 + drive.node_id: 5, 0x280 + drive.node_id: 8, 0x380 + drive.node_id: 2}
    assert reported[0x6077] == TORQUE and reported[0x6061] == 10 and reported[0x603F] == 0
    for index in (0x6041, 0x6061, 0x6064, 0x606C, 0x6077, 0x603F):      # each as SDO reads it
        assert node.sdo[index].raw == reported[index], hex(index)


def test_a_mapping_the_drive_cannot_send_is_refused_by_sdo_abort(rig):
    r = rig()
    r.emulator.start()
    master = r.master()
    sdo = master.node.sdo
    master.reset()
    sdo[0x1801][1].raw = sdo[0x1801][1].raw | 0x80000000     # CiA 301: the PDO invalid first
    sdo[0x1A01][0].raw = 0
    for sub, word in enumerate((0x60640020, 0x606C0020, 0x60410010), start=1):   # 80 bits
        sdo[0x1A01][sub].raw = word
    with pytest.raises(SdoAbortedError) as refused:
        sdo[0x1A01][0].raw = 3
    assert refused.value.code == 0x06040042
    sdo[0x1A01][1].raw = 0x60760020                    # motor rated torque: not mappable
    with pytest.raises(SdoAbortedError) as refused:
        sdo[0x1A01][0].raw = 1
    assert refused.value.code == 0x06040041
    assert sdo[0x1A01][0].raw == 0


def test_a_mapping_changes_only_in_cia_301_order(rig):
    """Invalid PDO, count 0, entries, count: a write out of that order is refused (0x06010000)
    and the PDO keeps the mapping it had."""
    r = rig()
    r.emulator.start()
    master = r.master()
    sdo = master.node.sdo
    master.reset()
    before = [sdo[0x1A01][sub].raw for sub in range(sdo[0x1A01][0].raw + 1)]
    assert not sdo[0x1801][1].raw & 0x80000000                # TPDO2 valid, as the EDS has it
    for sub, value in ((0, 0), (1, 0x60770010)):              # count or entry while valid
        with pytest.raises(SdoAbortedError) as refused:
            sdo[0x1A01][sub].raw = value
        assert refused.value.code == 0x06010000
    sdo[0x1801][1].raw |= 0x80000000
    with pytest.raises(SdoAbortedError) as refused:           # invalid, but its count still set
        sdo[0x1A01][1].raw = 0x60770010
    assert refused.value.code == 0x06010000
    assert [sdo[0x1A01][sub].raw for sub in range(sdo[0x1A01][0].raw + 1)] == before
    sdo[0x1A01][0].raw = 0                                    # the order: count 0, entry, count
    sdo[0x1A01][1].raw = 0x60770010
    sdo[0x1A01][0].raw = 1
    assert [sdo[0x1A01][sub].raw for sub in range(2)] == [1, 0x60770010]


def test_a_cleared_fault_is_said_with_an_error_reset_emcy(rig):
    """CiA 301: when the error goes, EMCY 0x0000 with the error register cleared."""
    r, master = enabled(rig)
    master.cycle(TORQUE)
    r.drive.emergency(0x2310, fault=True)                     # over-current: the drive faults
    assert master.emergency(0x2310).register & 0x03 == 0x03
    assert state_of(master.cycle(0)[0x6041]) is State.FAULT  # the master sees the fault
    assert not any(e.code == 0x0000 for e in master.node.emcy.log)       # no reset said before the reset
    with BusClock(master):
        master.node.state = "OPERATION ENABLED"               # canopen's 402 machine: fault reset first
    reset = master.emergency(0x0000)
    assert reset.register == 0 and master.node.sdo[0x1001].raw == 0 and master.node.sdo[0x603F].raw == 0
    codes = [e.code for e in master.node.emcy.log]
    assert codes.index(0x0000) > codes.index(0x2310)


def test_an_rpdo_that_stops_past_its_event_timer_is_an_emcy(rig):
    """0x1400:5, deadline monitoring: RPDO1 set to 250 ms (a loaded machine's gap between two
    RPDOs stays below it); with SYNC still coming the drive reports the RPDO timeout well
    before its SYNC watchdog (SYNC_TIMEOUT) would."""
    r = rig()
    r.emulator.start()
    master = r.master()
    node = master.node
    master.reset()
    node.sdo[0x1400][5].raw = 250
    master.bring_up()
    before_last_rpdo = time.monotonic()
    master.cycle(TORQUE)                               # the last RPDO
    stop = threading.Event()

    def sync_only():                                   # SYNC every 5 ms, no RPDO
        while not stop.wait(0.005):
            master.network.sync.transmit()
    clock = threading.Thread(target=sync_only, daemon=True)
    clock.start()
    try:
        master.emergency(0x8250)
        waited = time.monotonic() - before_last_rpdo
    finally:
        stop.set()
        clock.join(DEADLINE)
    assert 0.25 <= waited < SYNC_TIMEOUT               # the event timer: not before it, nor the SYNC watchdog
    assert node.sdo[0x603F].raw == 0x8250
    wait_for(lambda: r.drive.state is not State.OPERATION_ENABLED, "the drive to leave operation enabled")
