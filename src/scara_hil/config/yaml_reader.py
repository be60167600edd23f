"""Typed, path-aware reading of YAML mappings: every error names the file and the key.

Configuration is validated once at the edge (here); nothing deeper reads dicts. Each
reader method either returns a clean Python/numpy value or raises ConfigError with the dotted
key path, so a user sees `configs/paper.yaml: controller.L: not positive definite`.
"""
from __future__ import annotations

import copy
import difflib
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

from ..errors import ScaraHilError


# libyaml's safe loader where PyYAML has it (~10× faster: a sweep loads a configuration per point)
SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class ConfigError(ScaraHilError, ValueError):
    """A configuration that cannot be run, with the file and key it came from."""
    headline = "configuration refused: "

    def __init__(self, source: str, key: str, message: str):
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")


class ReadConfiguration(NamedTuple):
    """A configuration as read (read_configuration): its name for errors and its mapping, the
    files it extends merged in. It pickles, so a task on another machine builds the experiment
    from it without the files."""
    source: str
    data: dict


def did_you_mean(name, options, cutoff: float = 0.6) -> str:
    """" (did you mean X?)" for the option nearest a misspelt name, or "" when none is near: the
    hint every refusal of a name gives (keys, choices, interfaces, channels)."""
    match = difflib.get_close_matches(str(name), [str(o) for o in options], n=1, cutoff=cutoff)
    return f" (did you mean {match[0]}?)" if match else ""


def read_configuration(path: str | Path) -> ReadConfiguration:
    section = load_yaml(path)
    return ReadConfiguration(section.source, section._data)


def load_yaml(path: str | Path | ReadConfiguration, overrides: dict | None = None) -> "Section":
    """A configuration file, or a bundled one by name ("paper"), or one already read;
    `extends: OTHER.yaml` takes OTHER (relative to this file, or a bundled one by name) as the
    base and overrides it key by key. `overrides` ({"controller.beta": 0.1, ...}) set dotted keys last, as if the file
    said so."""
    if isinstance(path, ReadConfiguration):
        source, data = path.source, copy.deepcopy(path.data)
    else:
        source, data = _read_file(Path(path), 0)
    for dotted, value in (overrides or {}).items():
        data = _merged(data, _nested(dotted, value))
    return Section(data, source, "")


def _read_file(path: Path, depth: int) -> tuple[str, dict]:
    if not path.is_file() and depth == 0:       # a bare name, even beside a folder of that name
        from .bundled import bundled_config, bundled_names
        path = bundled_config(str(path)) or path
        if not path.exists():
            raise ConfigError(str(path), "", f"cannot read: no such file (bundled configurations, by name: "
                                             f"{', '.join(bundled_names())})")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot read: {exc.strerror}") from None
    try:
        data = yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), "", f"not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(str(path), "", "the top level must be a mapping")
    if "extends" in data:
        base = data.pop("extends")
        if not isinstance(base, str):
            raise ConfigError(str(path), "extends", "must name a configuration file")
        if depth > 8:
            raise ConfigError(str(path), "extends", "more than 8 levels (a cycle?)")
        base_path = extended(path, base)
        if not base_path.exists():
            from .bundled import bundled_names
            raise ConfigError(str(path), "extends", f"{base!r}: no such file beside {path.name}, nor a bundled "
                                                    f"configuration ({', '.join(bundled_names())})")
        data = _merged(_anchored(_read_file(base_path, depth + 1)[1], base_path.parent), data)
    return str(path), data


def extended(path: Path, base: str) -> Path:
    """The file `extends: base` in `path` names: relative to path's folder, else a bundled
    configuration by name ("paper", "paper.yaml"): a user's file anywhere can extend the paper."""
    beside = path.parent / base
    if beside.exists():
        return beside
    from .bundled import bundled_config
    return bundled_config(base.removesuffix(".yaml").removesuffix(".yml")) or beside


def _nested(dotted: str, value) -> dict:
    """"a.b.c", v → {"a": {"b": {"c": v}}}"""
    out = value
    for key in reversed(dotted.split(".")):
        out = {key: out}
    return out


def config_files(path: str | Path) -> list[Path]:
    """The file and every file it `extends`, in that order (to keep beside a run's logs)."""
    files = [Path(path)]
    while len(files) < 10:
        try:
            base = (yaml.safe_load(files[-1].read_text()) or {}).get("extends")
        except (OSError, yaml.YAMLError, AttributeError):
            break
        if not isinstance(base, str):
            break
        files.append(extended(files[-1], base))
    return files


# Keys whose values are paths relative to the file that names them ("*": each item of a list).
PATH_KEYS = (("bus", "defaults", "drive"), ("bus", "defaults", "eds"), ("bus", "joints", "*", "drive"),
             ("bus", "joints", "*", "eds"), ("trajectory", "file"))


def _anchored(data: dict, folder: Path) -> dict:
    """A base file's relative paths made absolute, so they keep pointing where the base meant."""
    for keys in PATH_KEYS:
        _anchor(data, keys, folder)
    return data


