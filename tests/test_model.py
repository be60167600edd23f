"""The SCARA model against its defining equations and against pinocchio."""
import numpy as np
import pinocchio as pin
import pytest

from scara_hil.config import load_experiment
from scara_hil.model import ScaraModel
from tests.conftest import PAPER

RNG = np.random.default_rng(7)


def random_states(n):
    for _ in range(n):
        yield (RNG.uniform(-np.pi, np.pi, 2), RNG.uniform(-5, 5, 2), RNG.uniform(-5, 5, 2),
               RNG.uniform(-20, 20, 2))


@pytest.fixture(scope="module")
def model():
    return ScaraModel.from_arm(load_experiment(PAPER).robot)


@pytest.fixture(scope="module")
def arm():
    return load_experiment(PAPER).robot


def test_theta_is_the_papers_parameterization(model, arm):
    a, b = arm.link1, arm.link2
    assert model.theta.shape == (10,)
    assert model.theta[3] == pytest.approx(b.mass * a.length * b.com)
    assert model.theta[0] == pytest.approx(a.mass * a.com**2)
    assert model.theta[9] == pytest.approx(b.coulomb)


def test_d_dot_minus_2b_is_skew_symmetric(model):
    """The passivity property the proofs rely on (fails with the paper's printed b12 sign)."""
    h = 1e-6
    for q, qd, _, _ in random_states(50):
        d_dot = (model.inertia(q + h * qd) - model.inertia(q - h * qd)) / (2 * h)
        n = d_dot - 2 * model.coriolis(q, qd)
        np.testing.assert_allclose(n + n.T, 0, atol=1e-7)


def test_inertia_is_symmetric_positive_definite(model):
    for q, *_ in random_states(50):
        d = model.inertia(q)
        assert np.allclose(d, d.T) and np.linalg.eigvalsh(d).min() > 0


def test_regressor_times_theta_is_d_a_plus_b_v_plus_g(model):
    for q, qd, v, a in random_states(100):
        expected = model.inertia(q) @ a + model.coriolis(q, qd) @ v + model.friction(qd)
        np.testing.assert_allclose(model.regressor(q, qd, v, a) @ model.theta, expected, atol=1e-12)


def test_error_regressor_is_the_computed_error_of_notes(model):
    """Y_e θ = [D(q)q̈_d + B(q,q̇)q̇_d + g(q̇)] − [D(q_d)q̈_d + B(q_d,q̇_d)q̇_d + g(q̇_d)] + a(D(q)ė + B(q,q̇)e)."""
    a_gain = 3.0
    for (q, qd, _, _), (q_des, qd_des, qdd_des, _) in zip(random_states(50), random_states(50)):
        e, ed = q_des - q, qd_des - qd
        expected = (model.inertia(q) @ qdd_des + model.coriolis(q, qd) @ qd_des + model.friction(qd)
                    - model.inertia(q_des) @ qdd_des - model.coriolis(q_des, qd_des) @ qd_des
                    - model.friction(qd_des) + a_gain * (model.inertia(q) @ ed + model.coriolis(q, qd) @ e))
        ye = model.error_regressor(q, qd, q_des, qd_des, qdd_des, a_gain)
        np.testing.assert_allclose(ye @ model.theta, expected, atol=1e-10)


def test_forward_dynamics_inverts_inverse_dynamics(model):
    for q, qd, qdd, _ in random_states(100):
        tau = model.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, tau), qdd, atol=1e-10)


def test_shape_errors_are_clear(model):
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        model.inertia([0.0, 0.0, 0.0])


def pinocchio_arm(arm):
    """The same arm built independently: two revolute-z joints, link 2 mounted at l1."""
    m = pin.Model()
    m.gravity.linear[:] = 0.0
    placement = pin.SE3.Identity()
    parent = 0
    for link in (arm.link1, arm.link2):
        joint = m.addJoint(parent, pin.JointModelRZ(), placement, f"joint{parent + 1}")
        inertia = pin.Inertia(link.mass, np.array([link.com, 0.0, 0.0]), np.diag([1e-3, 1e-3, link.inertia]))
        m.appendBodyToJoint(joint, inertia, pin.SE3.Identity())
        placement = pin.SE3(np.eye(3), np.array([link.length, 0.0, 0.0]))
        parent = joint
    return m


def test_agrees_with_pinocchio(model, arm):
    """D (crba), B (Christoffel Coriolis matrix) and inverse dynamics (rnea + friction) to 1e-9."""
    pm = pinocchio_arm(arm)
    data = pm.createData()
    k = np.array([arm.link1.viscous, arm.link2.viscous])
    p = np.array([arm.link1.coulomb, arm.link2.coulomb])
    for q, qd, qdd, _ in random_states(200):
        pin.crba(pm, data, q)
        mass = np.triu(data.M) + np.triu(data.M, 1).T
        np.testing.assert_allclose(model.inertia(q), mass, atol=1e-9)
        np.testing.assert_allclose(model.coriolis(q, qd), pin.computeCoriolisMatrix(pm, data, q, qd), atol=1e-9)
        expected = pin.rnea(pm, data, q, qd, qdd) + k * qd + p * np.sign(qd)
        np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), expected, atol=1e-9)


def test_only_six_parameter_combinations_are_excited_on_the_papers_trajectory(paper):
    """NOTES.md: θ1, θ2, θ5 and θ3, θ6 share columns; with q_d2 = −q_d1, a1 + a2 ≡ 0 as well."""
    model = ScaraModel.from_arm(paper.robot)
    rows = [model.regressor(q, qd, qd, qdd) for q, qd, qdd in paper.trajectory.sampled(paper.sample_period)]
    assert np.linalg.matrix_rank(np.vstack(rows), tol=1e-8) == 6
