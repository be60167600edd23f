"""Compiled two-joint SCARA dynamics in the paper's θ1..θ10 parameterization.

These are the only implementation of the physics: ScaraModel wraps them for scripts, and the
controller and simulated plant call them inside their own compiled loops. They are written
out element by element because a 2x2 system solved by hand costs a few nanoseconds, where
a numpy call costs a microsecond.

θ = (m1 lc1², m2 l1², m2 lc2², m2 l1 lc2, I1, I2, k1, k2, p1, p2)   (paper, section 4)
"""
import numpy as np
from .._numba_cache import njit

N_THETA = 10


@njit(cache=True)
def inertia(theta, q):
    """D(q). Depends on q2 only."""
    c2 = np.cos(q[1])
    d22 = theta[2] + theta[5]
    d12 = d22 + theta[3] * c2
    d11 = theta[0] + theta[1] + theta[4] + d22 + 2.0 * theta[3] * c2
    out = np.empty((2, 2))
    out[0, 0] = d11
    out[0, 1] = d12
    out[1, 0] = d12
    out[1, 1] = d22
    return out


@njit(cache=True)
def coriolis(theta, q, qd):
    """B(q, q̇), with the minus sign on b12 that the paper drops (NOTES.md): it makes Ḋ − 2B skew."""
    h = theta[3] * np.sin(q[1])
    out = np.empty((2, 2))
    out[0, 0] = -h * qd[1]
    out[0, 1] = -h * (qd[0] + qd[1])
    out[1, 0] = h * qd[0]
    out[1, 1] = 0.0
    return out


@njit(cache=True)
def friction(theta, qd):
    """g(q̇): viscous plus Coulomb. A horizontal SCARA has no gravity term."""
    out = np.empty(2)
    out[0] = theta[6] * qd[0] + theta[8] * np.sign(qd[0])
    out[1] = theta[7] * qd[1] + theta[9] * np.sign(qd[1])
    return out


@njit(cache=True)
def inverse_dynamics(theta, q, qd, qdd):
    """τ = D(q) q̈ + B(q, q̇) q̇ + g(q̇), the products by hand (a matmul compiles for seconds)."""
    d, b, out = inertia(theta, q), coriolis(theta, q, qd), friction(theta, qd)
    for i in range(2):
        out[i] += d[i, 0] * qdd[0] + d[i, 1] * qdd[1] + b[i, 0] * qd[0] + b[i, 1] * qd[1]
    return out


@njit(cache=True)
def acceleration(theta, q2, v1, v2, tau1, tau2):
    """q̈ = D(q)⁻¹ (τ − B(q, q̇) q̇ − g(q̇)) on scalars: the plant's inner loop allocates nothing."""
    c2, s2 = np.cos(q2), np.sin(q2)
    d22 = theta[2] + theta[5]
    d12 = d22 + theta[3] * c2
    d11 = theta[0] + theta[1] + theta[4] + d22 + 2.0 * theta[3] * c2
    h = theta[3] * s2
    r1 = tau1 + h * v2 * (2.0 * v1 + v2) - theta[6] * v1 - theta[8] * np.sign(v1)
    r2 = tau2 - h * v1 * v1 - theta[7] * v2 - theta[9] * np.sign(v2)
    det = d11 * d22 - d12 * d12
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det


@njit(cache=True)
def forward_dynamics(theta, q, qd, tau):
    """q̈ = D(q)⁻¹ (τ − B(q, q̇) q̇ − g(q̇))."""
    a1, a2 = acceleration(theta, q[1], qd[0], qd[1], tau[0], tau[1])
    out = np.empty(2)
    out[0], out[1] = a1, a2
    return out


@njit(cache=True)
def add_regressor(out, scale, q, qd, v, a):
    """out (2x10) += scale · Y(q, q̇, v, a), with Y θ = D(q) a + B(q, q̇) v + g(q̇).

    Accumulating in place lets Y_e = Y(...) − Y(...) be built in one buffer, without temporaries.
    """
    c2 = np.cos(q[1])
    s2 = np.sin(q[1])
    a12 = scale * (a[0] + a[1])
    a1 = scale * a[0]
    out[0, 0] += a1
    out[0, 1] += a1
    out[0, 2] += a12
    out[0, 3] += scale * ((2.0 * a[0] + a[1]) * c2 - s2 * (qd[1] * v[0] + (qd[0] + qd[1]) * v[1]))
    out[0, 4] += a1
    out[0, 5] += a12
    out[0, 6] += scale * qd[0]
    out[0, 8] += scale * np.sign(qd[0])
    out[1, 2] += a12
    out[1, 3] += scale * (a[0] * c2 + s2 * qd[0] * v[0])
    out[1, 5] += a12
    out[1, 7] += scale * qd[1]
    out[1, 9] += scale * np.sign(qd[1])


@njit(cache=True)
def regressor(q, qd, v, a):
    out = np.zeros((2, N_THETA))
    add_regressor(out, 1.0, q, qd, v, a)
    return out


@njit(cache=True)
def error_regressor_into(out, q, qd, q_des, qd_des, qdd_des, a_gain):
    """Y_e = Y(q, q̇, q̇_d + a e, q̈_d + a ė) − Y(q_d, q̇_d, q̇_d, q̈_d)  (NOTES.md, computed error)."""
    out[:] = 0.0
    v = np.empty(2)
    acc = np.empty(2)
    for i in range(2):
        v[i] = qd_des[i] + a_gain * (q_des[i] - q[i])
        acc[i] = qdd_des[i] + a_gain * (qd_des[i] - qd[i])
    add_regressor(out, 1.0, q, qd, v, acc)
    add_regressor(out, -1.0, q_des, qd_des, qd_des, qdd_des)


@njit(cache=True)
def error_regressor(q, qd, q_des, qd_des, qdd_des, a_gain):
    out = np.empty((2, N_THETA))
    error_regressor_into(out, q, qd, q_des, qd_des, qdd_des, a_gain)
    return out
