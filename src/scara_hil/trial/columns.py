"""The per-trial figures every summary has, named here only: (name, columns) in column order,
a pair (joint 1, joint 2) each but the count of saturated samples; and their column indices in
a metrics row. Apart from the kernels, so that what reads a summary imports no numba."""
from itertools import accumulate

METRIC_COLUMNS = (("rms_error_rad", 2), ("max_error_rad", 2), ("max_abs_z", 2), ("peak_torque_nm", 2),
                  ("saturated_samples", 1), ("torque_hf_rms_nm", 2), ("tau_o_hf_rms_nm", 2))
RMS_E, MAX_E, MAX_Z, PEAK_TAU, SATURATED, HF_TAU, HF_TAU_O, N_METRICS = accumulate(
    [0] + [width for _, width in METRIC_COLUMNS])
