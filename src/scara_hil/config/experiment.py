"""The experiment: a plant plus the controller, its nominal model and the runs to make,
validated against the paper's conditions before anything runs."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..control.conditions import condition_failure
from ..control.plugin import load_class
from ..control.spec import ControllerSpec, CustomController, IlcSpec
from ..drive.cia402 import CYCLIC_SYNC_INPUT_DELAY
from ..model import dynamics
from ..model.parameters import Arm
from .approach import ApproachSpec, read_approach
from .names import CONTROLLERS
from .plant import Plant, read_arm, read_plant
from .yaml_reader import ConfigError, ReadConfiguration, Section, load_yaml

ALPHA_MIN = 0.95   # paper, remark 4: in practice 0.95 ≤ α = e^{−λδ} ≤ 1
ALPHA_TYPED = 1e-4  # α = 0.95 typed as λ to four digits (0.0513) is still α = 0.95
RIG_DELAY = {"direct": 0, "can": CYCLIC_SYNC_INPUT_DELAY}   # cycles a rig holds a command back


@dataclass(frozen=True)
class RunSpec:
    """One run of `scara-hil experiment`: a controller, a λ and a boundary layer."""
    name: str
    kind: str
    lam: float
    boundary_layer: float | None   # None: auto


class _OfPlant:
    """One of the plant's fields (or properties), read through the experiment that holds it."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, experiment, owner=None):
        return self if experiment is None else getattr(experiment.plant, self.name)


@dataclass(frozen=True)
class Experiment:
    """The plant plus the controller, its nominal model and the runs to make. It holds its Plant
    and reads the plant's fields through (experiment.robot is experiment.plant.robot), so an
    Experiment serves wherever a Plant is asked for; with_plant() changes one."""
    plant: Plant
    trials: int
    nominal: Arm
    controller: ControllerSpec
    runs: tuple[RunSpec, ...]
    approach: ApproachSpec

    source = _OfPlant()
    sample_period = _OfPlant()
    robot = _OfPlant()
    torque_limit = _OfPlant()
    disturbance = _OfPlant()
    trajectory = _OfPlant()
    substeps = _OfPlant()
    start_at_rest = _OfPlant()
    rig_model = _OfPlant()
    hf_cutoff_hz = _OfPlant()
    bus = _OfPlant()
    safety = _OfPlant()
    initial_state = _OfPlant()
    rig = _OfPlant()

    @property
    def samples_per_trial(self) -> int:
        return self.trajectory.samples_per_period(self.sample_period)

    @property
    def rig_delay(self) -> int:
        """Cycles the configuration's rig holds a command back (what ε and the learning lead are chosen for)."""
        return RIG_DELAY[self.rig_model]

    def with_plant(self, **changes) -> "Experiment":
        """The same experiment on its plant with `changes` (bus, safety, sample_period, …)."""
        return replace(self, plant=replace(self.plant, **changes))

    def on_rig(self, kind: str) -> "Experiment":
        """The experiment as a command runs it on the `kind` rig (can | direct: --rig,
        --rig-model): the rig model simulated, and the delay the conditions are checked at, are
        that rig's, not the configuration's."""
        experiment = self.with_plant(rig_model=kind)
        _check_conditions(experiment)
        return experiment

    def for_run(self, run: RunSpec) -> "Experiment":
        """The experiment as one of its `runs:` entries runs it (ε auto for the run's λ unless it has its own)."""
        return self.with_controller(run.kind, run.lam, "auto" if run.boundary_layer is None else run.boundary_layer)

    def with_controller(self, kind: str | None = None, lam: float | None = None,
                        boundary_layer: float | str | None = None) -> "Experiment":
        """The same experiment with another controller, λ or boundary layer ("auto": chosen from
        the rig's delay), validated like the file; None keeps what the configuration says."""
        spec = self.controller
        if kind is not None:
            if kind not in CONTROLLERS:
                raise ConfigError(self.source, "controller.kind", f"must be one of {', '.join(CONTROLLERS)}")
            spec = replace(spec, kind=kind)
        if lam is not None:
            _check_lambda(self.source, lam, self.trajectory.period)
            spec = replace(spec, lam=float(lam))
        if boundary_layer == "auto":
            spec = replace(spec, boundary_layer=None)
        elif boundary_layer is not None:
            if not boundary_layer >= 0:
                raise ConfigError(self.source, "controller.boundary_layer", "must not be negative")
            spec = replace(spec, boundary_layer=float(boundary_layer))
        experiment = replace(self, controller=spec)
        _check_conditions(experiment)
        return experiment


