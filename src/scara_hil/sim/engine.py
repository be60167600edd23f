"""The closed loop in simulation: controller → actuator limit → plant, sample by sample.

The whole loop is one compiled kernel (a 25-trial run is 10,000 samples, and Python's per-call
overhead alone would eat the speed budget); trials are consecutive periods of one continuous
motion, so state and memories carry over from one call to the next.
"""
import numpy as np
from numba import njit, prange

from ..control.kernels import TAU_TOTAL, controller_step
from ..model.plant import advance

# Columns of the per-trial metrics array.
RMS_E, MAX_E, MAX_Z, PEAK_TAU, SATURATED = 0, 2, 4, 6, 8
N_METRICS = 9


@njit(cache=True)
def run_samples(g, theta_true, torque_limit, table, d1_table, d2, dt, substeps,
                k0, k1, state, tau_o, d0_hat, theta_hat, ye_buffer, metrics, record, log_q, log_z, log_tau, log_sat):
    """Run samples k0 ≤ k < k1; state = [q1, q2, q̇1, q̇2] is updated in place.

    metrics[trial] accumulates RMS (as sums of squares until the trial is complete), max |e|,
    max |z|, peak applied torque and saturated samples. With record, per-sample logs are kept.
    """
    m = table.shape[0]
    comps = np.zeros((4, 2))
    q, qd = state[:2].copy(), state[2:].copy()
    for k in range(k0, k1):
        j = k % m
        trial = k // m
        q_des, qd_des, qdd_des = table[j, 0], table[j, 1], table[j, 2]
        z = controller_step(g, k, q, qd, q_des, qd_des, qdd_des, tau_o, d0_hat, theta_hat, ye_buffer, comps)
        tau = np.minimum(np.maximum(comps[TAU_TOTAL], -torque_limit), torque_limit)
        saturated = tau[0] != comps[TAU_TOTAL, 0] or tau[1] != comps[TAU_TOTAL, 1]
        e = q_des - q
        row = metrics[trial]
        for i in range(2):
            row[0 + i] += e[i] * e[i]
            row[2 + i] = max(row[2 + i], abs(e[i]))
            row[4 + i] = max(row[4 + i], abs(z[i]))
            row[6 + i] = max(row[6 + i], abs(tau[i]))
        if saturated:
            row[8] += 1
        if record:
            log_q[k, 0], log_q[k, 1] = q
            log_q[k, 2], log_q[k, 3] = qd
            log_z[k] = z
            log_tau[k, :4] = comps
            log_tau[k, 4] = tau
            log_sat[k] = saturated
        q, qd = advance(theta_true, q, qd, tau - d2[k], d1_table[j], dt, substeps)
        if (k + 1) % m == 0:
            row[0] = np.sqrt(row[0] / m)
            row[1] = np.sqrt(row[1] / m)
    state[:2] = q
    state[2:] = qd


@njit(cache=True, parallel=True)
def run_batch(g, thetas, torque_limit, table, d1_table, d2, dt, substeps, n_samples,
              states, tau_o, d0_hat, theta_hat, ye_buffer, metrics):
    """Many plants (rows of thetas) under the same controller, in parallel; memories per plant."""
    empty2 = np.zeros((0, 4))
    emptyz = np.zeros((0, 2))
    empty3 = np.zeros((0, 5, 2))
    emptyb = np.zeros(0, dtype=np.bool_)
    for b in prange(thetas.shape[0]):
        run_samples(g, thetas[b], torque_limit, table, d1_table, d2, dt, substeps,
                    0, n_samples, states[b], tau_o[b], d0_hat[b], theta_hat[b], ye_buffer[b], metrics[b],
                    False, empty2, emptyz, empty3, emptyb)
