"""python-can's virtual bus at a fraction of its cost per frame, for the drives in lockstep.

VirtualBus.send deep-copies the message for every receiver (copy.deepcopy through the
Message's __deepcopy__ and its bytearray: ~7 µs) and hands it over through a queue.Queue (a
Condition per put and get: ~2 µs the pair). A lockstep cycle moves seven frames, about ten
copies with the frame log's echo, so an unpaced run spent most of its exchange there. Here each
receiver gets a new Message with its own copy of the data (Message.__copy__ shares it), through
a queue.SimpleQueue (C, no Condition): ~1.5 µs in all, and the lockstep cycle takes half
the time (benchmarks/bench_cycle_paths.py).
Everything else is VirtualBus's: the channel registry, so plain virtual buses on the same
channel still see every frame and are seen; their own sends still deep-copy.
"""
from __future__ import annotations

import queue
import time

import can
from can.interfaces import virtual


class InProcessBus(virtual.VirtualBus):
    def __init__(self, channel: str, receive_own_messages: bool = False, **kwargs):
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        with virtual.channels_lock:             # the same place in the channel, a cheaper queue
            index = self.channel.index(self.queue)
            self.queue = self.channel[index] = queue.SimpleQueue()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        all_sent = True
        for receiver in self.channel:
            if receiver is self.queue and not self.receive_own_messages:
                continue
            try:
                receiver.put(can.Message(timestamp=timestamp, arbitration_id=msg.arbitration_id,
                                         is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                                         is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc,
                                         data=bytearray(msg.data), is_fd=msg.is_fd, is_rx=receiver is not self.queue,
                                         bitrate_switch=msg.bitrate_switch,
                                         error_state_indicator=msg.error_state_indicator, check=False),
                             True, timeout)
            except queue.Full:            # a plain virtual bus's bounded queue
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")
