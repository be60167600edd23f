"""Scripted-frame unit tests of the host's CAN side: the cyclic exchange, SDO configuration and
the CiA 402 enable/disable sequences, frame by frame (in the style of canopen's test/test_sdo.py).

A ScriptedBus stands in for the wire: each frame the host sends must be the script's next
("tx", can_id, data) step, and the ("rx", ...) steps after it are the drives' answers, fed to
network.notify() before send() returns. No emulator, no notifier thread, no real sleeps: the
code's clocks (time.monotonic / perf_counter / sleep in drive_client and cyclic) are a fake
that advances only when the code sleeps or waits on the bus for a frame that never comes.
"""
import errno
import math
import struct
from pathlib import Path

import can
import canopen
import numpy as np
import pytest

from scara_hil.can import cyclic, drive_client
from scara_hil.can.cyclic import TX_RETRY_S, CyclicExchange
from scara_hil.can.drive_client import DriveClient, DriveError
from scara_hil.drive.cia402 import State
from scara_hil.drive.description import DriveDescription, Scaling
from scara_hil.drive.profile import DriveProfile

DRIVE_YAML = Path(__file__).resolve().parents[1] / "drivers" / "scara_joint_drive.yaml"
TX, RX, FULL, ALWAYS_FULL = "tx", "rx", "full", "always full"


def show(can_id, data) -> str:
    return f"0x{can_id:03X} [{bytes(data).hex(' ')}]"


class ScriptedBus(can.BusABC):
    """The wire, as a script of steps:
    (TX, id, data)            the host must send exactly this frame next;
    (RX, id, data[, t])       a drive answers (network.notify) right after the preceding TX;
    (FULL, id, data)          the host tries to send this frame once and the tx queue refuses it;
    (ALWAYS_FULL, id, data)   the queue refuses this frame every time (the step stays)."""

    def __init__(self, network: canopen.Network, clock: "FakeClock"):
        super().__init__(channel="scripted")
        self.network, self.clock = network, clock
        network.bus = self          # canopen sends through it; connect() is never called
        self.steps: list[tuple] = []
        self.sent: list[tuple[int, bytes]] = []       # what went on the wire, in order
        self.refused: list[tuple[int, bytes]] = []    # sends refused with ENOBUFS

    def expect(self, *steps) -> None:
        for step in steps:
            self.steps.extend(step if isinstance(step, list) else [step])

    def send(self, msg: can.Message, timeout=None) -> None:
        frame = (msg.arbitration_id, bytes(msg.data))
        assert self.steps, f"the host sent {show(*frame)} after the script ended"
        kind, can_id, data = self.steps[0][:3]
        assert kind != RX, f"the host sent {show(*frame)}, the script expects the drive to send first"
        assert frame == (can_id, data), f"the host sent {show(*frame)}, the script expects {show(can_id, data)}"
        if kind in (FULL, ALWAYS_FULL):
            if kind == FULL:
                self.steps.pop(0)
            self.refused.append(frame)
            raise can.CanOperationError("Transmit buffer full", error_code=errno.ENOBUFS)
        self.steps.pop(0)
        self.sent.append(frame)
        while self.steps and self.steps[0][0] == RX:
            _, can_id, data, *stamp = self.steps.pop(0)
            self.network.notify(can_id, bytearray(data), stamp[0] if stamp else 0.0)

    def recv(self, timeout=None):
        """Every answer was notified during send: a wait for more only lets the (fake) time pass."""
        self.clock.sleep(timeout or 0.0)
        return None

    def _recv_internal(self, timeout):
        return None, False

    def assert_done(self) -> None:
        assert not self.steps, f"the host stopped before {[show(*s[1:3]) for s in self.steps]}"


class FakeClock:
    """time.time / monotonic / perf_counter that only move when the code sleeps."""

    def __init__(self):
        self.now = 1000.0
        self.sleeps = 0

    def time(self):
        return self.now

    monotonic = perf_counter = time

    def sleep(self, seconds):
        self.sleeps += 1
        self.now += seconds


# -- CiA 301 SDO frames (expedited), written out from the spec, not from canopen ---------------
def _sdo(command, index, sub, payload=b""):
    return bytes([command]) + index.to_bytes(2, "little") + bytes([sub]) + payload.ljust(4, b"\0")


