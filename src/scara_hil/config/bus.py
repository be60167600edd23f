"""The CAN side of a configuration: the bus, one drive profile per joint, and the emulator.

Drive profiles follow ros2_canopen's bus.yml: `defaults:` for every joint's drive, then
`joints:` (joint 1, joint 2), each with its node id and whatever differs from the defaults
(mappings merge key by key, lists replace). Everything that can be checked without the drive
is checked here, before anything is opened: objects the EDS lacks, a PDO longer than 8 bytes,
a mapping without what the loop needs, a gear ratio of 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from ..drive.description import DescriptionError, DriveDescription
from ..drive.pdo import lookup
from ..drive.profile import DriveProfile, ObjectRef, SdoWrite, UnitOverrides
from .bundled import bundled_drive
from .fault_injection import FaultSpec, parse_faults
from .yaml_reader import ConfigError, Section, _merged, did_you_mean

DEFAULT_DRIVE = "../drivers/scara_joint_drive.yaml"


@dataclass(frozen=True)
class EmulatorSpec:
    """The emulated drives' side of bus.emulator: what a real drive and its mounting have built in."""
    clock: str                   # sync (each SYNC advances the plant one period) | realtime
    rated_torque: np.ndarray     # N·m per motor (0x6076)
    encoder_counts: tuple[int, int]  # increments per motor revolution (0x608F)
    gear_ratio: np.ndarray       # motor revolutions per joint revolution (0x6091)
    polarity: np.ndarray         # −1: the motor turns against the joint (0x607E)
    zero_offset: np.ndarray      # position actual value at the joint's zero (0x607C), increments
    start_pose: np.ndarray | None    # rad: the arm at rest here (None: where the trajectory starts)
    faults: tuple[FaultSpec, ...]    # to inject (config/fault_injection.py)
    spawn: bool = False          # scara-hil starts firmware-sim as a child process on this bus
    max_torque: tuple[int, int] | None = None   # ‰: 0x6072 as each drive keeps it (None: its EDS's default)
    process_id: int | None = None    # the child running these drives (rig.drives_running sets it)


@dataclass(frozen=True)
class BusSpec:
    """The CAN side of a rig: where the drives are and what they should be."""
    interface: str               # python-can interface: virtual | socketcan | ...
    channel: str
    bitrate: int                 # bit/s, for the bus-load figure and real interfaces
    drives: tuple[DriveProfile, DriveProfile]   # joint 1, joint 2
    heartbeat_ms: int            # drive producer heartbeat (0x1017)
    boot_timeout: float          # s to wait for each drive's boot-up
    feedback_timeout: float      # s to wait for the TPDOs after a SYNC
    sync_source: str             # host: the loop sends SYNC each cycle; kernel: SocketCAN's broadcast manager
    options: dict                # extra keyword arguments for can.Bus (e.g. port of local or udp_multicast)
    emulator: EmulatorSpec       # what firmware_sim plays on this bus when no real drive answers

    @property
    def nodes(self) -> tuple[int, int]:
        return tuple(d.node_id for d in self.drives)


def read_bus(section: Section, base: Path) -> BusSpec:
    spec = BusSpec(
        interface=section.choice("interface", tuple(sorted(can.interfaces.VALID_INTERFACES)), "virtual"),
        channel=section.string("channel", "scara-hil"),
        bitrate=section.integer("bitrate", 1_000_000, minimum=10_000),
        drives=_read_profiles(section, base),
        heartbeat_ms=section.integer("heartbeat_ms", 100, minimum=0),
        boot_timeout=section.number("boot_timeout", 2.0, positive=True),
        feedback_timeout=section.number("feedback_timeout", 0.002, positive=True),
        sync_source=section.choice("sync", ("host", "kernel"), "host"),
        options=_bus_options(section),
        emulator=_read_emulator(section.section("emulator", default={})),
    )
    section.finish()
    _check_emulated_units(spec, section)
    if spec.emulator.spawn and spec.interface == "virtual":
        raise ConfigError(section.source, section.key("emulator.spawn"),
                          "the virtual bus does not cross processes: give the bus an interface two processes "
                          "share (local or udp_multicast on any machine, socketcan on a vcan), or drop spawn to run "
                          "the drives in-process")
    return spec


