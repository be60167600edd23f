"""The paper's control law and learning rules as one compiled step (eqs. 2, 3, 8, 9, 10).

`controller_step` is pure: it reads the measured and desired state and the learning memories
and returns the torque components; the only state it changes is the memories it is handed.
Each learning memory holds one value per sample of the period (index j = k mod M).
"""
from collections import namedtuple

import numpy as np
from .._numba_cache import njit

from ..model.dynamics import error_regressor_into

PD, LEARNING, ADAPTIVE = 0, 1, 2

# Everything fixed at configuration time, in the form the step uses it.
Gains = namedtuple("Gains", [
    "mode",            # PD | LEARNING | ADAPTIVE
    "current_error",   # True: rules use z(t); False: z(t − δ) as in eqs. (8)-(10)
    "lead",            # slot j learns from z(j + lead): the first z its torque reaches (0: from z(j))
    "a",               # z = ė + a e
    "Gamma",           # (2, 2) feedback gain
    "alpha",           # forgetting factor e^{−λδ}
    "lam",             # λ, for the ramp of γ
    "period",          # δ
    "beta_bar_L",      # (2, 2) β̄ L
    "beta_bar",        # β̄ = α β
    "beta_bar_S_inv",  # (10, 10) β̄ S⁻¹
    "sigma0",          # robust-term bound
    "theta_norm",      # max |θ| over the projection box: σ(e, ė) = |Y_e|_F · theta_norm
    "epsilon",         # boundary layer of sgn(z); 0 = exact sgn
    "tau_o_bound",     # (2,) |τ_o⁺| ≤ bound
    "d0_bound",        # 0 ≤ d̂0⁺ ≤ bound
    "theta_lower",     # (10,) θ̂⁺ box
    "theta_upper",     # (10,)
    "decay_after",     # trials at the full learning gains; after that they fall as after/n (0: never)
    "decay_floor",     # ... down to this share of them
    "q_filter",        # (M, M) zero-phase low-pass of the τ_o memory between trials (circulant), or (0, 0)
])

# Rows of the components array returned by a step.
TAU_FB, TAU_CE, TAU_O, TAU_TOTAL = 0, 1, 2, 3
Z = 4       # controller_step_from_python's out: z after the torques


