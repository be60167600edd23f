"""The simulated plant: RK4 with zero-order-hold torque against scipy, and actuator limits."""
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from scara_hil.model import ScaraModel
from scara_hil.sim import simulate
from scara_hil.trial.columns import PEAK_TAU, SATURATED
from scara_hil.model.simulated_plant import advance, disturbance_table, periodic_disturbance, random_disturbance

DT = 0.0025


def reference(model, q, qd, torques, d_cos, d_sin):
    """solve_ivp at tight tolerance, restarted at every sample so the held torque is exact.

    Coulomb friction p sgn(q̇) jumps where a joint reverses; an adaptive solver would crawl
    there. Within a segment the direction of motion is frozen (a smooth right-hand side) and a
    terminal event at q̇_i = 0 starts the next segment with the new direction.
    """
    coulomb = model.theta[8:10]

    def rhs(t, x, tau, direction):
        d1 = periodic_disturbance(t, 1.0, d_cos, d_sin)
        smooth = tau - d1 - coulomb * direction + coulomb * np.sign(x[2:])   # undo the kernel's sgn
        return np.concatenate([x[2:], model.forward_dynamics(x[:2], x[2:], smooth)])

    def reversal(i):
        def event(t, x, tau, direction):
            return x[2 + i]
        event.terminal = True
        return event

    x = np.concatenate([q, qd])
    for k, tau in enumerate(torques):
        t, end = k * DT, (k + 1) * DT
        while t < end:
            direction = np.sign(x[2:])
            moving = direction != 0
            if not moving.all():      # at a reversal: the new direction is that of the acceleration
                acc = model.forward_dynamics(x[:2], np.where(moving, x[2:], 0.0), tau)
                direction = np.where(moving, direction, np.sign(acc))
            watched = [i for i in range(2) if moving[i]]   # an event at its own start would stop at once
            sol = solve_ivp(rhs, (t, end), x, args=(tau, direction), method="DOP853", rtol=1e-12,
                            atol=1e-12, events=[reversal(i) for i in watched])
            t, x = sol.t[-1], sol.y[:, -1].copy()
            for i, hits in zip(watched, sol.t_events):
                if len(hits):
                    x[2 + i] = 0.0
    return x


def ours(model, q, qd, torques, d_cos, d_sin, substeps):
    table = disturbance_table(1.0, d_cos, d_sin, DT, substeps)
    for k, tau in enumerate(torques):
        q, qd = advance(model.theta, q, qd, tau, table[k % len(table)], DT, substeps)
    return np.concatenate([q, qd])


@pytest.fixture(scope="module")
def plant(paper):
    d = paper.disturbance
    return ScaraModel(paper.robot.theta()), d.cos, d.sin


def test_rk4_matches_solve_ivp_away_from_velocity_reversal(plant):
    model, d_cos, d_sin = plant
    rng = np.random.default_rng(3)
    torques = rng.uniform(-5, 5, (40, 2)) + np.array([20.0, 2.0])   # 0.1 s, joints keep moving forward
    q0, qd0 = np.array([0.1, -0.3]), np.array([2.0, 1.5])
    ref = reference(model, q0, qd0, torques, d_cos, d_sin)
    assert np.all(ref[2:] > 0)
    np.testing.assert_allclose(ours(model, q0, qd0, torques, d_cos, d_sin, 4), ref, atol=1e-9)


def test_rk4_across_coulomb_reversal_stays_close(plant):
    """Coulomb friction jumps at q̇ = 0; fixed steps are first order there, so the bound is looser:
    after 0.2 s and one reversal per joint, 2.1e-3 rad/s of 1.5 rad/s with 4 substeps."""
    model, d_cos, d_sin = plant
    torques = np.tile([-60.0, -6.0], (80, 1))                          # decelerate through zero
    q0, qd0 = np.zeros(2), np.array([1.0, 1.0])
    ref = reference(model, q0, qd0, torques, d_cos, d_sin)
    assert np.all(ref[2:] < 0)                                          # both joints reversed
    np.testing.assert_allclose(ours(model, q0, qd0, torques, d_cos, d_sin, 4), ref, atol=3e-3)


def test_periodic_disturbance_is_the_configured_fourier_series(paper):
    d = paper.disturbance          # cos: [[1, 0], [0.2, 0]], sin: [[3, 0.5], [0.5, 0.1]]
    t = 0.3
    w = 2 * np.pi * t
    expected = [1.0 * np.cos(w) + 3.0 * np.sin(w) + 0.5 * np.sin(2 * w),
                0.2 * np.cos(w) + 0.5 * np.sin(w) + 0.1 * np.sin(2 * w)]
    np.testing.assert_allclose(periodic_disturbance(t, 1.0, d.cos, d.sin), expected, atol=1e-12)
    table = disturbance_table(1.0, d.cos, d.sin, DT, 4)
    np.testing.assert_allclose(table[120, 3], periodic_disturbance(120 * DT + 3 * DT / 8, 1.0, d.cos, d.sin))


def test_random_disturbance_is_bounded_and_reproducible():
    a, b = random_disturbance(0.3, 5000, seed=4), random_disturbance(0.3, 5000, seed=4)
    np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(a, axis=1).max() <= 0.3
    assert np.linalg.norm(a, axis=1).max() > 0.29                       # it does reach its bound


def test_commands_beyond_the_actuator_limit_are_clipped_and_counted(paper):
    huge = replace(paper.controller, kind="pd", Gamma=np.diag([1e6, 1e6]))
    result = simulate(replace(paper, controller=huge, trials=2))
    applied, commanded = result.log.torques[:, 4], result.log.torques[:, 3]
    assert np.all(np.abs(applied) <= paper.torque_limit)
    assert np.abs(commanded).max() > 10 * paper.torque_limit.max()
    assert result.metrics[:, PEAK_TAU:PEAK_TAU + 2].max(axis=0) == pytest.approx(paper.torque_limit)
    assert result.metrics[:, SATURATED].sum() == result.log.saturated.sum() > 0


def test_trials_continue_one_motion_without_reset(paper):
    """Trial 2 of a 2-trial run equals the second trial of a longer run: no reset in between."""
    two = simulate(replace(paper, trials=2))
    three = simulate(replace(paper, trials=3))
    np.testing.assert_array_equal(two.metrics, three.metrics[:2])
    np.testing.assert_allclose(two.log.state[-1], three.log.state[799])


def test_per_cycle_metrics_equal_the_engines(paper):
    """The run loop computes trial figures from records; the compiled engine computes them inline."""
    from scara_hil.trial.metrics import trial_metrics
    from scara_hil.trial.spectrum import first_hf_bin
    result = simulate(replace(paper, trials=2), rig="direct")
    log, m = result.log, paper.samples_per_trial
    hf_bin = first_hf_bin(paper.hf_cutoff_hz, m, paper.sample_period)
    for trial in range(2):
        s = slice(trial * m, (trial + 1) * m)
        row = trial_metrics(log.error[s], log.z[s], log.torques[s, 4], log.saturated[s], log.torques[s, 2], hf_bin)
        np.testing.assert_allclose(row, result.metrics[trial], rtol=1e-9, atol=1e-12)
