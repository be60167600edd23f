"""The experiment configuration (YAML) parsed once into typed objects.

Everything a run needs — true plant, the controller's nominal model, disturbance, trajectory,
gains — is read and validated here, before anything runs; deeper code never sees YAML.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .config_reader import ConfigError, Section, load_yaml
from .drive.cia402 import CYCLIC_SYNC_INPUT_DELAY
from .model.parameters import Arm, read_arm
from .model.trajectory import Trajectory, TrajectoryError

CONTROLLERS = ("pd", "learning", "adaptive")
ALPHA_MIN = 0.95   # paper, remark 4: in practice 0.95 ≤ α = e^{−λδ} ≤ 1
ALPHA_TYPED = 1e-4  # α = 0.95 typed as λ to four digits (0.0513) is still α = 0.95
RIG_DELAY = {"direct": 0, "can": CYCLIC_SYNC_INPUT_DELAY}   # cycles a rig holds a command back


@dataclass(frozen=True)
class Disturbance:
    """d = d1 + d2: d1 a Fourier series with the trajectory's period, |d2| ≤ bound (seeded)."""
    cos: np.ndarray      # (2, H) N·m
    sin: np.ndarray      # (2, H) N·m
    bound: float         # d0, N·m
    seed: int


@dataclass(frozen=True)
class ControllerSpec:
    kind: str                    # pd | learning | adaptive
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
    feedforward_bound: np.ndarray  # (2,) |τ_o| ≤ bound
    d0_bound: float              # 0 ≤ d̂0 ≤ d0_bound
    theta_range: tuple[float, float]  # θ̂ within these multiples of the nominal θ
    check_error: float           # |e| region (rad) where Proposition 2's L̄ is checked
    check_error_rate: float      # |ė| region (rad/s)

    def alpha(self, period: float) -> float:
        return math.exp(-self.lam * period)


@dataclass(frozen=True)
class BusSpec:
    """The CAN side of a rig: where the drives are and what they should be."""
    interface: str               # python-can interface: virtual | socketcan | ...
    channel: str
    bitrate: int                 # bit/s, for the bus-load figure and real interfaces
    drive: Path                  # the drive description (drivers/*.yaml)
    nodes: tuple[int, int]       # CANopen node id of joint 1 and joint 2
    vendor_id: int               # expected identity (0x1018)
    product_code: int
    heartbeat_ms: int            # drive producer heartbeat (0x1017)
    boot_timeout: float          # s to wait for each drive's boot-up
    feedback_timeout: float      # s to wait for the TPDOs after a SYNC
    sync_source: str             # host: the loop sends SYNC each cycle; kernel: SocketCAN's broadcast manager
    clock: str                   # emulator: sync (SYNC advances the plant) | realtime
    rated_torque: np.ndarray     # emulator: N·m per joint (0x6076)
    encoder_counts: tuple[int, int]  # emulator: increments per revolution (0x608F)
    options: dict                # extra keyword arguments for can.Bus (e.g. port of udp_multicast)
    faults: tuple[dict, ...]     # emulator: faults to inject (firmware_sim/faults.py)


@dataclass(frozen=True)
class SafetySpec:
    """What the loop and the drives treat as a fault, and the real-time set-up to ask for."""
    overrun_consecutive: int     # fault on this many overruns in a row (0: never)
    overrun_max: int             # ... or more than this many in the last `window` cycles (0: never)
    stale_consecutive: int       # the same for stale or missing feedback
    stale_max: int
    window: int
    soft_position: np.ndarray | None   # (2, 2) [low, high] rad per joint
    soft_velocity: np.ndarray | None   # (2,) rad/s
    max_tracking_error: float | None   # rad: a larger |e| (a jammed joint, a runaway) is a fault
    heartbeat_timeout: float     # s without a drive heartbeat: fault (0: not watched)
    host_heartbeat_ms: int       # host heartbeat the drives consume (0x1016); 0: none
    host_heartbeat_timeout: float  # s: a drive stops when the host heartbeat is this late
    host_node_id: int            # the host's node id for that heartbeat
    drive_sync_timeout: float    # s without SYNC or RPDO while enabled: the drive aborts (0x6007)
    max_error_frames: int        # SocketCAN error frames tolerated (0: count only); bus-off is a fault
    rt_priority: int             # SCHED_FIFO priority (0: none)
    rt_cpu: int | None           # CPU to pin the loop to
    rt_lock_memory: bool         # mlockall
    rt_gc_freeze: bool           # gc.freeze and no collection inside trials


