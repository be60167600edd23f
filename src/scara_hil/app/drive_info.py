"""`scara-hil drive-info FILE [--interface I --channel C]`: what the host would use from a drive's
file, offline, and with --interface what the live drive answers.

FILE is a drive description (drivers/NAME.yaml) or a vendor's EDS or DCF alone, which is read
with the project's own drive's cyclic mapping and the CiA 402 names. Said in sections: the
identity the file declares, the object behind each role the loop uses, each unit and where it
would come from at start-up (the drive's object, or a value the profile must give), the modes,
the default mapping the file declares and the cyclic mapping the host would write, and what a
profile must still supply before a run. Live, by SDO through canopen (nothing is written, no
NMT command sent): its identity, each unit's object, its modes and the mapping it holds now.
"""
from __future__ import annotations

from pathlib import Path

import can
import canopen

from ..config.bundled import DRIVERS
from ..drive.cia402 import CST, supported_modes
from ..drive.description import (CIA402_OBJECTS, COMMAND_ROLES, FEEDBACK_ROLES, DescriptionError,
                                 DriveDescription, import_eds, standard_object)
from ..errors import UsageError

PDO_NOT_VALID = 0x80000000    # COB-ID bit 31
# (profile key, object, subindex, what it is): the units DriveClient.read_scaling reads, in its order
UNITS = (("rated_torque_nm", 0x6076, 0, "motor rated torque (mN·m): the wire's torque unit is 0.1 % of it"),
         ("counts_per_rev", 0x608F, 1, "encoder increments per motor revolution (sub 1 / sub 2)"),
         ("gear_ratio", 0x6091, 1, "motor revolutions per joint revolution (sub 1 / sub 2)"),
         ("polarity", 0x607E, 0, "polarity: 0xC0 reverses position and velocity"),
         ("zero_offset", 0x607C, 0, "the position actual value at the joint's zero"))
REQUIRED_UNITS = ("rated_torque_nm", "counts_per_rev")      # no CiA 402 default to fall back on
DEFAULTS = {"gear_ratio": "1", "polarity": "+1", "zero_offset": "0"}


def command(args, drawing) -> int:
    """`scara-hil drive-info`."""
    if (args.interface is None) != (args.channel is None):
        raise UsageError("--interface and --channel go together: the bus the live drive is on")
    if not 1 <= args.node <= 127:
        raise UsageError(f"--node {args.node}: a CANopen node id is 1..127")
    lines = drive_info(args.file, args.node)
    if args.interface is not None:
        lines += ["", *live(args.file, args.node, args.interface, args.channel)]
    print("\n".join(lines))
    return 0


def live(path: Path, node: int, interface: str, channel: str) -> list[str]:
    """What the drive at `node` answers by SDO, read through the file's object dictionary."""
    description, _ = _describe(Path(path))
    od = import_eds(description.eds if description is not None else Path(path), node)
    network = canopen.Network()
    try:
        network.connect(interface=interface, channel=channel)
    except (can.CanError, OSError, ValueError) as exc:
        raise UsageError(f"cannot open {interface}:{channel}: {exc}") from None
    try:
        remote = network.add_node(node, od)
        try:
            read = _reader(remote)
            identity = [read(0x1018, sub) for sub in (1, 2, 3, 4)]
        except canopen.SdoCommunicationError as exc:
            return [f"live: no answer from node {node} on {interface}:{channel} ({exc})"]
        lines = [f"live (node {node} on {interface}:{channel}, by SDO):",
                 "  identity 0x1018: vendor {}, product {}, revision {}, serial {}".format(*map(_hex, identity))]
        for key, index, sub, _ in UNITS:
            if index in od:
                subs = (1, 2) if index in (0x608F, 0x6091) else (sub,)
                lines.append(f"  {key:16s} 0x{index:04X}: {' / '.join(str(read(index, s)) for s in subs)}")
        if 0x6502 in od:
            supported = read(0x6502)
            modes = list(supported_modes(supported))
            lines.append(f"  0x6502 supported modes {_hex(supported)}: {modes or 'none'}; "
                         f"{'CST supported' if CST in modes else 'no CST'}")
        if 0x6061 in od:
            lines.append(f"  0x6061 mode now: {read(0x6061)}")
        lines.append("  mapping it holds now:")
        for kind, comm, mapping in (("RPDO", 0x1400, 0x1600), ("TPDO", 0x1800, 0x1A00)):
            for n in range(4):
                if comm + n in od and mapping + n in od:
                    cob, count = read(comm + n, 1), read(mapping + n, 0)
                    words = [read(mapping + n, s) for s in range(1, count + 1)] if isinstance(count, int) else []
                    names = [_mapped_name(od, w) for w in words if isinstance(w, int)]
                    disabled = isinstance(cob, int) and cob & PDO_NOT_VALID
                    lines.append(f"    {kind}{n + 1}: COB-ID {_hex(cob)}{' (disabled)' if disabled else ''}, "
                                 f"transmission {read(comm + n, 2)}: {', '.join(names) or 'nothing mapped'}")
        return lines
    finally:
        network.disconnect()


