"""The figures the paper's experiment should show, computed from run summaries.

Shared by the report (which prints them) and the tests (which hold them): the claims live in
one place, so the report cannot say something the tests do not check.
"""
from __future__ import annotations

import numpy as np

from ..trial.columns import HF_TAU, RMS_E
from .summary import max_z_by_trial, rms_by_trial


def improvement(reference: dict, run: dict, trial: int = -1) -> np.ndarray:
    """Per joint: reference RMS error / run RMS error at a trial (default: the last)."""
    return rms_by_trial(reference)[trial] / rms_by_trial(run)[trial]


def flatness(summary: dict, skip: int = 1) -> np.ndarray:
    """Per joint: (max − min) / mean of the RMS error over the trials after the first `skip`."""
    rms = rms_by_trial(summary)[skip:]
    return (rms.max(axis=0) - rms.min(axis=0)) / rms.mean(axis=0)


def trend(summary: dict, window: int = 5) -> np.ndarray:
    """Per joint: mean RMS of the last `window` trials / mean of the `window` before (<1: falling)."""
    rms = rms_by_trial(summary)
    return rms[-window:].mean(axis=0) / rms[-2 * window:-window].mean(axis=0)


def rise_over(summary: dict, last: int = 15, window: int = 5) -> np.ndarray:
    """Per joint: mean RMS of the final `window` trials / mean of the first `window` of the last
    `last` trials; ≤ 1 means no rise over those trials."""
    rms = rms_by_trial(summary)[-last:]
    return rms[-window:].mean(axis=0) / rms[:window].mean(axis=0)


def envelope_margin(summary: dict, period: float) -> float:
    """min over trials 2.. of envelope / max |z|, with envelope = max|z|(trial 1) e^{−λ(k−1)δ};
    ≥ 1 means every later trial stays inside it."""
    z = max_z_by_trial(summary)
    k = np.arange(len(z))
    envelope = z[0] * np.exp(-summary["lambda"] * period * k)
    return float(np.min(envelope[1:] / z[1:]))


def long_run_growth(metrics: np.ndarray, late: int = 20, early: slice = slice(20, 40)) -> tuple[np.ndarray, np.ndarray]:
    """Issue 10's "no growth after trial 25" on a run's metrics (sim.engine's rows): the mean of
    the last `late` trials and its ratio to trials 21-40's; rows RMS error and HF torque,
    columns joints (a ratio ≤ 1: no growth)."""
    figures = np.stack([metrics[:, RMS_E:RMS_E + 2], metrics[:, HF_TAU:HF_TAU + 2]])
    level = figures[:, -late:].mean(axis=1)
    return level, level / figures[:, early].mean(axis=1)
