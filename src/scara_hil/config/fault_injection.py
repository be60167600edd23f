"""The emulator's fault specs, parsed and checked like the rest of the configuration.

Each fault has a kind and a window in SYNCs ([at, until), until open-ended by default):
    drop     frames the emulator sends (ids, or all), with probability `rate`
    delay    the same, sent `delay_ms` later
    corrupt  the same, truncated to one byte (a length error the host must catch)
    silence  the drives stop answering: nothing sent, heartbeats stopped
    bus_off  a drive (`node`, default all) loses the bus: it neither sends nor hears
    drive_fault   `node` raises EMCY `code` (default 0x2310 over-current) and goes to FAULT
    encoder_glitch  `joint` reports `counts` extra increments
    stuck_joint     `joint` jams: its velocity is zero and its position frozen
"""
from __future__ import annotations

from dataclasses import dataclass

from .yaml_reader import ConfigError
from ..errors import ScaraHilError

KINDS = ("drop", "delay", "corrupt", "silence", "bus_off", "drive_fault", "encoder_glitch", "stuck_joint")
_KEYS = {"kind", "ids", "rate", "at", "until", "delay_ms", "node", "code", "joint", "counts", "seed"}


class FaultSpecError(ScaraHilError, ValueError):
    """A `faults:` entry the emulator cannot inject."""


@dataclass(frozen=True)
class FaultSpec:
    kind: str
    at: int = 0
    until: int | None = None
    ids: tuple[int, ...] | None = None
    rate: float = 1.0
    delay_ms: float = 10.0
    node: int | None = None
    code: int = 0x2310
    joint: int = 1
    counts: int = 100_000
    seed: int = 0

    def active(self, sync: int) -> bool:
        return sync >= self.at and (self.until is None or sync < self.until)

    @classmethod
    def from_dict(cls, item: dict) -> "FaultSpec":
        if not isinstance(item, dict) or item.get("kind") not in KINDS:
            raise FaultSpecError(f"a fault needs kind: one of {', '.join(KINDS)}; got {item!r}")
        unknown = set(item) - _KEYS
        if unknown:
            raise FaultSpecError(f"fault {item['kind']}: unknown key {sorted(unknown)[0]!r}")
        values = dict(item)
        if "ids" in values:
            values["ids"] = tuple(int(i) for i in values["ids"])
        if not 0.0 <= float(values.get("rate", 1.0)) <= 1.0:
            raise FaultSpecError(f"fault {item['kind']}: rate must be within 0..1")
        if values.get("joint", 1) not in (1, 2):
            raise FaultSpecError(f"fault {item['kind']}: joint must be 1 or 2")
        return cls(**values)

    @classmethod
    def parse(cls, text: str) -> "FaultSpec":
        """CLI form: KIND[:key=value,...], ids separated by '/': drop:ids=0x182/0x282,rate=0.5,at=100"""
        kind, _, rest = text.partition(":")
        item: dict = {"kind": kind}
        for pair in filter(None, rest.split(",")):
            key, _, value = pair.partition("=")
            if key == "ids":
                item[key] = [int(v, 0) for v in value.split("/")]
            elif key in ("rate", "delay_ms"):
                item[key] = float(value)
            else:
                item[key] = int(value, 0)
        return cls.from_dict(item)


def parse_faults(items, source: str) -> tuple[FaultSpec, ...]:
    """bus.emulator.faults of a configuration, each refused with its position when malformed."""
    out = []
    for i, item in enumerate(items):
        try:
            out.append(FaultSpec.from_dict(item))
        except (FaultSpecError, TypeError, ValueError) as exc:
            raise ConfigError(source, f"bus.emulator.faults[{i}]", str(exc)) from None
    return tuple(out)
