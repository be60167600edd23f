"""drivers/*.yaml + its EDS: the joint drive as data, loaded once for host and emulator."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import canopen
import yaml

from ..errors import ScaraHilError
from .pdo import PdoLayout, lookup

SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)     # libyaml's where PyYAML has it


@dataclass(frozen=True)
class PdoSpec:
    number: int              # 1..4: RPDO/TPDO n, communication 0x1400/0x1800 + n − 1
    layout: PdoLayout
    transmission: int = 1    # 0x1400/0x1800 sub 2: 1 = synchronous, every SYNC


# What the host writes and reads each cycle, and the CiA 402 object of each. A vendor's EDS keeps
# the index and may rename the object (`target_torque`), so a role is found by its index first,
# by CiA 402's name second, or where `cyclic.roles:` names it (an EDS name or "0xINDEX").
COMMAND_ROLES = ("controlword", "target_torque")
FEEDBACK_ROLES = ("statusword", "position", "velocity", "torque")
CIA402_OBJECTS = {"controlword": (0x6040, "Controlword"), "target_torque": (0x6071, "Target torque"),
                  "statusword": (0x6041, "Statusword"), "position": (0x6064, "Position actual value"),
                  "velocity": (0x606C, "Velocity actual value"), "torque": (0x6077, "Torque actual value")}
# Synchronous transmission types (CiA 301): the loop needs feedback after every SYNC.
TPDO_TRANSMISSIONS = (1,)
RPDO_TRANSMISSIONS = tuple(range(0, 241)) + (254, 255)


@dataclass(frozen=True)
class WatchdogObject:
    """The drive's own SYNC/RPDO watchdog, where its vendor keeps it (CiA 402 has no object for
    it): the host writes safety.drive_sync_timeout there at start-up, in the object's unit."""
    index: int
    subindex: int
    seconds_per_unit: float

    def to_wire(self, seconds: float) -> int:
        return int(round(seconds / self.seconds_per_unit))


WATCHDOG_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


class DescriptionError(ScaraHilError, ValueError):
    """A drive description or mapping the loop cannot run on; `key` is where, under cyclic."""

    def __init__(self, key: str, message: str):
        self.key, self.reason = key, message
        super().__init__(f"{key}: {message}")


@dataclass(frozen=True)
class DriveDescription:
    path: Path
    eds: Path
    mode_of_operation: int
    rpdos: tuple[PdoSpec, ...]
    tpdos: tuple[PdoSpec, ...]
    roles: dict[int, str]            # object index -> role (COMMAND_ROLES, FEEDBACK_ROLES)
    od: canopen.ObjectDictionary = field(compare=False, repr=False)   # the EDS, no node id
    watchdog: WatchdogObject | None = None      # `watchdog:` {object, unit}: where the drive's own is kept

    def roles_of(self, layout: PdoLayout) -> tuple[str | None, ...]:
        """The role of each object a PDO maps, in order (None: mapped, but not used here)."""
        return tuple(self.roles.get(o.index) for o in layout.objects)

    @classmethod
    def load(cls, path: str | Path, eds: str | Path | None = None, cyclic: dict | None = None) -> "DriveDescription":
        """drivers/NAME.yaml, optionally with another EDS (a vendor's, or a DCF) and another
        cyclic mapping than the file's: each mapped object must be in the EDS, each PDO fit 8
        bytes, and the mapping carry every role the loop uses (DescriptionError says which)."""
        path = Path(path)
        data = yaml.load(path.read_text(), Loader=SAFE_LOADER)
        eds = Path(eds) if eds is not None else path.parent / data["eds"]
        od = _read_eds(eds)
        cyclic = {**data["cyclic"], **(cyclic or {})}
        roles = find_roles(od, cyclic.get("roles") or {}, eds.name)
        rpdos, tpdos = (_pdos(od, eds, cyclic, kind, roles) for kind in ("rpdo", "tpdo"))
        description = cls(path, eds, int(data["mode_of_operation"]), rpdos, tpdos, roles, od,
                          _watchdog(od, eds.name, data.get("watchdog")))
        for kind, wanted in (("rpdo", COMMAND_ROLES), ("tpdo", FEEDBACK_ROLES)):
            mapped = {r for spec in getattr(description, kind + "s") for r in description.roles_of(spec.layout)}
            missing = [od[index].name for index, r in roles.items() if r in wanted and r not in mapped]
            if missing:
                raise DescriptionError(f"cyclic.{kind}", f"maps no {', '.join(missing)}: the loop "
                                       f"{'writes' if kind == 'rpdo' else 'reads'} it every cycle; add it to a "
                                       f"{kind.upper()}")
        return description

    def object_dictionary(self, node_id: int) -> canopen.ObjectDictionary:
        return import_eds(self.eds, node_id)


