"""The figures the paper's experiment should show, computed from run summaries.

Shared by the report (which prints them) and the tests (which hold them): the claims live in
one place, so the report cannot say something the tests do not check.
"""
from __future__ import annotations

import numpy as np

from ..trial.columns import HF_TAU, RMS_E
from .summary import max_z_by_trial, rms_by_trial


TARGET_IMPROVEMENT = 100.0      # the paper's "two orders of magnitude" over PD


def trials_to(improvement_by_trial: np.ndarray, target: float = TARGET_IMPROVEMENT) -> tuple[list, int | None]:
    """From (trials, 2) improvements over PD: per joint the first trial (1, 2, …) at `target` or
    beyond (None: never), and the later of the two (None if either never), "trials to 100×"."""
    firsts = []
    for j in range(improvement_by_trial.shape[1]):
        hits = np.nonzero(improvement_by_trial[:, j] >= target)[0]
        firsts.append(int(hits[0]) + 1 if len(hits) else None)
    return firsts, None if None in firsts else max(firsts)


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
