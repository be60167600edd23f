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


@dataclass(frozen=True)
class DriveDescription:
    path: Path
    eds: Path
    mode_of_operation: int
    rpdos: tuple[PdoSpec, ...]
    tpdos: tuple[PdoSpec, ...]

    @classmethod
    def load(cls, path: str | Path) -> "DriveDescription":
        path = Path(path)
        data = yaml.safe_load(path.read_text())
        eds = path.parent / data["eds"]
        od = canopen.import_od(str(eds))

        def pdos(kind):
            return tuple(PdoSpec(int(p["number"]), PdoLayout.from_names(od, p["objects"]))
                         for p in data["cyclic"][kind])
        return cls(path, eds, int(data["mode_of_operation"]), pdos("rpdo"), pdos("tpdo"))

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
