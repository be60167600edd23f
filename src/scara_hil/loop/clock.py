"""The loop's release clock: releases on a fixed grid k·T after the start, so lateness never
accumulates as drift. A cycle that ends past its successor's release is an overrun; the next
cycle then starts at once, late, rather than skipping to the grid's next free slot: cycle k
keeps standing for the rig's time k·T. A rig whose arm moves on the wall clock (real drives,
the emulator's realtime clock) would otherwise see every skipped release slip the loop's sample
index a period against the arm's time, and with it the learned memories against the
disturbance, which is periodic in time (the paper's d1 with period δ)."""
from __future__ import annotations

import time


class ReleaseClock:
    """Who paces the loop:
    "clock": this clock, sleeping until each release on the grid;
    "bus": the rig (a bus-sent SYNC), and the grid only measures;
    "none": nothing (an unpaced run, faster than the rig's time): each cycle's release is when
    it is ready, so its figures say whether its work would fit a period; the grid would run
    ever further ahead of the wall clock."""

    PACERS = ("clock", "bus", "none")

    def __init__(self, period: float, *, paced_by: str):
        if paced_by not in self.PACERS:
            raise ValueError(f"paced_by must be one of {self.PACERS}, got {paced_by!r}")
        self.period, self.paced_by = period, paced_by
        self.origin = 0.0
        self.slot = 0

    def start(self) -> float:
        self.origin, self.slot = time.perf_counter(), 0
        return self.origin

    def wait(self) -> float:
        """Sleep until this cycle's release (if the clock sleeps and it is still ahead); returns
        the release time."""
        if self.paced_by == "none":
            return time.perf_counter()
        release = self.origin + self.slot * self.period
        if self.paced_by == "clock":
            delay = release - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        return release

    def advance(self) -> None:
        """The next release: the next slot of the grid, whether or not it has passed."""
        self.slot += 1
