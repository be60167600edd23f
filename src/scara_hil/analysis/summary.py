"""summary.json: the per-trial figures of a run, the same for simulate, run and replay."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..sim.engine import HF_TAU, HF_TAU_O, MAX_E, MAX_Z, N_METRICS, PEAK_TAU, RMS_E, SATURATED


def trial_rows(metrics: np.ndarray) -> list[dict]:
    """One dict per trial from the engine's metrics array (trials, N_METRICS)."""
    def pair(col):
        return [float(v) for v in col]
    return [{
        "index": k + 1,
        "rms_error_rad": pair(row[RMS_E:RMS_E + 2]),
        "max_error_rad": pair(row[MAX_E:MAX_E + 2]),
        "max_abs_z": pair(row[MAX_Z:MAX_Z + 2]),
        "peak_torque_nm": pair(row[PEAK_TAU:PEAK_TAU + 2]),
        "saturated_samples": int(row[SATURATED]),
        "torque_hf_rms_nm": pair(row[HF_TAU:HF_TAU + 2]),      # commanded torque above the cutoff
        "tau_o_hf_rms_nm": pair(row[HF_TAU_O:HF_TAU_O + 2]),   # the learned τ_o's part of it
    } for k, row in enumerate(metrics)]


def metrics_array(rows) -> np.ndarray:
    """(trials, N_METRICS) from a sequence of metric rows (possibly none)."""
    return np.array(rows, dtype=float).reshape(-1, N_METRICS)


def make_summary(controller: str, lam: float, period: float, metrics: np.ndarray, **extra) -> dict:
    return {"controller": controller, "lambda": float(lam), "alpha": math.exp(-lam * period),
            **extra, "trials": trial_rows(metrics)}


def write_summary(path: Path, summary: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.part")
    tmp.write_text(json.dumps(summary, indent=1) + "\n")
    tmp.replace(path)


def read_summary(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def rms_by_trial(summary: dict) -> np.ndarray:
    """(trials, 2) RMS joint error of each trial."""
    return np.array([t["rms_error_rad"] for t in summary["trials"]])


def max_z_by_trial(summary: dict) -> np.ndarray:
    """(trials,) the larger joint's max |z_i| of each trial."""
    return np.array([max(t["max_abs_z"]) for t in summary["trials"]])
