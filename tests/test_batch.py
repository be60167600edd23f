"""Batch mode: many plants at once give what each would give alone."""
from dataclasses import replace

import numpy as np
import pytest

from scara_hil.sim import simulate, simulate_batch
from scara_hil.trial.columns import N_METRICS


def test_batch_equals_one_run_per_plant(paper):
    arms = [paper.robot, paper.robot.scaled(1.2), paper.robot.scaled(0.9)]
    exp = replace(paper, trials=3)
    batch = simulate_batch(exp, np.array([arm.theta() for arm in arms]))
    assert batch.shape == (3, 3, N_METRICS)
    for arm, metrics in zip(arms, batch):
        single = simulate(exp.with_plant(robot=arm), record=False).metrics
        np.testing.assert_allclose(metrics, single, rtol=1e-12, atol=1e-15)
    assert not np.allclose(batch[0], batch[1])        # the plants do differ


def test_batch_refuses_wrong_shapes(paper):
    with pytest.raises(ValueError, match=r"\(B, 10\)"):
        simulate_batch(paper, np.zeros((4, 9)))
