"""The cyclic exchange of one control period: RPDOs (controlword, target torque) → SYNC →
TPDOs (statusword, position, velocity, torque), decoded with precompiled layouts; each object
is found by its role in the drive description (drive/description.py), not by its index.

The control thread reads the bus itself during the cycle, up to the feedback timeout, and hands
every frame to `dispatch` (canopen's and the host's listeners; the TPDOs come back through
network.notify into per-drive slots): no reader thread stands between the TPDO and the loop,
so no GIL hand-off either. Frames that came between cycles are dispatched first, TPDOs among
them counted late. No other thread may read the bus meanwhile (CanDevice stops its notifier
for the cyclic phase). Missing, late, short or out-of-range
feedback makes the cycle stale and is counted, never raised. A full tx queue (ENOBUFS) is
retried briefly; if a command still cannot go out, no SYNC is sent and the cycle is stale.
"""
from __future__ import annotations

import errno
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import can
import canopen
import numpy as np

from ..drive import cia402, cob_id
from ..drive.cia402 import State
from .drive_client import DriveClient

DRAIN_MAX = 256         # frames dispatched between two cycles at most (a cycle brings ~10)
QUEUED_AFTER_DEADLINE = 16   # frames a cycle still reads once its feedback timeout has passed
TX_RETRY_S = 0.0005     # how long a full tx queue may hold a cycle's commands back


@dataclass
class Counters:
    frames_sent: int = 0
    frames_received: int = 0
    stale_cycles: int = 0
    missing_feedback: int = 0
    malformed_frames: int = 0
    late_frames: int = 0
    unknown_frames: int = 0
    tx_queue_full: int = 0        # sends refused by a full tx queue (ENOBUFS), each retried
    tx_lost_cycles: int = 0       # cycles whose commands could not be sent: no SYNC, a stale cycle

    def as_dict(self) -> dict:
        return dict(self.__dict__)


class Feedback(NamedTuple):
    """One cycle's decoded TPDOs (a NamedTuple: built every cycle)."""
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    states: list
    timestamp: float
    stale: bool


