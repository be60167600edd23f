"""The control law and learning rules against the paper's equations, written out here."""
import math
from dataclasses import replace

import numpy as np
import pytest

from scara_hil.control import Controller
from scara_hil.control.controller import gains_for
from scara_hil.model import ScaraModel

STATE = dict(q=np.array([0.1, -0.2]), qd=np.array([1.0, -0.5]), q_des=np.array([0.12, -0.25]),
             qd_des=np.array([1.1, -0.4]), qdd_des=np.array([-3.0, 2.0]))


def variant(paper, **controller):
    return replace(paper, controller=replace(paper.controller, **controller))


def z_of(s, a):
    return (s["qd_des"] - s["qd"]) + a * (s["q_des"] - s["q"])


def test_pd_is_gamma_z(paper):
    ctrl = Controller(paper.with_controller("pd"))
    out = ctrl.step(0, **STATE)
    z = z_of(STATE, paper.controller.a)
    np.testing.assert_allclose(out.total, paper.controller.Gamma @ z)
    np.testing.assert_allclose(out.z, z)
    assert not out.tau_ce.any() and not out.tau_o.any()


def test_gamma_defaults_to_beta_times_i_plus_l(paper):
    spec = paper.controller
    np.testing.assert_allclose(spec.Gamma, spec.beta * (np.eye(2) + spec.L))


def test_alpha_and_beta_bar(paper):
    exp = paper.with_controller("learning", lam=0.03)
    g = gains_for(exp)
    assert g.alpha == pytest.approx(math.exp(-0.03 * 1.0))
    assert g.beta_bar == pytest.approx(g.alpha * 0.6)
    np.testing.assert_allclose(g.beta_bar_L, g.alpha * 0.6 * exp.controller.L)


@pytest.mark.parametrize("kind", ["learning", "adaptive"])
def test_torque_is_feedback_plus_computed_error_plus_feedforward(paper, kind):
    """Eqs. (2), (3) at λ = 0 with the exact sgn: τ = Γz + d̂0 z/|z| + Y_e θ̂ + τ_o."""
    exp = variant(paper, boundary_layer=0.0, kind=kind)   # the kernel alone: no rig to refuse sgn for
    ctrl = Controller(exp)
    j = 7
    ctrl.memory.d0_hat[j] = 0.4
    theta_hat, tau_o = ctrl.memory.theta_hat[j].copy(), ctrl.memory.tau_o[j].copy()
    out = ctrl.step(j, **STATE)
    a = exp.controller.a
    z = z_of(STATE, a)
    model = ScaraModel(exp.robot.theta())
    ye = model.error_regressor(STATE["q"], STATE["qd"], STATE["q_des"], STATE["qd_des"], STATE["qdd_des"], a)
    np.testing.assert_allclose(out.tau_fb, exp.controller.Gamma @ z + 0.4 * z / np.linalg.norm(z))
    np.testing.assert_allclose(out.tau_ce, ye @ theta_hat)
    np.testing.assert_allclose(out.tau_o, tau_o)
    np.testing.assert_allclose(out.total, out.tau_fb + out.tau_ce + out.tau_o)


def test_delayed_rule_learns_slot_j_from_the_next_sample(paper):
    """Eqs. (8), (9) with lead 1: after step k+1, slot k = α τ_o(k) + β̄ L z(k+1), d̂0 = α d̂0 + β̄ |z|."""
    exp = variant(paper, boundary_layer=0.0, kind="learning", lam=0.02)
    g = gains_for(exp)
    ctrl = Controller(exp)
    k = 10
    before_tau, before_d0 = ctrl.memory.tau_o[k].copy(), ctrl.memory.d0_hat[k]
    ctrl.step(k, **STATE)
    np.testing.assert_allclose(ctrl.memory.tau_o[k], before_tau)       # not yet: z(k+1) unknown
    nxt = dict(STATE, q=STATE["q"] + 0.01)
    ctrl.step(k + 1, **nxt)
    z = z_of(nxt, exp.controller.a)
    expected = np.clip(g.alpha * before_tau + g.beta_bar * exp.controller.L @ z,
                       -exp.controller.feedforward_bound, exp.controller.feedforward_bound)
    np.testing.assert_allclose(ctrl.memory.tau_o[k], expected)
    assert ctrl.memory.d0_hat[k] == pytest.approx(g.alpha * before_d0 + g.beta_bar * np.linalg.norm(z))


