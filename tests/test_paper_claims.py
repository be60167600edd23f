"""The paper's experiment (configs/paper.yaml) shows what the paper claims, in simulation."""
from dataclasses import replace

import numpy as np
import pytest

from scara_hil.analysis import claims
from scara_hil.analysis.summary import make_summary
from scara_hil.control.controller import LearningMemory, gains_for, q_filter
from scara_hil.model import ScaraModel
from scara_hil.sim import simulate
from scara_hil.model.simulated_plant import periodic_disturbance


def run(experiment, **overrides):
    exp = experiment
    for key in ("kind", "lam", "boundary_layer"):
        if key in overrides:
            exp = exp.with_controller(**{key: overrides.pop(key)})
    exp = replace(exp, **overrides)
    result = simulate(exp, record=False)
    return make_summary(exp.controller.kind, exp.controller.lam, exp.trajectory.period, result.metrics), result


@pytest.fixture(scope="module")
def runs(paper):
    out = {spec.name: run(paper.for_run(spec))[0]
           for spec in paper.runs}
    return out


def test_pd_error_is_flat_across_trials(runs):
    assert np.all(claims.flatness(runs["pd"]) < 0.05)


def test_learning_is_100x_below_pd_on_joint_1_and_50x_on_joint_2(runs):
    ratio = claims.improvement(runs["pd"], runs["learning"])
    assert ratio[0] >= 100 and ratio[1] >= 50, ratio


def test_adaptive_is_50x_below_pd_on_both_joints(runs):
    ratio = claims.improvement(runs["pd"], runs["adaptive"])
    assert np.all(ratio >= 50), ratio


@pytest.mark.parametrize("name", ["alpha-0.98", "alpha-0.95"])
def test_max_z_stays_inside_the_exponential_envelope(runs, paper, name):
    summary = runs[name]
    assert summary["alpha"] == pytest.approx(float(name.split("-")[1]))
    assert claims.envelope_margin(summary, paper.trajectory.period) >= 1.0


@pytest.mark.parametrize("kind", ["learning", "adaptive"])
def test_error_keeps_falling_over_200_trials(paper, kind):
    """No slow build-up on the CAN rig model: trials 181-200 no worse than trials 21-40, in error and
    in torque above 20 Hz (a real rig runs for hours). By trial 21 the error sits at the floor the
    non-repeating disturbance and the friction reversals set, so 10 % is left for that floor's
    trial-to-trial scatter; what this guards against grew 3× (error) and 10× (HF torque) before."""
    summary, _ = run(paper, kind=kind, trials=200)
    for key in ("rms_error_rad", "torque_hf_rms_nm"):
        values = np.array([t[key] for t in summary["trials"]])
        assert np.all(values[180:].mean(axis=0) <= 1.1 * values[20:40].mean(axis=0)), key


def test_the_literal_index_pairing_diverges(paper):
    """Why learning_lead = 1: pairing slot j with z(j) under zero-order hold blows up joint 2
    (the direct rig and the rules as printed, without the Q-filter that would mask it)."""
    literal = replace(paper.with_plant(rig_model="direct"),
                      controller=replace(paper.controller, learning_lead=0, learning_filter_hz=0.0))
    summary, _ = run(literal, kind="learning", trials=60)
    rms = np.array([t["rms_error_rad"] for t in summary["trials"]])
    assert rms[40:].mean(axis=0)[1] > 10 * rms[15:25].mean(axis=0)[1]


def test_learned_feedforward_approaches_the_true_inverse_dynamics(paper):
    """τ_o⁺ learns τ_d = D(q_d)q̈_d + B q̇_d + g + d1 of the true plant, which the controller never saw.

    Slot j acts over [(j+d)T, (j+d+1)T) on a rig with d cycles of command delay, so it is compared
    with τ_d at the middle of that interval, as far as the Q-filter lets the memory follow it
    (the harmonics above learning_filter_hz are left to the feedback terms).
    """
    _, result = run(paper, kind="learning")
    model = ScaraModel(paper.robot.theta())
    t = (np.arange(paper.samples_per_trial) + 0.5 + paper.rig_delay) * paper.sample_period
    q, qd, qdd = paper.trajectory.evaluate(t)
    d = paper.disturbance
    tau_d = q_filter(paper.samples_per_trial, paper.sample_period, paper.controller.learning_filter_hz) @ np.array(
        [model.inverse_dynamics(*row) + periodic_disturbance(ti, 1.0, d.cos, d.sin) for ti, *row in zip(t, q, qd, qdd)])
    rms = np.sqrt(((result.memory.tau_o - tau_d) ** 2).mean(axis=0))
    nominal_start = np.sqrt(((initial_feedforward(paper) - tau_d) ** 2).mean(axis=0))
    peak = np.abs(tau_d).max(axis=0)
    assert np.all(rms < np.array([0.02, 0.1]) * peak), (rms, peak)
    assert np.all(rms < 0.25 * nominal_start), (rms, nominal_start)


def initial_feedforward(paper):
    return LearningMemory(paper, gains_for(paper)).tau_o


def test_adaptation_moves_y_e_theta_hat_toward_y_e_theta(paper):
    """θ̂ is not identifiable (NOTES.md); what it must get right is Y_e θ̂ near the trajectory."""
    _, result = run(paper, kind="adaptive")
    true, nominal = paper.robot.theta(), paper.nominal.theta()
    model = ScaraModel(true)
    rng = np.random.default_rng(0)
    table = paper.trajectory.sampled(paper.sample_period)
    before, after = [], []
    for j in range(0, len(table), 5):
        q_d, qd_d, qdd_d = table[j]
        for _ in range(4):
            q, qd = q_d - rng.normal(0, 0.05, 2), qd_d - rng.normal(0, 0.5, 2)
            ye = model.error_regressor(q, qd, q_d, qd_d, qdd_d, paper.controller.a)
            before.append(np.linalg.norm(ye @ (nominal - true)))
            after.append(np.linalg.norm(ye @ (result.memory.theta_hat[j] - true)))
    assert np.mean(after) < 0.95 * np.mean(before)
