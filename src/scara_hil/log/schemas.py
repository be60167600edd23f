"""The channels of a trial log: JSON messages with a JSON Schema each, so Foxglove can show them.
orjson encodes them (numpy arrays directly, floats in shortest round-trip form, ~7× json's speed).

Where Foxglove has a well-known schema, a channel uses it, so its panels work without set-up:
`/events` is a foxglove.Log (with the event's kind and fields beside), `/joint_states` a
foxglove.JointStates (joint names as in the URDF: the 3D panel moves the arm), `/tf` the links'
frames from forward kinematics as foxglove.FrameTransforms, `/robot_description` the URDF as
std_msgs/String (once per file). The rest keep our own schemas; only they are read back.

The records are NamedTuples, one definition for the loop and the writer; the loop builds them
as plain tuples (cycle_row, timing_row, frame_row) that `unpack` turns into them, and `encode`
turns each into its channels' messages off the cycle. Every record carries the cycle number k
(the sample index since the run's start; trial = k // M + 1) and its wall-clock time in ns.
"""
from __future__ import annotations

import json
import math
from typing import NamedTuple

import numpy as np
import orjson

NUMBER, INTEGER, BOOLEAN, STRING = ({"type": t} for t in ("number", "integer", "boolean", "string"))
PAIR = {"type": "array", "items": NUMBER, "minItems": 2, "maxItems": 2}
VECTOR = {"type": "array", "items": NUMBER}
TIME = {"type": "object", "properties": {"sec": INTEGER, "nsec": INTEGER}}
XYZ = {"type": "object", "properties": {"x": NUMBER, "y": NUMBER, "z": NUMBER}}
QUATERNION = {"type": "object", "properties": {"x": NUMBER, "y": NUMBER, "z": NUMBER, "w": NUMBER}}

# channel topic -> (schema name, properties besides "cycle"): ours, read back by the reader
CHANNELS = {
    "/joint_state": ("scara_hil.JointState", {"q": PAIR, "qd": PAIR, "tau_measured": PAIR, "stale": BOOLEAN}),
    "/reference": ("scara_hil.Reference", {"q_d": PAIR, "qd_d": PAIR, "qdd_d": PAIR}),
    "/error": ("scara_hil.Error", {"e": PAIR, "ed": PAIR, "z": PAIR}),
    "/torque": ("scara_hil.Torque", {"tau_fb": PAIR, "tau_ce": PAIR, "tau_o": PAIR, "total": PAIR,
                                     "command": PAIR, "saturated": BOOLEAN}),
    "/learning": ("scara_hil.Learning", {"d0_hat": NUMBER, "theta_hat": VECTOR, "tau_o_memory": PAIR}),
    "/timing": ("scara_hil.Timing", {"latency_us": NUMBER, "interval_us": NUMBER, "exchange_us": NUMBER,
                                     "control_us": NUMBER, "checks_us": NUMBER, "log_us": NUMBER,
                                     "slack_us": NUMBER, "overrun": BOOLEAN}),
    "/events": ("foxglove.Log", {"timestamp": TIME, "level": {"type": "integer", "minimum": 0, "maximum": 5},
                                 "message": STRING, "name": STRING, "file": STRING, "line": INTEGER,
                                 "kind": STRING, "fields": {"type": "object"}}),
    "/can": ("scara_hil.CanFrame", {"timestamp": NUMBER, "id": INTEGER, "dlc": INTEGER, "data": STRING,
                                    "direction": {"type": "string", "enum": ["rx", "tx"]},
                                    "error_frame": BOOLEAN, "extended": BOOLEAN}),
}
# Foxglove's views of the same cycles (derived, never read back)
VIEWS = {
    "/joint_states": ("foxglove.JointStates", {"timestamp": TIME, "joints": {"type": "array", "items": {
        "type": "object", "properties": {"name": STRING, "position": NUMBER, "velocity": NUMBER, "effort": NUMBER}}}}),
    "/tf": ("foxglove.FrameTransforms", {"transforms": {"type": "array", "items": {
        "type": "object", "properties": {"timestamp": TIME, "parent_frame_id": STRING, "child_frame_id": STRING,
                                         "translation": XYZ, "rotation": QUATERNION}}}}),
    "/robot_description": ("std_msgs/String", {"data": STRING}),
}
CYCLE_CHANNELS = ("/joint_state", "/reference", "/error", "/torque", "/learning")
JOINTS = ("joint1", "joint2")
FRAMES = ("base_link", "link1", "link2", "tool")        # the URDF's links, base to tool
# foxglove.Log levels: INFO 2, WARNING 3, ERROR 4
LOG_LEVELS = {"fault": 4, "emcy": 4, "bus_error": 4, "log_drop": 3, "doctor_overridden": 3}


