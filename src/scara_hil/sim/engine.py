"""The closed loop in simulation: controller → rig → plant, sample by sample.

The whole loop is one compiled kernel (a 25-trial run is 10,000 samples, and Python's per-call
overhead alone would eat the speed budget); trials are consecutive periods of one continuous
motion, so state and memories carry over from one call to the next.

The rig between controller and plant is modelled as a RigModel: the command delay of the
drives (CiA 402 CST applies a target at the next SYNC: one cycle) and the wire's quantization
of torque, position and velocity, so that simulate predicts a run over CAN (see rig_model.py).
"""
from collections import namedtuple

import numpy as np
from numba import prange

from .._numba_cache import njit
from ..control.law import TAU_O, TAU_TOTAL, controller_step, copy_into
from ..model.simulated_plant import advance
from ..trial.columns import HF_TAU, HF_TAU_O, MAX_E, MAX_Z, PEAK_TAU, RMS_E, SATURATED
from ..trial.spectrum import high_frequency_rms

RigModel = namedtuple("RigModel", [
    "delay",           # cycles a command waits before it acts (beyond the zero-order hold)
    "torque_step",     # (2,) N·m of one torque increment on the wire; 0: exact
    "position_step",   # (2,) rad of one encoder increment; 0: exact
    "velocity_step",   # (2,) rad/s of one velocity increment; 0: exact
])


@njit(cache=True)
def _quantized(x, step):
    out = x.copy()
    for i in range(x.shape[0]):
        if step[i] > 0.0:
            out[i] = np.round(x[i] / step[i]) * step[i]
    return out


@njit(cache=True)
def run_samples(g, rig, theta_true, torque_limit, table, d1_table, d2, dt, substeps, hf_bin,
                k0, k1, state, pending, tau_o, d0_hat, theta_hat, ye_buffer, metrics,
                record, log_q, log_z, log_tau, log_sat):
    """Run samples k0 ≤ k < k1; state = [q1, q2, q̇1, q̇2] is updated in place.

    pending (delay + 1, 2): the commands still on their way to the plant (a ring by k), kept
    across calls. metrics[trial] accumulates RMS (as sums of squares until the trial is
    complete), max |e|, max |z|, peak commanded torque, saturated samples and, at the trial's
    end, the RMS above the cutoff (DFT bins ≥ hf_bin) of the commanded torque and of τ_o.
    With record, per-sample logs are kept.
    """
    m = table.shape[0]
    comps = np.zeros((4, 2))
    trial_tau, trial_tau_o = np.zeros((m, 2)), np.zeros((m, 2))
    q, qd = state[:2].copy(), state[2:].copy()
    for k in range(k0, k1):
        j = k % m
        trial = k // m
        q_des, qd_des, qdd_des = table[j, 0], table[j, 1], table[j, 2]
        q_meas, qd_meas = _quantized(q, rig.position_step), _quantized(qd, rig.velocity_step)
        z = controller_step(g, k, q_meas, qd_meas, q_des, qd_des, qdd_des, tau_o, d0_hat, theta_hat, ye_buffer,
                            comps)
        tau = np.minimum(np.maximum(comps[TAU_TOTAL], -torque_limit), torque_limit)
        saturated = tau[0] != comps[TAU_TOTAL, 0] or tau[1] != comps[TAU_TOTAL, 1]
        e = q_des - q_meas
        row = metrics[trial]
        for i in range(2):
            row[RMS_E + i] += e[i] * e[i]
            row[MAX_E + i] = max(row[MAX_E + i], abs(e[i]))
            row[MAX_Z + i] = max(row[MAX_Z + i], abs(z[i]))
            row[PEAK_TAU + i] = max(row[PEAK_TAU + i], abs(tau[i]))
        if saturated:
            row[SATURATED] += 1
        copy_into(trial_tau[j], tau)
        copy_into(trial_tau_o[j], comps[TAU_O])
        copy_into(pending[k % pending.shape[0]], tau)
        applied = _quantized(pending[(k - rig.delay) % pending.shape[0]], rig.torque_step) \
            if k >= rig.delay else np.zeros(2)
        if record:
            log_q[k, 0], log_q[k, 1] = q
            log_q[k, 2], log_q[k, 3] = qd
            copy_into(log_z[k], z)
            for c in range(4):
                copy_into(log_tau[k, c], comps[c])
            copy_into(log_tau[k, 4], tau)
            log_sat[k] = saturated
        q, qd = advance(theta_true, q, qd, applied - d2[k], d1_table[j], dt, substeps)
        if (k + 1) % m == 0:
            for i in range(2):
                row[RMS_E + i] = np.sqrt(row[RMS_E + i] / m)
                row[HF_TAU + i] = high_frequency_rms(trial_tau[:, i].copy(), hf_bin)
                row[HF_TAU_O + i] = high_frequency_rms(trial_tau_o[:, i].copy(), hf_bin)
    copy_into(state[:2], q)
    copy_into(state[2:], qd)


@njit(cache=True, parallel=True)
def run_batch(g, rig, thetas, torque_limit, table, d1_table, d2, dt, substeps, hf_bin, n_samples,
              states, pending, tau_o, d0_hat, theta_hat, ye_buffer, metrics):
    """Many plants (rows of thetas) under the same controller, in parallel; memories per plant."""
    empty2 = np.zeros((0, 4))
    emptyz = np.zeros((0, 2))
    empty3 = np.zeros((0, 5, 2))
    emptyb = np.zeros(0, dtype=np.bool_)
    for b in prange(thetas.shape[0]):
        run_samples(g, rig, thetas[b], torque_limit, table, d1_table, d2, dt, substeps, hf_bin,
                    0, n_samples, states[b], pending[b], tau_o[b], d0_hat[b], theta_hat[b], ye_buffer[b], metrics[b],
                    False, empty2, emptyz, empty3, emptyb)
