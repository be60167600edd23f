"""Trials through a Device on a deadline-monitored clock, every failure ending in the safe state.

    release k ──► device.exchange(τ_k) ──► controller.step(k, state_k, desired_k) ──► τ_{k+1}
              ──► limits, watchdogs, miss policies ──► log (non-blocking) ──► next release

Any fault — overrun or stale policy, drive heartbeat loss, EMCY, soft limit, NaN, Ctrl-C,
SIGTERM, a DeviceFault — becomes a Fault; the one safe sequence (zero torque, quick stop,
drives disabled) then runs in `finally`. The loop knows the rig only as a Device.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from ..analysis.metrics import trial_metrics
from ..analysis.timing import TrialTiming
from ..config import Experiment
from ..control import Controller
from ..device import Device, DeviceFault
from ..log import RunLog
from ..log.schemas import CycleRecord, TimingRecord
from ..safety.faults import Fault
from ..safety.limits import MissPolicy, SoftLimits, TorqueGuard
from ..sim.spectrum import first_hf_bin
from . import realtime
from .clock import ReleaseClock
from .trials import TrialBuffer, TrialFigures, TrialRecord


@dataclass
class RunResult:
    trials: list[TrialRecord] = field(default_factory=list)
    fault: Fault | None = None          # what ended the run early, if anything
    realtime: dict = field(default_factory=dict)
    cycles: int = 0

    @property
    def stopped_by(self) -> str | None:
        return str(self.fault) if self.fault else None


def run_trials(experiment: Experiment, device: Device, trials: int, *, pace: bool = True,
               progress: bool = False, controller: Controller | None = None, log: RunLog | None = None,
               on_trial: Callable[[TrialRecord], None] | None = None) -> RunResult:
    """Open and arm `device`, run `trials` periods of the experiment through it, and always end
    disarmed and closed, whatever happens; a fault ends the run early (RunResult.fault). A
    refused start raises DeviceFault from open(): no drive was enabled, there is nothing to stop.

    pace: hold the sample period (False: as fast as the rig answers, no overrun policy);
    log: every cycle, its timing and the run's events go to the trial logs (never blocking);
    on_trial: gets each finished trial's figures (default: kept in RunResult.trials)."""
    m = experiment.samples_per_trial
    controller = controller or Controller(experiment, input_delay=device.input_delay)
    _warm_up(experiment, device, m)
    result = RunResult()
    events = _EventLog(device, log)
    cycles = _Cycles(experiment, device, controller, pace, log, events)
    with realtime.tuned_process(experiment.safety) as granted:
        result.realtime = granted
        device.open()       # refused (DeviceFault): nothing was enabled, the device closed itself
        figures = TrialFigures(on_trial or result.trials.append, first_hf_bin(experiment.hf_cutoff_hz, m,
                                                                              experiment.sample_period))
        bar = tqdm(total=trials, desc=f"run {experiment.controller.kind} ({device.name})", unit="trial",
                   disable=not progress, leave=False)
        try:
            # the full collection before arming: it holds the GIL (~90 ms idle, more when loaded),
            # and once the drives are enabled their watchdogs count the host heartbeat it delays
            with realtime.collector_frozen(experiment.safety.rt_gc_freeze):
                device.arm()
                events.note("armed", f"{device.name} armed; realtime {granted or 'not asked'}")
                cycles.run(trials, result, figures, bar)
        except Fault as fault:
            result.fault = fault
        except KeyboardInterrupt:
            result.fault = Fault("interrupt", "Ctrl-C")
        except DeviceFault as exc:
            result.fault = Fault(exc.kind, str(exc))
        finally:
            bar.close()
            try:
                device.disarm()
            finally:
                device.close()
                events.closing(result.fault)       # after the safe sequence: nothing may delay it
    figures.close()
    return result


def _warm_up(experiment: Experiment, device: Device, m: int) -> None:
    """Load the compiled code before arming (the controller's trial boundary too, and the trial
    figures' kernel): a cold numba cache would otherwise compile mid-run, holding the GIL."""
    table = experiment.trajectory.sampled(experiment.sample_period)
    warm = Controller(experiment, input_delay=device.input_delay)
    for k in (0, m):
        warm.step(k, *table[0, :2], *table[0])
    records = np.zeros((m, 2))
    trial_metrics(records, records, records, np.zeros(m, bool), records, 1)


