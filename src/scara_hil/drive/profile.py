"""One joint's drive as the rig configuration describes it (bus.defaults + bus.joints[i]): node,
EDS and mapping, expected identity, extra SDO writes, and the units the host may not read."""
from __future__ import annotations

from dataclasses import dataclass, field

from .description import DriveDescription


@dataclass(frozen=True)
class SdoWrite:
    """One `sdo:` entry: written at start-up, before anything is enabled, and read back."""
    index: int
    subindex: int
    value: int

    def __str__(self) -> str:
        return f"0x{self.index:04X}:{self.subindex} = {self.value}"


@dataclass(frozen=True)
class ObjectRef:
    """A drive's own object (a manufacturer's, 0x2000-0x5FFF) that holds a unit in place of the
    CiA 402 one, in that object's unit: mN·m for the rated torque, increments per motor
    revolution, motor revolutions per joint revolution."""
    index: int
    subindex: int = 0

    def __str__(self) -> str:
        return f"0x{self.index:04X}:{self.subindex}"


@dataclass(frozen=True)
class UnitOverrides:
    """Joint-side units given in the configuration: a value, or the drive's object that holds
    it (ObjectRef); None: read from the drive's own CiA 402 object (0x6076, 0x608F, 0x6091,
    0x607E, 0x607C), or the CiA 402 default where the EDS has none."""
    rated_torque_nm: float | ObjectRef | None = None
    counts_per_rev: float | ObjectRef | None = None
    gear_ratio: float | ObjectRef | None = None
    polarity: int | None = None          # 1 or −1
    zero_offset: int | None = None       # position actual value (increments) at the joint's zero


@dataclass(frozen=True)
class DriveProfile:
    joint: int                          # 1 or 2
    node_id: int
    description: DriveDescription       # EDS, mode of operation, cyclic mapping and roles
    vendor_id: int                      # expected 0x1018
    product_code: int
    sdo: tuple[SdoWrite, ...] = ()
    units: UnitOverrides = field(default_factory=UnitOverrides)
    # 0x6072: "write" the run's torque_limit, or "keep_lower": a lower limit the drive holds (its
    # own commissioning) is kept, never raised, and the run limits that joint at it too
    max_torque: str = "write"

    def name(self) -> str:
        return f"joint {self.joint} (node {self.node_id})"