def load_experiment(path: str | Path | ReadConfiguration, overrides: dict | None = None, *, figure_runs: bool = True) -> Experiment:
    """A configuration file as a validated Experiment (ConfigError names the file and the key);
    overrides: dotted keys set on top of the file ({"controller.L": [40, 20]}), as a sweep does;
    figure_runs=False: `runs:` (the experiment report's list) is left unread, as only the
    configured controller is wanted (checking an adaptive run's conditions takes ~0.8 s)."""
    root = load_yaml(path, overrides=overrides)
    plant = read_plant(root)
    trials = root.integer("trials", minimum=1)
    robot = plant["robot"]
    nominal_section = root.section("nominal")
    if nominal_section.raw("scale", None) is not None:        # scale: null, beside links, as identify writes
        nominal = robot.scaled(nominal_section.number("scale", positive=True))
    else:
        nominal = read_arm(nominal_section)
    nominal_section.finish()
    period = plant["trajectory"].period
    controller = _read_controller(root.section("controller"), period, plant["torque_limit"], plant["sample_period"])
    if figure_runs:
        runs = _read_runs(root, controller, period)
    else:
        root.raw("runs", None)
        runs = (RunSpec(controller.kind, controller.kind, controller.lam, None),)
    approach = read_approach(root.section("approach", default={}))
    root.finish()
    experiment = Experiment(Plant(**plant), trials=trials, nominal=nominal, controller=controller, runs=runs,
                            approach=approach)
    _check_trajectory(experiment)
    _check_conditions(experiment)
    for run in runs:
        experiment.for_run(run)
    return experiment


def _read_runs(root: Section, controller: ControllerSpec, period: float) -> tuple[RunSpec, ...]:
    """`runs:` a list of {name, controller, alpha or lambda, boundary_layer}; default: one run."""
    items = root.raw("runs", [{"name": controller.kind, "controller": controller.kind}])
    if not isinstance(items, list) or not items:
        raise root.error("runs", "must be a non-empty list of runs")
    runs = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise root.error(f"runs[{i}]", "must be a mapping")
        run = Section(item, root.source, root.key(f"runs[{i}]"))
        kind = run.choice("controller", CONTROLLERS)
        if run.has("alpha"):
            lam = -math.log(run.number("alpha", minimum=ALPHA_MIN, maximum=1.0)) / period
        else:
            lam = run.number("lambda", controller.lam)
        # a run's own ε, else auto for its λ (the controller's ε was chosen for the controller's λ)
        runs.append(RunSpec(run.string("name", kind), kind, lam, _read_boundary_layer(run, None)))
        run.finish()
    names = [r.name for r in runs]
    if len(set(names)) != len(names):
        raise root.error("runs", f"run names must be unique, got {names}")
    return tuple(runs)


def _check_lambda(source: str, lam: float, period: float) -> None:
    if not math.isfinite(lam) or lam < 0:
        raise ConfigError(source, "controller.lambda", f"must be a number ≥ 0, got {lam}")
    alpha = math.exp(-lam * period)
    if alpha < ALPHA_MIN - ALPHA_TYPED:
        raise ConfigError(source, "controller.lambda",
                          f"λ = {lam:g} gives α = e^(−λδ) = {alpha:.4f}, outside [{ALPHA_MIN}, 1] "
                          f"(paper, remark 4); the largest λ allowed is {math.floor(-math.log(ALPHA_MIN) / period * 1e5) / 1e5:.5f}")


def _read_controller(section: Section, period: float, torque_limit: np.ndarray, sample_period: float) -> ControllerSpec:
    kind = section.choice("kind", CONTROLLERS, "learning")
    L = section.gain_matrix("L", 2)
    beta = section.number("beta", positive=True)
    lam = section.number("lambda", 0.0)
    _check_lambda(section.source, lam, period)
    Gamma = section.gain_matrix("Gamma", 2, beta * (np.eye(2) + L))
    bounds = section.section("bounds", default={})
    theta_range = bounds.array("theta", (2,), (0.25, 4.0), positive=True)
    if theta_range[0] >= theta_range[1]:
        raise bounds.error("theta", f"lower multiple {theta_range[0]:g} must be below upper {theta_range[1]:g}")
    check = section.section("adaptation_check", default={})
    ilc = _read_ilc(section.section("ilc", default={}))
    spec = ControllerSpec(
        kind=kind, a=section.number("a", positive=True), L=L, beta=beta, lam=lam, Gamma=Gamma,
        S=section.gain_matrix("S", 10, np.ones(10)),
        sigma0=section.number("sigma0", 0.0, nonnegative=True),
        initial_feedforward=section.choice("initial_feedforward", ("nominal", "zero"), "nominal"),
        d0_initial=section.number("d0_initial", 0.0, nonnegative=True),
        current_error=section.choice("error_in_rules", ("delayed", "current"), "delayed") == "current",
        learning_lead=_read_lead(section),
        boundary_layer=_read_boundary_layer(section, None),
        learning_filter_hz=section.number("learning_filter_hz", 0.0, nonnegative=True),
        learning_decay_after=section.integer("learning_decay_after", 0, minimum=0),
        learning_decay_floor=section.number("learning_decay_floor", 0.1, positive=True, maximum=1.0),
        feedforward_bound=bounds.array("feedforward", (2,), torque_limit, positive=True),
        d0_bound=bounds.number("d0", 50.0, nonnegative=True),
        theta_range=(float(theta_range[0]), float(theta_range[1])),
        check_error=check.number("error", 0.2, positive=True),
        check_error_rate=check.number("error_rate", 2.0, positive=True),
        custom=_read_custom(section),
        ilc=ilc,
    )
    if spec.learning_filter_hz * 2 * sample_period > 1:
        raise section.error("learning_filter_hz", f"must be below the Nyquist frequency {0.5 / sample_period:g} Hz "
                                                  f"(0: no filter)")
    if spec.d0_initial > spec.d0_bound:
        raise section.error("d0_initial", f"{spec.d0_initial:g} exceeds bounds.d0 = {spec.d0_bound:g}")
    bounds.finish()
    check.finish()
    section.finish()
    return spec


