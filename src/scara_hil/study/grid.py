"""A study's points: every combination of the --grid values, crossed with --samples random
draws of the --sample ranges; each point is a set of dotted configuration keys to override.

Values are YAML, so a key takes what its configuration entry takes:
    controller.beta=0.05,0.1,0.2        a list (top-level commas; [20,10],[40,20] is two values)
    nominal.scale=0.5:1.5:11            11 values evenly from 0.5 to 1.5 (integers if both ends are)
    controller.L=x0.5,x1,x2             the configured value times each factor (numbers or lists)
    --sample nominal.scale=0.8:1.2      uniform in [0.8, 1.2] for each of --samples draws
"""
from __future__ import annotations

import hashlib
import itertools
import json

import numpy as np
import yaml

from ..errors import ScaraHilError


class GridError(ScaraHilError, ValueError):
    """A --grid or --sample that cannot be read: said with the text that was given."""
    headline = "sweep refused: "


def parse_assignment(text: str) -> tuple[str, str]:
    key, sep, values = text.partition("=")
    if not sep or not key.strip() or not values.strip():
        raise GridError(f"{text!r}: expected KEY=VALUES (e.g. controller.beta=0.05,0.1)")
    return key.strip(), values.strip()


def grid_values(key: str, text: str, configured) -> list:
    """The values of one --grid KEY=TEXT; `configured` is the key's value in the file (for ×)."""
    if _is_range(text):
        low, high, count = _range(key, text, 3)
        values = np.round(np.linspace(low, high, int(count)), 12).tolist()     # 0.6, not 0.6000000000000001
        if float(low).is_integer() and float(high).is_integer() and all(float(v).is_integer() for v in values):
            values = [int(v) for v in values]
        return values
    values = [_value(key, item, configured) for item in _split(text)]
    if not values:
        raise GridError(f"{key}: no values")
    return values


def sample_range(key: str, text: str) -> tuple[float, float]:
    low, high = _range(key, text, 2)
    if not low < high:
        raise GridError(f"{key}={text}: the range must have low < high")
    return low, high


def points(grid: dict[str, list], ranges: dict[str, tuple[float, float]], samples: int, seed: int) -> list[dict]:
    """Every grid combination (in the keys' order), each with `samples` draws of the ranges."""
    combos = [dict(zip(grid, values)) for values in itertools.product(*grid.values())] or [{}]
    if not ranges:
        return combos
    rng = np.random.default_rng(seed)
    draws = [{key: float(rng.uniform(low, high)) for key, (low, high) in ranges.items()} for _ in range(samples)]
    return [{**combo, **draw} for combo in combos for draw in draws]


def point_id(overrides: dict) -> str:
    """A point's name, the same in every run of the study: what a resumed sweep skips by."""
    return hashlib.sha1(json.dumps(overrides, sort_keys=True).encode()).hexdigest()[:12]


def _is_range(text: str) -> bool:
    return text.count(":") in (1, 2) and not text.lstrip().startswith(("[", "{", "x"))


def _range(key: str, text: str, parts: int) -> tuple:
    try:
        numbers = [float(part) for part in text.split(":")]
    except ValueError:
        raise GridError(f"{key}={text}: a range is LOW:HIGH{':COUNT' if parts == 3 else ''} of numbers") from None
    if len(numbers) != parts or (parts == 3 and (numbers[2] < 1 or not numbers[2].is_integer())):
        raise GridError(f"{key}={text}: a range is LOW:HIGH{':COUNT' if parts == 3 else ''}"
                        f"{' with a whole COUNT ≥ 1' if parts == 3 else ''}")
    return tuple(numbers)


def _split(text: str) -> list[str]:
    """Top-level comma-separated items: brackets group."""
    items, depth, current = [], 0, ""
    for char in text:
        depth += char in "[{"
        depth -= char in "]}"
        if char == "," and depth == 0:
            items.append(current)
            current = ""
        else:
            current += char
    items.append(current)
    return [item.strip() for item in items if item.strip()]


def _value(key: str, item: str, configured):
    if item.startswith("x"):
        try:
            factor = float(item[1:])
        except ValueError:
            raise GridError(f"{key}: {item!r}: a factor is x followed by a number (x0.5)") from None
        if configured is None:
            raise GridError(f"{key}: {item!r} scales the configured value, and the configuration has none")
        scaled = np.asarray(configured, dtype=float) * factor
        return scaled.tolist() if scaled.ndim else float(scaled)
    try:
        return yaml.safe_load(item)
    except yaml.YAMLError:
        raise GridError(f"{key}: {item!r} is not a YAML value") from None