# What bus.defaults and each of bus.joints may say of a drive (a joint also its node_id).
MAX_TORQUE_POLICIES = ("write", "keep_lower")   # what the host does with the drive's 0x6072
DRIVE_KEYS = ("drive", "eds", "identity", "cyclic", "sdo", "units", "max_torque")


def _read_profiles(section: Section, base: Path) -> tuple[DriveProfile, DriveProfile]:
    defaults = section.raw("defaults", {})
    joints = section.raw("joints", [{"node_id": 1}, {"node_id": 2}])
    if not isinstance(defaults, dict):
        raise section.error("defaults", f"must be a mapping of drive keys ({', '.join(DRIVE_KEYS)})")
    for key in defaults:            # refused here, by its own name (merged, it would be joints[0]'s)
        if key not in DRIVE_KEYS:
            raise section.error(f"defaults.{key}", f"unknown key{did_you_mean(key, DRIVE_KEYS) or ''} "
                                                   f"(a drive's keys here: {', '.join(DRIVE_KEYS)})")
    if not (isinstance(joints, list) and len(joints) == 2 and all(isinstance(j, dict) for j in joints)):
        raise section.error("joints", "must list two mappings, joint 1 then joint 2, each with its node_id")
    profiles = tuple(_read_profile(Section(_merged(defaults, entry), section.source, section.key(f"joints[{i}]")),
                                   i + 1, base) for i, entry in enumerate(joints))
    if profiles[0].node_id == profiles[1].node_id:
        raise section.error("joints", f"both joints have node id {profiles[0].node_id}")
    return profiles


def _read_profile(s: Section, joint: int, base: Path) -> DriveProfile:
    node_id = s.integer("node_id", minimum=1)
    if node_id > 127:
        raise s.error("node_id", f"must be 1..127, got {node_id}")
    drive = _path(s, "drive", base, DEFAULT_DRIVE)
    eds = _path(s, "eds", base, None)
    cyclic = s.raw("cyclic", None)
    if cyclic is not None and not isinstance(cyclic, dict):
        raise s.error("cyclic", "must be a mapping with rpdo and/or tpdo lists (and roles)")
    try:
        description = DriveDescription.load(drive, eds, cyclic)
    except DescriptionError as exc:
        raise ConfigError(s.source, s.key(exc.key), f"node {node_id}: {str(exc).split(': ', 1)[1]}") from None
    except (OSError, ValueError, KeyError) as exc:
        raise s.error("eds" if eds else "drive", f"node {node_id}: cannot read the drive description: {exc}") from None
    identity = s.section("identity", default={})
    profile = DriveProfile(joint, node_id, description,
                           identity.integer("vendor_id", 0x539, minimum=0),
                           identity.integer("product_code", 0x5CA1, minimum=0),
                           _read_sdo(s, description.od, node_id), _read_units(s.section("units", default={}), description.od),
                           s.choice("max_torque", MAX_TORQUE_POLICIES, "write"))
    identity.finish()
    s.finish()
    return profile


def _path(s: Section, name: str, base: Path, default: str | None) -> Path | None:
    value = s.string(name, default) if (s.has(name) or default) else None
    if value is None:
        return None
    path = (base / value).resolve()
    if not path.exists():           # a configuration copied out of configs/: the package's file of that name
        path = bundled_drive(path) or path
    if not path.exists():
        raise s.error(name, f"no such file: {path}")
    return path


