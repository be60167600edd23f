"""Per-cycle timing of the loop and its per-trial statistics (log-bucket histograms, tails).

Arrays are preallocated for one trial; recording a cycle is a few stores, the statistics are
computed once per trial, outside the cycles' deadlines.
"""
from __future__ import annotations

import numpy as np

PHASES = ("exchange", "control", "checks", "log")
# Log buckets: 4 per octave from 1 µs to ~1 s; the last bucket takes everything above.
BUCKET_EDGES_US = 2.0 ** (np.arange(0, 81) / 4.0)


class TrialTiming:
    def __init__(self, cycles: int, period: float, *, deadlines: bool = True):
        """deadlines: False for an unpaced run, which has none: its slack says whether the work
        would fit a period, and no cycle is an overrun."""
        self.period, self.deadlines = period, deadlines
        self.n = 0
        self.latency = np.zeros(cycles)       # wake-up − release, s
        self.interval = np.zeros(cycles)      # wake-up − previous wake-up, s
        self.phases = np.zeros((cycles, len(PHASES)))
        self.slack = np.zeros(cycles)         # next release − end of work, s (< 0: past its deadline)
        self.overrun = np.zeros(cycles, bool)
        self.slept = np.zeros(cycles, bool)   # released in the future when the cycle before ended
        self.late = 0                         # releases that passed entirely while one cycle ran (run late)
        self.catching_up = 0                  # cycles past their deadline only for starting late
        self._previous_slack = np.inf

    def record(self, latency, interval, phases, slack) -> bool:
        """One cycle's figures; True if it was an overrun: past its deadline and no less so than
        the cycle before. A cycle after a stall starts late and ends past its deadline, but less
        so than its predecessor: it is catching up (counted apart), and one stall is one
        overrun, while a loop losing ground every cycle overruns every cycle."""
        i = self.n
        self.latency[i], self.interval[i], self.slack[i] = latency, interval, slack
        self.phases[i] = phases
        self.n += 1
        overrun = bool(self.deadlines and slack < 0 and slack <= self._previous_slack)
        self.overrun[i] = overrun
        self.slept[i] = self._previous_slack >= 0
        self._previous_slack = slack
        if slack < 0 and self.deadlines:
            self.catching_up += not overrun
            self.late += int(-slack // self.period)
        return overrun

    def summary(self) -> dict:
        n = self.n
        overrun = self.overrun[:n]
        longest, run = 0, 0
        for o in overrun:
            run = run + 1 if o else 0
            longest = max(longest, run)
        work = self.phases[:n].sum(axis=1)
        return {
            "cycles": n,
            "overruns": int(overrun.sum()),
            "catching_up": self.catching_up,
            "releases_run_late": self.late,
            "longest_overrun_run": longest,
            # the OS's wake-up latency: cycles that slept (a cycle catching up on a stall did not)
            "latency_us": _tails(self.latency[:n][self.slept[:n]]),
            "release_lag_us": _tails(self.latency[:n]),        # every cycle's start after its release
            "period_us": _tails(self.interval[1:n]),
            "slack_us": _tails(self.slack[:n]),
            "work_us": _tails(work),
            "phases_us": {p: _tails(self.phases[:n, i]) for i, p in enumerate(PHASES)},
            "latency_histogram": histogram(self.latency[:n][self.slept[:n]]),
            "period_histogram": histogram(self.interval[1:n]),
        }


def _tails(seconds: np.ndarray) -> dict:
    if len(seconds) == 0:
        return {}
    us = seconds * 1e6
    p50, p99, p999 = np.percentile(us, [50, 99, 99.9])
    return {"p50": float(p50), "p99": float(p99), "p99.9": float(p999), "max": float(us.max()),
            "min": float(us.min())}


def histogram(seconds: np.ndarray) -> dict:
    """Counts per log bucket of |value| in µs: {"edges_us": [...], "counts": [...]} (non-empty only)."""
    us = np.abs(seconds) * 1e6
    counts, _ = np.histogram(np.clip(us, BUCKET_EDGES_US[0], BUCKET_EDGES_US[-1] * 0.999), BUCKET_EDGES_US)
    keep = np.nonzero(counts)[0]
    return {"edges_us": [round(float(BUCKET_EDGES_US[i]), 2) for i in keep],
            "counts": [int(counts[i]) for i in keep]}
