"""The arm's parameters from a run's logs: least squares on the paper's regressor, Y(q, q̇, q̈) θ = τ.

The torque that acted over [t_k, t_{k+1}) is the command logged at cycle k − d (d: the rig's
command delay, 1 for CiA 402 CST drives, 0 direct), held; over that interval the mean
acceleration is (q̇_{k+1} − q̇_k)/T and the state is taken at its middle. Each column of the
regressor and the torque then pass through the same zero-phase low-pass (Butterworth, forward
and backward: no lag): the differentiated velocity's noise is filtered, and the equation stays
exact, where filtering q, q̇ and τ before building Y would smear the Coulomb friction's step in
τ but not in sign(q̇).

Not every θ_i is seen by the torque: on a horizontal SCARA m1·lc1², m2·l1² and I1 enter only
together, as do m2·lc2² and I2. The regressor's columns say which combinations are identifiable
(QR with column pivoting): the base parameters, each θ_i plus multiples of the θ_j it cannot be
told apart from. Standard errors assume white residuals; filtered residuals are not, so they are
optimistic, and a base parameter whose standard error is a large share of its value is one the
trajectory does not excite.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UsageError
from ..log import LogError, read_trial, trial_files
from .drawing import Drawing
from ..model import dynamics
from ..model.parameters import Arm, Link

THETA_NAMES = ("m1·lc1²", "m2·l1²", "m2·lc2²", "m2·l1·lc2", "I1", "I2", "k1", "k2", "p1", "p2")
EDGE = 100                 # samples dropped at each end of the filtered record (the filter's start-up)
POORLY_EXCITED = 0.05      # standard error above this share of the estimate


@dataclass
class Identification:
    combination: np.ndarray     # (r, 10): base parameters = combination @ θ
    independent: np.ndarray     # (r,): the θ_i each combination is led by (coefficient 1)
    estimate: np.ndarray        # (r,)
    std_error: np.ndarray       # (r,)
    condition: float            # of the base regressor, columns scaled to unit norm
    samples: int
    residual_rms: np.ndarray    # (2,) N·m
    cutoff_hz: float
    input_delay: int
    t: np.ndarray               # (samples,) s: the cycles the fit used
    torque: np.ndarray          # (samples, 2) N·m: the applied torque, filtered
    predicted: np.ndarray       # (samples, 2) N·m: Y θ̂ at the estimate, filtered alike

    @property
    def names(self) -> list[str]:
        return [" + ".join([THETA_NAMES[lead]] + [_term(c, THETA_NAMES[i]) for i, c in enumerate(row)
                                                  if i != lead and abs(c) > 1e-9])
                for lead, row in zip(self.independent, self.combination)]

    @property
    def unidentifiable(self) -> list[str]:
        """The θ_i that appear only inside another's combination (or not at all)."""
        return [THETA_NAMES[i] for i in range(10) if i not in set(self.independent.tolist())]

    @property
    def poorly_excited(self) -> list[str]:
        share = self.std_error / np.maximum(np.abs(self.estimate), 1e-12)
        return [name for name, s in zip(self.names, share) if s > POORLY_EXCITED]

    def nominal(self, arm: Arm) -> Arm:
        """Physical parameters with exactly these base parameters: `arm`'s lengths and centres
        of mass (measured, not identified), masses and inertias solved from the combinations,
        friction as identified. The controller sees only θ, so any split with the same base
        parameters is the same model to it."""
        theta = arm.theta()
        theta_base = self.combination @ theta
        full = theta.copy()
        for i, value, old in zip(self.independent, self.estimate, theta_base):
            full[i] += value - old          # the leading θ_i takes the whole change of its combination
        a, b = arm.link1, arm.link2
        m2 = full[3] / (a.length * b.com)
        i2 = full[2] + full[5] - m2 * b.com ** 2
        i1 = full[0] + full[1] + full[4] - a.mass * a.com ** 2 - m2 * a.length ** 2
        return Arm(Link(a.mass, a.length, a.com, i1, full[6], full[8]), Link(m2, b.length, b.com, i2, full[7], full[9]))