class _Cycles:
    """The cycle body and what it needs between cycles: limits, policies, the clock, a trial's
    records."""

    def __init__(self, experiment: Experiment, device: Device, controller: Controller, pace: bool,
                 log: RunLog | None, events: "_EventLog"):
        safety = experiment.safety
        self.experiment, self.device, self.controller, self.pace, self.log, self.events = (
            experiment, device, controller, pace, log, events)
        self.m, self.period = experiment.samples_per_trial, experiment.sample_period
        self.table = experiment.trajectory.sampled(self.period)
        self.guard = TorqueGuard(experiment.torque_limit)
        self.soft = SoftLimits(safety.soft_position, safety.soft_velocity, safety.max_tracking_error)
        self.overruns = MissPolicy("overrun", safety.overrun_consecutive, safety.overrun_max, safety.window)
        self.stale = MissPolicy("stale", safety.stale_consecutive, safety.stale_max, safety.window)
        self.clock = ReleaseClock(self.period, sleeps=pace and not device.paced_by_bus, resyncs=pace)
        self.buffer = TrialBuffer(self.m)

    def run(self, trials: int, result: RunResult, figures: TrialFigures, bar: tqdm) -> None:
        device, controller, table, log, m = self.device, self.controller, self.table, self.log, self.m
        tau = np.zeros(2)
        before = device.counters()
        timing, spare_timing = TrialTiming(m, self.period), TrialTiming(m, self.period)
        start = self.clock.start()
        epoch_ns = time.time_ns() - int(start * 1e9)     # perf_counter → wall clock, for log times
        woke_last = start
        for k in range(trials * m):
            j = k % m
            release = self.clock.wait()
            woke = time.perf_counter()
            if log is not None:
                log.cycle = k
            state = device.exchange(tau)                              # RPDOs ─► SYNC ─► TPDOs
            t_exchange = time.perf_counter()
            desired = table[j]
            out = controller.step(k, state.q, state.qd, *desired)
            tau, saturated = self.guard(out.total)                    # τ_{k+1}, within the limits
            t_control = time.perf_counter()
            error = desired[0] - state.q
            self.buffer.record(j, error, out.z, tau, out.tau_o, saturated, state.stale)
            self._check(state, error)
            t_checks = time.perf_counter()
            t_ns = epoch_ns + int(woke * 1e9)
            if log is not None:
                log.put(CycleRecord(k, t_ns, state.q, state.qd, state.tau, state.stale, *desired, out.tau_fb,
                                    out.tau_ce, out.tau_o, out.total, out.z, tau, saturated,
                                    *controller.learning_state(j)))
                self.events.flush()
            end = time.perf_counter()
            phases = (t_exchange - woke, t_control - t_exchange, t_checks - t_control, end - t_checks)
            slack = release + self.period - end
            missed = timing.record(woke - release, woke - woke_last, phases, slack)
            if log is not None:
                log.end_cycle(TimingRecord(k, t_ns, woke - release, woke - woke_last, phases, slack, missed))
            if self.pace:
                self.overruns.record(missed)
            self.clock.advance(end, missed)
            woke_last = woke
            result.cycles = k + 1
            if j == m - 1:      # hand the trial's records over; figures are computed off the cycle
                after = device.counters()
                counters = {key: after[key] - before.get(key, 0) for key in after}
                counters["rss_kib"] = _rss_kib()
                figures.put(self.buffer.take(), counters, timing)
                before, timing, spare_timing = after, spare_timing, TrialTiming(m, self.period)
                bar.update()
                if self.experiment.safety.rt_gc_freeze:      # in this cycle's slack
                    realtime.collect_garbage()

    def _check(self, state, error: np.ndarray) -> None:
        """Stale policy, soft limits on fresh feedback, the device's watchdogs; each raises Fault."""
        self.stale.record(state.stale)
        if not state.stale:
            self.soft.check(state.q, state.qd, error)
        self.device.check()


class _EventLog:
    """The run's events into its log (if any): the loop's own and what the device reported."""

    def __init__(self, device: Device, log: RunLog | None):
        self.device, self.log, self.seen = device, log, 0

    def note(self, kind: str, message: str, /, **fields) -> None:
        if self.log is not None:
            self.log.event(kind, message, **fields)

    def flush(self) -> None:
        """The device's new events; a writer that failed ends the run."""
        if self.log is not None:
            self._device_events()
            if self.log.error:
                raise Fault("log", self.log.error)

    def closing(self, fault: Fault | None) -> None:
        if self.log is None:
            return
        if fault is not None:
            self.note("fault", str(fault), kind=fault.kind, exit_code=fault.exit_code)
        self._device_events()
        self.note("disarmed", "zero torque, quick stop, drives disabled")

    def _device_events(self) -> None:
        events = self.device.events()
        for event in events[self.seen:]:
            kind = ("emcy" if "emcy" in event else "drive_state" if "state" in event
                    else "bus_error" if "bus_error" in event else "drive")
            self.log.event(kind, event.get("description", ""), **event)
        self.seen = len(events)


def _rss_kib() -> int:
    """Resident set size now (Linux), for the soak's memory-growth figure."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)
