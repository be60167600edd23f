"""How much of a trial's torque is vibration: the RMS of its spectrum above a cutoff.

A trial is one period of the motion, so its DFT bins are the harmonics of 1/δ and no window
is needed. The power above the cutoff is the mean power minus the power of the few bins below
it (Parseval), each bin by Goertzel's recurrence: ~20 bins instead of a whole FFT, compiled so
that the simulator can report it per trial at no visible cost.
"""
import math

import numpy as np
from numba import njit


def first_hf_bin(cutoff_hz: float, samples: int, sample_period: float) -> int:
    """The lowest DFT bin of a `samples`-long trial whose frequency lies above cutoff_hz."""
    return int(math.floor(cutoff_hz * samples * sample_period + 1e-9)) + 1


@njit(cache=True)
def high_frequency_rms(x, first_bin):
    """RMS of the part of x (M samples, one period) in DFT bins ≥ first_bin, up to Nyquist."""
    n = x.shape[0]
    total = 0.0
    for v in x:
        total += v * v
    low = 0.0
    for f in range(min(first_bin, n // 2 + 1)):
        coeff = 2.0 * np.cos(2.0 * np.pi * f / n)
        s1 = s2 = 0.0
        for v in x:
            s0 = v + coeff * s1 - s2
            s2, s1 = s1, s0
        power = s1 * s1 + s2 * s2 - coeff * s1 * s2       # |X_f|²
        low += power if f == 0 or 2 * f == n else 2.0 * power
    return np.sqrt(max(total / n - low / (n * n), 0.0))