def identify(run: Path, *, cutoff_hz: float = 20.0, input_delay: int | None = None,
             workers: Drawing | None = None) -> Identification:
    """workers: a command's figure workers, which read the trial files meanwhile."""
    files = (workers or Drawing()).map(_trial_arrays, trial_files(Path(run)))
    import scipy.signal         # here, not above: loading it (~1 s) overlaps the workers' reading
    q, qd, tau, stale, period, delay = _joined(Path(run), list(files), input_delay)
    if len(q) < 2 * EDGE + 50:
        raise LogError(f"{run}: {len(q)} cycles logged; identification needs at least {2 * EDGE + 50}")
    applied = np.roll(tau, delay, axis=0)[:-1]  # what acted over [t_k, t_k+1): the command of cycle k − d
    q_mid, qd_mid = (q[:-1] + q[1:]) / 2, (qd[:-1] + qd[1:]) / 2
    qdd = np.diff(qd, axis=0) / period
    Y = np.array([dynamics.regressor(q_mid[k], qd_mid[k], qd_mid[k], qdd[k]) for k in range(len(qdd))])
    # Both sides through the same filter: the regressor's columns (Coulomb's sign steps as the
    # torque's do) and the torque, so that filtering changes neither the equation nor its timing.
    if not 0 < cutoff_hz < 0.5 / period:
        raise UsageError(f"the cutoff {cutoff_hz:g} Hz must lie inside (0, {0.5 / period:g}) Hz: half the run's "
                         f"sample rate")
    b, a = scipy.signal.butter(4, cutoff_hz, fs=1.0 / period)
    Yf, tauf = (scipy.signal.filtfilt(b, a, x, axis=0) for x in (Y, applied))
    usable = ~(stale[:-1] | stale[1:])
    usable[:EDGE + delay] = usable[-EDGE:] = False
    rows = np.nonzero(usable)[0]
    W = Yf[rows].reshape(-1, Y.shape[2])
    y = tauf[rows].reshape(-1)
    combination, independent = _base_parameters(W)
    Wb = W[:, independent]                      # W θ = W_ind (θ_ind + β θ_dep): the base parameters' columns
    estimate, *_ = np.linalg.lstsq(Wb, y, rcond=None)
    residual = y - Wb @ estimate
    dof = max(1, len(y) - len(estimate))
    covariance = residual @ residual / dof * np.linalg.inv(Wb.T @ Wb)
    scaled = Wb / np.linalg.norm(Wb, axis=0)
    return Identification(combination, independent, estimate, np.sqrt(np.diag(covariance)), float(np.linalg.cond(scaled)),
                          len(rows), np.sqrt(np.mean(residual.reshape(-1, 2) ** 2, axis=0)), cutoff_hz, delay,
                          t=rows * period, torque=y.reshape(-1, 2), predicted=(Wb @ estimate).reshape(-1, 2))


def _base_parameters(W: np.ndarray, tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """(r, 10) combinations of θ that W's columns determine, and the θ_i leading each: a column
    is independent if it adds to the rank of those before it (in θ's order, so that the
    combinations read the same for every run), and each dependent one is written in them
    (W_dep = W_ind β ⇒ the base parameters θ_ind + β θ_dep)."""
    norms = np.linalg.norm(W, axis=0)
    scaled = W / np.where(norms > 0, norms, 1.0)
    independent = []
    for i in np.nonzero(norms > tol * norms.max())[0]:
        if np.linalg.matrix_rank(scaled[:, independent + [i]], tol=1e-6) > len(independent):
            independent.append(int(i))
    dependent = [i for i in range(W.shape[1]) if i not in independent]
    beta = np.linalg.lstsq(W[:, independent], W[:, dependent], rcond=None)[0]     # (r, n_dep)
    combination = np.zeros((len(independent), W.shape[1]))
    for row, i in enumerate(independent):
        combination[row, i] = 1.0
        combination[row, dependent] = np.where(np.abs(beta[row]) > 1e-6, beta[row], 0.0)
    return combination, np.array(independent)


def _trial_arrays(path: Path) -> tuple:
    """One trial file's metadata, q, q̇, stale flags, commanded torque and cycle numbers."""
    log = read_trial(path)

    def state(name: str) -> np.ndarray:
        return log.values("/joint_state", name)
    return (log.metadata, state("q").reshape(-1, 2), state("qd").reshape(-1, 2), state("stale").astype(bool),
            log.values("/torque", "command").reshape(-1, 2), state("cycle"))


def _joined(run: Path, files: list[tuple], input_delay: int | None):
    metadata = files[0][0]
    q, qd, stale, tau, cycles = (np.concatenate(column) for column in list(zip(*files))[1:])
    if len(cycles) and np.any(np.diff(cycles) != 1):
        raise LogError(f"{run}: the logged cycles are not consecutive (a trial file is missing or cut)")
    if input_delay is None:
        input_delay = int(metadata.get("input_delay", 0 if metadata.get("rig", "").startswith("direct") else 1))
    return q, qd, tau, stale, float(metadata["sample_period"]), input_delay


def _term(coefficient: float, name: str) -> str:
    return name if abs(coefficient - 1.0) < 1e-9 else f"{coefficient:.4g}·{name}"
