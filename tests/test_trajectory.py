"""Desired trajectories: periodic with δ, derivatives consistent, or refused."""
import numpy as np
import pytest

from scara_hil.model.trajectory import Trajectory, TrajectoryError


def test_papers_sinusoid():
    traj = Trajectory.sinusoid(1.0, [np.pi / 6, -np.pi / 6])
    t = np.array([0.0, 0.125, 0.25])
    q, qd, qdd = traj.evaluate(t)
    np.testing.assert_allclose(q[:, 0], np.pi / 6 * np.sin(2 * np.pi * t), atol=1e-15)
    np.testing.assert_allclose(q[:, 1], -q[:, 0])
    np.testing.assert_allclose(qd[:, 0], np.pi / 6 * 2 * np.pi * np.cos(2 * np.pi * t), atol=1e-12)
    np.testing.assert_allclose(qdd[:, 0], -(2 * np.pi) ** 2 * q[:, 0], atol=1e-12)


def test_fourier_repeats_and_is_sampled_once_per_period():
    traj = Trajectory.fourier(2.0, [0.1, 0.0], [[0.2, 0.05], [0.0, 0.1]], [[0.0, 0.1], [0.3, 0.0]])
    table = traj.sampled(0.01)
    assert table.shape == (200, 3, 2)
    later = np.stack(traj.evaluate(np.arange(200) * 0.01 + 2.0), axis=1)
    np.testing.assert_allclose(table, later, atol=1e-12)


def test_frequency_that_does_not_fit_the_period_is_refused():
    with pytest.raises(TrajectoryError, match="not periodic"):
        Trajectory.sinusoid(1.0, [0.5, 0.5], frequency=1.5)


def test_period_that_is_not_whole_samples_is_refused():
    traj = Trajectory.sinusoid(1.0, [0.5, 0.5])
    with pytest.raises(TrajectoryError, match="whole number"):
        traj.sampled(0.003)


def test_spline_through_samples_is_periodic_and_c2():
    t = np.linspace(0, 1, 41)
    q = np.stack([np.sin(2 * np.pi * t), 0.5 * np.cos(2 * np.pi * t)], axis=1)
    q[-1] = q[0]
    traj = Trajectory.from_samples(1.0, t, q)
    tt = np.linspace(0, 1, 7)
    qs, qds, _ = traj.evaluate(tt)
    np.testing.assert_allclose(qs[:, 0], np.sin(2 * np.pi * tt), atol=2e-4)
    np.testing.assert_allclose(qds[:, 0], 2 * np.pi * np.cos(2 * np.pi * tt), atol=5e-3)


def test_samples_that_do_not_close_the_period_are_refused():
    t = np.linspace(0, 1, 21)
    q = np.stack([t, t], axis=1)      # a ramp: q(1) ≠ q(0)
    with pytest.raises(TrajectoryError, match="not periodic"):
        Trajectory.from_samples(1.0, t, q)


def test_samples_with_inconsistent_velocities_are_refused():
    t = np.linspace(0, 1, 41)
    q = np.stack([np.sin(2 * np.pi * t), np.sin(2 * np.pi * t)], axis=1)
    q[-1] = q[0]
    wrong_qd = np.stack([np.cos(2 * np.pi * t), np.cos(2 * np.pi * t)], axis=1)   # missing the 2π
    with pytest.raises(TrajectoryError, match="derivatives inconsistent"):
        Trajectory.from_samples(1.0, t, q, wrong_qd)


def test_evaluator_with_wrong_derivative_is_refused():
    def evaluate(t):
        q = np.stack([np.sin(2 * np.pi * t)] * 2, axis=1)
        return q, q, -q                # q̇ = q is not the derivative of sin
    with pytest.raises(TrajectoryError, match="derivatives inconsistent"):
        Trajectory(1.0, evaluate, "broken")