@dataclass(frozen=True)
class Plant:
    """The physical side alone: what firmware_sim needs, without any controller."""
    source: str
    sample_period: float
    robot: Arm
    torque_limit: np.ndarray
    disturbance: Disturbance
    trajectory: Trajectory
    substeps: int
    start_at_rest: bool
    rig_model: str               # what simulate puts between controller and plant: can | direct
    hf_cutoff_hz: float          # torque above this is vibration (torque_hf_rms_nm)
    bus: BusSpec
    safety: SafetySpec

    def initial_state(self) -> np.ndarray:
        """[q1, q2, q̇1, q̇2] at t = 0: on the trajectory, or at rest at q_d(0)."""
        q, qd, _ = self.trajectory.evaluate(0.0)
        return np.concatenate([q[0], np.zeros(2) if self.start_at_rest else qd[0]])


@dataclass(frozen=True)
class RunSpec:
    """One run of `scara-hil experiment`: a controller, a λ and a boundary layer."""
    name: str
    kind: str
    lam: float
    boundary_layer: float | None   # None: auto


@dataclass(frozen=True)
class Experiment:
    """A plant (as Plant) plus the controller, its nominal model and the runs to make."""
    source: str
    sample_period: float
    trials: int
    robot: Arm
    nominal: Arm
    torque_limit: np.ndarray
    disturbance: Disturbance
    trajectory: Trajectory
    controller: ControllerSpec
    substeps: int
    start_at_rest: bool
    rig_model: str
    hf_cutoff_hz: float
    runs: tuple[RunSpec, ...]
    bus: BusSpec
    safety: SafetySpec

    @property
    def samples_per_trial(self) -> int:
        return self.trajectory.samples_per_period(self.sample_period)

    @property
    def rig_delay(self) -> int:
        """Cycles the configuration's rig holds a command back (what ε and the learning lead are chosen for)."""
        return RIG_DELAY[self.rig_model]

    initial_state = Plant.initial_state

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


def load_plant(path: str | Path) -> Plant:
    """The plant sections of a configuration (robot, disturbance, trajectory, bus), validated."""
    root = load_yaml(path)
    return Plant(**_read_plant(root))


def _read_plant(root: Section) -> dict:
    sample_period = root.number("sample_period", positive=True)
    robot_section = root.section("robot")
    torque_limit = robot_section.array("torque_limit", (2,), positive=True)
    robot = read_arm(robot_section)
    trajectory = _read_trajectory(root.section("trajectory"), Path(root.source).parent)
    try:
        trajectory.samples_per_period(sample_period)
    except TrajectoryError as exc:
        raise ConfigError(root.source, "sample_period", str(exc)) from None
    disturbance = _read_disturbance(root.section("disturbance"))
    simulation = root.section("simulation", default={})
    substeps = simulation.integer("integration_substeps", 4, minimum=1)
    start_at_rest = simulation.boolean("start_at_rest", False)
    # simulate stands for the rig the configuration runs on: its bus, unless it has none
    rig_model = simulation.choice("rig_model", ("can", "direct"), "can" if root.has("bus") else "direct")
    simulation.finish()
    analysis = root.section("analysis", default={})
    nyquist = 0.5 / sample_period
    hf_cutoff = analysis.number("hf_cutoff_hz", min(20.0, nyquist / 2), positive=True)
    if hf_cutoff >= nyquist:
        raise analysis.error("hf_cutoff_hz", f"must be below the Nyquist frequency {nyquist:g} Hz")
    analysis.finish()
    bus = _read_bus(root.section("bus", default={}), Path(root.source).parent)
    safety = _read_safety(root.section("safety", default={}))
    return dict(source=root.source, sample_period=sample_period, robot=robot, torque_limit=torque_limit,
                disturbance=disturbance, trajectory=trajectory, substeps=substeps,
                start_at_rest=start_at_rest, rig_model=rig_model, hf_cutoff_hz=hf_cutoff, bus=bus, safety=safety)