@njit(cache=True)
def copy_into(dst, src):
    """dst[:] = src, for 1-D arrays, by a loop. numba 0.68 compiles each array-into-slice
    assignment with a formatted shape-mismatch error (str, join, f-strings): with a dozen of
    them that was ~10 s of a cold compile's ~25."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(cache=True)
def vector_sign(z, epsilon):
    """sgn(z) = z/|z| (0 at z = 0); with ε > 0 the boundary layer z / max(|z|, ε)."""
    norm = np.sqrt(z[0] * z[0] + z[1] * z[1])
    if epsilon > 0.0:
        return z / max(norm, epsilon)
    if norm == 0.0:
        return np.zeros(2)
    return z / norm


@njit(cache=True)
def _clip(x, lower, upper):
    return min(max(x, lower), upper)


@njit(cache=True)
def _learn_into(g, j, z, ye, tau_o, d0_hat, theta_hat, share):
    """Slot j ← one step of eqs. (8), (9) and, when adaptive, (10), each increment times share
    (learning_share); memories keep projected values."""
    for i in range(2):
        step = share * (g.beta_bar_L[i, 0] * z[0] + g.beta_bar_L[i, 1] * z[1])
        tau_o[j, i] = _clip(g.alpha * tau_o[j, i] + step, -g.tau_o_bound[i], g.tau_o_bound[i])
    norm_z = np.sqrt(z[0] * z[0] + z[1] * z[1])
    d0_hat[j] = _clip(g.alpha * d0_hat[j] + share * g.beta_bar * norm_z, 0.0, g.d0_bound)
    if g.mode == ADAPTIVE:
        n = theta_hat.shape[1]
        gradient = np.empty(n)                       # Y_eᵀ z
        for c in range(n):
            gradient[c] = share * (ye[0, c] * z[0] + ye[1, c] * z[1])
        for r in range(n):
            step = 0.0
            for c in range(n):
                step += g.beta_bar_S_inv[r, c] * gradient[c]
            theta_hat[j, r] = _clip(g.alpha * theta_hat[j, r] + step, g.theta_lower[r], g.theta_upper[r])


@njit(cache=True)
def learning_share(g, trial):
    """The share of the learning gains a trial (1, 2, ...) learns with: 1, then after/trial
    past decay_after, down to decay_floor. A constant gain writes a share of every trial's
    non-repeating error into the memories for good; a falling one averages it out
    (stochastic approximation, as in Saab's stochastic ILC), and the floor keeps the
    learning able to follow a change of the arm."""
    if g.decay_after <= 0 or trial <= g.decay_after:
        return 1.0
    return max(g.decay_floor, g.decay_after / trial)


@njit(cache=True)
def _filter_memory(q, memory):
    """memory ← q @ memory by plain loops: no BLAS call (its threads and first-call set-up) in a cycle."""
    filtered = np.empty_like(memory)
    for r in range(q.shape[0]):
        for i in range(memory.shape[1]):
            acc = 0.0
            for c in range(q.shape[1]):          # q's row r is contiguous
                acc += q[r, c] * memory[c, i]
            filtered[r, i] = acc
    for r in range(memory.shape[0]):
        copy_into(memory[r], filtered[r])


@njit(cache=True)
def controller_step(g, k, q, qd, q_des, qd_des, qdd_des, tau_o, d0_hat, theta_hat, ye_buffer, out):
    """τ at sample k into out (rows TAU_FB, TAU_CE, TAU_O, TAU_TOTAL); returns z.

    Delayed rules (eqs. 8-10): the value used now was learned one period ago from z(t − δ).
    Current rules: the value used now also holds this sample's z(t) term.

    Sampling (our interpretation, see README): the torque of slot j is held over [jT, (j+1)T),
    so the first z it affects is z(j+1), or z(j+1+d) when the device delays the command by d
    cycles. In continuous time τ and z meet at the same instant; the sampled-data equivalent
    pairs slot j with z(j + lead), lead = 1 + d. Pairing it with z(j) (lead = 0, the literal
    index) lets high-frequency error build up trial after trial.
    ye_buffer (lead + 1, 2, 10) is a ring of the last Y_e, so slot j's θ̂ learns with Y_e(j).
    """
    e = q_des - q
    z = (qd_des - qd) + g.a * e
    for i in range(2):
        out[TAU_FB, i] = g.Gamma[i, 0] * z[0] + g.Gamma[i, 1] * z[1]
    if g.mode == PD:
        out[TAU_CE] = 0.0
        out[TAU_O] = 0.0
        copy_into(out[TAU_TOTAL], out[TAU_FB])
        return z
    m = tau_o.shape[0]
    j = k % m
    if j == 0 and k > 0 and g.q_filter.shape[0] == m:
        _filter_memory(g.q_filter, tau_o)     # between trials: the learned torque keeps no vibration
    share = learning_share(g, k // m + 1)
    nb = ye_buffer.shape[0]          # lead + 1 regressors kept
    ye = ye_buffer[k % nb]
    error_regressor_into(ye, q, qd, q_des, qd_des, qdd_des, g.a)
    if g.lead > 0:
        if k >= g.lead:
            _learn_into(g, (k - g.lead) % m, z, ye_buffer[(k - g.lead) % nb], tau_o, d0_hat, theta_hat, share)
    elif g.current_error:
        _learn_into(g, j, z, ye, tau_o, d0_hat, theta_hat, share)
    # The values applied now: slot j, plus this sample's z in the current-error form (lead 1).
    tau_o_now, d0_now, theta_now = tau_o[j], d0_hat[j], theta_hat[j]
    if g.current_error and g.lead > 0:
        tau_o_now, d0_now, theta_now = tau_o[j:j + 1].copy(), d0_hat[j:j + 1].copy(), theta_hat[j:j + 1].copy()
        _learn_into(g, 0, z, ye, tau_o_now, d0_now, theta_now, share)
        tau_o_now, d0_now, theta_now = tau_o_now[0], d0_now[0], theta_now[0]
    s = vector_sign(z, g.epsilon)
    # γ ramps in after the first period: (1 − e^{−λ(t−δ)}), taken as 0 for t < δ.
    ramp = max(0.0, 1.0 - np.exp(-g.lam * (k * g.period / m - g.period))) if g.lam > 0.0 else 0.0
    sigma = g.sigma0
    if g.mode == ADAPTIVE:
        sigma += np.sqrt(np.sum(ye * ye)) * g.theta_norm
    robust = d0_now + ramp * sigma
    for i in range(2):
        ce = 0.0
        for c in range(theta_now.shape[0]):
            ce += ye[i, c] * theta_now[c]
        out[TAU_FB, i] += robust * s[i]
        out[TAU_CE, i] = ce
        out[TAU_O, i] = tau_o_now[i]
        out[TAU_TOTAL, i] = out[TAU_FB, i] + ce + tau_o_now[i]
    if g.lead == 0 and not g.current_error:
        _learn_into(g, j, z, ye, tau_o, d0_hat, theta_hat, share)
    return z


@njit(cache=True)
def controller_step_from_python(gains, k, q, qd, q_des, qd_des, qdd_des, tau_o, d0_hat, theta_hat, ye_buffer, out):
    """controller_step for a caller in Python, `gains` as a plain tuple of Gains' fields: numba
    types a plain tuple's arguments in C but a namedtuple's field by field in Python, ~2 µs of
    the ~5 µs a call from Python cost (compiled callers pass the Gains themselves). z goes into
    out's row Z, after the torques': a returned array is boxed anew each call (~0.7 µs)."""
    z = controller_step(Gains(*gains), k, q, qd, q_des, qd_des, qdd_des, tau_o, d0_hat, theta_hat, ye_buffer,
                        out[:Z])
    copy_into(out[Z], z)