def _reader(remote):
    """read(index, sub): the value, or what the drive answered instead (an SDO abort's text)."""
    def read(index: int, sub: int = 0):
        entry = remote.sdo[index] if isinstance(remote.object_dictionary[index], canopen.objectdictionary.ODVariable) \
            else remote.sdo[index][sub]
        try:
            return entry.raw
        except canopen.SdoAbortedError as exc:
            return f"refused ({exc})"
    return read


def _hex(value) -> str:
    return f"0x{value:X}" if isinstance(value, int) else str(value)


def drive_info(path: Path, node: int = 1) -> list[str]:
    """The report's lines for a description (.yaml) or an EDS/DCF."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{path}: no such file")
    description, problem = _describe(path)
    eds = description.eds if description is not None else path
    od = import_eds(eds, node)          # _describe parsed it already: it reads
    missing = [problem] if problem else []
    lines = [f"{eds}" + (f" (described by {path.name})" if description is not None and eds != path else ""),
             *_identity(od), "", "roles (what the loop writes and reads each cycle):"]
    lines += _roles(od, description)
    lines += ["", "units (read from the drive at start-up unless its profile's units: gives them):"]
    unit_lines, unit_missing = _units(od)
    lines += unit_lines
    missing += unit_missing
    lines += ["", "modes:", *_modes(od, description)]
    lines += ["", "default mapping (the file's):", *_default_mapping(od)]
    lines += ["", "cyclic mapping the host writes at start-up:"]
    lines += _cyclic(description) if description is not None else ["  none: the file cannot carry the loop's mapping"]
    lines += ["", "a profile must still supply:", *([f"  - {m}" for m in missing] or ["  nothing"])]
    return lines


def _describe(path: Path) -> tuple[DriveDescription | None, str | None]:
    """The description the host would build, and what stops it (None: nothing)."""
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            return DriveDescription.load(path), None
        return DriveDescription.load(DRIVERS / "scara_joint_drive.yaml", eds=path), None
    except DescriptionError as exc:
        if exc.key == "eds":
            raise UsageError(exc.reason) from None
        return None, f"{exc} (in the profile's cyclic:)"
    except KeyError as exc:
        return None, f"the description has no {exc.args[0]!r} key"


def _identity(od) -> list[str]:
    info = od.device_information

    def number(value):
        return "not given" if value is None else f"0x{value:X}"
    return [f"  vendor {info.vendor_name or '?'} ({number(info.vendor_number)}), product "
            f"{info.product_name or '?'} ({number(info.product_number)}), revision {number(info.revision_number)}",
            "  the rig checks 0x1018 against the profile's identity, if it gives one"]


def _roles(od, description: DriveDescription | None) -> list[str]:
    if description is not None:
        by_role = {role: index for index, role in description.roles.items()}
    else:
        by_role = {role: obj.index for role in CIA402_OBJECTS if (obj := standard_object(od, role)) is not None}
    lines = []
    for role in (*COMMAND_ROLES, *FEEDBACK_ROLES):
        index = by_role.get(role)
        if index is None:
            cia_index, name = CIA402_OBJECTS[role]
            lines.append(f"  {role:14s} not found: no 0x{cia_index:04X}, no object named {name!r}")
            continue
        obj = od[index]
        lines.append(f"  {role:14s} 0x{index:04X} {obj.name!r}, {_type(obj)}, {obj.access_type}")
    return lines


def _units(od) -> tuple[list[str], list[str]]:
    lines, missing = [], []
    for key, index, sub, what in UNITS:
        if index not in od:
            if key in REQUIRED_UNITS:
                lines.append(f"  {key:16s} 0x{index:04X} not in the file: the profile must give units.{key} "
                             f"(a value, or the drive's object that holds it, as \"0xINDEX:SUB\")")
                missing.append(f"units.{key} ({what}): the file has no 0x{index:04X}")
            else:
                lines.append(f"  {key:16s} 0x{index:04X} not in the file: CiA 402's default, {DEFAULTS[key]}")
            continue
        obj = _entry(od, index, sub)
        default = "no default" if obj is None or obj.default is None else f"the file's default {obj.default}"
        lines.append(f"  {key:16s} 0x{index:04X}:{sub} read from the drive ({default}); {what}")
    return lines, missing


def _modes(od, description: DriveDescription | None) -> list[str]:
    wanted = description.mode_of_operation if description is not None else CST
    lines = [f"  the host writes 0x6060 = {wanted} ({'cyclic synchronous torque' if wanted == CST else 'the description’s mode'})"]
    supported = od[0x6502] if 0x6502 in od else None
    if supported is None:
        lines.append("  0x6502 (supported modes) not in the file: CST support unknown until the drive answers "
                     "0x6060 (doctor writes it and reads 0x6061 back)")
    elif supported.default is None:
        lines.append("  0x6502 has no default: read from the drive at start-up")
    else:
        modes = list(supported_modes(supported.default))
        verdict = "CST declared" if CST in modes else "CST NOT declared: the drive may refuse 0x6060 = 10"
        lines.append(f"  0x6502 default 0x{supported.default:X}: modes {modes or 'none'}; {verdict}")
    return lines


def _default_mapping(od) -> list[str]:
    lines = []
    for kind, comm, mapping in (("RPDO", 0x1400, 0x1600), ("TPDO", 0x1800, 0x1A00)):
        for n in range(4):
            if comm + n not in od or mapping + n not in od:
                continue
            cob = _default(od, comm + n, 1)
            transmission = _default(od, comm + n, 2)
            count = _default(od, mapping + n, 0) or 0
            names = []
            for sub in range(1, count + 1):
                word = _default(od, mapping + n, sub)
                names.append(_mapped_name(od, word) if word else "(no default)")
            state = ("no COB-ID default" if cob is None else
                     f"COB-ID 0x{cob & 0x7FF:03X}{' (disabled)' if cob & PDO_NOT_VALID else ''}")
            lines.append(f"  {kind}{n + 1}: {state}, transmission {transmission if transmission is not None else '?'}"
                         f"{' (event)' if transmission in (254, 255) else ''}: {', '.join(names) or 'nothing mapped'}")
    return lines or ["  no PDO parameters in the file"]


def _cyclic(description: DriveDescription) -> list[str]:
    lines = []
    for kind, specs in (("RPDO", description.rpdos), ("TPDO", description.tpdos)):
        for spec in specs:
            objects = ", ".join(f"{o.name} 0x{o.index:04X} ({o.bits} bit)" for o in spec.layout.objects)
            lines.append(f"  {kind}{spec.number}, transmission {spec.transmission}, {spec.layout.size} bytes: {objects}")
    return lines


def _mapped_name(od, word: int) -> str:
    index, sub = word >> 16, (word >> 8) & 0xFF
    obj = _entry(od, index, sub)
    return f"0x{index:04X}:{sub} (not in the file)" if obj is None else f"{obj.name} 0x{index:04X}"


def _entry(od, index: int, sub: int):
    if index not in od:
        return None
    obj = od[index]
    if isinstance(obj, canopen.objectdictionary.ODVariable):
        return obj
    return obj[sub] if sub in obj else None


def _default(od, index: int, sub: int):
    obj = _entry(od, index, sub)
    return None if obj is None else obj.default


def _type(obj) -> str:
    if not isinstance(obj, canopen.objectdictionary.ODVariable):
        return "a record"
    return {0x2: "INTEGER8", 0x3: "INTEGER16", 0x4: "INTEGER32", 0x5: "UNSIGNED8", 0x6: "UNSIGNED16",
            0x7: "UNSIGNED32"}.get(obj.data_type, f"type 0x{obj.data_type:X}")
