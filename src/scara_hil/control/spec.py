"""The controller's settings, and what it reads of an experiment: the control package
defines them, the configuration fills them (config/ depends on control/, never the reverse)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..model.parameters import Arm
from ..model.trajectory import Trajectory


@dataclass(frozen=True)
class CustomController:
    """controller.class and controller.params: a user's controller (control/plugin.py)."""
    target: str                  # "package.module:Class"
    params: dict


COMPILED_KINDS = ("pd", "learning", "adaptive")     # the kinds the compiled engine (and law.py) runs


@dataclass(frozen=True)
class IlcSpec:
    """controller.ilc: the classic learning laws' settings (control/ilc.py); None is auto."""
    gain_p: np.ndarray | None = None        # (2,) ilc-p, ilc-pd: N·m per rad; auto: a β L
    gain_d: np.ndarray | None = None        # (2,) ilc-pd: N·m per rad/s; auto: β L
    lead: int | None = None                 # ilc-p, ilc-pd: 1 + the rig's delay; ilc-q: designed
    cutoff_hz: float = 40.0                 # ilc-q: Q keeps the harmonics up to this
    gain: np.ndarray | None = None          # (2,) ilc-q's and rc's γ, N·m per rad/s of z; auto: designed
    taps: int = 1                           # rc: its binomial Q's half-width (1: ¼, ½, ¼)
    weight_change: np.ndarray | None = None  # (2,) noilc's r, rad² per (N·m)²; auto: P(0)² / 4


@dataclass(frozen=True)
class ControllerSpec:
    kind: str                    # pd | learning | adaptive | ilc-p | ilc-pd | ilc-q | noilc | rc
    a: float                     # z = ė + a e
    L: np.ndarray                # (2, 2) learning gain
    beta: float
    lam: float                   # λ ≥ 0; α = e^{−λδ}
    Gamma: np.ndarray            # (2, 2) feedback gain, β (I + L) unless overridden
    S: np.ndarray                # (10, 10) adaptation weight of eq. (10)
    sigma0: float                # robust-term bound, σ0 ≥ |τ_d| + d0
    initial_feedforward: str     # nominal | zero
    d0_initial: float            # d̄
    current_error: bool          # z(t) instead of z(t − δ) in the rules
    learning_lead: int | None    # slot j learns from z(j + lead); None: 1 + the rig's command delay
    boundary_layer: float | None  # ε of sat(z/ε); 0 = the paper's sgn; None = auto (control/sampled_loop.py)
    learning_filter_hz: float    # Q-filter: τ_o memory low-passed between trials above this; 0 = none
    learning_decay_after: int    # trials at the paper's learning gains, then after/n of them (0: always)
    learning_decay_floor: float  # ... never below this share
    feedforward_bound: np.ndarray  # (2,) |τ_o| ≤ bound
    d0_bound: float              # 0 ≤ d̂0 ≤ d0_bound
    theta_range: tuple[float, float]  # θ̂ within these multiples of the nominal θ
    check_error: float           # |e| region (rad) where Proposition 2's L̄ is checked
    check_error_rate: float      # |ė| region (rad/s)
    custom: CustomController | None = None   # a user's controller instead of the paper's
    ilc: IlcSpec = IlcSpec()

    @property
    def compiled(self) -> bool:
        """The paper's controllers: the compiled engine simulates them; the rest run through the
        loop's Python (a user's class, the classic learning laws)."""
        return self.custom is None and self.kind in COMPILED_KINDS

    @property
    def name(self) -> str:
        """What summaries call it: the paper's kind, or the user's class."""
        return self.custom.target if self.custom else self.kind

    def alpha(self, period: float) -> float:
        return math.exp(-self.lam * period)


class ControlProblem(Protocol):
    """What the controller and the configuration checks read of an experiment
    (config.Experiment is one)."""
    controller: ControllerSpec
    nominal: Arm
    trajectory: Trajectory
    sample_period: float
    rig_model: str

    @property
    def samples_per_trial(self) -> int: ...

    @property
    def rig_delay(self) -> int: ...