def _value(value, size):
    return value.to_bytes(size, "little", signed=value < 0)


def sdo_read(node, index, sub, value, size):
    """Upload: request 0x40, expedited answer 0x43/0x4B/0x4F (4/2/1 bytes)."""
    return [(TX, 0x600 + node, _sdo(0x40, index, sub)),
            (RX, 0x580 + node, _sdo(0x43 | (4 - size) << 2, index, sub, _value(value, size)))]


def sdo_write(node, index, sub, value, size):
    """Download: expedited request 0x23/0x2B/0x2F (4/2/1 bytes), answer 0x60."""
    return [(TX, 0x600 + node, _sdo(0x23 | (4 - size) << 2, index, sub, _value(value, size))),
            (RX, 0x580 + node, _sdo(0x60, index, sub))]


def sdo_write_verified(node, index, sub, value, size, reads_back=None):
    return sdo_write(node, index, sub, value, size) + sdo_read(
        node, index, sub, value if reads_back is None else reads_back, size)


def sdo_abort(node, index, sub, code):
    return (RX, 0x580 + node, _sdo(0x80, index, sub, code.to_bytes(4, "little")))


# -- PDOs of drivers/scara_joint_drive.yaml ------------------------------------------------------
SYNC = (TX, 0x80, b"")


def rpdo1(node, controlword, torque):
    return (TX, 0x200 + node, struct.pack("<Hh", controlword, torque))


def tpdo1(node, statusword, position, t=0.0):
    return (RX, 0x180 + node, struct.pack("<Hi", statusword, position), t)


def tpdo2(node, velocity, torque, t=0.0):
    return (RX, 0x280 + node, struct.pack("<ih", velocity, torque), t)


# Statuswords (CiA 402 table 30, with "remote" and, where it applies, "voltage enabled").
SW_SWITCH_ON_DISABLED, SW_READY, SW_SWITCHED_ON, SW_ENABLED = 0x0240, 0x0231, 0x0233, 0x0237
SW_QUICK_STOP, SW_FAULT = 0x0217, 0x0208


# -- fixtures ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def description():
    return DriveDescription.load(DRIVE_YAML)


