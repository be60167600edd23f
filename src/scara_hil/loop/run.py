"""Trials through a Device, paced by the wall clock: exchange → controller step → next release.

    release k ──► device.exchange(τ_k) ──► controller.step(k, state_k, desired_k) ──► τ_{k+1}

Releases are absolute (k·T after the start), so lateness never accumulates as drift; a cycle
that ends after its successor's release is an overrun, counted per trial.
"""
from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field

import can
import numpy as np
from tqdm import tqdm

from ..analysis.metrics import trial_metrics
from ..control import Controller
from ..can.drive_client import DriveError
from ..device import Device, DeviceFault
from ..experiment import Experiment


@dataclass
class TrialRecord:
    metrics: np.ndarray
    counters: dict
    overruns: int
    stale_cycles: int


@dataclass
class RunResult:
    trials: list[TrialRecord] = field(default_factory=list)
    stopped_by: str | None = None     # the fault or interruption that ended the run early


def run_trials(experiment: Experiment, device: Device, trials: int, *, pace: bool = True,
               progress: bool = False) -> RunResult:
    """Open, arm and run `trials` periods; always disarm and close, whatever happens."""
    m = experiment.samples_per_trial
    period = experiment.sample_period
    table = experiment.trajectory.sampled(period)
    limit = experiment.torque_limit
    controller = Controller(experiment, input_delay=device.input_delay)
    Controller(experiment, input_delay=device.input_delay).step(0, *table[0, :2], *table[0])  # load compiled code
    error, z, torque = np.zeros((m, 2)), np.zeros((m, 2)), np.zeros((m, 2))
    saturated, stale = np.zeros(m, bool), np.zeros(m, bool)
    result = RunResult()
    tau = np.zeros(2)
    bar = tqdm(total=trials, desc=f"run {experiment.controller.kind} ({device.name})", unit="trial",
               disable=not progress, leave=False)
    device.open()
    gc.collect()
    gc.freeze()          # what exists now is never scanned again: collections stay short in the loop
    try:
        device.arm()
        before = device.counters()
        start = time.perf_counter()
        overruns = 0
        for k in range(trials * m):
            j = k % m
            if pace:
                delay = start + k * period - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -period:
                    overruns += 1
            state = device.exchange(tau)
            q_d, qd_d, qdd_d = table[j]
            out = controller.step(k, state.q, state.qd, q_d, qd_d, qdd_d)
            tau = np.clip(out.total, -limit, limit)
            error[j], z[j], torque[j] = q_d - state.q, out.z, tau
            saturated[j], stale[j] = np.any(tau != out.total), state.stale
            if j == m - 1:
                after = device.counters()
                result.trials.append(TrialRecord(trial_metrics(error, z, torque, saturated),
                                                 {key: after[key] - before.get(key, 0) for key in after},
                                                 overruns, int(stale.sum())))
                before, overruns = after, 0
                bar.update()
    except KeyboardInterrupt:
        result.stopped_by = "interrupted (Ctrl-C)"
    except (DeviceFault, DriveError, can.CanError) as exc:    # stop safely, report, let the caller exit
        result.stopped_by = f"{type(exc).__name__}: {exc}"
    finally:
        gc.unfreeze()
        bar.close()
        try:
            device.disarm()
        finally:
            device.close()
    return result
