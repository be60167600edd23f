"""A host bus on which in-process emulated drives answer in the sender's thread.

On python-can's virtual bus the emulator read its frames with a thread of its own, so a stale
cycle meant only that the scheduler had not yet run that thread (a busy machine, a GIL
hand-off), never anything a drive does. LockstepBus wraps the host's end of the channel and,
after every frame it sends, has the drives answer at once in the caller's thread: when send()
returns, every answer to it (SDO response, boot-up, TPDOs of a SYNC) is queued for the host.
The drives' own timers (heartbeats, watchdogs) keep their threads. The realistic timing of a
bus between computers is the emulator in its own process (rig-process) or real drives.
"""
from __future__ import annotations

from collections.abc import Callable

import can


class LockstepBus(can.BusABC):
    def __init__(self, bus: can.BusABC, answer: Callable[[], None]):
        """bus: the host's end of the channel; answer: the drives read and answer what they got."""
        super().__init__(channel=getattr(bus, "channel_info", "lockstep"))
        self.inner, self._answer = bus, answer
        self.channel_info = f"{bus.channel_info} (drives answering in lockstep)"

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.inner.send(msg, timeout)
        self._answer()

    def _recv_internal(self, timeout: float | None):
        return self.inner._recv_internal(timeout)

    def shutdown(self) -> None:
        super().shutdown()          # the periodic sends (host heartbeat) first: they call send()
        self.inner.shutdown()
