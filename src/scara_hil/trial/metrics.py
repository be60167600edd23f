"""Per-trial figures from per-cycle records (the run loop, replay): the same columns as the
compiled engine computes inline (tests hold the two equal)."""
from __future__ import annotations

import numpy as np

from .columns import HF_TAU, HF_TAU_O, MAX_E, MAX_Z, N_METRICS, PEAK_TAU, RMS_E, SATURATED
from .spectrum import high_frequency_rms


def trial_metrics(error: np.ndarray, z: np.ndarray, torque: np.ndarray, saturated: np.ndarray,
                  tau_o: np.ndarray, hf_bin: int) -> np.ndarray:
    """error, z, torque (commanded), tau_o: (M, 2) over one trial; saturated: (M,) bool;
    hf_bin: the first DFT bin counted as vibration (spectrum.first_hf_bin). Returns (N_METRICS,)."""
    row = np.zeros(N_METRICS)
    row[RMS_E:RMS_E + 2] = np.sqrt(np.mean(error**2, axis=0))
    row[MAX_E:MAX_E + 2] = np.abs(error).max(axis=0)
    row[MAX_Z:MAX_Z + 2] = np.abs(z).max(axis=0)
    row[PEAK_TAU:PEAK_TAU + 2] = np.abs(torque).max(axis=0)
    row[SATURATED] = np.count_nonzero(saturated)
    for i in range(2):
        row[HF_TAU + i] = high_frequency_rms(np.ascontiguousarray(torque[:, i], dtype=float), hf_bin)
        row[HF_TAU_O + i] = high_frequency_rms(np.ascontiguousarray(tau_o[:, i], dtype=float), hf_bin)
    return row
