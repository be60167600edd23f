"""How much of a trial's torque is vibration: the RMS of its spectrum above a cutoff.

A trial is one period of the motion, so its DFT bins are the harmonics of 1/δ and no window
is needed. The few bins below the cutoff (~20) are subtracted from the signal and the RMS of
what remains is taken: cheaper than a whole FFT, compiled so that the simulator reports it per
trial, and exact to rounding (subtracting powers instead would lose 1e-5 N·m to cancellation
beside a 50 N·m torque).
"""
import math

import numpy as np
from .._numba_cache import njit


def first_hf_bin(cutoff_hz: float, samples: int, sample_period: float) -> int:
    """The lowest DFT bin of a `samples`-long trial whose frequency lies above cutoff_hz."""
    return int(math.floor(cutoff_hz * samples * sample_period + 1e-9)) + 1


@njit(cache=True)
def high_frequency_rms(x, first_bin):
    """RMS of the part of x (M samples, one period) in DFT bins ≥ first_bin, up to Nyquist."""
    n = x.shape[0]
    residual = x.copy()
    for f in range(min(first_bin, n // 2 + 1)):
        c, s = np.cos(2.0 * np.pi * f / n), np.sin(2.0 * np.pi * f / n)
        re = im = 0.0
        cr, sr = 1.0, 0.0                    # cos, sin of 2πfk/n by rotation: no trigonometry per sample
        for k in range(n):
            re += x[k] * cr
            im += x[k] * sr
            cr, sr = cr * c - sr * s, sr * c + cr * s
        scale = (1.0 if f == 0 or 2 * f == n else 2.0) / n
        cr, sr = 1.0, 0.0
        for k in range(n):
            residual[k] -= scale * (re * cr + im * sr)
            cr, sr = cr * c - sr * s, sr * c + cr * s
    total = 0.0
    for v in residual:
        total += v * v
    return np.sqrt(total / n)
