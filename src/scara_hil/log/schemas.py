"""The channels of a trial log: JSON messages with a JSON Schema each, so Foxglove can plot them.
orjson encodes them (numpy arrays directly, floats in shortest round-trip form, ~7× json's speed).

The loop hands the writer plain tuples (cheap to build inside a cycle); `encode` turns each
into its channels' messages off the cycle. Every message carries the cycle number k (the
sample index since the run's start; trial = k // M + 1). A tuple's first field is its kind:

    ("cycle", k, t_ns, state, desired row, components, command, saturated, learning)
    ("timing", k, t_ns, latency, interval, phases, slack, overrun)
    ("event", k, t_ns, kind, message, fields)
    ("frame", k, t_ns, arbitration id, data, is_rx, is_error_frame, is_extended_id)
"""
from __future__ import annotations

import json

import orjson

NUMBER, INTEGER, BOOLEAN, STRING = ({"type": t} for t in ("number", "integer", "boolean", "string"))
PAIR = {"type": "array", "items": NUMBER, "minItems": 2, "maxItems": 2}
VECTOR = {"type": "array", "items": NUMBER}

# channel topic -> (schema name, properties besides "cycle")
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
    "/events": ("scara_hil.Event", {"kind": STRING, "message": STRING, "fields": {"type": "object"}}),
    "/can": ("scara_hil.CanFrame", {"timestamp": NUMBER, "id": INTEGER, "dlc": INTEGER, "data": STRING,
                                    "direction": {"type": "string", "enum": ["rx", "tx"]},
                                    "error_frame": BOOLEAN, "extended": BOOLEAN}),
}
CYCLE_CHANNELS = ("/joint_state", "/reference", "/error", "/torque", "/learning")


def schema(topic: str) -> bytes:
    name, properties = CHANNELS[topic]
    return json.dumps({"title": name, "type": "object", "properties": {"cycle": INTEGER, **properties},
                       "required": ["cycle", *properties]}).encode()


def encode(record: tuple) -> list[tuple[str, int, bytes]]:
    """(topic, log time in ns, JSON bytes) for each message of one record."""
    kind, k, t_ns = record[:3]
    if kind == "cycle":
        _, _, _, state, desired, parts, command, saturated, learning = record
        q, qd, tau_measured, stale = state
        q_d, qd_d, qdd_d = desired
        tau_fb, tau_ce, tau_o, total, z = parts
        d0_hat, theta_hat, tau_o_memory = learning
        messages = (
            ("/joint_state", {"q": q, "qd": qd, "tau_measured": tau_measured, "stale": stale}),
            ("/reference", {"q_d": q_d, "qd_d": qd_d, "qdd_d": qdd_d}),
            ("/error", {"e": q_d - q, "ed": qd_d - qd, "z": z}),
            ("/torque", {"tau_fb": tau_fb, "tau_ce": tau_ce, "tau_o": tau_o, "total": total,
                         "command": command, "saturated": saturated}),
            ("/learning", {"d0_hat": d0_hat, "theta_hat": theta_hat, "tau_o_memory": tau_o_memory}),
        )
    elif kind == "timing":
        _, _, _, latency, interval, phases, slack, overrun = record
        exchange, control, checks, log = phases
        messages = (("/timing", {"latency_us": latency * 1e6, "interval_us": interval * 1e6,
                                 "exchange_us": exchange * 1e6, "control_us": control * 1e6,
                                 "checks_us": checks * 1e6, "log_us": log * 1e6,
                                 "slack_us": slack * 1e6, "overrun": overrun}),)
    elif kind == "event":
        _, _, _, event_kind, message, fields = record
        messages = (("/events", {"kind": event_kind, "message": message, "fields": fields}),)
    elif kind == "frame":
        _, _, _, can_id, data, is_rx, is_error, extended = record
        messages = (("/can", {"timestamp": t_ns / 1e9, "id": can_id, "dlc": len(data), "data": data.hex(),
                              "direction": "rx" if is_rx else "tx", "error_frame": is_error,
                              "extended": extended}),)
    else:
        raise ValueError(f"unknown log record kind {kind!r}")
    return [(topic, t_ns, orjson.dumps({"cycle": k, **body}, option=orjson.OPT_SERIALIZE_NUMPY))
            for topic, body in messages]
