"""drivers/*.yaml + its EDS: the joint drive as data, loaded once for host and emulator."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import canopen
import yaml

from .pdo import PdoLayout


@dataclass(frozen=True)
class PdoSpec:
    number: int              # 1..4: RPDO/TPDO n, communication 0x1400/0x1800 + n − 1
    layout: PdoLayout


# What the host writes and reads each cycle, and the CiA 402 names of those objects; a vendor's
# EDS may name them otherwise (`cyclic.roles:` in the description says which is which).
COMMAND_ROLES = ("controlword", "target_torque")
FEEDBACK_ROLES = ("statusword", "position", "velocity", "torque")
CIA402_NAMES = {"controlword": "Controlword", "target_torque": "Target torque", "statusword": "Statusword",
                "position": "Position actual value", "velocity": "Velocity actual value",
                "torque": "Torque actual value"}


@dataclass(frozen=True)
class DriveDescription:
    path: Path
    eds: Path
    mode_of_operation: int
    rpdos: tuple[PdoSpec, ...]
    tpdos: tuple[PdoSpec, ...]
    roles: dict[int, str]            # object index -> role (COMMAND_ROLES, FEEDBACK_ROLES)

    def roles_of(self, layout: PdoLayout) -> tuple[str | None, ...]:
        """The role of each object a PDO maps, in order (None: mapped, but not used here)."""
        return tuple(self.roles.get(o.index) for o in layout.objects)

    @classmethod
    def load(cls, path: str | Path) -> "DriveDescription":
        path = Path(path)
        data = yaml.safe_load(path.read_text())
        eds = path.parent / data["eds"]
        od = canopen.import_od(str(eds))

        def pdos(kind):
            return tuple(PdoSpec(int(p["number"]), PdoLayout.from_names(od, p["objects"]))
                         for p in data["cyclic"][kind])
        names = {**CIA402_NAMES, **data["cyclic"].get("roles", {})}
        roles = {}
        for role, name in names.items():
            if name not in od:
                raise ValueError(f"{path}: cyclic.roles.{role}: no object {name!r} in {eds.name}")
            roles[od[name].index] = role
        description = cls(path, eds, int(data["mode_of_operation"]), pdos("rpdo"), pdos("tpdo"), roles)
        for kind, wanted in (("rpdo", COMMAND_ROLES), ("tpdo", FEEDBACK_ROLES)):
            mapped = {r for spec in getattr(description, kind + "s") for r in description.roles_of(spec.layout)}
            missing = [names[r] for r in wanted if r not in mapped]
            if missing:
                raise ValueError(f"{path}: cyclic.{kind} maps no {', '.join(missing)}")
        return description

    def object_dictionary(self, node_id: int) -> canopen.ObjectDictionary:
        return canopen.import_od(str(self.eds), node_id)


@dataclass(frozen=True)
class Scaling:
    """CiA 402 wire units of one drive, from its 0x6076 and 0x608F."""
    rated_torque_nm: float          # 0x6076 / 1000
    counts_per_rev: float           # 0x608F sub 1 / sub 2

    def torque_to_wire(self, tau_nm: float) -> int:
        """N·m → per mille of rated torque, rounded (INTEGER16 range enforced by the caller)."""
        return int(round(tau_nm * 1000.0 / self.rated_torque_nm))

    def torque_from_wire(self, per_mille: int) -> float:
        return per_mille * self.rated_torque_nm / 1000.0

    def position_to_wire(self, rad: float) -> int:
        return int(round(rad * self.counts_per_rev / (2 * math.pi)))

    def position_from_wire(self, counts: int) -> float:
        return counts * 2 * math.pi / self.counts_per_rev

    velocity_to_wire = position_to_wire      # increments per second
    velocity_from_wire = position_from_wire
