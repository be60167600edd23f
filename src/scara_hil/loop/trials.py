"""One trial's per-cycle records and the worker that turns each finished trial into its
figures, so that neither the computation (ms) sits in a cycle nor raw arrays pile up."""
from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..trial.metrics import trial_metrics
from ..trial.timing import TrialTiming


@dataclass
class TrialRecord:
    metrics: np.ndarray         # (N_METRICS,), columns as in sim/engine.py
    counters: dict              # the device's counters over the trial, plus rss_kib
    timing: dict                # TrialTiming.summary()
    stale_cycles: int
    error: np.ndarray           # (M, 2) e = q_d − q over the trial, rad (for a sink that wants it)

    @property
    def overruns(self) -> int:
        return self.timing["overruns"]


class TrialBuffer:
    """Preallocated per-sample records of one trial (what its figures are computed from)."""

    def __init__(self, samples: int):
        self.error, self.z, self.torque, self.tau_o = (np.zeros((samples, 2)) for _ in range(4))
        self.saturated, self.stale = np.zeros(samples, bool), np.zeros(samples, bool)

    def record(self, j: int, error, z, torque, tau_o, saturated: bool, stale: bool) -> None:
        self.error[j], self.z[j], self.torque[j], self.tau_o[j] = error, z, torque, tau_o
        self.saturated[j], self.stale[j] = saturated, stale

    def take(self) -> tuple:
        """A copy of the trial's records; the buffer is reused for the next trial."""
        return (self.error.copy(), self.z.copy(), self.torque.copy(), self.tau_o.copy(), self.saturated.copy(),
                int(self.stale.sum()))


class TrialFigures:
    """A worker thread: each finished trial's records → TrialRecord → sink."""

    def __init__(self, sink: Callable[[TrialRecord], None], hf_bin: int):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._work, args=(sink, hf_bin), name="trial-figures", daemon=True)
        self._thread.start()

    def put(self, records: tuple, counters: dict, timing: TrialTiming) -> None:
        self._queue.put((records, counters, timing))

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()

    def _work(self, sink: Callable[[TrialRecord], None], hf_bin: int) -> None:
        while (item := self._queue.get()) is not None:
            (error, z, torque, tau_o, saturated, stale_count), counters, timing = item
            sink(TrialRecord(trial_metrics(error, z, torque, saturated, tau_o, hf_bin), counters, timing.summary(),
                             stale_count, error))
