"""summary.json: the per-trial figures of a run, the same for simulate, run and replay."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..trial.columns import trial_rows


TRIAL_ROWS = "trials.jsonl"     # beside summary.json: each trial's row, appended as the trial ends


def read_trial_rows(path: Path) -> list[dict]:
    """The rows of a trials.jsonl (summary.json's "trials" entries), complete lines only."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def make_summary(controller: str, lam: float, period: float, metrics: np.ndarray, **extra) -> dict:
    return {"controller": controller, "lambda": float(lam), "alpha": math.exp(-lam * period),
            **extra, "trials": trial_rows(metrics)}


def decay_settings(after: int, floor: float) -> dict | None:
    """The falling learning gains as a summary says them (None: the paper's constant gains)."""
    return {"after_trials": int(after), "floor": float(floor)} if after > 0 else None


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
