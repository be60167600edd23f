"""The loop's release clock: releases on a fixed grid k·T after the start, so lateness never
accumulates as drift; a cycle that ends past its successor's release is an overrun, and the
releases it covered are skipped so that the next cycle starts on the grid again."""
from __future__ import annotations

import time


class ReleaseClock:
    """sleeps: wait for each release (False: the rig paces the loop, a bus-sent SYNC, or nothing
    does, and the grid only measures); resyncs: skip the releases an overrun covered."""

    def __init__(self, period: float, *, sleeps: bool, resyncs: bool):
        self.period, self.sleeps, self.resyncs = period, sleeps, resyncs
        self.origin = 0.0
        self.slot = 0

    def start(self) -> float:
        self.origin, self.slot = time.perf_counter(), 0
        return self.origin

    def wait(self) -> float:
        """Sleep until this cycle's release (if the clock sleeps); returns the release time."""
        release = self.origin + self.slot * self.period
        if self.sleeps:
            delay = release - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        return release

    def advance(self, end: float, missed: bool) -> None:
        """After a cycle that ended at `end`: the next release, past the ones an overrun covered."""
        self.slot += 1
        if missed and self.resyncs:
            self.slot = int((end - self.origin) / self.period) + 1
