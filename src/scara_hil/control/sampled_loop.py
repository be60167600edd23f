"""How much feedback gain a sampled loop with a command delay can hold, and the boundary
layer ε that keeps the robust term d̂0 sgn(z) (+ γ) inside it.

Near z = 0 the robust term with sat(z/ε) is a linear gain ρ/ε (ρ: the bound of d̂0, plus σ0
once γ ramps in when λ > 0) beside Γ. Each joint's z then obeys, per sample,
    z[k+1] = z[k] − T (D⁻¹)_ii (Γ_ii + ρ/ε) z[k − d]
for a command that acts d cycles late. That recursion is stable for a per-sample gain below
2 sin(π / (2 (2d + 1))): 2 without delay, 1 with the CAN drives' one cycle. Past it the robust
term oscillates near fs/6 (67 Hz at 400 Hz) and, as d̂0 learns upward, the memory carries
it into every following trial: the chatter measured over the bus (README, "Interpretations").

The controller knows only its nominal model, so D̂ is used (30 % light in paper.yaml, which
makes the bound conservative for the true arm), and the worst joint sets ε.
"""
from __future__ import annotations

import math
import numpy as np

from ..model import dynamics
from .spec import ControlProblem

LOOP_GAIN_SHARE = 0.9    # of the stability limit, with the nominal D̂; measured clean at 0.65 of the true one


def gain_limit(delay: int) -> float:
    """The largest stable per-sample gain g of z[k+1] = z[k] − g z[k − delay]."""
    return 2.0 * math.sin(math.pi / (2 * (2 * delay + 1)))


def max_inverse_inertia(theta: np.ndarray) -> np.ndarray:
    """max over q of each diagonal entry of D(q)⁻¹ (D depends on q2 alone)."""
    q2 = np.linspace(0.0, np.pi, 181)
    inverse = np.linalg.inv(np.array([dynamics.inertia(theta, np.array([0.0, a])) for a in q2]))
    return inverse.diagonal(axis1=1, axis2=2).max(axis=0)


def robust_gain_bound(experiment: ControlProblem) -> float:
    """ρ: the largest coefficient of sgn(z) the controller can reach (d̂0's bound, plus σ0 once λ > 0)."""
    spec = experiment.controller
    return spec.d0_bound + (spec.sigma0 if spec.lam > 0 else 0.0)


def gain_budget(experiment: ControlProblem, delay: int) -> np.ndarray:
    """Per joint, the robust gain ρ/ε (N·m·s/rad) left beside Γ within LOOP_GAIN_SHARE of the limit."""
    per_sample = experiment.sample_period * max_inverse_inertia(experiment.nominal.theta())
    return LOOP_GAIN_SHARE * gain_limit(delay) / per_sample - np.diag(experiment.controller.Gamma)


def boundary_layer_floor(experiment: ControlProblem, delay: int) -> float:
    """The smallest ε (rad/s) that keeps the loop inside the budget; inf when Γ alone exceeds it."""
    budget = gain_budget(experiment, delay).min()
    return robust_gain_bound(experiment) / budget if budget > 0 else math.inf