# Cycles at or below this are the approach's (the loop numbers them −n−1 … −2); −1 is start-up.
APPROACH_CYCLES = -2


class CycleRecord(NamedTuple):
    """One cycle: the state measured, the reference, the controller's parts and the command sent."""
    cycle: int
    t_ns: int
    q: np.ndarray
    qd: np.ndarray
    tau_measured: np.ndarray
    stale: bool
    q_d: np.ndarray
    qd_d: np.ndarray
    qdd_d: np.ndarray
    tau_fb: np.ndarray
    tau_ce: np.ndarray
    tau_o: np.ndarray
    total: np.ndarray
    z: np.ndarray
    command: np.ndarray          # what went to the drives: total after the torque guard
    saturated: bool
    d0_hat: float
    theta_hat: np.ndarray
    tau_o_memory: np.ndarray


class TimingRecord(NamedTuple):
    """One cycle's timing, s: wake-up after release, since the last wake-up, the phases, the slack."""
    cycle: int
    t_ns: int
    latency: float
    interval: float
    phases: tuple[float, float, float, float]    # exchange, control, checks, log
    slack: float
    overrun: bool


class EventRecord(NamedTuple):
    cycle: int
    t_ns: int
    kind: str
    message: str
    fields: dict


class FrameRecord(NamedTuple):
    cycle: int
    t_ns: int
    can_id: int
    data: bytes
    is_rx: bool
    is_error_frame: bool
    is_extended_id: bool


# The records as the loop builds them: plain tuples, each starting with its kind's tag, so that
# the writer thread pickles a batch as it is. A cycle's 14 arrays go as one float64 buffer
# (pickling them one by one cost ~50 µs a cycle, their bytes joined ~2); a NamedTuple pickles
# with its class (a cycle's nine records took ~10 µs, as tuples ~2). Events go as EventRecords.
_CYCLE, _TIMING, _FRAME = 0, 1, 2
_PLAIN_KINDS = {_TIMING: TimingRecord, _FRAME: FrameRecord}
_CYCLE_SCALARS = ("cycle", "t_ns", "stale", "saturated", "d0_hat")
_CYCLE_ARRAYS = tuple(name for name in CycleRecord._fields if name not in _CYCLE_SCALARS)


def cycle_row(cycle: int, t_ns: int, state, desired: np.ndarray, step, command: np.ndarray, saturated: bool,
              learning: tuple) -> tuple:
    """A cycle's record from the loop's parts: the device's JointState, the reference (3, 2:
    q_d, q̇_d, q̈_d), the controller's step, the command sent and (d̂0, θ̂, τ_o memory);
    `unpack` gives it back as a CycleRecord. The loop's own arrays are float64; what comes from
    a controller (perhaps a user's) is made so."""
    d0_hat, theta_hat, tau_o_memory = learning
    floats = np.asarray
    buffer = b"".join(map(np.ndarray.tobytes, (
        state.q, state.qd, state.tau, desired, floats(step.tau_fb, float), floats(step.tau_ce, float),
        floats(step.tau_o, float), floats(step.total, float), floats(step.z, float), command,
        floats(theta_hat, float), floats(tau_o_memory, float))))
    return _CYCLE, cycle, t_ns, state.stale, saturated, float(d0_hat), len(theta_hat), buffer


def timing_row(cycle: int, t_ns: int, latency: float, interval: float, phases: tuple, slack: float,
               overrun: bool) -> tuple:
    """A cycle's TimingRecord (its fields in order), as the loop puts it."""
    return _TIMING, cycle, t_ns, latency, interval, phases, slack, overrun


def frame_row(cycle: int, t_ns: int, can_id: int, data: bytes, is_rx: bool, is_error_frame: bool,
              is_extended_id: bool) -> tuple:
    """A FrameRecord (its fields in order), as the frame tap puts it."""
    return _FRAME, cycle, t_ns, can_id, data, is_rx, is_error_frame, is_extended_id


def unpack(item):
    """A record as the encoder takes it: a row (above) as its NamedTuple, a cycle's arrays as
    lists (orjson writes a list of floats in half the time of a numpy array, and the writer
    process only encodes them); a NamedTuple as it is."""
    if type(item) is not tuple:
        return item
    tag = item[0]
    if tag != _CYCLE:
        return _PLAIN_KINDS[tag](*item[1:])
    cycle, t_ns, stale, saturated, d0_hat, n_theta, buffer = item[1:]
    values = np.frombuffer(buffer).tolist()
    fields, at = {}, 0
    for name in _CYCLE_ARRAYS:
        size = n_theta if name == "theta_hat" else 2
        fields[name] = values[at:at + size]
        at += size
    return CycleRecord(cycle=cycle, t_ns=t_ns, stale=bool(stale), saturated=bool(saturated), d0_hat=d0_hat, **fields)


