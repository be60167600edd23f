"""The classic iterative-learning laws beside the paper's, as built-in controllers of the same
kind as a user's (control/plugin.py: a class with step and learning_state), so each is also an
example of one. References: Bristow, Tharayil, Alleyne 2006 (survey); Longman 2000 (Q-filter,
phase lead); Amann, Owens, Rogers 1996 (norm-optimal).

Each has the paper's PD feedback, τ_fb = Γ z with z = ė + a e, and a learned feedforward u(j),
one value per sample j of the period, which the ILC laws change between trials only, from the
whole last trial's error e(j) = q_d(j) − q(j), and repetitive control at every sample:

    ilc-p    u⁺ = u + Γp e(· + λ)                                   (Arimoto, P-type)
    ilc-pd   u⁺ = u + Γp e(· + λ) + Γd ė(· + λ)                     (Arimoto, PD-type)
    ilc-q    u⁺ = Q(u + γ z(· + λ)), Q a zero-phase low-pass        (Longman)
    noilc    u⁺ = u + (GᵀG + R)⁻¹ Gᵀ e, R = diag(r) per joint      (Amann, Owens, Rogers)
    rc       u(k) = Q[u(k − N) + γ z(k − N + λ)], every sample        (repetitive control)

λ is the lead: the first sample a command reaches is 1 + d later (d, the rig's command delay).
The motion is periodic and continuous (no reset between trials), so e(j + λ) past the trial's
end is the trial's own start, and every map over a period is circular. u starts as the paper's
τ_o does (controller.initial_feedforward) and stays within controller.bounds.feedforward.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.special

from ..model import dynamics
from .controller import TorqueComponents
from .loop_model import LoopModel, lifted_along_reference, loop_model


class _TrialLearning:
    """PD feedback plus a feedforward learned between trials: `update` is each law's, applied
    as a trial ends (repetitive control, which learns every sample, has its own step)."""

    def __init__(self, experiment, input_delay: int = 0, lead: int | None = None):
        spec = experiment.controller
        self.m = experiment.samples_per_trial
        self.lead = 1 + input_delay if lead is None else lead
        self.a, self.gamma = spec.a, np.asarray(spec.Gamma, float)
        self.bound = np.asarray(spec.feedforward_bound, float)
        table = experiment.trajectory.sampled(experiment.sample_period)
        theta = experiment.nominal.theta()
        start = (np.array([dynamics.inverse_dynamics(theta, *row) for row in table])
                 if spec.initial_feedforward == "nominal" else np.zeros((self.m, 2)))
        self.u = np.clip(start, -self.bound, self.bound)
        self.e, self.ed = np.zeros((self.m, 2)), np.zeros((self.m, 2))
        self.zero = np.zeros(2)

    def step(self, k, q, qd, q_des, qd_des, qdd_des) -> TorqueComponents:
        j = k % self.m
        if j == 0 and k > 0:        # the last trial is complete: learn from all of it
            self.u = np.clip(self.update(self.u, self.e, self.ed), -self.bound, self.bound)
        e, ed = q_des - q, qd_des - qd
        self.e[j], self.ed[j] = e, ed
        z = ed + self.a * e
        feedback = self.gamma @ z
        learned = self.u[j].copy()
        return TorqueComponents(feedback, self.zero, learned, feedback + learned, z)

    def learning_state(self, j: int):
        return 0.0, np.zeros(10), self.u[j]

    def ahead(self, x: np.ndarray) -> np.ndarray:
        """x(j + λ) for every j, circularly over the period."""
        return np.roll(x, -self.lead, axis=0)

    def update(self, u, e, ed):
        raise NotImplementedError


class ArimotoILC(_TrialLearning):
    """P-type (gain_d 0) or PD-type learning. Defaults: the paper's own rule without its
    forgetting and robust term, β L z = β L(ė + a e): gain_p = a β L, gain_d = β L (diagonal)."""

    def __init__(self, experiment, input_delay: int = 0, gain_p=None, gain_d=None, lead=None):
        super().__init__(experiment, input_delay, lead)
        spec = experiment.controller
        paper = spec.beta * np.diag(spec.L)
        self.gain_p = np.asarray(spec.a * paper if gain_p is None else gain_p, float)
        self.gain_d = np.asarray(paper if gain_d is None else gain_d, float)

    def update(self, u, e, ed):
        return u + self.gain_p * self.ahead(e) + self.gain_d * self.ahead(ed)


class QFilteredILC(_TrialLearning):
    """u⁺ = Q(u + γ z(· + λ)): Q keeps the harmonics of 1/δ up to cutoff_hz (zero phase, exact
    over the circular period). It learns from z = ė + a e, as the paper's rule does, not from e:
    past the PD loop's ~1 Hz the arm's q lags u by up to 180°, which no lead compensates over a
    band, and q̇ + a q by up to 90°. gain (per joint) and lead, None: chosen from the loop's
    frequency response P (u to z) for the smallest worst-case contraction inside Q's band
    (QDesign); a gain and lead for which |Q(1 − γ e^{jωλ} P)| ≥ 1 there are refused."""

    def __init__(self, experiment, input_delay: int = 0, cutoff_hz: float = 40.0, gain=None, lead=None,
                 model: LoopModel | None = None):
        model = model or loop_model(experiment, input_delay)
        hz = model.harmonics_hz()
        if not 0 < cutoff_hz < hz[-1]:
            raise ValueError(f"the Q-filter's cutoff {cutoff_hz:g} Hz must be inside (0, {hz[-1]:g}) Hz")
        design = QDesign(model.z_response(experiment.controller.a), hz, (hz <= cutoff_hz).astype(float), gain, lead,
                         f"cutoff {cutoff_hz:g} Hz", samples=model.samples)
        super().__init__(experiment, input_delay, design.lead)
        self.design, self.gain, self.keep = design, design.gain, design.q

    def update(self, u, e, ed):
        learned = u + self.gain * self.ahead(ed + self.a * e)
        spectrum = np.fft.rfft(learned, axis=0)
        return np.fft.irfft(spectrum * self.keep[:, None], n=self.m, axis=0)


class QDesign:
    """A Q-filtered law's gain γ, lead λ and worst-case contraction from one period to the next
    (the largest of |Q| times the largest singular value of I − e^{jωλ} P(e^{jω}) diag γ over the
    harmonics Q passes), from the response P (m//2 + 1, 2, 2) at the harmonics `hz` of a period
    of `samples` (m: odd or even, the lead's phase needs it) and Q's magnitude q there (0..1);
    gain, lead None: the pair with the smallest worst case. ValueError, with the frequency, where
    it is 1 or more."""

    LEADS = range(0, 21)
    SCALES = np.linspace(0.05, 1.5, 30)       # γ as these multiples of 1/P(0) per joint

    def __init__(self, response: np.ndarray, hz: np.ndarray, q: np.ndarray, gain=None, lead: int | None = None,
                 describe: str = "", *, samples: int):
        self.q, self.hz, self.response, self.samples = np.asarray(q, float), hz, response, samples
        dc = 1.0 / np.abs(np.diagonal(self.response[0]))
        leads = self.LEADS if lead is None else [int(lead)]
        gains = [s * dc for s in self.SCALES] if gain is None else [np.asarray(gain, float) * np.ones(2)]
        worst, self.gain, self.lead = min((self.factors(g, ld).max(), tuple(g), ld) for g in gains for ld in leads)
        self.gain = np.array(self.gain)
        factors = self.factors(self.gain, self.lead)
        self.contraction = float(factors.max())
        if self.contraction >= 1.0:
            hz = self.hz[self.passed]
            worst, first = int(np.argmax(factors)), int(np.argmax(factors >= 1.0))
            raise ValueError(f"|Q(1 − γ e^(jωλ) P)| = {factors[worst]:.3f} ≥ 1 at {hz[worst]:g} Hz (≥ 1 from "
                             f"{hz[first]:g} Hz; γ = {np.round(self.gain, 3).tolist()}, lead {self.lead}, {describe}): "
                             f"the error there would grow from one period to the next")

    @property
    def passed(self) -> np.ndarray:
        """The harmonics Q lets through (the others it removes, and the law learns nothing there)."""
        return self.q > 0

    def factors(self, gain: np.ndarray, lead: int) -> np.ndarray:
        """Per harmonic Q passes: |Q| times the largest singular value of (I − e^{jωλ} P diag γ)."""
        n = np.arange(len(self.hz))[self.passed]
        shift = np.exp(2j * np.pi * n * lead / self.samples)[:, None, None]
        matrices = np.eye(2) - shift * self.response[self.passed] * gain[None, None, :]
        return self.q[self.passed] * np.linalg.norm(matrices, ord=2, axis=(1, 2))


class NormOptimalILC(_TrialLearning):
    """Each trial's change minimises ‖e⁺‖² + Σ r ‖Δu‖² over the lifted model of the trial
    (G: the loop linearised about the reference at every sample, loop_model.py; or `model`'s
    own, circulant): Δu = (GᵀG + R)⁻¹ Gᵀ e, one solve per trial with the factor kept.
    weight_change r per joint, None: a quarter of P(0)², so that the error's mean falls to a
    fifth each trial. The predicted error's norm never grows from trial to trial."""

    def __init__(self, experiment, input_delay: int = 0, weight_change=None, model: LoopModel | None = None):
        super().__init__(experiment, input_delay, lead=0)     # G holds the delay: no lead of its own
        dc = np.abs(np.diagonal((model or loop_model(experiment, input_delay)).frequency_response()[0]))
        r = 0.25 * dc ** 2 if weight_change is None else np.asarray(weight_change, float) * np.ones(2)
        self.weight_change = r
        self.g = model.lifted() if model is not None else lifted_along_reference(experiment, input_delay)
        normal = self.g.T @ self.g + np.diag(np.tile(r, self.m))
        self._factor = scipy.linalg.cho_factor(normal)

    def update(self, u, e, ed):
        change = scipy.linalg.cho_solve(self._factor, self.g.T @ e.reshape(-1))
        return u + change.reshape(self.m, 2)


class RepetitiveControl(_TrialLearning):
    """Repetitive control (Tomizuka, Tsao, Chew 1989; Longman 2000): the continuous periodic
    motion learned every sample, not between trials,
        u(k) = Σ_i w_i [u(k − N + i) + γ z(k − N + i + λ)],   i = −taps..taps,
    N the period's samples, w the zero-phase binomial FIR (¼, ½, ¼ for one tap): it looks ahead
    `taps` samples, which the period's delay allows, and its magnitude cos^{2 taps}(ω/2) lets the
    highest harmonics go. gain and lead designed as ilc-q's (QDesign), over every harmonic with
    |Q| as it is; a pair that cannot contract is refused."""

    def __init__(self, experiment, input_delay: int = 0, taps: int = 1, gain=None, lead=None,
                 model: LoopModel | None = None):
        model = model or loop_model(experiment, input_delay)
        m = experiment.samples_per_trial
        self.weights = np.array([float(scipy.special.comb(2 * taps, taps + i)) for i in range(-taps, taps + 1)])
        self.weights /= self.weights.sum()
        omega = 2 * np.pi * np.arange(m // 2 + 1) / m
        q = np.cos(omega / 2) ** (2 * taps)            # the FIR's (real, zero-phase) response
        design = QDesign(model.z_response(experiment.controller.a), model.harmonics_hz(), q, gain, lead,
                         f"binomial Q of {2 * taps + 1} taps", samples=m)
        super().__init__(experiment, input_delay, design.lead)
        self.design, self.gain, self.taps = design, design.gain, taps
        self.start = self.u.copy()                    # u before the first period: the initial feedforward
        self.length = m + taps + 1                    # the ring reaches back to k − N − taps
        self.applied, self.learned_z = np.zeros((self.length, 2)), np.zeros((self.length, 2))

    def step(self, k, q, qd, q_des, qd_des, qdd_des) -> TorqueComponents:
        e, ed = q_des - q, qd_des - qd
        z = ed + self.a * e
        self.learned_z[k % self.length] = z
        m, learned = self.m, np.zeros(2)
        for i, w in zip(range(-self.taps, self.taps + 1), self.weights):
            back, ahead = k - m + i, k - m + i + self.lead
            past = self.applied[back % self.length] if back >= 0 else self.start[back % m]
            seen = self.learned_z[ahead % self.length] if ahead >= 0 else 0.0
            learned += w * (past + self.gain * seen)
        learned = np.clip(learned, -self.bound, self.bound)
        self.applied[k % self.length] = learned
        self.u[k % m] = learned
        feedback = self.gamma @ z
        return TorqueComponents(feedback, self.zero, learned, feedback + learned, z)


def make_ilc(experiment, input_delay: int = 0) -> _TrialLearning:
    """The law controller.kind names, with controller.ilc's settings (None: auto)."""
    spec, ilc = experiment.controller, experiment.controller.ilc
    if spec.kind == "ilc-p":
        return ArimotoILC(experiment, input_delay, ilc.gain_p, np.zeros(2), ilc.lead)
    if spec.kind == "ilc-pd":
        return ArimotoILC(experiment, input_delay, ilc.gain_p, ilc.gain_d, ilc.lead)
    if spec.kind == "ilc-q":
        return QFilteredILC(experiment, input_delay, ilc.cutoff_hz, ilc.gain, ilc.lead)
    if spec.kind == "noilc":
        return NormOptimalILC(experiment, input_delay, ilc.weight_change)
    if spec.kind == "rc":
        return RepetitiveControl(experiment, input_delay, ilc.taps, ilc.gain, ilc.lead)
    raise ValueError(f"no classic learning law is called {spec.kind!r}")
