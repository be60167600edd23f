"""SocketCAN error frames, decoded (linux/can/error.h) into events, and the policy that turns
them into faults: bus-off always, other error frames when more than `max_error_frames` arrive
(0: count and report only)."""
from __future__ import annotations

import threading

import can

from ..errors import DeviceFault

# can_id bits of an error frame (CAN_ERR_*)
CLASSES = {0x001: "tx timeout", 0x002: "lost arbitration", 0x004: "controller problem", 0x008: "protocol violation",
           0x010: "transceiver status", 0x020: "no ACK on transmission", 0x040: "bus-off",
           0x080: "bus error", 0x100: "controller restarted"}
BUS_OFF, CONTROLLER = 0x040, 0x004
# data[1] of a controller problem (CAN_ERR_CRTL_*)
CONTROLLER_STATUS = {0x01: "rx overflow", 0x02: "tx overflow", 0x04: "rx error warning", 0x08: "tx error warning",
                     0x10: "rx error passive", 0x20: "tx error passive", 0x40: "back to error active"}


def describe(msg: can.Message) -> str:
    """An error frame in words, e.g. 'controller problem (tx error passive)'."""
    bits = msg.arbitration_id & 0x1FFFFFFF
    names = [name for bit, name in CLASSES.items() if bits & bit] or [f"error class 0x{bits:X}"]
    if bits & CONTROLLER and len(msg.data) > 1:
        status = [name for bit, name in CONTROLLER_STATUS.items() if msg.data[1] & bit]
        if status:
            names[names.index("controller problem")] += f" ({', '.join(status)})"
    return ", ".join(names)


class BusErrorMonitor(can.Listener):
    """Listens for error frames; `check()` (in the loop, between cycles) raises the fault."""

    def __init__(self, max_error_frames: int = 0):
        self.max_error_frames = max_error_frames
        self.count = 0
        self.events: list[dict] = []
        self._bus_off = None
        self._lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        if not msg.is_error_frame:
            return
        text = describe(msg)
        with self._lock:
            self.count += 1
            if len(self.events) < 100:           # a storm is counted, not stored frame by frame
                self.events.append({"t": msg.timestamp, "bus_error": text, "description": f"bus error: {text}"})
            if msg.arbitration_id & BUS_OFF:
                self._bus_off = text

    def take_events(self) -> list[dict]:
        with self._lock:
            events, self.events = self.events, []
        return events

    def check(self) -> None:
        if self._bus_off:
            raise DeviceFault(f"the CAN controller went bus-off ({self._bus_off})", "bus")
        if self.max_error_frames and self.count > self.max_error_frames:
            raise DeviceFault(f"{self.count} error frames (policy: at most {self.max_error_frames})", "bus")
