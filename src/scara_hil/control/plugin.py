"""Your own controller in place of the paper's: any class with the Controller's `step`, named in
the configuration as

    controller:
      class: "package.module:Class"     # importable from where scara-hil runs
      params: {gain: 2.0}               # keyword arguments of its constructor

It is built as Class(experiment, input_delay=d, **params): `experiment` is the validated
configuration (trajectory, sample period, nominal model, the paper's gains), `d` the cycles
the rig holds a command back (CAN drives: 1). `run` calls it every cycle through the same
limits, watchdogs and fault path as the paper's controller; `simulate` runs it through the same
loop on the direct rig, with the rig model's delay and quantization (Python speed, not the
compiled engine: sim/through_loop.py). examples/p_type_learning.py is one; so is each of the
classic learning laws (control/ilc.py).
"""
from __future__ import annotations

import importlib
import os
import sys
from typing import Protocol

import numpy as np

from .controller import Controller, TorqueComponents


class StepController(Protocol):
    def step(self, k: int, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
             qdd_des: np.ndarray) -> TorqueComponents:
        """Sample k (k mod samples_per_trial is the slot in the period): the measured q, q̇ (rad,
        rad/s, per joint) and the reference → the torque to command next (N·m, before the
        actuator limits), split as TorqueComponents(tau_fb, tau_ce, tau_o, total, z) for the log."""

    # Optional: learning_state(j) -> (d0_hat: float, theta_hat: (10,), tau_o memory: (2,)) for
    # the log's /learning channel; zeros when the class has none.


def load_class(target: str) -> type:
    """'package.module:Class' → the class (ValueError says what is wrong with it)."""
    module_name, _, name = target.partition(":")
    if not module_name or not name:
        raise ValueError(f"{target!r}: give it as 'package.module:Class'")
    if os.getcwd() not in sys.path:          # "importable from where scara-hil runs", as `python -m` has it
        sys.path.insert(0, os.getcwd())
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import {module_name!r}: {exc}") from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not callable(getattr(cls, "step", None)):
        raise ValueError(f"{module_name} has no class {name!r} with a step() method")
    return cls


class _WithLearningState:
    """A user controller without learning_state: zeros for the log, everything else its own."""

    def __init__(self, inner):
        self.inner, self.step = inner, inner.step

    def learning_state(self, j: int):
        return 0.0, np.zeros(10), np.zeros(2)


def make_controller(experiment, input_delay: int = 0):
    """The configured controller: the paper's, a classic learning law (control/ilc.py), or
    controller.class built with its params."""
    custom = experiment.controller.custom
    if custom is None and not experiment.controller.compiled:
        from .ilc import make_ilc          # scipy's linear algebra: only for these laws
        return make_ilc(experiment, input_delay)
    if custom is None:
        return Controller(experiment, input_delay=input_delay)
    controller = load_class(custom.target)(experiment, input_delay=input_delay, **custom.params)
    return controller if callable(getattr(controller, "learning_state", None)) else _WithLearningState(controller)