def _watchdog(od, eds_name: str, entry) -> WatchdogObject | None:
    """`watchdog: {object: "0x2100", unit: ms}`: the writable object that holds the drive's own
    SYNC/RPDO watchdog, and its unit."""
    if entry is None:
        return None
    if not isinstance(entry, dict) or sorted(entry) != ["object", "unit"]:
        raise DescriptionError("watchdog", "needs object (\"0xINDEX[:SUB]\") and unit (s, ms or us)")
    ref = entry["object"] if isinstance(entry["object"], str) else f"0x{entry['object']:04X}"   # YAML reads 0x2100 as a number
    try:
        obj = lookup(od, ref)
    except KeyError:
        raise DescriptionError("watchdog.object", f"no object {ref} in {eds_name}") from None
    if not obj.writable:
        raise DescriptionError("watchdog.object", f"{ref} ({obj.name}) is read-only in {eds_name}")
    if entry["unit"] not in WATCHDOG_UNITS:
        raise DescriptionError("watchdog.unit", f"{entry['unit']!r}: one of {', '.join(WATCHDOG_UNITS)}")
    return WatchdogObject(obj.index, obj.subindex, WATCHDOG_UNITS[entry["unit"]])


def find_roles(od, named: dict[str, str], eds_name: str) -> dict[int, str]:
    """Object index -> role for every role the loop uses; `named`: role -> EDS name or "0xINDEX"
    (`cyclic.roles:`), else the CiA 402 index, else the CiA 402 name (DescriptionError: none)."""
    roles = {}
    for role, (index, name) in CIA402_OBJECTS.items():
        key = f"cyclic.roles.{role}"
        if role in named:
            try:
                obj = lookup(od, named[role])
            except KeyError:
                raise DescriptionError(key, f"no object {named[role]!r} in {eds_name}") from None
        elif (obj := standard_object(od, role)) is None:
            raise DescriptionError(key, f"no object 0x{index:04X} ({name}) in {eds_name}; name the object that "
                                   f"holds the {role} in this EDS (its ParameterName or \"0xINDEX\")")
        roles[obj.index] = role
    return roles


def standard_object(od, role: str):
    """The object that holds `role` by CiA 402 alone: at its index, else under its name; None."""
    index, name = CIA402_OBJECTS[role]
    return od[index] if index in od else od[name] if name in od else None


def import_eds(path: Path, node_id: int | None = None) -> canopen.ObjectDictionary:
    """An EDS or DCF whatever its file is called (vendors ship `.EDS`, `.dcf`, or no extension,
    and canopen's import_od goes by the extension); an EPF by canopen's own reader."""
    if Path(path).suffix.lower() == ".epf":
        return canopen.import_od(str(path), node_id)
    return canopen.objectdictionary.eds.import_eds(str(path), node_id)


def _read_eds(eds: Path) -> canopen.ObjectDictionary:
    """The file's object dictionary (no node id), parsed once per version of the file: a sweep
    builds two drives per point, and parsing an EDS was most of building a point. Read only."""
    stat = eds.stat()
    return _parsed_eds(str(eds.resolve()), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=32)
def _parsed_eds(path: str, _mtime_ns: int, _size: int) -> canopen.ObjectDictionary:
    try:
        return import_eds(Path(path))
    except Exception as exc:        # canopen's parser raises what it met: configparser's errors, ValueError, KeyError
        raise DescriptionError("eds", f"{Path(path).name} is not a readable EDS or DCF ({type(exc).__name__}: "
                               f"{' '.join(str(exc).split())})") from None


