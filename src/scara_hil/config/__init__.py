"""Configuration (YAML) parsed once, at the edge, into typed objects; nothing deeper reads YAML.

    load_plant(path)       the physical side: arm, disturbance, trajectory, bus, safety
    load_experiment(path)  the plant plus the controller, its nominal model and the runs

The names load on first use (PEP 562): `config.names` and `config.yaml_reader` alone do not pull in
the model's compiled kernels that the experiment's checks need.
"""
from importlib import import_module

_HOMES = {
    "experiment": ("ALPHA_MIN", "RIG_DELAY", "Experiment", "RunSpec", "load_experiment"),
    "names": ("CONTROLLERS",),
    "fault_injection": ("FaultSpec", "FaultSpecError"),
    "bus": ("BusSpec", "EmulatorSpec"),
    "plant": ("Disturbance", "Plant", "RigSpec", "SafetySpec", "load_plant"),
    "yaml_reader": ("ConfigError", "Section", "config_files", "load_yaml"),
}
_HOME = {name: module for module, names in _HOMES.items() for name in names}
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f".{_HOME[name]}", __name__), name)


def __dir__() -> list[str]:
    return __all__