def test_literal_rule_learns_slot_j_from_its_own_sample(paper):
    exp = variant(paper, learning_lead=0).with_controller("learning")
    g = gains_for(exp)
    ctrl = Controller(exp)
    before = ctrl.memory.tau_o[3].copy()
    ctrl.step(3, **STATE)
    np.testing.assert_allclose(ctrl.memory.tau_o[3], before + g.beta_bar_L @ z_of(STATE, exp.controller.a))


def test_current_error_rule_applies_this_samples_z(paper):
    """τ_o(t) = α τ_o⁺(t − δ) + β̄ L z(t): the applied feedforward already holds z(t)."""
    exp = variant(paper, current_error=True).with_controller("learning")
    g = gains_for(exp)
    ctrl = Controller(exp)
    before = ctrl.memory.tau_o[5].copy()
    out = ctrl.step(5, **STATE)
    np.testing.assert_allclose(out.tau_o, before + g.beta_bar_L @ z_of(STATE, exp.controller.a))


def test_adaptive_rule_follows_eq_10(paper):
    exp = variant(paper, learning_lead=0).with_controller("adaptive")
    g = gains_for(exp)
    ctrl = Controller(exp)
    before = ctrl.memory.theta_hat[4].copy()
    ctrl.step(4, **STATE)
    ye = ScaraModel(exp.robot.theta()).error_regressor(STATE["q"], STATE["qd"], STATE["q_des"],
                                                       STATE["qd_des"], STATE["qdd_des"], exp.controller.a)
    expected = np.clip(before + g.beta_bar_S_inv @ ye.T @ z_of(STATE, exp.controller.a),
                       g.theta_lower, g.theta_upper)
    np.testing.assert_allclose(ctrl.memory.theta_hat[4], expected)


def test_memories_stay_inside_the_projection_under_absurd_errors(paper):
    exp = paper.with_controller("adaptive")
    g = gains_for(exp)
    ctrl = Controller(exp)
    wild = dict(STATE, q=np.array([50.0, -80.0]), qd=np.array([400.0, -900.0]))
    for k in range(1200):
        ctrl.step(k, **wild)
    m = ctrl.memory
    assert np.all(np.abs(m.tau_o) <= g.tau_o_bound + 1e-12)
    assert np.all((m.d0_hat >= 0) & (m.d0_hat <= g.d0_bound))
    assert np.all((m.theta_hat >= g.theta_lower - 1e-12) & (m.theta_hat <= g.theta_upper + 1e-12))


def test_sign_is_the_vector_sign_with_optional_boundary_layer(paper):
    from scara_hil.control.law import vector_sign
    np.testing.assert_allclose(vector_sign(np.array([3.0, 4.0]), 0.0), [0.6, 0.8])
    np.testing.assert_allclose(vector_sign(np.zeros(2), 0.0), [0.0, 0.0])
    np.testing.assert_allclose(vector_sign(np.array([0.03, 0.04]), 0.1), [0.3, 0.4])   # inside the layer
    np.testing.assert_allclose(vector_sign(np.array([3.0, 4.0]), 0.1), [0.6, 0.8])     # outside it


def test_robust_term_is_zero_for_lambda_zero_and_ramps_after_one_period(paper):
    """γ = (1 − e^{−λ(t−δ)}) σ0 sgn(z): 0 when λ = 0, and 0 on the first period."""
    def tau_fb_at(exp, k):
        ctrl = Controller(exp)
        ctrl.memory.d0_hat[:] = 0.0
        return ctrl.step(k, **STATE).tau_fb
    z = z_of(STATE, paper.controller.a)
    lam0 = variant(paper, boundary_layer=0.0, kind="learning", lam=0.0)
    np.testing.assert_allclose(tau_fb_at(lam0, 1000), lam0.controller.Gamma @ z)
    lam = variant(paper, boundary_layer=0.0, kind="learning", lam=0.05)
    np.testing.assert_allclose(tau_fb_at(lam, 200), lam.controller.Gamma @ z)     # t = 0.5 s < δ
    ramp = 1 - math.exp(-0.05 * (2.5 - 1.0))                                       # k = 1000: t = 2.5 s
    expected = lam.controller.Gamma @ z + ramp * lam.controller.sigma0 * z / np.linalg.norm(z)
    np.testing.assert_allclose(tau_fb_at(lam, 1000), expected)


