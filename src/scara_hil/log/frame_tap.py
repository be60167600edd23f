"""Every CAN frame the host sends or receives, handed to the run's log with the current cycle.

Buses that echo their own frames (virtual, socketcan, local with receive_own_messages) give both
directions in the bus's order, with the bus's timestamps, through one listener; on the
others the host's sends are tapped as they are handed to the bus.
"""
from __future__ import annotations

import time

import can

from .schemas import frame_row

ECHOING_INTERFACES = ("virtual", "socketcan", "local")


class FrameTap(can.Listener):
    def __init__(self, run_log):
        self.run_log = run_log

    def on_message_received(self, msg: can.Message) -> None:
        self.run_log.put(frame_row(self.run_log.cycle, int(msg.timestamp * 1e9), msg.arbitration_id,
                                   bytes(msg.data), msg.is_rx, msg.is_error_frame, msg.is_extended_id))

    def tap_sends(self, bus: can.BusABC) -> None:
        """For a bus that cannot echo: record each frame the host sends, stamped when sent."""
        send = bus.send

        def tapped(msg: can.Message, timeout: float | None = None) -> None:
            send(msg, timeout)
            self.on_message_received(can.Message(timestamp=time.time(), arbitration_id=msg.arbitration_id,
                                                 data=msg.data, is_extended_id=msg.is_extended_id,
                                                 is_error_frame=msg.is_error_frame, is_rx=False))
        bus.send = tapped
