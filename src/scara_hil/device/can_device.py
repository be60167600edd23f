"""The CAN joint drives as a Device: CANopen start-up, CiA 402 enable, SYNC-driven cycles.

Sealed: whatever goes wrong below (a drive's refusal, DriveError; the interface's, can.CanError)
leaves as DeviceFault, and the dispatch thread and the periodic sends are stopped before the
caller may shut the bus, on every path out of open() and in close().

Who reads the bus: a notifier thread while SDO and NMT wait for answers (start-up, enable,
recovery's state reads, disable); the loop's own thread in the cyclic phase (can/cyclic.py),
so a TPDO reaches the loop without a thread hand-off.
"""
from __future__ import annotations

import contextlib
import logging
import time

import can
import canopen
import numpy as np

from ..can.bus_errors import BusErrorMonitor
from ..can.cyclic import CyclicExchange, any_fault
from ..can.drive_client import DriveClient, DriveError
from ..drive import cia402, cob_id
from ..config import RigSpec
from ..errors import DeviceFault
from .base import Device, JointState
from .prediction import StatePredictor

log = logging.getLogger("scara_hil.device")
INT16 = 32767
# python-can's udp_multicast hands each process its own frames back, marked as received. CANopen
# gives every COB-ID one producer, so a frame with an ID the host produces is the host's echo.
UNMARKED_ECHOES = ("udp_multicast",)
NOTIFIER_POLL_S = 0.01     # how often the notifier re-checks whether it should stop
# How long stopping may wait for the notifier's thread. The wait ends when the thread does
# (within a poll); the bound only guards a hang. A short bound was a race: on a loaded machine
# the thread could outlive it and then read the bus its owner had shut (a thread exception).
THREAD_STOP_TIMEOUT_S = 30.0


class _UnknownFrames(can.Listener):
    """Counts frames nobody on the host listens for (other nodes, garbage): logged, not fatal."""

    def __init__(self, known: set[int]):
        self.known, self.count = known, 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_rx and not msg.is_error_frame and msg.arbitration_id not in self.known:
            self.count += 1