def test_initial_feedforward_is_the_nominal_inverse_dynamics_or_zero(paper):
    model = ScaraModel(paper.nominal.theta())
    q, qd, qdd = paper.trajectory.sampled(paper.sample_period)[100]
    np.testing.assert_allclose(Controller(paper).memory.tau_o[100], model.inverse_dynamics(q, qd, qdd))
    assert not Controller(variant(paper, initial_feedforward="zero")).memory.tau_o.any()


def test_step_is_pure_given_its_memory(paper):
    a, b = Controller(paper), Controller(paper)
    for k in range(5):
        oa, ob = a.step(k, **STATE), b.step(k, **STATE)
        np.testing.assert_array_equal(oa.total, ob.total)


@pytest.mark.parametrize("kind", ["learning", "adaptive"])
@pytest.mark.parametrize("trial, share", [(1, 1.0), (25, 1.0), (26, 25 / 26), (100, 0.25), (250, 0.1), (2000, 0.1)])
def test_falling_gains_scale_every_rule_by_after_over_n_down_to_the_floor(paper, kind, trial, share):
    """learning_decay_after 25, floor 0.1: in trial n the increments of eqs. (8), (9), (10) are
    max(0.1, 25/n) of the paper's; the forgetting term α (·) is untouched."""
    exp = variant(paper, learning_lead=0, learning_decay_after=25, learning_decay_floor=0.1).with_controller(kind)
    g = gains_for(exp)
    ctrl = Controller(exp)
    j = 6
    k = (trial - 1) * exp.samples_per_trial + j
    ctrl.memory.d0_hat[j] = 0.2
    before_tau, before_theta = ctrl.memory.tau_o[j].copy(), ctrl.memory.theta_hat[j].copy()
    ctrl.step(k, **STATE)
    z = z_of(STATE, exp.controller.a)
    np.testing.assert_allclose(ctrl.memory.tau_o[j], before_tau + share * g.beta_bar_L @ z)
    assert ctrl.memory.d0_hat[j] == pytest.approx(0.2 + share * g.beta_bar * np.linalg.norm(z))
    if kind == "adaptive":
        ye = ScaraModel(exp.robot.theta()).error_regressor(STATE["q"], STATE["qd"], STATE["q_des"],
                                                           STATE["qd_des"], STATE["qdd_des"], exp.controller.a)
        expected = np.clip(before_theta + share * g.beta_bar_S_inv @ ye.T @ z, g.theta_lower, g.theta_upper)
        np.testing.assert_allclose(ctrl.memory.theta_hat[j], expected)


def test_falling_gains_are_off_with_forgetting_and_for_pd(paper):
    """With λ > 0 a falling gain would let α < 1 drain the memories (their fixed point is the
    gain over 1 − α): the paper's constant gains then, whatever the configuration says."""
    decaying = variant(paper, learning_decay_after=25)
    assert gains_for(decaying).decay_after == 25
    assert gains_for(decaying.with_controller(lam=0.02)).decay_after == 0
    assert gains_for(decaying.with_controller("pd")).decay_after == 0
    forgetting = variant(decaying, lam=0.02, learning_lead=0)
    ctrl, g = Controller(forgetting), gains_for(forgetting)
    before = ctrl.memory.tau_o[3].copy()
    ctrl.step(99 * decaying.samples_per_trial + 3, **STATE)
    np.testing.assert_allclose(ctrl.memory.tau_o[3], g.alpha * before + g.beta_bar_L @ z_of(STATE, paper.controller.a))
