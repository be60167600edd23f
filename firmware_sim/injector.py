"""Fault injection: the emulated drives misbehave on purpose, from configuration or CLI
(the kinds and their keys: scara_hil/config/fault_injection.py)."""
from __future__ import annotations

import random
import threading

from scara_hil.config.fault_injection import KINDS, FaultSpec


class Injector:
    """Applies the active faults to what the emulator sends and to what its drives report."""

    def __init__(self, faults: list[FaultSpec], send):
        self.faults = faults
        self._send = send
        self.sync = 0
        self.injected = {kind: 0 for kind in KINDS}
        self._timers: list[threading.Timer] = []
        self._random = random.Random(faults[0].seed if faults else 0)

    def send(self, can_id: int, data: bytes, remote: bool = False) -> None:
        for f in self.faults:
            if not f.active(self.sync) or f.kind not in ("drop", "delay", "corrupt", "silence"):
                continue
            if f.kind != "silence" and f.ids is not None and can_id not in f.ids:
                continue
            if f.kind != "silence" and self._random.random() >= f.rate:
                continue
            self.injected[f.kind] += 1
            if f.kind in ("drop", "silence"):
                return
            if f.kind == "delay":
                timer = threading.Timer(f.delay_ms / 1000.0, self._send, (can_id, data))
                self._timers = [t for t in self._timers if t.is_alive()] + [timer]
                timer.start()
                return
            data = bytes(data[:1])
        self._send(can_id, data, remote)

    def cancel(self) -> None:
        """Drop delayed frames still pending (the bus is about to close)."""
        for timer in self._timers:
            timer.cancel()

    def active(self, kind: str):
        return [f for f in self.faults if f.kind == kind and f.active(self.sync)]