@pytest.fixture(autouse=True)
def clock(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(cyclic, "time", clock)
    monkeypatch.setattr(drive_client, "time", clock)
    return clock


@pytest.fixture
def network():
    return canopen.Network()


@pytest.fixture
def bus(network, clock):
    bus = ScriptedBus(network, clock)
    yield bus
    bus.shutdown()


def make_drive(network, description, node, joint=None):
    drive = DriveClient(network, DriveProfile(joint or node, node, description, 0x539, 0x5CA1))
    drive.node.sdo.RESPONSE_TIMEOUT = 0.05    # answers are synchronous; a script gap fails fast
    return drive


@pytest.fixture
def drives(network, bus, description):
    one, two = make_drive(network, description, 1), make_drive(network, description, 2)
    one.scaling = Scaling(rated_torque_nm=100.0, counts_per_rev=2**20)
    two.scaling = Scaling(rated_torque_nm=20.0, counts_per_rev=2**17)
    return [one, two]


@pytest.fixture
def exchange(network, bus, drives):
    return CyclicExchange(network, bus, drives, timeout=0.001)


def all_feedback(t=0.0):
    """Both drives' TPDOs: drive 1 enabled at +π/2 rad, −π rad/s, 12.3 N·m; drive 2 switched on
    at −π/2 rad, 2π rad/s, −10 N·m."""
    return [tpdo1(1, SW_ENABLED, 2**18, t), tpdo2(1, -2**19, 123, t),
            tpdo1(2, SW_SWITCHED_ON, -2**15, t), tpdo2(2, 2**17, -500, t)]


def counters(exchange, **nonzero):
    """The exchange's counters must be exactly these, all others zero."""
    expected = {name: 0 for name in exchange.counters.as_dict()} | nonzero
    assert exchange.counters.as_dict() == expected


# == 1. the cyclic exchange ===================================================================
def test_cycle_sends_every_rpdo1_then_one_sync_and_decodes_the_tpdos(exchange, bus):
    bus.expect((TX, 0x201, b"\x0f\x00\xd2\x04"),              # controlword 0x000F, torque +1234 ‰
               (TX, 0x202, b"\x0f\x00\x38\xff"),              # controlword 0x000F, torque −200 ‰
               (TX, 0x80, b""),                               # SYNC, then the drives answer
               tpdo1(1, SW_ENABLED, 2**18, 5.001), tpdo2(1, -2**19, 123, 5.002),
               tpdo1(2, SW_SWITCHED_ON, -2**15, 5.003), tpdo2(2, 2**17, -500, 5.004))
    fb = exchange.cycle([1234, -200])
    bus.assert_done()
    assert [can_id for can_id, _ in bus.sent] == [0x201, 0x202, 0x80]
    np.testing.assert_allclose(fb.q, [math.pi / 2, -math.pi / 2], rtol=1e-12)
    np.testing.assert_allclose(fb.qd, [-math.pi, 2 * math.pi], rtol=1e-12)
    np.testing.assert_allclose(fb.tau, [12.3, -10.0], rtol=1e-12)
    assert fb.states == [State.OPERATION_ENABLED, State.SWITCHED_ON]
    assert not fb.stale and fb.timestamp == 5.004             # the newest TPDO's bus timestamp
    counters(exchange, frames_sent=3, frames_received=4)


def test_cycle_sends_one_controlword_per_drive_when_given_a_list(exchange, bus):
    bus.expect(rpdo1(1, 0x0006, 0), rpdo1(2, 0x0080, -32767), SYNC, *all_feedback())
    fb = exchange.cycle([0, -32767], [0x0006, 0x0080])
    bus.assert_done()
    assert bus.sent[:2] == [(0x201, b"\x06\x00\x00\x00"), (0x202, b"\x80\x00\x01\x80")]
    assert not fb.stale


def test_a_missing_tpdo_makes_the_cycle_stale_and_leaves_no_old_values(exchange, bus):
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *all_feedback(t=1.0))
    assert not exchange.cycle([0, 0]).stale
    feedback = all_feedback(t=2.0)
    del feedback[2]                                           # drive 2's TPDO1 (0x182) is lost
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *feedback)
    fb = exchange.cycle([0, 0])                               # waits the 1 ms timeout for it
    bus.assert_done()
    assert fb.stale
    assert fb.states == [State.OPERATION_ENABLED, None]
    assert fb.q[0] == math.pi / 2 and np.isnan(fb.q[1])       # not cycle 1's value
    assert fb.timestamp == 2.0
    counters(exchange, frames_sent=6, frames_received=7, stale_cycles=1, missing_feedback=1)


def test_a_missing_tpdo2_is_missing_feedback_not_a_malformed_frame(exchange, bus):
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *all_feedback()[:3])   # no 0x282
    fb = exchange.cycle([0, 0])
    bus.assert_done()
    assert fb.stale
    counters(exchange, frames_sent=3, frames_received=3, stale_cycles=1, missing_feedback=1)


def test_a_short_tpdo_is_malformed_and_the_cycle_stale(exchange, bus):
    feedback = all_feedback()
    feedback[2] = (RX, 0x182, struct.pack("<Hi", SW_ENABLED, 0)[:4])   # 4 of TPDO1's 6 bytes
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *feedback)
    fb = exchange.cycle([0, 0])
    bus.assert_done()
    assert fb.stale and fb.states == [State.OPERATION_ENABLED, None] and np.isnan(fb.q[1])
    counters(exchange, frames_sent=3, frames_received=3, malformed_frames=1, stale_cycles=1,
             missing_feedback=1)


def test_a_statusword_of_no_cia402_state_is_malformed_though_nothing_is_missing(exchange, bus):
    feedback = all_feedback()
    feedback[2] = tpdo1(2, 0x0001, 0)           # bits that match no state of table 30
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *feedback)
    fb = exchange.cycle([0, 0])
    bus.assert_done()
    assert fb.stale and fb.states == [State.OPERATION_ENABLED, None]
    counters(exchange, frames_sent=3, frames_received=4, malformed_frames=1, stale_cycles=1)