def _read_safety(section: Section) -> SafetySpec:
    overrun = section.section("overrun", default={})
    stale = section.section("stale", default={})
    soft = section.section("soft_limits", default={})
    rt = section.section("realtime", default={})
    position = soft.array("position", (2, 2)) if soft.has("position") else None
    if position is not None and np.any(position[:, 0] >= position[:, 1]):
        raise soft.error("position", "each joint needs [low, high] with low < high")
    spec = SafetySpec(
        overrun_consecutive=overrun.integer("consecutive", 2, minimum=0),
        overrun_max=overrun.integer("max_in_window", 20, minimum=0),
        stale_consecutive=stale.integer("consecutive", 3, minimum=0),
        stale_max=stale.integer("max_in_window", 40, minimum=0),
        window=section.integer("window", 400, minimum=1),
        soft_position=position,
        soft_velocity=soft.array("velocity", (2,), positive=True) if soft.has("velocity") else None,
        max_tracking_error=soft.number("tracking_error", positive=True) if soft.has("tracking_error") else None,
        heartbeat_timeout=section.number("heartbeat_timeout", 0.35, nonnegative=True),
        host_heartbeat_ms=section.integer("host_heartbeat_ms", 20, minimum=0),
        host_heartbeat_timeout=section.number("host_heartbeat_timeout", 0.06, positive=True),
        host_node_id=section.integer("host_node_id", 0x7F, minimum=1),
        drive_sync_timeout=section.number("drive_sync_timeout", 0.02, positive=True),
        max_error_frames=section.integer("max_error_frames", 0, minimum=0),
        rt_priority=rt.integer("priority", 0, minimum=0),
        rt_cpu=rt.integer("cpu", None, minimum=0) if rt.has("cpu") else None,
        rt_lock_memory=rt.boolean("lock_memory", False),
        rt_gc_freeze=rt.boolean("gc_freeze", True),
    )
    for sub in (overrun, stale, soft, rt):
        sub.finish()
    section.finish()
    return spec


def _read_bus(section: Section, base: Path) -> BusSpec:
    identity = section.section("identity", default={})
    emulator = section.section("emulator", default={})
    nodes = section.array("nodes", (2,), (1, 2))
    if not all(1 <= n <= 127 and n == int(n) for n in nodes) or nodes[0] == nodes[1]:
        raise section.error("nodes", f"must be two different node ids in 1..127, got {nodes.tolist()}")
    drive = (base / section.string("drive", "../drivers/scara_joint_drive.yaml")).resolve()
    if not drive.exists():
        raise section.error("drive", f"no drive description at {drive}")
    counts = emulator.array("encoder_counts", (2,), (2**20, 2**20), positive=True)
    spec = BusSpec(
        interface=section.string("interface", "virtual"), channel=section.string("channel", "scara-hil"),
        bitrate=section.integer("bitrate", 1_000_000, minimum=10_000), drive=drive,
        nodes=(int(nodes[0]), int(nodes[1])),
        vendor_id=identity.integer("vendor_id", 0x539, minimum=0),
        product_code=identity.integer("product_code", 0x5CA1, minimum=0),
        heartbeat_ms=section.integer("heartbeat_ms", 100, minimum=0),
        boot_timeout=section.number("boot_timeout", 2.0, positive=True),
        feedback_timeout=section.number("feedback_timeout", 0.002, positive=True),
        sync_source=section.choice("sync", ("host", "kernel"), "host"),
        clock=emulator.choice("clock", ("sync", "realtime"), "sync"),
        rated_torque=emulator.array("rated_torque", (2,), (100.0, 20.0), positive=True),
        encoder_counts=(int(counts[0]), int(counts[1])),
        options=_bus_options(section),
        faults=_emulator_faults(emulator),
    )
    identity.finish()
    emulator.finish()
    section.finish()
    return spec


def _emulator_faults(section: Section) -> tuple[dict, ...]:
    faults = section.raw("faults", [])
    if not isinstance(faults, list) or not all(isinstance(f, dict) and "kind" in f for f in faults):
        raise section.error("faults", "must be a list of mappings, each with a kind")
    return tuple(faults)