def _pdos(od, eds: Path, cyclic: dict, kind: str, roles: dict[int, str]) -> tuple[PdoSpec, ...]:
    """Each entry's objects by EDS name, "0xINDEX[:SUB]", or role (`target_torque`: whatever
    object holds it in this EDS)."""
    by_role = {role: f"0x{index:04X}" for index, role in roles.items()}
    allowed = TPDO_TRANSMISSIONS if kind == "tpdo" else RPDO_TRANSMISSIONS
    specs = []
    for i, entry in enumerate(cyclic.get(kind) or ()):
        key = f"cyclic.{kind}[{i}]"
        if not isinstance(entry, dict) or "number" not in entry or "objects" not in entry:
            raise DescriptionError(key, "needs number (1..4) and objects (names or 0xINDEX[:SUB])")
        number, transmission = entry["number"], entry.get("transmission", 1)
        if number not in (1, 2, 3, 4) or number in (s.number for s in specs):
            raise DescriptionError(f"{key}.number", f"must be a distinct 1..4, got {number!r}")
        if transmission not in allowed:
            raise DescriptionError(f"{key}.transmission", f"{transmission!r}: a {kind.upper()} here must be "
                                   + ("synchronous every SYNC (1): the loop reads all feedback each cycle"
                                      if kind == "tpdo" else "0..240 (synchronous) or 254/255 (event)"))
        try:
            layout = PdoLayout.from_names(od, [by_role.get(name, name) for name in entry["objects"]])
        except KeyError as exc:
            raise DescriptionError(f"{key}.objects", f"no object {exc.args[0]} in {eds.name} (a role, an EDS "
                                   f"ParameterName, or \"0xINDEX:SUB\")") from None
        except ValueError as exc:
            raise DescriptionError(f"{key}.objects", f"{exc}; split it over two {kind.upper()}s") from None
        specs.append(PdoSpec(number, layout, transmission))
    return tuple(specs)


@dataclass(frozen=True)
class Scaling:
    """Joint-side units of one drive: its CiA 402 wire units (0x6076 rated torque, 0x608F
    encoder), through the gear (0x6091), the mounting sign (0x607E) and the encoder's count at
    the joint's zero (0x607C). The drive reports motor-side values; the host converts both ways."""
    rated_torque_nm: float          # motor: 0x6076 / 1000
    counts_per_rev: float           # motor: 0x608F sub 1 / sub 2
    gear_ratio: float = 1.0         # motor revolutions per joint revolution: 0x6091 sub 1 / sub 2
    sign: int = 1                   # −1: the joint turns against the motor
    zero_counts: int = 0            # position actual value at the joint's zero

    def __post_init__(self):
        for name in ("rated_torque_nm", "counts_per_rev", "gear_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value:g}")
        if self.sign not in (1, -1):
            raise ValueError(f"sign must be 1 or -1, got {self.sign}")

    # computed once: both ends convert six values a cycle (a property cost ~0.4 µs each time)
    @cached_property
    def _counts_per_rad(self) -> float:
        return self.counts_per_rev * self.gear_ratio / (2 * math.pi)

    @cached_property
    def _nm_per_mille(self) -> float:
        return self.rated_torque_nm * self.gear_ratio / 1000.0

    def torque_to_wire(self, tau_nm: float) -> int:
        """Joint N·m → per mille of the motor's rated torque, rounded (INTEGER16 range enforced
        by the caller)."""
        return int(round(self.sign * tau_nm / self._nm_per_mille))

    def torque_from_wire(self, per_mille: int) -> float:
        return self.sign * per_mille * self._nm_per_mille

    def torque_limit_to_wire(self, limit_nm: float) -> int:
        """A joint torque limit as 0x6072 (per mille of rated, unsigned)."""
        return int(round(limit_nm / self._nm_per_mille))

    def position_to_wire(self, rad: float) -> int:
        return self.zero_counts + int(round(self.sign * rad * self._counts_per_rad))

    def position_from_wire(self, counts: int) -> float:
        return self.sign * (counts - self.zero_counts) / self._counts_per_rad

    def velocity_to_wire(self, rad_s: float) -> int:
        """Joint rad/s → motor increments per second."""
        return int(round(self.sign * rad_s * self._counts_per_rad))

    def velocity_from_wire(self, counts_s: int) -> float:
        return self.sign * counts_s / self._counts_per_rad

    def describe(self) -> str:
        rad, nm = self.joint_resolution()
        return (f"rated {self.rated_torque_nm:g} N·m × gear {self.gear_ratio:g} = {nm:.4g} N·m per ‰ at the joint; "
                f"{self.counts_per_rev:g} increments/rev × {self.gear_ratio:g} = {rad:.3g} rad per increment; "
                f"polarity {self.sign:+d}; joint zero at {self.zero_counts} increments")

    def joint_resolution(self) -> tuple[float, float]:
        """(rad per increment, N·m per ‰) at the joint: what the wire quantizes to."""
        return 1.0 / self._counts_per_rad, self._nm_per_mille