def test_a_tpdo_when_no_cycle_waits_is_late_and_not_used(exchange, bus, network):
    network.notify(0x181, bytearray(struct.pack("<Hi", SW_ENABLED, 1)), 0.0)     # before any cycle
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *all_feedback()[:2])   # drive 2 silent
    fb = exchange.cycle([0, 0])
    assert fb.stale and fb.states == [State.OPERATION_ENABLED, None]
    assert fb.q[0] == math.pi / 2                             # this cycle's TPDO, not the early one
    for frame in all_feedback()[2:]:                                           # after its cycle
        network.notify(frame[1], bytearray(frame[2]), 0.0)
    bus.assert_done()
    counters(exchange, frames_sent=3, frames_received=2, late_frames=3, stale_cycles=1,
             missing_feedback=1)


def test_a_full_tx_queue_is_retried_and_the_cycle_completes(exchange, bus):
    command = rpdo1(1, 0x0F, 100)
    bus.expect((FULL, *command[1:]), command, rpdo1(2, 0x0F, 0), SYNC, *all_feedback())
    fb = exchange.cycle([100, 0])
    bus.assert_done()
    assert bus.refused == [command[1:]] and [i for i, _ in bus.sent] == [0x201, 0x202, 0x80]
    assert not fb.stale
    counters(exchange, frames_sent=3, frames_received=4, tx_queue_full=1)


def test_a_tx_queue_that_stays_full_loses_the_cycle_and_sends_no_sync(exchange, bus, clock):
    stuck = rpdo1(2, 0x0F, 0)
    bus.expect(rpdo1(1, 0x0F, 0), (ALWAYS_FULL, *stuck[1:]))
    start = clock.now
    fb = exchange.cycle([0, 0])
    assert bus.steps == [(ALWAYS_FULL, *stuck[1:])]
    assert bus.sent == [(0x201, b"\x0f\x00\x00\x00")]           # no 0x202, and no SYNC
    assert len(bus.refused) >= 2 and set(bus.refused) == {stuck[1:]}
    assert TX_RETRY_S < clock.now - start < 2 * TX_RETRY_S      # retried for TX_RETRY_S, then gave up
    assert fb.stale and np.isnan(fb.q).all() and fb.states == [None, None]
    assert fb.timestamp == clock.now            # no feedback at all: stamped with the send time
    counters(exchange, frames_sent=1, tx_queue_full=len(bus.refused), tx_lost_cycles=1, stale_cycles=1,
             missing_feedback=1)                # 0x201 went out: counted as sent


def test_other_bus_errors_are_raised_not_retried(exchange, bus):
    def send(msg, timeout=None):
        raise can.CanOperationError("Network is down", error_code=errno.ENETDOWN)
    bus.send = send
    with pytest.raises(can.CanOperationError, match="Network is down"):
        exchange.cycle([0, 0])
    assert exchange.counters.tx_queue_full == 0


# == 2. configuration by SDO ==================================================================
NODE = 2
# 0x6076 = 20 000 mN·m, 0x608F = 2^20 increments per 4 revolutions
SCALING_READS = (sdo_read(NODE, 0x6076, 0, 20000, 4) + sdo_read(NODE, 0x608F, 1, 2**20, 4)
                 + sdo_read(NODE, 0x608F, 2, 4, 4))
# CST: 0x6502 says the drive has it (bit 9), 0x6060 written and read back, 0x6061 reports it
MODE_SET = sdo_read(NODE, 0x6502, 0, 0x200, 4) + sdo_write_verified(NODE, 0x6060, 0, 10, 1) + sdo_read(
    NODE, 0x6061, 0, 10, 1)


def test_a_value_that_reads_back_different_is_a_drive_error(network, bus, description):
    drive = make_drive(network, description, NODE)
    bus.expect(SCALING_READS, MODE_SET,
               sdo_write_verified(NODE, 0x6072, 0, 10000, 2, reads_back=5000))
    with pytest.raises(DriveError, match=r"^joint 2 \(node 2\): 0x6072:0 \(Max torque\) reads back 5000, "
                                         r"written 10000$"):
        drive.configure(200.0, 0.0025, 50)
    bus.assert_done()


def test_a_drive_without_cst_is_sent_no_mode(network, bus, description):
    """0x6502 says cyclic synchronous position alone: nothing is written after reading it."""
    drive = make_drive(network, description, NODE)
    bus.expect(SCALING_READS, sdo_read(NODE, 0x6502, 0, 0x80, 4))
    with pytest.raises(DriveError, match=r"does not support mode 10 \(0x6502 = 0x80: modes \[8\]\)"):
        drive.configure(200.0, 0.0025, 50)
    bus.assert_done()


