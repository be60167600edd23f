"""A stale cycle's state: the last measurement carried forward at its measured acceleration."""
import numpy as np
import pytest

from scara_hil.device.prediction import StatePredictor

T = 0.0025


def trajectory(t):
    """The paper's q_d: ±(π/6) sin 2πt, with its velocity."""
    w = 2 * np.pi
    return np.array([1, -1]) * np.pi / 6 * np.sin(w * t), np.array([1, -1]) * np.pi / 6 * w * np.cos(w * t)


@pytest.mark.parametrize("start", [0.1, 0.3, 0.55, 0.8])
@pytest.mark.parametrize("missing", [1, 3])
def test_prediction_over_missing_samples_is_far_closer_than_a_held_velocity(start, missing):
    predictor = StatePredictor(T)
    for k in range(3):
        predictor.measured(*trajectory(start + k * T))
    q0, qd0 = trajectory(start + 2 * T)
    for n in range(1, missing + 1):
        q, qd = predictor.predict()
        true_q, true_qd = trajectory(start + (2 + n) * T)
        held_q, held_qd = q0 + qd0 * n * T, qd0                   # what the device reported before
        assert np.all(np.abs(qd - true_qd) <= 0.1 * np.abs(held_qd - true_qd) + 1e-9)
        assert np.all(np.abs(q - true_q) <= 0.2 * np.abs(held_q - true_q) + 1e-12)


def test_acceleration_comes_only_from_consecutive_measurements():
    predictor = StatePredictor(T)
    predictor.measured(np.zeros(2), np.zeros(2))
    predictor.measured(np.zeros(2), np.array([1.0, -1.0]) * T)    # q̈ = ±1
    np.testing.assert_allclose(predictor.acceleration, [1.0, -1.0])
    predictor.predict()
    predictor.measured(np.zeros(2), np.array([5.0, 5.0]))         # after a gap: not a difference of one period
    np.testing.assert_allclose(predictor.acceleration, [1.0, -1.0])


def test_nothing_measured_or_read_predicts_nothing_not_the_origin():
    assert StatePredictor(T).predict() is None


def test_a_first_stale_cycle_predicts_from_the_state_read_before_arming():
    predictor = StatePredictor(T)
    predictor.start_from(np.array([0.3, -0.4]), np.zeros(2))
    q, qd = predictor.predict()
    np.testing.assert_array_equal(q, [0.3, -0.4])      # at rest: no acceleration is carried in
    np.testing.assert_array_equal(qd, [0.0, 0.0])
    predictor.measured(np.array([0.3, -0.4]), np.array([0.1, 0.0]))
    np.testing.assert_allclose(predictor.acceleration, [0.0, 0.0])  # not a difference with a read state
