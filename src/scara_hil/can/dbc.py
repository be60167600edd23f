"""The cyclic frames of a rig as a DBC database (cantools), for CAN tools that decode by DBC:
SYNC, every drive's RPDOs and TPDOs, each signal named by joint and role. Without the drives'
units the signals are in wire units (‰ of rated torque, increments); with them (read from the
drives, as doctor does) in joint units: rad, rad/s, N·m."""
from __future__ import annotations

from cantools.database.can import Database, Message, Node, Signal
from cantools.database.conversion import LinearConversion

from ..drive import cob_id
from ..drive.description import Scaling
from ..drive.profile import DriveProfile

HOST = "host"
WIRE_UNITS = {"position": "inc", "velocity": "inc/s", "torque": "permille", "target_torque": "permille"}
JOINT_UNITS = {"position": "rad", "velocity": "rad/s", "torque": "Nm", "target_torque": "Nm"}


def cyclic_database(drives: tuple[DriveProfile, ...], scalings: list[Scaling] | None = None) -> Database:
    messages = [Message(cob_id.SYNC, "SYNC", 0, [], senders=[HOST], comment="CiA 301 SYNC, one per cycle")]
    for d, profile in enumerate(drives):
        node = f"drive_{profile.node_id}"
        scaling = scalings[d] if scalings else None
        for kind, specs in (("rpdo", profile.description.rpdos), ("tpdo", profile.description.tpdos)):
            for spec in specs:
                signals, start = [], 0
                for obj, role in zip(spec.layout.objects, profile.description.roles_of(spec.layout)):
                    name = f"j{profile.joint}_{role or _identifier(obj.name)}"
                    signals.append(Signal(name, start, obj.bits, is_signed=obj.signed,
                                          conversion=_conversion(role, scaling), unit=_unit(role, scaling),
                                          comment=f"0x{obj.index:04X}:{obj.subindex} {obj.name}",
                                          receivers=[node] if kind == "rpdo" else [HOST]))
                    start += obj.bits
                messages.append(Message(cob_id.pdo(kind, spec.number, profile.node_id),
                                        f"{kind.upper()}{spec.number}_node{profile.node_id}", spec.layout.size,
                                        signals, senders=[HOST if kind == "rpdo" else node],
                                        comment=f"joint {profile.joint}, transmission type {spec.transmission}"))
    nodes = [Node(HOST)] + [Node(f"drive_{p.node_id}") for p in drives]
    return Database(messages, nodes)


def _conversion(role: str | None, scaling: Scaling | None) -> LinearConversion | None:
    """Joint units from wire units: value = scale × raw + offset (cantools' linear conversion)."""
    if scaling is None or role not in JOINT_UNITS:
        return None
    rad_per_increment, nm_per_mille = scaling.joint_resolution()
    if role in ("torque", "target_torque"):
        return LinearConversion(scaling.sign * nm_per_mille, 0.0, is_float=False)
    scale = scaling.sign * rad_per_increment
    offset = -scaling.zero_counts * scale if role == "position" else 0.0
    return LinearConversion(scale, offset, is_float=False)


def _unit(role: str | None, scaling: Scaling | None) -> str | None:
    return (JOINT_UNITS if scaling else WIRE_UNITS).get(role)


def _identifier(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name.lower()).strip("_")