def test_a_torque_limit_outside_0x6072_is_refused_before_any_write(network, bus, description):
    drive = make_drive(network, description, NODE)
    bus.expect(SCALING_READS)
    with pytest.raises(DriveError, match=r"torque limit 2000 N·m is 100000 ‰ of its rated 20 N·m"):
        drive.configure(2000.0, 0.0025, 50)
    bus.assert_done()


# == 3. the CiA 402 state machine by SDO ======================================================
def read_status(word, node=1):
    return sdo_read(node, 0x6041, 0, word, 2)


def command(word, node=1):
    return sdo_write(node, 0x6040, 0, word, 2)


def controlwords(bus, node=1):
    return [int.from_bytes(data[4:6], "little") for can_id, data in bus.sent
            if can_id == 0x600 + node and data[:4] == b"\x2b\x40\x60\x00"]


@pytest.fixture
def drive(network, bus, description):
    return make_drive(network, description, 1)


def test_enable_walks_shutdown_switch_on_enable_operation(drive, bus):
    bus.expect(read_status(SW_SWITCH_ON_DISABLED),
               command(0x06), read_status(SW_READY),
               command(0x07), read_status(SW_READY), read_status(SW_SWITCHED_ON),   # one poll later
               command(0x0F), read_status(SW_ENABLED))
    drive.enable()
    bus.assert_done()
    assert controlwords(bus) == [0x06, 0x07, 0x0F]


def test_enable_leaves_an_enabled_drive_alone(drive, bus):
    bus.expect(read_status(SW_ENABLED))
    drive.enable()
    bus.assert_done()
    assert controlwords(bus) == []


def test_enable_resets_a_fault_by_a_rising_edge_first(drive, bus):
    bus.expect(read_status(SW_FAULT), command(0x00),
               command(0x80), read_status(SW_SWITCH_ON_DISABLED),
               command(0x06), read_status(SW_READY),
               command(0x07), read_status(SW_SWITCHED_ON),
               command(0x0F), read_status(SW_ENABLED))
    drive.enable()
    bus.assert_done()
    assert controlwords(bus) == [0x00, 0x80, 0x06, 0x07, 0x0F]


def test_enable_is_a_drive_error_when_the_drive_never_reaches_the_next_state(drive, bus, clock):
    # Polled every 1 ms (fake clock) with a 3.5 ms timeout: at 0, 1, 2, 3 ms, then 4 ms is past it.
    bus.expect(read_status(SW_SWITCH_ON_DISABLED), command(0x06),
               *[read_status(SW_SWITCH_ON_DISABLED) for _ in range(5)])
    with pytest.raises(DriveError, match=r"^joint 1 \(node 1\): controlword 0x0006 should lead to "
                                         r"'ready to switch on', the drive is in 'switch on disabled'$"):
        drive.enable(timeout=0.0035)
    bus.assert_done()
    assert controlwords(bus) == [0x06]         # gave up: no switch on after a failed shutdown


def test_disable_quick_stops_an_enabled_drive_then_disables_voltage(drive, bus):
    bus.expect(read_status(SW_ENABLED), command(0x02),
               command(0x00), read_status(SW_QUICK_STOP), read_status(SW_SWITCH_ON_DISABLED))
    drive.disable()
    bus.assert_done()
    assert controlwords(bus) == [0x02, 0x00]


def test_disable_of_a_drive_not_enabled_only_disables_voltage_and_checks_it(drive, bus):
    bus.expect(read_status(SW_SWITCHED_ON), command(0x00), *[read_status(SW_SWITCHED_ON) for _ in range(2)])
    with pytest.raises(DriveError, match=r"controlword 0x0000 should lead to 'switch on disabled', "
                                         r"the drive is in 'switched on'"):
        drive.disable(timeout=0.0005)
    bus.assert_done()
    assert controlwords(bus) == [0x00]