def schema(topic: str) -> tuple[str, bytes]:
    """(schema name, JSON Schema) of a channel."""
    if topic in VIEWS:
        name, properties = VIEWS[topic]
        return name, json.dumps({"title": name, "type": "object", "properties": properties}).encode()
    name, properties = CHANNELS[topic]
    required = [p for p in properties if p not in ("file", "line")]
    return name, json.dumps({"title": name, "type": "object", "properties": {"cycle": INTEGER, **properties},
                             "required": ["cycle", *required]}).encode()


def robot_description(urdf: str) -> bytes:
    return orjson.dumps({"data": urdf})


class Encoder:
    """Records to messages; the arm's link lengths give the frames of `/tf`."""

    def __init__(self, link_lengths: tuple[float, float] | None = None):
        self.lengths = link_lengths

    def encode(self, record) -> list[tuple[str, int, bytes]]:
        """(topic, log time in ns, JSON bytes) for each message of one record. Its fields are
        numpy arrays (the loop's records) or lists (unpacked in the writer process)."""
        kind, k, t_ns = type(record), record.cycle, record.t_ns
        if kind is FrameRecord:         # the commonest: seven a cycle
            r = record
            messages = (("/can", {"cycle": k, "timestamp": t_ns / 1e9, "id": r.can_id, "dlc": len(r.data),
                                  "data": r.data.hex(), "direction": "rx" if r.is_rx else "tx",
                                  "error_frame": r.is_error_frame, "extended": r.is_extended_id}),)
        elif kind is CycleRecord:
            r = record
            q, qd, q_d, qd_d = r.q, r.qd, r.q_d, r.qd_d
            messages = [
                ("/joint_state", {"cycle": k, "q": q, "qd": qd, "tau_measured": r.tau_measured, "stale": r.stale}),
                ("/reference", {"cycle": k, "q_d": q_d, "qd_d": qd_d, "qdd_d": r.qdd_d}),
                ("/error", {"cycle": k, "e": [q_d[0] - q[0], q_d[1] - q[1]], "ed": [qd_d[0] - qd[0], qd_d[1] - qd[1]],
                            "z": r.z}),
                ("/torque", {"cycle": k, "tau_fb": r.tau_fb, "tau_ce": r.tau_ce, "tau_o": r.tau_o, "total": r.total,
                             "command": r.command, "saturated": r.saturated}),
                ("/learning", {"cycle": k, "d0_hat": r.d0_hat, "theta_hat": r.theta_hat, "tau_o_memory": r.tau_o_memory}),
                ("/joint_states", {"cycle": k, **joint_states(t_ns, q, qd, r.tau_measured)}),
            ]
            if self.lengths is not None:
                messages.append(("/tf", {"cycle": k, **frame_transforms(t_ns, q, self.lengths)}))
        elif kind is TimingRecord:
            exchange, control, checks, log = record.phases
            messages = (("/timing", {"cycle": k, "latency_us": record.latency * 1e6,
                                     "interval_us": record.interval * 1e6, "exchange_us": exchange * 1e6,
                                     "control_us": control * 1e6, "checks_us": checks * 1e6, "log_us": log * 1e6,
                                     "slack_us": record.slack * 1e6, "overrun": record.overrun}),)
        elif kind is EventRecord:
            messages = (("/events", {"cycle": k, "timestamp": _time(t_ns), "level": LOG_LEVELS.get(record.kind, 2),
                                     "message": record.message, "name": "scara-hil", "kind": record.kind,
                                     "fields": record.fields}),)
        else:
            raise ValueError(f"unknown log record {record!r}")
        return [(topic, t_ns, orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)) for topic, body in messages]


encode = Encoder().encode


def joint_states(t_ns: int, q, qd, tau) -> dict:
    """foxglove.JointStates: what the URDF layer of Foxglove's 3D panel moves the arm by."""
    stamp = _time(t_ns)
    return {"timestamp": stamp, "joints": [
        {"name": name, "position": float(q[j]), "velocity": float(qd[j]), "effort": float(tau[j])}
        for j, name in enumerate(JOINTS)]}


def frame_transforms(t_ns: int, q, lengths) -> dict:
    """foxglove.FrameTransforms: each link's frame in its parent's, the URDF's joints at q (planar
    arm, vertical joint axes: a rotation about z after the parent link's length along x)."""
    stamp = _time(t_ns)
    offsets, angles = (0.0, lengths[0], lengths[1]), (float(q[0]), float(q[1]), 0.0)
    return {"transforms": [
        {"timestamp": stamp, "parent_frame_id": parent, "child_frame_id": child,
         "translation": {"x": offset, "y": 0.0, "z": 0.0},
         "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(angle / 2), "w": math.cos(angle / 2)}}
        for parent, child, offset, angle in zip(FRAMES, FRAMES[1:], offsets, angles)]}


def _time(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}
