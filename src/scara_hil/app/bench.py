"""`scara-hil bench`: the loop's figures at 400 Hz, the highest rate it sustains over the
virtual bus with the emulator, the controller step's cost and the CAN path's cost."""
from __future__ import annotations

import statistics
import time
from dataclasses import replace

import can
import canopen
import numpy as np

from ..can.cyclic import CyclicExchange
from ..config import Experiment
from ..control import Controller
from ..drive import cob_id
from ..loop.run import run_trials
from ..rig import open_rig


def controller_step_us(experiment: Experiment, calls: int = 4000) -> float:
    """Median cost of one adaptive-controller step through its Python API."""
    exp = experiment.with_controller("adaptive")
    ctrl = Controller(exp, input_delay=1)
    table = exp.trajectory.sampled(exp.sample_period)
    times = []
    for k in range(calls):
        q_d, qd_d, qdd_d = table[k % len(table)]
        start = time.perf_counter()
        ctrl.step(k, q_d + 1e-3, qd_d, q_d, qd_d, qdd_d)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


class _LoopbackDrives(can.BusABC):
    """Swallows the commands and, on SYNC, hands `exchange` its TPDOs at once in the calling
    thread: the host's own cost, without a bus or another thread."""

    def __init__(self):
        super().__init__(channel="loopback")
        self.answer: list[tuple[int, bytes]] = []
        self.deliver = None

    def send(self, msg, timeout=None):
        if msg.arbitration_id == cob_id.SYNC:
            for cob, data in self.answer:
                self.deliver(cob, data, 0.0)

    def _recv_internal(self, timeout):
        time.sleep(timeout or 0.01)
        return None, False


def host_cycle_us(experiment: Experiment, cycles: int = 4000) -> dict:
    """Median host work of one CAN cycle (encode RPDOs + SYNC, decode TPDOs, CiA 402 check,
    controller step), no waiting; and a whole cycle through the emulator for reference."""
    with open_rig(experiment, "can", 1) as (device, _):
        device.open()
        device.arm()
        whole = []
        for _ in range(min(cycles, 2000)):
            start = time.perf_counter()
            device.exchange(np.array([12.0, 1.5]))
            whole.append(time.perf_counter() - start)
        # the same device over drives that answer at once: its exchange path is a public seam
        over_the_bus, loopback = device.exchange_path, _LoopbackDrives()
        device.exchange_path = CyclicExchange(canopen.Network(), loopback, device.drives, experiment.bus.feedback_timeout)
        loopback.deliver = device.exchange_path.on_tpdo
        loopback.answer = [(cob, layout.pack(*([0x27] + [1000] * (len(layout.objects) - 1))))
                           for cob, layout in device.exchange_path.tpdo_layouts()]
        ctrl = Controller(experiment, input_delay=1)
        table = experiment.trajectory.sampled(experiment.sample_period)
        work, tau = [], np.zeros(2)
        for k in range(cycles):
            start = time.perf_counter()
            state = device.exchange(tau)
            tau = ctrl.step(k, state.q, state.qd, *table[k % len(table)]).total
            work.append(time.perf_counter() - start)
        loopback.shutdown()
        device.exchange_path = over_the_bus
        device.disarm()
        device.close()
    return {"host_cycle_us": statistics.median(work) * 1e6,
            "whole_cycle_us": statistics.median(whole) * 1e6,
            "whole_cycle_p99_us": float(np.percentile(whole, 99) * 1e6)}


def paced_run(experiment: Experiment, seconds: int) -> dict:
    """A paced run over the virtual bus: timing tails and overruns of its trials."""
    exp = replace(experiment, trials=seconds)
    with open_rig(exp, "can", seconds) as (device, _):
        result = run_trials(exp, device, seconds)
    lat = [t.timing["latency_us"]["p99"] for t in result.trials]
    return {"latency_p99_us": max(lat) if lat else float("nan"),
            "latency_max_us": max((t.timing["latency_us"]["max"] for t in result.trials), default=float("nan")),
            "overruns": sum(t.overruns for t in result.trials), "cycles": result.cycles,
            "fault": result.stopped_by, "realtime": result.realtime}


def max_rate_hz(experiment: Experiment, rates=(400, 800, 1600, 3200), seconds: int = 2) -> dict:
    """The highest rate whose paced run ends without a fault and with ≤ 1 % overruns."""
    tried, best = {}, 0
    for rate in rates:
        exp = replace(experiment, sample_period=1.0 / rate)
        figures = paced_run(exp, seconds)
        ok = figures["fault"] is None and figures["overruns"] <= 0.01 * figures["cycles"]
        tried[rate] = {"sustained": ok, "overruns": figures["overruns"], "cycles": figures["cycles"],
                       "fault": figures["fault"]}
        if not ok:
            break
        best = rate
    return {"max_rate_hz": best, "rates": tried}


def bench(experiment: Experiment, seconds: int = 5) -> dict:
    period_us = experiment.sample_period * 1e6
    out = {"period_us": period_us, "controller_step_us": controller_step_us(experiment)}
    out.update(host_cycle_us(experiment))
    out.update(paced_run(experiment, seconds))
    out.update(max_rate_hz(experiment))
    out["ratios_to_period"] = {k: out[k] / period_us for k in ("controller_step_us", "host_cycle_us",
                                                               "whole_cycle_us", "latency_p99_us")}
    return out
