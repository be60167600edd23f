"""Issue 10: the learned torque stays free of vibration over the CAN rig, and the simulator
predicts that rig. The HF figure is checked against numpy's FFT, the stability limit of the
delayed loop against the roots of its characteristic polynomial."""
from dataclasses import replace

import numpy as np
import pytest

from scara_hil.config import ConfigError
from scara_hil.control.controller import gains_for, q_filter
from scara_hil.control.sampled_loop import boundary_layer_floor, gain_limit
from scara_hil.sim import simulate
from scara_hil.analysis.claims import long_run_growth
from scara_hil.trial.columns import HF_TAU, MAX_Z
from scara_hil.trial.spectrum import first_hf_bin, high_frequency_rms


@pytest.mark.parametrize("seed", range(5))
def test_high_frequency_rms_is_the_fft_power_above_the_cutoff(seed):
    rng = np.random.default_rng(seed)
    n = 400
    x = rng.normal(size=n) + 50 * np.sin(2 * np.pi * np.arange(n) / n + seed)
    power = np.abs(np.fft.rfft(x)) ** 2 / n**2
    power[1:-1] *= 2                                   # one-sided; DC and Nyquist once
    for first in (1, 21, 100, 200, 201):
        assert high_frequency_rms(x, first) == pytest.approx(np.sqrt(power[first:].sum()), rel=1e-6, abs=1e-9)


def test_first_hf_bin_counts_bins_strictly_above_the_cutoff():
    assert first_hf_bin(20.0, 400, 0.0025) == 21       # 1 Hz bins: 21 Hz is the first above 20
    assert first_hf_bin(19.5, 400, 0.0025) == 20
    assert first_hf_bin(20.0, 800, 0.0025) == 41       # 0.5 Hz bins


@pytest.mark.parametrize("delay", [0, 1, 2, 3])
def test_gain_limit_is_where_the_delayed_recursion_loses_stability(delay):
    """z[k+1] = z[k] − g z[k−d]: characteristic polynomial λ^{d+1} − λ^d + g."""
    def spectral_radius(g):
        return np.abs(np.roots([1.0, -1.0] + [0.0] * (delay - 1) + [g] if delay else [1.0, g - 1.0])).max()
    limit = gain_limit(delay)
    assert spectral_radius(0.99 * limit) < 1 < spectral_radius(1.01 * limit)


def test_auto_boundary_layer_follows_the_rig_delay_and_lambda(paper):
    can, direct = gains_for(paper, 1).epsilon, gains_for(paper, 0).epsilon
    assert can == pytest.approx(boundary_layer_floor(paper, 1)) and direct == pytest.approx(boundary_layer_floor(paper, 0))
    assert 2 * direct < can                            # one cycle of delay halves the gain the loop holds
    with_lambda = paper.with_controller(lam=0.05)
    assert gains_for(with_lambda, 1).epsilon > 50 * can   # σ0 = 80 N·m joins d̂0's 1 N·m


def test_a_configured_boundary_layer_below_the_floor_is_refused_with_the_fix(write_config):
    from scara_hil.config import load_experiment
    with pytest.raises(ConfigError, match=r"controller.boundary_layer: ε = 0.03 .*auto \(here 0.104"):
        load_experiment(write_config({"controller.boundary_layer": 0.03}))
    assert load_experiment(write_config({"controller.boundary_layer": 0.2})).controller.boundary_layer == 0.2


def test_q_filter_keeps_the_harmonics_below_its_cutoff_and_nothing_above():
    t = np.arange(400) / 400
    low, high = np.sin(2 * np.pi * 5 * t), np.sin(2 * np.pi * 67 * t)
    q = q_filter(400, 0.0025, 60.0)
    np.testing.assert_allclose(q @ (low + high), low, atol=1e-12)
    np.testing.assert_allclose(q @ np.ones(400), np.ones(400), atol=1e-12)
    assert q_filter(400, 0.0025, 0.0).shape == (0, 0)


def test_simulate_sees_the_chatter_the_old_boundary_layer_made_over_can(paper):
    """ε = 0.03 (main before the fix) on the CAN model: joint 2's torque above 20 Hz several times
    the direct rig's; the auto ε and Q-filter bring it within 1.5×, at 25 and at 100 trials."""
    old = replace(paper, trials=25, controller=replace(paper.controller, boundary_layer=0.03, learning_filter_hz=0.0))
    hf = {rig: simulate(old, record=False, rig=rig).metrics[-1, HF_TAU + 1] for rig in ("can", "direct")}
    assert hf["can"] > 4 * hf["direct"]
    fixed = replace(paper, trials=100)
    can, direct = (simulate(fixed, record=False, rig=rig).metrics for rig in ("can", "direct"))
    for trial in (24, 99):
        assert np.all(can[trial, HF_TAU:HF_TAU + 2] < 1.5 * direct[trial, HF_TAU:HF_TAU + 2]), trial


@pytest.mark.parametrize("alpha", [0.98, 0.95])
def test_lambda_as_typed_stays_inside_the_envelope_on_both_joints(paper, alpha):
    """`simulate --lambda` with no ε of its own: the auto ε keeps max|z| within e^{−λt} of trial 1."""
    lam = round(-np.log(alpha), 4)
    metrics = simulate(replace(paper.with_controller(lam=lam), trials=25), record=False).metrics
    z = metrics[:, MAX_Z:MAX_Z + 2]
    envelope = z[0] * np.exp(-lam * np.arange(len(z)))[:, None]
    assert np.all(z <= envelope * (1 + 1e-9))


def _late_and_ratio(exp, trials=200):
    return long_run_growth(simulate(replace(exp, trials=trials), record=False, rig="can").metrics)


def test_falling_gains_stop_the_200_trial_creep_of_constant_ones(paper):
    """Issue 10's long run on the CAN model: with the paper's constant gains d̂0 climbs and the
    memories keep what does not repeat, so joint 2's torque above 20 Hz creeps up on every seed
    of d2; the configured falling gains end lower on joint 2's error and HF torque on every seed,
    and the configured run (seed 1) ends no higher than trials 21-40 on any figure or joint."""
    assert paper.controller.learning_decay_after > 0
    constant = replace(paper, controller=replace(paper.controller, learning_decay_after=0))
    for seed in range(1, 9):
        seeded = replace(paper.disturbance, seed=seed)
        falling_late, falling_ratio = _late_and_ratio(paper.with_plant(disturbance=seeded))
        constant_late, constant_ratio = _late_and_ratio(
            constant.with_plant(disturbance=replace(constant.disturbance, seed=seed)))
        assert constant_ratio[1, 1] > 1.01, seed                   # the creep
        assert np.all(falling_late[:, 1] < constant_late[:, 1]), seed
        if seed == paper.disturbance.seed:
            assert np.all(falling_ratio <= 1.0), falling_ratio
