"""The per-trial figures every summary has, named here only: (name, columns) in column order,
a pair (joint 1, joint 2) each but the count of saturated samples; and their column indices in
a metrics row; a row of metrics as summary.json names it, and back. Apart from the kernels,
so that what reads a summary imports no numba."""
from itertools import accumulate

import numpy as np

METRIC_COLUMNS = (("rms_error_rad", 2), ("max_error_rad", 2), ("max_abs_z", 2), ("peak_torque_nm", 2),
                  ("saturated_samples", 1), ("torque_hf_rms_nm", 2), ("tau_o_hf_rms_nm", 2))
RMS_E, MAX_E, MAX_Z, PEAK_TAU, SATURATED, HF_TAU, HF_TAU_O, N_METRICS = accumulate(
    [0] + [width for _, width in METRIC_COLUMNS])


def trial_rows(metrics: np.ndarray) -> list[dict]:
    """One dict per trial from the engine's metrics array (trials, N_METRICS)."""
    def value(row, start, width):
        return int(row[start]) if width == 1 else [float(v) for v in row[start:start + width]]
    starts = accumulate([0] + [width for _, width in METRIC_COLUMNS])
    layout = [(name, start, width) for (name, width), start in zip(METRIC_COLUMNS, starts)]
    return [{"index": k + 1, **{name: value(row, start, width) for name, start, width in layout}}
            for k, row in enumerate(metrics)]


def metrics_array(rows) -> np.ndarray:
    """(trials, N_METRICS) from a sequence of metric rows (possibly none)."""
    return np.array(rows, dtype=float).reshape(-1, N_METRICS)


def metrics_from_rows(rows: list[dict]) -> np.ndarray:
    """(trials, N_METRICS) back from named trial rows (trial_rows' inverse)."""
    return metrics_array([np.hstack([row[name] for name, _ in METRIC_COLUMNS]) for row in rows])