def _read_ilc(section: Section) -> IlcSpec:
    """controller.ilc: gains per joint, the lead, Q's cutoff, noilc's weight; "auto" or absent: designed."""
    def pair(key: str, **bounds):
        return None if section.raw(key, "auto") == "auto" else section.array(key, (2,), None, **bounds)
    lead = section.raw("lead", "auto")
    if lead != "auto" and (isinstance(lead, bool) or not isinstance(lead, int) or not 0 <= lead <= 20):
        raise section.error("lead", f"must be auto or an integer 0..20, got {lead!r}")
    spec = IlcSpec(gain_p=pair("gain_p", nonnegative=True), gain_d=pair("gain_d", nonnegative=True),
                   lead=None if lead == "auto" else lead, cutoff_hz=section.number("cutoff_hz", 40.0, positive=True),
                   gain=pair("gain", positive=True), weight_change=pair("weight_change", positive=True),
                   taps=section.integer("taps", 1, minimum=1))
    section.finish()
    return spec


def _read_custom(section: Section) -> CustomController | None:
    """controller.class (+ params): imported now, so a wrong name is refused before anything runs."""
    if not section.has("class"):
        if section.has("params"):
            raise section.error("params", "only goes with controller.class")
        return None
    target = section.string("class")
    params = section.raw("params", {})
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise section.error("params", "must be a mapping of the class's keyword arguments")
    try:
        load_class(target)
    except ValueError as exc:
        raise section.error("class", str(exc)) from None
    return CustomController(target, dict(params))


def _read_boundary_layer(section: Section, default: float | None) -> float | None:
    """ε in rad/s, or auto (None): the smallest ε the rig's delay allows (control/sampled_loop.py)."""
    if section.raw("boundary_layer", default) in ("auto", None):
        return None
    return section.number("boundary_layer", default, nonnegative=True)


def _read_lead(section: Section) -> int | None:
    value = section.raw("learning_lead", "auto")
    if value == "auto":
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 8:
        raise section.error("learning_lead", f"must be auto or an integer 0..8, got {value!r}")
    return value


def _check_trajectory(experiment: Experiment) -> None:
    """The reference must lie inside the soft limits and need no more than the actuators' torque
    (inverse dynamics of the configured arm, its load included): otherwise the run arms the
    drives only to stop on its first cycles, and a controller's condition would take the blame."""
    traj, limits = experiment.trajectory, experiment.safety
    t = np.arange(4 * experiment.samples_per_trial) * experiment.sample_period / 4     # between samples too
    q, qd, qdd = traj.evaluate(t)
    theta = experiment.robot.theta()
    torque = np.array([dynamics.inverse_dynamics(theta, *row) for row in zip(q, qd, qdd)])
    what = "the trajectory"
    for j in range(2):
        low, high = q[:, j].min(), q[:, j].max()
        if limits.soft_position is not None and (low <= limits.soft_position[j, 0] or high >= limits.soft_position[j, 1]):
            lo, hi = limits.soft_position[j]
            raise ConfigError(experiment.source, "trajectory", f"{what} spans [{low:.3g}, {high:.3g}] rad on joint "
                              f"{j + 1}, beyond safety.soft_limits.position [{lo:g}, {hi:g}]")
        peak = np.abs(qd[:, j]).max()
        if limits.soft_velocity is not None and peak >= limits.soft_velocity[j]:
            raise ConfigError(experiment.source, "trajectory", f"{what} peaks at {peak:.3g} rad/s on joint {j + 1}, "
                              f"beyond safety.soft_limits.velocity {limits.soft_velocity[j]:g} rad/s")
        need = np.abs(torque[:, j]).max()
        if need > experiment.torque_limit[j]:
            raise ConfigError(experiment.source, "trajectory", f"{what} needs {need:.4g} N·m on joint {j + 1} "
                              f"(inverse dynamics of robot:), beyond torque_limit {experiment.torque_limit[j]:g} N·m")


def _check_conditions(experiment: Experiment) -> None:
    """Propositions 1 and 2 need L̄ > 0; say which one fails and where."""
    failure = condition_failure(experiment)
    if failure:
        raise ConfigError(experiment.source, *failure)
