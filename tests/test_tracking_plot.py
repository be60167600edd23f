"""The figure a control engineer looks at first: reference against measured joint position over
the first and the last trial, in the replay report, drawn from the trial logs themselves."""
from dataclasses import replace

import numpy as np

from scara_hil.analysis import plots
from scara_hil.analysis.drawing import TRACKING_PLOT
from scara_hil.analysis.log_replay import replay, write_report
from scara_hil.app.run import run_and_report
from scara_hil.log import read_trial, trial_files


def test_the_replay_report_plots_the_first_and_last_trials_reference_and_measured_position(paper, tmp_path,
                                                                                          monkeypatch):
    run = tmp_path / "run"
    run_and_report(replace(paper, trials=3), run, rig="direct", pace=False)
    drawn = []
    draw = plots.plot_tracking
    monkeypatch.setattr(plots, "plot_tracking", lambda *args: drawn.append(draw(*args)) or drawn[-1])
    monkeypatch.setattr("os.cpu_count", lambda: 1)        # the report's figures drawn in this process
    write_report(replay(run), tmp_path / "report", "learning")

    assert (tmp_path / "report" / TRACKING_PLOT).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    [figure] = drawn
    files = trial_files(run)
    rows = np.reshape(figure.axes, (-1, 2))
    assert len(rows) == 2                                  # the first trial and the last
    for row, file in zip(rows, (files[0], files[-1])):
        log = read_trial(file)
        reference = log.values("/reference", "q_d").reshape(-1, 2)
        measured = log.values("/joint_state", "q").reshape(-1, 2)
        t = (log.values("/joint_state", "cycle") % log.samples_per_trial) * float(log.metadata["sample_period"])
        assert not np.array_equal(reference, measured)     # two curves, not one drawn twice
        for j, ax in enumerate(row):
            lines = {line.get_label(): line for line in ax.get_lines()}
            np.testing.assert_array_equal(lines["reference q_d"].get_ydata(), np.degrees(reference[:, j]))
            np.testing.assert_array_equal(lines["measured q"].get_ydata(), np.degrees(measured[:, j]))
            np.testing.assert_array_equal(lines["measured q"].get_xdata(), t)
            assert f"trial {log.trial}" in ax.get_title() and ax.get_ylabel() == f"q{j + 1} (deg)"
    assert rows[-1][0].get_xlabel() == "time in trial (s)"