def _bus_options(section: Section) -> dict:
    options = section.raw("options", {})
    if not isinstance(options, dict) or not all(
            isinstance(k, str) and isinstance(v, (str, int, float, bool)) for k, v in options.items()):
        raise section.error("options", "must be a mapping of python-can Bus keyword arguments to scalars")
    return dict(options)


def load_experiment(path: str | Path) -> Experiment:
    root = load_yaml(path)
    plant = _read_plant(root)
    trials = root.integer("trials", minimum=1)
    robot = plant["robot"]
    nominal_section = root.section("nominal")
    if nominal_section.has("scale"):
        nominal = robot.scaled(nominal_section.number("scale", positive=True))
    else:
        nominal = read_arm(nominal_section)
    nominal_section.finish()
    period = plant["trajectory"].period
    controller = _read_controller(root.section("controller"), period, plant["torque_limit"], plant["sample_period"])
    runs = _read_runs(root, controller, period)
    root.finish()
    experiment = Experiment(trials=trials, nominal=nominal, controller=controller, runs=runs, **plant)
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


def _read_trajectory(section: Section, base: Path) -> Trajectory:
    kind = section.choice("kind", ("sinusoid", "fourier", "samples"))
    period = section.number("period", positive=True)
    try:
        if kind == "sinusoid":
            traj = Trajectory.sinusoid(
                period, section.array("amplitude", (2,)), section.array("offset", (2,), (0.0, 0.0)),
                section.array("phase", (2,), (0.0, 0.0)),
                section.number("frequency", None, positive=True) if section.has("frequency") else None)
        elif kind == "fourier":
            cos = np.array(section.raw("cos"), dtype=float, ndmin=2)
            harmonics = cos.shape[1] if cos.ndim == 2 else 0
            traj = Trajectory.fourier(
                period, section.array("offset", (2,), (0.0, 0.0)), section.array("cos", (2, harmonics)),
                section.array("sin", (2, harmonics)),
                section.number("frequency", None, positive=True) if section.has("frequency") else None)
        else:
            traj = _read_samples(section, base, period)
    except TrajectoryError as exc:
        raise section.error("kind", f"{kind} trajectory refused: {exc}") from None
    section.finish()
    return traj


def _read_samples(section: Section, base: Path, period: float) -> Trajectory:
    """CSV with a header: t, q1, q2 and optionally qd1, qd2 (checked against the spline)."""
    path = base / section.string("file")
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        t = np.array([float(r["t"]) for r in rows])
        q = np.array([[float(r["q1"]), float(r["q2"])] for r in rows])
        qd = (np.array([[float(r["qd1"]), float(r["qd2"])] for r in rows])
              if rows and "qd1" in rows[0] else None)
    except OSError as exc:
        raise section.error("file", f"cannot read {path}: {exc.strerror}") from None
    except (KeyError, ValueError, TypeError) as exc:
        raise section.error("file", f"{path}: needs numeric columns t, q1, q2 ({exc})") from None
    return Trajectory.from_samples(period, t, q, qd)


def _read_disturbance(section: Section) -> Disturbance:
    periodic = section.section("periodic", default={})
    cos = np.array(periodic.raw("cos", [[0.0], [0.0]]), dtype=float, ndmin=2)
    harmonics = cos.shape[1] if cos.ndim == 2 else 0
    disturbance = Disturbance(periodic.array("cos", (2, harmonics)),
                              periodic.array("sin", (2, harmonics), np.zeros((2, harmonics))),
                              section.number("bound", 0.0, nonnegative=True),
                              section.integer("seed", 0, minimum=0))
    periodic.finish()
    section.finish()
    return disturbance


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
        feedforward_bound=bounds.array("feedforward", (2,), torque_limit, positive=True),
        d0_bound=bounds.number("d0", 50.0, nonnegative=True),
        theta_range=(float(theta_range[0]), float(theta_range[1])),
        check_error=check.number("error", 0.2, positive=True),
        check_error_rate=check.number("error_rate", 2.0, positive=True),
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


def _check_conditions(experiment: Experiment) -> None:
    """Propositions 1 and 2 need L̄ > 0; say which one fails and where."""
    from .control.conditions import condition_failure

    failure = condition_failure(experiment)
    if failure:
        raise ConfigError(experiment.source, *failure)
