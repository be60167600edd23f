"""Configuration (YAML) parsed once, at the edge, into typed objects; nothing deeper reads YAML.

    load_plant(path)       the physical side: arm, disturbance, trajectory, bus, safety
    load_experiment(path)  the plant plus the controller, its nominal model and the runs
"""
from .experiment import ALPHA_MIN, CONTROLLERS, RIG_DELAY, Experiment, RunSpec, load_experiment
from .faults import FaultSpec, FaultSpecError
from .bus import BusSpec, EmulatorSpec
from .plant import Disturbance, Plant, SafetySpec, load_plant
from .reader import ConfigError, Section, config_files, load_yaml

__all__ = ["ALPHA_MIN", "CONTROLLERS", "RIG_DELAY", "BusSpec", "ConfigError", "Disturbance", "EmulatorSpec",
           "Experiment", "FaultSpec", "FaultSpecError", "Plant", "RunSpec", "SafetySpec", "Section",
           "config_files", "load_experiment", "load_plant", "load_yaml"]
