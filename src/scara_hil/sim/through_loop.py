"""A controller with no compiled form (a user's class, the classic learning laws) simulated
through the loop itself: the direct device, unpaced, with the rig model the engine would put
between controller and plant (rig_model.py). For the paper's controllers the two give the same
trials bit for bit (tests/test_compare.py), so either stands for the other."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Experiment
from ..errors import Fault
from ..trial.columns import metrics_array
from .rig_model import rig_model


@dataclass
class LoopSimulation:
    metrics: np.ndarray          # (trials, N_METRICS), as the engine's
    errors: list[np.ndarray]     # each trial's e = q_d − q, (M, 2)
    fault: Fault | None          # what stopped it early (a soft limit: the law ran away), if anything
    rig_model: str


def through_loop(experiment: Experiment, rig: str | None = None, *, progress: bool = False) -> LoopSimulation:
    """experiment.trials trials of its controller on the direct device with rig model `rig`
    (default: the configuration's). Ctrl-C, which the loop turns into its safe stop, is the
    caller's again: a simulation has no run to report, and the command stops, not its next run."""
    from ..device.direct import DirectDevice
    from ..loop.cycles import run_trials
    rig = rig or experiment.rig_model
    records = []
    result = run_trials(experiment, DirectDevice(experiment, rig_model(experiment, rig)), experiment.trials,
                        pace=False, progress=progress, on_trial=records.append)
    if result.fault is not None and result.fault.kind in ("interrupt", "sigterm"):
        raise KeyboardInterrupt
    return LoopSimulation(metrics_array([r.metrics.tolist() for r in records]), [r.error for r in records],
                          result.fault, rig)


def metrics_of(experiment: Experiment, rig: str | None = None) -> np.ndarray:
    """The trials' figures of the experiment's controller, by the engine where it is compiled and
    through the loop where not; a run the loop stopped early raises its Fault."""
    if experiment.controller.compiled:
        from .simulator import simulate
        return simulate(experiment, record=False, rig=rig).metrics
    simulation = through_loop(experiment, rig)
    if simulation.fault is not None:
        raise simulation.fault
    return simulation.metrics