class CyclicExchange:
    """sync_period: None, the host sends SYNC after the commands each cycle; a period, the bus
    sends it periodically (on SocketCAN the kernel's broadcast manager) and each cycle sends the
    commands and waits for the feedback of the next SYNC, so the SYNCs pace the loop."""

    def __init__(self, network: canopen.Network, bus: can.BusABC, drives: list[DriveClient],
                 timeout: float, sync_period: float | None = None,
                 dispatch: Callable[[can.Message], None] | None = None):
        self.bus, self.drives, self.timeout = bus, drives, timeout
        self.sync_period = sync_period
        self.dispatch = dispatch or (lambda msg: network.notify(msg.arbitration_id, msg.data, msg.timestamp))
        self._sync_task = None
        self.counters = Counters()
        self._commands = []     # per drive: (its RPDO, packed in place each cycle, controlword first?)
        self._slots: dict[int, tuple] = {}     # TPDO COB-ID -> (drive, layout, its unpack_from, roles)
        for d, drive in enumerate(drives):
            spec = drive.description.rpdos[0]
            roles = drive.description.roles_of(spec.layout)
            if sorted(roles, key=str) != ["controlword", "target_torque"]:
                raise ValueError(f"{drive.description.path}: RPDO{spec.number} must map the controlword and the "
                                 f"target torque alone, not {spec.layout}")
            command = can.Message(arbitration_id=cob_id.pdo("rpdo", spec.number, drive.node_id),
                                  is_extended_id=False, data=bytes(spec.layout.size))
            self._commands.append((command, spec.layout.struct.pack_into, roles[0] == "controlword"))
            for tpdo in drive.description.tpdos:
                cob = cob_id.pdo("tpdo", tpdo.number, drive.node_id)
                self._slots[cob] = (d, tpdo.layout, tpdo.layout.struct.unpack_from,
                                    drive.description.roles_of(tpdo.layout))
                network.subscribe(cob, self.on_tpdo)
        self._expected = len(self._slots)
        self._values = [dict() for _ in drives]
        self._arrived: set[int] = set()
        self._waiting = False
        self._sync = can.Message(arbitration_id=cob_id.SYNC, data=b"", is_extended_id=False)
        self._frames = (*(command for command, *_ in self._commands), self._sync)     # a host-sent SYNC's cycle

    def tpdo_layouts(self) -> list[tuple[int, object]]:
        """(COB-ID, layout) of every TPDO a cycle waits for."""
        return [(cob, layout) for cob, (_, layout, _, _) in self._slots.items()]

    def on_tpdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        """A TPDO as canopen's network.notify hands it over (the network subscribes this)."""
        drive, layout, unpack_from, roles = self._slots[can_id]
        if not self._waiting:
            self.counters.late_frames += 1
            return
        if len(data) < layout.size:
            self.counters.malformed_frames += 1
            return
        self.counters.frames_received += 1
        values = self._values[drive]
        for role, value in zip(roles, unpack_from(data)):
            values[role] = value
        values["t"] = timestamp
        self._arrived.add(can_id)

    def _receive(self, seconds: float) -> bool:
        """Read and dispatch frames until every TPDO of the cycle is in or `seconds` have
        passed, however busy the bus (then what was queued by then still counts: a thread
        preempted past its deadline is not a drive that answered late); True if complete."""
        deadline = time.perf_counter() + seconds
        queued = QUEUED_AFTER_DEADLINE
        while len(self._arrived) < self._expected:
            left = deadline - time.perf_counter()
            if left <= 0:       # the bus had them in time if this thread was preempted past it
                queued -= 1
                if queued < 0:
                    break
            msg = self.bus.recv(max(left, 0.0))
            if msg is not None:
                self.dispatch(msg)
            elif left <= 0:
                break
        return len(self._arrived) == self._expected

    def cycle(self, torque_wire: list[int], controlword: int | list[int] = cia402.ENABLE_OPERATION) -> Feedback:
        """One period: command every drive, SYNC, and wait for every TPDO (at most `timeout`).
        controlword: one for all drives, or one per drive."""
        words = controlword if isinstance(controlword, list) else [controlword] * len(self._commands)
        self._drain()
        self._arrived.clear()
        for values in self._values:
            values.clear()
        self._waiting = True
        # the same Message objects every cycle: every bus copies a frame as it sends it
        for (command, pack_into, controlword_first), torque, word in zip(self._commands, torque_wire, words):
            if controlword_first:
                pack_into(command.data, 0, word, torque)
            else:
                pack_into(command.data, 0, torque, word)
        if self.sync_period is not None:
            return self._cycle_on_periodic_sync()
        # Every drive's command, or no SYNC: a drive must not apply a stale target as if current.
        sent = True
        for msg in self._frames:
            if not self._send(msg):
                sent = False
                break
        sent_at = time.time()
        if sent:
            complete = self._receive(self.timeout)
        else:
            self.counters.tx_lost_cycles += 1
            complete = False
        return self._collect(complete, sent_at)

    def _cycle_on_periodic_sync(self) -> Feedback:
        if self._sync_task is None:
            self._sync_task = self.bus.send_periodic(self._sync, self.sync_period)
        sent = all(self._send(msg) for msg, *_ in self._commands)
        sent_at = time.time()
        if not sent:
            self.counters.tx_lost_cycles += 1
        complete = self._receive(self.sync_period + self.timeout)
        return self._collect(complete and sent, sent_at)

    def _drain(self) -> None:
        """Dispatch what came since the last cycle (heartbeats, EMCY, late TPDOs), without waiting;
        on a flooded bus at most DRAIN_MAX frames, the rest at the next cycle."""
        self._waiting = False
        for _ in range(DRAIN_MAX):
            msg = self.bus.recv(0.0)
            if msg is None:
                return
            self.dispatch(msg)

    def _collect(self, complete: bool, sent_at: float) -> Feedback:
        """Stop accepting TPDOs for this cycle and decode what arrived."""
        self._waiting = False
        return self._decode(self._values, complete, sent_at)

    def stop_sync(self) -> None:
        """Stop a periodic SYNC (the drives' SYNC watchdogs then stop them, if still enabled)."""
        if self._sync_task is not None:
            self._sync_task.stop()
            self._sync_task = None

    def _send(self, msg: can.Message) -> bool:
        """Send, retrying while the tx queue is full (ENOBUFS): once in any case, then for up to
        TX_RETRY_S; False if it stays full. Any other bus error is raised."""
        deadline = None
        while True:
            try:
                self.bus.send(msg)
                self.counters.frames_sent += 1          # what went on the wire, whatever follows
                return True
            except can.CanOperationError as exc:
                if exc.error_code != errno.ENOBUFS and "buffer full" not in str(exc):
                    raise
                self.counters.tx_queue_full += 1
                if deadline is None:
                    deadline = time.perf_counter() + TX_RETRY_S
                elif time.perf_counter() > deadline:
                    return False
                time.sleep(TX_RETRY_S / 10)

    def _decode(self, values, complete, sent_at) -> Feedback:
        n = len(self.drives)
        q, qd, tau = [math.nan] * n, [math.nan] * n, [math.nan] * n     # floats: arrays only at the end
        states, stale = [], not complete
        for d, (drive, v) in enumerate(zip(self.drives, values)):
            scale = drive.scaling
            try:
                q[d] = scale.position_from_wire(v["position"])
                qd[d] = scale.velocity_from_wire(v["velocity"])
                tau[d] = scale.torque_from_wire(v["torque"])
            except KeyError:
                stale = True
            word = v.get("statusword")
            state = cia402.state_of(word) if word is not None else None
            if word is not None and state is None:      # no CiA 402 state has this statusword
                self.counters.malformed_frames += 1
                stale = True
            elif word is None:
                stale = True
            states.append(state)
        if stale:
            self.counters.stale_cycles += 1
            if not complete:
                self.counters.missing_feedback += 1
        stamps = [v.get("t", sent_at) for v in values]
        return Feedback(np.array(q), np.array(qd), np.array(tau), states, max(stamps), stale)


def any_fault(states) -> bool:
    return any(s in (State.FAULT, State.FAULT_REACTION_ACTIVE) for s in states)
