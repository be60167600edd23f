"""One point of a study: the configured controller (any kind: by the engine or through the loop,
sim/through_loop.py) and PD simulated on the same plant, and the figures a table row keeps.
Points come in chunks (one task of a pool or a Ray cluster), and a point that fails becomes a
row saying why: it never takes the chunk or the sweep down."""
from __future__ import annotations

import time
import traceback

import numpy as np

from ..analysis.claims import trials_to
from ..trial.columns import RMS_E, trial_rows
from ..config import Experiment
from ..sim import simulate
from ..sim.through_loop import metrics_of



def evaluate(experiment: Experiment, rig: str | None = None) -> dict:
    """The last trial's figures per joint (`rms_error_rad_j1`, …), the improvement over PD at
    that trial, and the trials to TARGET_IMPROVEMENT (analysis/claims.trials_to)."""
    learning = metrics_of(experiment, rig)
    pd = simulate(experiment.with_controller("pd"), record=False, rig=rig).metrics
    if not np.all(np.isfinite(learning)):
        raise FloatingPointError("the simulation diverged (non-finite figures)")
    improvement = pd[:, RMS_E:RMS_E + 2] / learning[:, RMS_E:RMS_E + 2]
    row = {}
    for name, value in trial_rows(learning)[-1].items():
        if isinstance(value, list):
            row.update({f"{name}_j{j + 1}": v for j, v in enumerate(value)})
        elif name != "index":
            row[name] = value
    reached, both = trials_to(improvement)
    for j in range(2):
        row[f"improvement_j{j + 1}"] = float(improvement[-1, j])
        row[f"trials_to_100x_j{j + 1}"] = reached[j]
    row["trials_to_100x"] = both
    row["trials"] = len(learning)
    return row


def run_chunk(chunk: list[tuple[str, dict, Experiment | str]], rig: str | None = None) -> list[dict]:
    """(point id, overrides, experiment or the error that kept it from being built) → rows."""
    rows = []
    for point, overrides, experiment in chunk:
        started = time.perf_counter()
        row = {"point": point, **{f"set:{key}": _cell(value) for key, value in overrides.items()}}
        if isinstance(experiment, str):
            row.update(status="failed", error=experiment)
        else:
            try:
                row.update(status="ok", error=None, **evaluate(experiment, rig))
            except Exception as exc:      # a point's failure is its row, never the sweep's end
                last = traceback.extract_tb(exc.__traceback__)[-1]
                row.update(status="failed", error=f"{type(exc).__name__}: {exc} ({last.filename}:{last.lineno})")
        row["seconds"] = time.perf_counter() - started
        rows.append(row)
    return rows


def _cell(value):
    """A table cell for an override: lists as their YAML-like text (one column type per key)."""
    return str(value) if isinstance(value, (list, dict)) else value
