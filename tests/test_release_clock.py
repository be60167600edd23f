"""The loop's clock: cycle k stands for the rig's time k·T, so an arm that moves on the wall
clock stays in step with the loop's sample index, and with it the learned memories with the
disturbance, whatever overruns come."""
import time
from dataclasses import replace

import numpy as np

from scara_hil.device.direct import DirectDevice
from scara_hil.loop.cycles import run_trials

STALLS = (100, 200)         # exchanges that take 2.6 periods: an overrun, provoked


class StallingDevice(DirectDevice):
    """The direct plant, stalling on STALLS; notes at each exchange how many periods of wall
    time have passed since the first one, against the exchanges made: the index's lag."""

    def __init__(self, plant):
        super().__init__(plant)
        self.lags: list[float] = []

    def exchange(self, tau):
        i = len(self.lags)
        if i in STALLS:
            time.sleep(2.6 * self.plant.sample_period)
        now = time.perf_counter()
        if i == 0:
            self.first = now
        self.lags.append((now - self.first) / self.plant.sample_period - i)
        return super().exchange(tau)


def test_an_overrun_is_caught_up_so_the_index_keeps_the_wall_clocks_time(paper):
    exp = replace(paper.with_plant(safety=replace(paper.safety, overrun_consecutive=0, overrun_max=0)), trials=1)
    device = StallingDevice(exp)
    result = run_trials(exp, device, 1)
    assert result.fault is None and result.cycles == exp.samples_per_trial
    lags = np.array(device.lags)
    assert lags[STALLS[0] + 1] > 1.5                      # the cycle after a stall runs late, at once
    # Caught up within a few cycles: a loop that skipped the covered releases would lag ≥ 2
    # periods for good after the first stall, ≥ 4 after the second.
    assert np.median(lags[STALLS[0] + 20:STALLS[1]]) < 0.5
    assert np.median(lags[STALLS[1] + 20:]) < 0.5
    assert result.trials[0].timing["overruns"] >= len(STALLS)


def test_an_unpaced_run_times_each_cycle_from_when_it_was_ready(paper):
    """Unpaced, the loop runs ahead of the rig's time: measured against the grid k·T its
    wake-ups came ever earlier (−97 s by trial 200 of a 200-trial run) and its slack grew
    without bound. Each release is the cycle's own start instead: no latency to speak of, and
    slack is what the period would leave after the cycle's work."""
    exp = replace(paper, trials=3)
    result = run_trials(exp, DirectDevice(exp), 3, pace=False)
    assert result.fault is None
    for trial in result.trials:
        timing = trial.timing
        assert 0 <= timing["latency_us"]["min"] and timing["latency_us"]["max"] < 1e6 * exp.sample_period
        work = np.array([timing["work_us"]["p50"], timing["work_us"]["max"]])
        slack = np.array([timing["slack_us"]["p50"], timing["slack_us"]["min"]])
        assert np.all(slack <= 1e6 * exp.sample_period) and np.all(slack + work <= 1e6 * exp.sample_period + 1)
