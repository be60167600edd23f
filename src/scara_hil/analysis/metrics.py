"""Per-trial figures from per-cycle records (the run loop, replay): the same columns as the
compiled engine computes inline (tests hold the two equal)."""
from __future__ import annotations

import numpy as np

from ..sim.engine import MAX_E, MAX_Z, N_METRICS, PEAK_TAU, RMS_E, SATURATED


def trial_metrics(error: np.ndarray, z: np.ndarray, torque: np.ndarray, saturated: np.ndarray) -> np.ndarray:
    """error, z, torque: (M, 2) over one trial; saturated: (M,) bool. Returns (N_METRICS,)."""
    row = np.zeros(N_METRICS)
    row[RMS_E:RMS_E + 2] = np.sqrt(np.mean(error**2, axis=0))
    row[MAX_E:MAX_E + 2] = np.abs(error).max(axis=0)
    row[MAX_Z:MAX_Z + 2] = np.abs(z).max(axis=0)
    row[PEAK_TAU:PEAK_TAU + 2] = np.abs(torque).max(axis=0)
    row[SATURATED] = np.count_nonzero(saturated)
    return row