class CanDevice(Device):
    """Two CiA 402 drives over CANopen on a python-can bus: the lab rig, or firmware_sim."""
    name = "can"
    input_delay = cia402.CYCLIC_SYNC_INPUT_DELAY   # a target torque received before SYNC k acts from SYNC k on

    def __init__(self, rig: RigSpec, bus: can.BusABC, *, echoes_own_frames: bool = False):
        """rig: the configuration's bus, drives, safety limits, period and torque limit (Plant.rig)."""
        self.rig, self.bus = rig, bus
        self.echoes_own_frames = echoes_own_frames
        self.spec = rig.bus
        self.network = canopen.Network(bus)
        self.drives = [DriveClient(self.network, profile) for profile in self.spec.drives]
        known = {cob_id.SYNC}.union(*(cob_id.sent_by(n) for n in self.spec.nodes))
        self._unknown = _UnknownFrames(known)
        self.bus_errors = BusErrorMonitor(rig.safety.max_error_frames)
        self._listeners: list[can.Listener] = [*self.network.listeners, self._unknown, self.bus_errors]
        self._own_ids = ({cob_id.NMT, cob_id.SYNC, cob_id.heartbeat(rig.safety.host_node_id)}.union(
            *(cob_id.sent_to(n) for n in self.spec.nodes)) if self.spec.interface in UNMARKED_ECHOES else set())
        self.network.notifier = None
        self._read_in_background(True)
        self.exchange_path: CyclicExchange | None = None
        self._heartbeat = None
        self._events: list[dict] = []         # EMCY, CiA 402 state changes and bus errors, in order
        self._states: list = [None] * len(self.drives)
        self._all_enabled = [cia402.State.OPERATION_ENABLED] * len(self.drives)
        self._identities: list[dict] = []
        self.last_state = JointState(np.zeros(2), np.zeros(2), np.zeros(2), 0.0, True)
        self._predictor = StatePredictor(rig.sample_period)
        self.armed = False

    def open(self) -> None:
        """Reset every drive, wait for its boot-up, check identity, configure by SDO, NMT start.
        A refusal closes the device (threads stopped) and raises DeviceFault."""
        try:
            with _sealed("starting the drives"):
                self._start_drives()
        except BaseException:
            self.close()
            raise

    def _start_drives(self) -> None:
        for drive in self.drives:
            drive.reset_and_wait_for_boot(self.spec.boot_timeout)
        for drive, limit in zip(self.drives, self.rig.torque_limit):
            self._identities.append(drive.check_identity())
            drive.configure(float(limit), self.rig.sample_period, self.spec.heartbeat_ms, self.spec.feedback_timeout,
                            self.rig.safety.drive_sync_timeout)
        self.torque_limit = np.minimum(self.rig.torque_limit, [d.torque_limit_nm for d in self.drives])
        safety = self.rig.safety
        if safety.host_heartbeat_ms:
            consumer_ms = int(round(safety.host_heartbeat_timeout * 1000))
            self._heartbeat = self.network.send_periodic(cob_id.heartbeat(safety.host_node_id), [0x05],
                                                         safety.host_heartbeat_ms / 1000.0)
            for drive in self.drives:
                drive.write(0x1016, 1, safety.host_node_id << 16 | consumer_ms)
        for drive in self.drives:
            drive.start()
        self.exchange_path = CyclicExchange(self.network, self.bus, self.drives, self.spec.feedback_timeout,
                                            self.rig.sample_period if self.spec.sync_source == "kernel" else None,
                                            dispatch=self._dispatch)

    def _dispatch(self, msg: can.Message) -> None:
        if msg.arbitration_id in self._own_ids:      # the host's own frame back (tapped when sent)
            return
        for listener in self._listeners:
            listener.on_message_received(msg)

    def _read_in_background(self, on: bool) -> None:
        """A notifier thread reads the bus (on), or nobody but the cyclic exchange does (off)."""
        notifier = self.network.notifier
        if on and notifier is None:
            self.network.notifier = can.Notifier(self.bus, [self._dispatch], NOTIFIER_POLL_S)
        elif not on and notifier is not None:
            notifier.stop(THREAD_STOP_TIMEOUT_S)
            self.network.notifier = None

    @property
    def paced_by_bus(self) -> bool:
        return self.spec.sync_source == "kernel"

    def record_frames(self, tap: can.Listener) -> None:
        """Hand `tap` every frame in both directions: the bus echoes the host's own frames,
        or (interfaces that cannot) the host's sends are tapped."""
        self._listeners.append(tap)
        if not self.echoes_own_frames:
            tap.tap_sends(self.bus)

    def arm(self) -> None:
        """Read where the arm is (SDO), then each drive up its CiA 402 state machine to
        Operation Enabled (a fault reset first)."""
        with _sealed("enabling the drives"):
            self.read_state()               # where a stale first cycle predicts from
            for drive in self.drives:
                drive.enable()
        self.armed = True
        self._read_in_background(False)       # the cyclic phase: the loop reads the bus itself

    def read_state(self) -> JointState:
        """Each drive's position and velocity actual values by SDO (no SYNC, nothing enabled)."""
        with _sealed("reading where the arm is"):
            q, qd = np.array([d.read_joint_state() for d in self.drives]).T
        self._predictor.start_from(q, qd)
        return JointState(q, qd, np.zeros(2), time.time(), False)

    def events(self) -> list[dict]:
        return self._events

    def identities(self) -> list[dict]:
        return self._identities

    def exchange(self, tau: np.ndarray) -> JointState:
        """RPDOs (clamped to the wire's range) → SYNC → TPDOs; a drive fault or a drive that left
        Operation Enabled is a DeviceFault; a stale cycle's state is predicted, marked stale."""
        wire = [max(-INT16, min(INT16, d.scaling.torque_to_wire(t))) for d, t in zip(self.drives, tau.tolist())]
        try:
            fb = self.exchange_path.cycle(wire, cia402.ENABLE_OPERATION if self.armed else cia402.SHUTDOWN)
        except can.CanError as exc:
            raise DeviceFault(f"the bus refused a frame: {exc}", "bus") from exc
        if not fb.stale and fb.states != self._states:
            self._note_state_changes(fb.states, fb.timestamp)
        if fb.states != self._all_enabled:        # the usual cycle (every drive enabled) skips both
            self._check_states(fb)
        if fb.stale:     # predicted from the last measurements: a held state would read as an error
            predicted = self._predictor.predict()
            if predicted is None:
                raise DeviceFault("no feedback in the first cycle and no state read before it")
            q, qd = predicted
            self.last_state = JointState(q, qd, self.last_state.tau, fb.timestamp, True)
        else:
            self._predictor.measured(fb.q, fb.qd)
            self.last_state = JointState(fb.q, fb.qd, fb.tau, fb.timestamp, False)
        return self.last_state

    def _check_states(self, fb) -> None:
        """A drive in fault, or (armed, fresh feedback) one that left Operation Enabled: DeviceFault."""
        if any_fault(fb.states):
            self.check_emergencies()
            faulted = [d.name() for d, s in zip(self.drives, fb.states) if s in (cia402.State.FAULT,)]
            codes = [f"{e['emcy']} ({e['description']})" for e in self._events if "emcy" in e]
            raise DeviceFault(f"drive fault on {', '.join(faulted) or 'a drive'}"
                              + (f"; EMCY {', '.join(codes)}" if codes else ""))
        if self.armed and not fb.stale:
            left = [(d, st) for d, st in zip(self.drives, fb.states) if st is not cia402.State.OPERATION_ENABLED]
            if left:
                d, st = left[0]
                raise DeviceFault(f"{d.name()} left operation enabled: now '{st.value if st else 'unknown'}' "
                                  f"(its own watchdog or a local stop)")

    def recover(self, hold_torque: np.ndarray | None = None, max_cycles: int = 100) -> JointState:
        """After a fault, in cyclic operation (SYNC keeps coming, so no drive's watchdog trips):
        each drive not enabled is walked up its state machine by controlword — fault reset
        (a rising edge), shutdown, switch on, enable — with zero torque, while enabled drives
        keep `hold_torque`. No NMT reset: the drives keep their configuration."""
        with _sealed("recovering the drives"):
            self._recover(self.last_state.tau.copy() if hold_torque is None else hold_torque, max_cycles)
        return self.last_state

    def _recover(self, hold_torque: np.ndarray, max_cycles: int) -> None:
        self.check_emergencies()
        steps = {cia402.State.SWITCH_ON_DISABLED: cia402.SHUTDOWN, cia402.State.READY_TO_SWITCH_ON: cia402.SWITCH_ON,
                 cia402.State.SWITCHED_ON: cia402.ENABLE_OPERATION, cia402.State.OPERATION_ENABLED: cia402.ENABLE_OPERATION,
                 cia402.State.QUICK_STOP_ACTIVE: cia402.DISABLE_VOLTAGE}
        hold = [max(-INT16, min(INT16, d.scaling.torque_to_wire(t))) for d, t in zip(self.drives, hold_torque)]
        self._read_in_background(True)        # the SDO reads wait for answers
        states = [d.state() for d in self.drives]
        self._read_in_background(False)
        sent = [0] * len(self.drives)
        for _ in range(max_cycles):
            words, torques = [], []
            for d, state in enumerate(states):
                if state is cia402.State.FAULT:      # fault reset acts on a rising edge of bit 7
                    word = 0 if sent[d] & cia402.FAULT_RESET else cia402.FAULT_RESET
                else:
                    word = steps.get(state, cia402.DISABLE_VOLTAGE)
                words.append(word)
                torques.append(hold[d] if state is cia402.State.OPERATION_ENABLED else 0)
            sent = words
            fb = self.exchange_path.cycle(torques, words)
            if not fb.stale:
                states = fb.states
                self._predictor.measured(fb.q, fb.qd)
                self.last_state = JointState(fb.q, fb.qd, fb.tau, fb.timestamp, False)
            if all(s is cia402.State.OPERATION_ENABLED for s in states):
                self.armed = True
                return
        raise DriveError(f"recovery failed: drive states {[s.value if s else None for s in states]}")

    def disarm(self) -> None:
        """Zero torque for one cycle, then quick stop and disable each drive (best effort)."""
        if self.exchange_path is not None and self.armed:
            try:
                self.exchange_path.cycle([0] * len(self.drives), cia402.QUICK_STOP)
            except can.CanError as exc:
                log.warning("zero-torque cycle failed: %s", exc)
        self.armed = False
        self._read_in_background(True)
        for drive in self.drives:
            try:
                drive.disable()
                if self._heartbeat is not None:     # disabled: its watch on the host's heartbeat ends with it,
                    drive.write(0x1016, 1, 0)       # or stopping the heartbeat (close) would read as a lost host
            except DriveError as exc:
                log.warning("%s", exc)
        if self.exchange_path is not None:
            self.exchange_path.stop_sync()

    def check(self) -> None:
        """Drive heartbeats must keep coming; EMCY and error frames become events (drive faults
        come with the statusword's fault bit, in exchange; bus-off is a fault here)."""
        self.check_emergencies()
        if self.bus_errors.count:
            self._events.extend(self.bus_errors.take_events())
            self.bus_errors.check()
        now = time.time()
        timeout = self.rig.safety.heartbeat_timeout
        for drive in self.drives:
            if timeout and drive.last_heartbeat is not None and now - drive.last_heartbeat > timeout:
                raise DeviceFault(f"{drive.name()}: no heartbeat for {now - drive.last_heartbeat:.3f} s "
                                  f"(timeout {timeout:g} s)", "heartbeat")

    def _note_state_changes(self, states: list, timestamp: float) -> None:
        """CiA 402 state changes seen in the statuswords, as events (for the log and summary)."""
        for drive, before, after in zip(self.drives, self._states, states):
            if before is not after:
                self._events.append({"t": timestamp, "node": drive.node_id, "state": after.value if after else None,
                                    "was": before.value if before else None,
                                    "description": f"{drive.name()}: {before.value if before else 'unknown'} -> "
                                                   f"{after.value if after else 'unknown'}"})
        self._states = list(states)

    def check_emergencies(self) -> None:
        """EMCY frames received since the last call, as events."""
        for drive in self.drives:
            while drive.emergencies:
                e = drive.emergencies.pop(0)
                self._events.append({"t": e.timestamp, "node": drive.node_id, "emcy": f"0x{e.code:04X}",
                                    "register": e.register, "description": e.get_desc()})

    def close(self) -> None:
        """Stop the periodic sends and the dispatch thread (joined): the caller may then shut
        the bus without a thread still reading it. Safe to call twice."""
        if self.exchange_path is not None:
            self.exchange_path.stop_sync()
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat = None
        self._read_in_background(False)

    def counters(self) -> dict:
        out = self.exchange_path.counters.as_dict() if self.exchange_path else {}
        out["unknown_frames"] = self._unknown.count
        out["error_frames"] = self.bus_errors.count
        return out


@contextlib.contextmanager
def _sealed(doing: str):
    """DriveError and can.CanError out of a block, as DeviceFault."""
    try:
        yield
    except DriveError as exc:
        raise DeviceFault(str(exc), "drive") from exc
    except can.CanError as exc:
        raise DeviceFault(f"the bus refused a frame while {doing}: {exc}", "bus") from exc