def test_a_flooded_bus_ends_the_cycle_stale_on_time(network, clock, drives):
    """Someone floods the bus with a frame nobody listens for (0x7E5, each taking its 47 µs of
    wire time) and drive 2 is silent: the cycle still ends at its feedback timeout (and the
    few frames it reads after it, in case its own thread was late), stale, and between cycles
    the loop dispatches a bounded number of frames instead of reading forever."""
    class Flood(ScriptedBus):
        def recv(self, timeout=None):
            self.read += 1
            self.clock.sleep(47e-6)
            return can.Message(arbitration_id=0x7E5, data=b"\xff" * 8, is_extended_id=False)

    bus = Flood(network, clock)
    bus.read = 0
    exchange = CyclicExchange(network, bus, drives, timeout=0.001)
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *all_feedback()[:2])     # drive 2: nothing
    started = clock.now
    fb = exchange.cycle([0, 0])
    assert fb.stale and fb.q[0] == math.pi / 2 and np.isnan(fb.q[1])
    after = cyclic.QUEUED_AFTER_DEADLINE
    assert clock.now - started == pytest.approx((cyclic.DRAIN_MAX + after) * 47e-6 + 0.001, abs=50e-6)
    assert bus.read == cyclic.DRAIN_MAX + math.ceil(0.001 / 47e-6) + after
    bus.shutdown()


def test_feedback_queued_while_the_host_was_preempted_past_its_timeout_is_fresh(network, clock, drives):
    """The drives answer the SYNC at once, but the host's thread loses the CPU for 2 ms (twice
    its feedback timeout) before it reads them: the TPDOs were on the bus in time, so the
    cycle is complete, not stale with its own feedback counted late at the next cycle."""
    class Preempted(ScriptedBus):
        def send(self, msg, timeout=None):
            notify, queue = self.network.notify, self.queue
            self.network.notify = lambda can_id, data, t: queue.append(
                can.Message(arbitration_id=can_id, data=data, timestamp=t, is_extended_id=False))
            try:
                super().send(msg, timeout)
            finally:
                self.network.notify = notify

        def recv(self, timeout=None):
            if self.queue:
                self.clock.sleep(0.002)
                return self.queue.pop(0)
            return super().recv(timeout)

    bus = Preempted(network, clock)
    bus.queue = []
    exchange = CyclicExchange(network, bus, drives, timeout=0.001)
    bus.expect(rpdo1(1, 0x0F, 0), rpdo1(2, 0x0F, 0), SYNC, *all_feedback())
    fb = exchange.cycle([0, 0])
    bus.assert_done()
    assert not fb.stale
    np.testing.assert_allclose(fb.q, [math.pi / 2, -math.pi / 2], rtol=1e-12)
    counters(exchange, frames_sent=3, frames_received=4)
    bus.shutdown()


def test_a_unit_from_a_manufacturer_object_is_read_there(network, bus, tmp_path):
    """units: {rated_torque_nm: "0x3001:5"}: the rated torque is read from the vendor's object
    (mN·m, as 0x6076 holds it), not from 0x6076; the rest as before."""
    from scara_hil.drive.profile import ObjectRef, UnitOverrides

    eds = tmp_path / "vendor.eds"
    subs = "".join(f"\n[3001sub{s}]\nParameterName=motor data {s}\nObjectType=0x7\nDataType=0x0007\n"
                   f"AccessType=ro\nDefaultValue={5 if s == 0 else 0}\nPDOMapping=0\n" for s in range(6))
    eds.write_text(DRIVE_YAML.with_name("scara_joint_drive.eds").read_text()
                   + "\n[3001]\nParameterName=Motor data\nObjectType=0x9\nSubNumber=6\n" + subs)
    vendor = DriveDescription.load(DRIVE_YAML, eds=eds)
    drive = DriveClient(network, DriveProfile(NODE, NODE, vendor, 0x539, 0x5CA1,
                                              units=UnitOverrides(rated_torque_nm=ObjectRef(0x3001, 5))))
    drive.node.sdo.RESPONSE_TIMEOUT = 0.05
    bus.expect(sdo_read(NODE, 0x3001, 5, 12500, 4), sdo_read(NODE, 0x608F, 1, 2**20, 4),
               sdo_read(NODE, 0x608F, 2, 4, 4))
    scaling = drive.read_scaling()
    bus.assert_done()
    assert scaling.rated_torque_nm == 12.5 and scaling.counts_per_rev == 2**18
