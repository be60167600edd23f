"""Configuration-time checks of the conditions the paper's convergence proofs need."""
from __future__ import annotations

import itertools
import numpy as np

from ..model import dynamics
from .spec import ControlProblem
from .sampled_loop import boundary_layer_floor, gain_budget, robust_gain_bound


def condition_failure(experiment: ControlProblem) -> tuple[str, str] | None:
    """(key, reason) for the first violated condition, or None when all hold.

    The controller only knows the nominal model, so that is the D used here. D(q) is affine in
    cos q2, so positive definiteness over all q follows from the two ends cos q2 = ±1.
    """
    spec = experiment.controller
    if spec.kind in ("ilc-q", "rc"):
        return _q_design_failure(experiment)
    if spec.kind not in ("learning", "adaptive"):
        return None
    theta = experiment.nominal.theta()
    margin = 2 * spec.lam / spec.beta
    base = np.eye(2) + spec.L
    for q2 in (0.0, np.pi):
        d = dynamics.inertia(theta, np.array([0.0, q2]))
        smallest = np.linalg.eigvalsh(base - margin * d).min()
        if smallest <= 0:
            return ("controller.L", f"Proposition 1 needs L̄ = I + L − (2λ/β) D > 0; at q2 = {q2:g} its "
                    f"smallest eigenvalue is {smallest:.3g} (raise L or β, or lower λ)")
    if spec.kind == "adaptive":
        failure = _adaptive_failure(experiment, theta, base, margin)
        if failure:
            return failure
    if spec.lam > 0:
        table = experiment.trajectory.sampled(experiment.sample_period)
        peak = max(np.linalg.norm(dynamics.inverse_dynamics(theta, *row)) for row in table)
        needed = peak + spec.d0_initial
        if spec.sigma0 < needed:
            return ("controller.sigma0", f"λ > 0 needs σ0 ≥ |τ_d| + d0; the nominal model gives "
                    f"|τ_d| up to {peak:.3g} N·m, so σ0 ≥ {needed:.3g}, got {spec.sigma0:g}")
    return _sampled_loop_failure(experiment)


def _sampled_loop_failure(experiment: ControlProblem):
    """Γ and the robust term ρ/ε must stay within what the sampled loop, with the configured
    rig's command delay, can hold (sampled_loop.py); an ε below that would chatter."""
    spec, delay = experiment.controller, experiment.rig_delay
    floor = boundary_layer_floor(experiment, delay)
    rig = f"{experiment.rig_model} rig ({delay} cycle{'s' if delay != 1 else ''} of command delay)"
    if floor == float("inf"):
        joint = int(np.argmin(gain_budget(experiment, delay))) + 1
        return ("controller.Gamma", f"Γ alone is more feedback than the sampled loop of the {rig} holds on "
                f"joint {joint}: lower Γ (or β, L)")
    if spec.boundary_layer is not None and spec.boundary_layer < floor * (1 - 1e-9):
        rho = robust_gain_bound(experiment)
        gain = f"{rho / spec.boundary_layer:.3g}" if spec.boundary_layer > 0 else "an unbounded"
        return ("controller.boundary_layer",
                f"ε = {spec.boundary_layer:g} rad/s gives the robust term {gain} N·m·s/rad of gain (ρ = {rho:g} N·m "
                f"over ε), more than the {rig} holds beside Γ: it would chatter. Use boundary_layer: auto "
                f"(here {floor:.3g} rad/s) or at least that")
    return None


def _adaptive_failure(experiment: ControlProblem, theta, base, margin):
    """Proposition 2: L̄ = I + L − Y_e S⁻¹ Y_eᵀ − (2λ/β) D > 0 over the trajectory and an error box.

    Y_e depends on the tracking error, so the condition is checked where the error is expected
    to stay (controller.adaptation_check): every sample of the period, every corner and centre of
    the box |e| ≤ error, |ė| ≤ error_rate.
    """
    spec = experiment.controller
    s_inv = np.linalg.inv(spec.S)
    steps = [(-spec.check_error, 0.0, spec.check_error), (-spec.check_error_rate, 0.0, spec.check_error_rate)]
    offsets = [np.array(c) for c in itertools.product(steps[0], steps[0], steps[1], steps[1])]
    worst = (np.inf, None)
    for j, (q_d, qd_d, qdd_d) in enumerate(experiment.trajectory.sampled(experiment.sample_period)):
        for off in offsets:
            q, qd = q_d - off[:2], qd_d - off[2:]
            ye = dynamics.error_regressor(q, qd, q_d, qd_d, qdd_d, spec.a)
            lbar = base - ye @ s_inv @ ye.T - margin * dynamics.inertia(theta, q)
            smallest = np.linalg.eigvalsh(lbar).min()
            if smallest < worst[0]:
                worst = (smallest, (j, off))
    if worst[0] <= 0:
        j, off = worst[1]
        return ("controller.S", f"Proposition 2 needs L̄ = I + L − Y_e S⁻¹ Y_eᵀ − (2λ/β) D > 0; at sample "
                f"{j} with e = {off[:2].tolist()}, ė = {off[2:].tolist()} its smallest eigenvalue is "
                f"{worst[0]:.3g} (raise S or L, or shrink controller.adaptation_check)")
    return None


def _q_design_failure(experiment: ControlProblem) -> tuple[str, str] | None:
    """ilc-q's and rc's condition, |Q(1 − γ e^{jωλ} P)| < 1 wherever Q passes, for the
    configured or designed gain and lead on the loop's model: the law built as a run builds it
    (control/ilc.py), refusing."""
    from .ilc import make_ilc               # scipy's linear algebra: only for these laws
    try:
        make_ilc(experiment, experiment.rig_delay)
    except ValueError as exc:       # the rig named: a command's --rig-model may not be the file's
        return "controller.ilc", f"{exc} (on the {experiment.rig_model} rig: commands delayed {experiment.rig_delay} cycle(s))"
    return None
