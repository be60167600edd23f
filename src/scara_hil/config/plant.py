"""The physical side of a configuration: the arm, its disturbance and trajectory, the bus and
its drives (or their emulator), and the safety limits — what firmware_sim needs, no controller."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.parameters import LINK_KEYS, Arm, Link
from ..model.trajectory import Trajectory, TrajectoryError
from .bus import BusSpec, read_bus
from .yaml_reader import ConfigError, Section, load_yaml


@dataclass(frozen=True)
class Disturbance:
    """d = d1 + d2: d1 a Fourier series with the trajectory's period, |d2| ≤ bound (seeded)."""
    cos: np.ndarray      # (2, H) N·m
    sin: np.ndarray      # (2, H) N·m
    bound: float         # d0, N·m
    seed: int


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
    drive_sync_timeout: float    # s without SYNC or RPDO while enabled: the EMULATED drive aborts (0x6007);
                                 # a real drive's watchdog is its vendor's object, set by its sdo:
    max_error_frames: int        # SocketCAN error frames tolerated (0: count only); bus-off is a fault
    rt_priority: int             # SCHED_FIFO priority (0: none)
    rt_cpu: int | None           # CPU to pin the loop to
    rt_lock_memory: bool         # mlockall
    rt_gc_freeze: bool           # gc.freeze and no collection inside trials


@dataclass(frozen=True)
class RigSpec:
    """What a CAN device is handed, and nothing else: its bus and drives, the safety limits, the
    sample period and the torque limit."""
    bus: BusSpec
    safety: SafetySpec
    sample_period: float
    torque_limit: np.ndarray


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

    @property
    def rig(self) -> RigSpec:
        return RigSpec(self.bus, self.safety, self.sample_period, self.torque_limit)


def load_plant(path: str | Path) -> Plant:
    """The plant sections of a configuration (robot, disturbance, trajectory, bus), validated."""
    root = load_yaml(path)
    return Plant(**read_plant(root))


def read_plant(root: Section) -> dict:
    """The Plant's fields from a configuration's root (Experiment adds its own to them)."""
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
    bus = read_bus(root.section("bus", default={}), Path(root.source).parent)
    safety = _read_safety(root.section("safety", default={}))
    return dict(source=root.source, sample_period=sample_period, robot=robot, torque_limit=torque_limit,
                disturbance=disturbance, trajectory=trajectory, substeps=substeps,
                start_at_rest=start_at_rest, rig_model=rig_model, hf_cutoff_hz=hf_cutoff, bus=bus, safety=safety)


# SCHED_FIFO 40 for the loop by default (its other threads and the emulator one below, the log
# writer ten below: loop/realtime.py), under the kernel's threaded interrupts (50), which
# cyclictest's 80 is not: the run must not starve the machine's own I/O. Where the OS does not
# grant it the run says so and goes on.
DEFAULT_PRIORITY = 40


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
        rt_priority=rt.integer("priority", DEFAULT_PRIORITY, minimum=0),
        rt_cpu=rt.integer("cpu", None, minimum=0) if rt.has("cpu") else None,
        rt_lock_memory=rt.boolean("lock_memory", True),
        rt_gc_freeze=rt.boolean("gc_freeze", True),
    )
    for sub in (overrun, stale, soft, rt):
        sub.finish()
    section.finish()
    return spec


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
            harmonics = _harmonics(section, "cos", ...)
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


def _harmonics(section: Section, name: str, default) -> int:
    """H of a (2, H) Fourier coefficient table; a ragged or non-numeric one is refused by name."""
    value = section.raw(name, default)
    try:
        table = np.array(value, dtype=float, ndmin=2)
    except (TypeError, ValueError):
        raise section.error(name, f"must be two rows of numbers of the same length (joint 1, joint 2: one per "
                                  f"harmonic), got {value!r}") from None
    return table.shape[1] if table.ndim == 2 else 0


def _read_disturbance(section: Section) -> Disturbance:
    periodic = section.section("periodic", default={})
    harmonics = _harmonics(periodic, "cos", [[0.0], [0.0]])
    disturbance = Disturbance(periodic.array("cos", (2, harmonics)),
                              periodic.array("sin", (2, harmonics), np.zeros((2, harmonics))),
                              section.number("bound", 0.0, nonnegative=True),
                              section.integer("seed", 0, minimum=0))
    periodic.finish()
    section.finish()
    return disturbance


def _read_link(section: Section) -> Link:
    values = {k: section.number(k, nonnegative=k in ("viscous", "coulomb"),
                                positive=k not in ("viscous", "coulomb")) for k in LINK_KEYS}
    section.finish()
    return Link(**values)


def read_arm(section: Section) -> Arm:
    arm = Arm(_read_link(section.section("link1")), _read_link(section.section("link2")))
    section.finish()
    return arm