def _read_sdo(s: Section, od, node_id: int) -> tuple[SdoWrite, ...]:
    entries = s.raw("sdo", [])
    if not isinstance(entries, list):
        raise s.error("sdo", "must be a list of {index, subindex, value}")
    writes = []
    for i, entry in enumerate(entries):
        e = Section(entry if isinstance(entry, dict) else {}, s.source, s.key(f"sdo[{i}]"))
        write = SdoWrite(e.integer("index", minimum=0), e.integer("subindex", 0, minimum=0), e.integer("value"))
        e.finish()
        ref = f"0x{write.index:04X}:{write.subindex}"
        try:
            obj = lookup(od, ref)
        except KeyError:
            raise e.error("index", f"node {node_id}: no object {ref} in its EDS") from None
        if not obj.writable:
            raise e.error("index", f"node {node_id}: {ref} ({obj.name}) is read-only in its EDS")
        writes.append(write)
    return tuple(writes)


def _read_units(u: Section, od) -> UnitOverrides:
    def optional(name, **checks):
        """A number, or "0xINDEX[:SUB]": the drive's object that holds it (in the EDS)."""
        if not u.has(name):
            return None
        value = u.raw(name)
        if not isinstance(value, str):
            return u.number(name, **checks)
        try:
            obj = lookup(od, value)
        except KeyError:
            raise u.error(name, f"{value!r}: a number, or an object of the drive's EDS as \"0xINDEX:SUB\"") from None
        return ObjectRef(obj.index, obj.subindex)
    polarity = u.integer("polarity") if u.has("polarity") else None
    if polarity not in (None, 1, -1):
        raise u.error("polarity", f"must be 1 or -1, got {polarity}")
    units = UnitOverrides(rated_torque_nm=optional("rated_torque_nm", positive=True),
                          counts_per_rev=optional("counts_per_rev", positive=True),
                          gear_ratio=optional("gear_ratio", positive=True),
                          polarity=polarity,
                          zero_offset=u.integer("zero_offset") if u.has("zero_offset") else None)
    u.finish()
    return units


def _read_emulator(section: Section) -> EmulatorSpec:
    counts = section.array("encoder_counts", (2,), (2**20, 2**20), positive=True)
    polarity = section.array("polarity", (2,), (1, 1))
    if not np.all(np.isin(polarity, (1, -1))):
        raise section.error("polarity", f"must be 1 or -1 per joint, got {polarity.tolist()}")
    zero = section.array("zero_offset", (2,), (0, 0))
    faults = section.raw("faults", [])
    if not isinstance(faults, list):
        raise section.error("faults", "must be a list of mappings, each with a kind")
    spec = EmulatorSpec(clock=section.choice("clock", ("sync", "realtime"), "sync"),
                        rated_torque=section.array("rated_torque", (2,), (100.0, 20.0), positive=True),
                        encoder_counts=(int(counts[0]), int(counts[1])),
                        gear_ratio=section.array("gear_ratio", (2,), (1.0, 1.0), positive=True),
                        polarity=polarity.astype(int), zero_offset=zero.astype(int),
                        start_pose=section.array("start_pose", (2,)) if section.has("start_pose") else None,
                        max_torque=(tuple(int(v) for v in section.array("max_torque", (2,), positive=True))
                                    if section.has("max_torque") else None),
                        faults=parse_faults(faults, section.source),
                        spawn=section.boolean("spawn", False))
    section.finish()
    return spec


# Where the emulated drive reports its mounting; without the object it cannot say it.
_EMULATED_OBJECTS = (("gear_ratio", 0x6091, 1.0), ("polarity", 0x607E, 1), ("zero_offset", 0x607C, 0))


def _check_emulated_units(spec: BusSpec, section: Section) -> None:
    emulator = spec.emulator
    for profile in spec.drives:
        for name, index, neutral in _EMULATED_OBJECTS:
            if getattr(emulator, name)[profile.joint - 1] != neutral and index not in profile.description.od:
                raise ConfigError(section.source, section.key(f"emulator.{name}"),
                                  f"node {profile.node_id}'s EDS has no 0x{index:04X} to report it; "
                                  f"use a drive description whose EDS has it")


def _bus_options(section: Section) -> dict:
    options = section.raw("options", {})
    if not isinstance(options, dict) or not all(
            isinstance(k, str) and isinstance(v, (str, int, float, bool)) for k, v in options.items()):
        raise section.error("options", "must be a mapping of python-can Bus keyword arguments to scalars")
    return dict(options)