def _anchor(node, keys: tuple, folder: Path) -> None:
    head, rest = keys[0], keys[1:]
    if head == "*":
        for item in node if isinstance(node, list) else ():
            _anchor(item, rest, folder)
    elif isinstance(node, dict) and head in node:
        if rest:
            _anchor(node[head], rest, folder)
        elif isinstance(node[head], str) and not Path(node[head]).is_absolute():
            node[head] = str((folder / node[head]).resolve())


def _merged(base: dict, override: dict) -> dict:
    """`override` on top of `base`: mappings merge key by key, null removes the base's key (a
    fourier trajectory over a sinusoid's: `amplitude: null`), anything else replaces."""
    out = dict(base)
    for key, value in override.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


class Section:
    """One mapping of the configuration, with the path that leads to it."""

    def __init__(self, data: dict, source: str, prefix: str):
        self._data, self.source, self.prefix = data, source, prefix
        self._used: set[str] = set()
        self._asked: set[str] = set()          # every key a reader asked for: the known ones

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, message: str) -> ConfigError:
        return ConfigError(self.source, self.key(name), message)

    def has(self, name: str) -> bool:
        return name in self._data

    def raw(self, name: str, default=...):
        self._asked.add(name)
        if name not in self._data:
            if default is ...:
                misspelt = self._closest(name)
                if misspelt:        # `betta:` is the problem the user must see, not `beta: missing`
                    raise self.error(misspelt, f"unknown key (did you mean {name}?)")
                raise self.error(name, "missing (required)")
            return default
        self._used.add(name)
        return self._data[name]

    def section(self, name: str, default=...) -> "Section":
        value = self.raw(name, {} if default is not ... else ...)
        if not isinstance(value, dict):
            raise self.error(name, f"must be a mapping, got {type(value).__name__}")
        return Section(value, self.source, self.key(name))

    def number(self, name: str, default=..., *, positive=False, nonnegative=False,
               minimum=None, maximum=None) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        if positive and value <= 0:
            raise self.error(name, f"must be positive, got {value:g}")
        if nonnegative and value < 0:
            raise self.error(name, f"must not be negative, got {value:g}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be at least {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be at most {maximum:g}, got {value:g}")
        return value

    def integer(self, name: str, default=..., *, minimum=None) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {type(value).__name__} {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be at least {minimum}, got {value}")
        return value

    def boolean(self, name: str, default=...) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def choice(self, name: str, options: tuple[str, ...], default=...) -> str:
        value = self.raw(name, default)
        if value not in options:
            raise self.error(name, f"{value!r} is not one of {', '.join(map(str, options))}{did_you_mean(value, options)}")
        return value

    def string(self, name: str, default=...) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {type(value).__name__}")
        return value

    def array(self, name: str, shape: tuple[int, ...], default=..., *, positive=False,
              nonnegative=False) -> np.ndarray:
        value = self.raw(name, default)
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise self.error(name, f"must be numbers of shape {shape}, got {value!r}") from None
        if arr.shape != shape:
            raise self.error(name, f"must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise self.error(name, "must be finite")
        if positive and np.any(arr <= 0):
            raise self.error(name, f"must be positive, got {value!r}")
        if nonnegative and np.any(arr < 0):
            raise self.error(name, f"must not be negative, got {value!r}")
        return arr

    def gain_matrix(self, name: str, n: int, default=...) -> np.ndarray:
        """A symmetric positive definite n×n gain, given as a diagonal (n numbers) or a matrix."""
        value = self.raw(name, default)
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise self.error(name, f"must be {n} numbers or an {n}x{n} matrix, got {value!r}") from None
        if arr.shape == (n,):
            arr = np.diag(arr)
        if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
            raise self.error(name, f"must be {n} diagonal entries or an {n}x{n} matrix")
        if not np.allclose(arr, arr.T):
            raise self.error(name, "must be symmetric")
        smallest = np.linalg.eigvalsh(arr).min()
        if smallest <= 0:
            raise self.error(name, f"must be positive definite (smallest eigenvalue {smallest:g})")
        return arr

    def _closest(self, name: str) -> str | None:
        """The unread key of this mapping that looks most like `name`, if any does."""
        unread = [k for k in self._data if k not in self._used and isinstance(k, str)]
        match = difflib.get_close_matches(name, unread, n=1, cutoff=0.75)
        return match[0] if match else None

    def finish(self) -> None:
        """Refuse keys nobody read: a misspelt key must not be silently ignored."""
        unknown = sorted(set(self._data) - self._used, key=str)
        if unknown:
            known = sorted(self._asked)
            match = difflib.get_close_matches(str(unknown[0]), known, n=1, cutoff=0.6)
            hint = f"did you mean {match[0]}?" if match else (f"known here: {', '.join(known)}" if known else "misspelt?")
            raise self.error(unknown[0], f"unknown key ({hint})")
