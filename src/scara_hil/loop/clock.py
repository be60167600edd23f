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
    """sleeps: wait for each release (False: the rig paces the loop, a bus-sent SYNC, and the
    grid only measures). on_grid=False: nothing paces the loop (an unpaced run, faster than
    the rig's time), so each cycle's release is when it is ready, and its figures say whether
    its work would fit a period; the grid's would run ever further ahead of the wall clock."""

    def __init__(self, period: float, *, sleeps: bool, on_grid: bool = True):
        self.period, self.sleeps, self.on_grid = period, sleeps and on_grid, on_grid
        self.origin = 0.0
        self.slot = 0

    def start(self) -> float:
        self.origin, self.slot = time.perf_counter(), 0
        return self.origin

    def wait(self) -> float:
        """Sleep until this cycle's release (if the clock sleeps and it is still ahead); returns
        the release time."""
        if not self.on_grid:
            return time.perf_counter()
        release = self.origin + self.slot * self.period
        if self.sleeps:
            delay = release - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        return release

    def advance(self) -> None:
        """The next release: the next slot of the grid, whether or not it has passed."""
        self.slot += 1
