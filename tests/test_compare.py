"""`scara-hil compare`: every controller on the same plant, disturbance and seed, in simulation
and through the drives, and the comparison's figures read from the controllers' own summaries."""
import csv
import json

import numpy as np
import pytest

from scara_hil.cli import main
from scara_hil.config import load_experiment
from scara_hil.device.direct import DirectDevice
from scara_hil.loop.cycles import run_trials
from scara_hil.sim import simulate
from scara_hil.sim.rig_model import rig_model

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("rig", ["can", "direct"])
def test_the_loop_on_the_direct_device_is_the_compiled_engine_for_the_same_rig_model(paper, rig):
    """Two implementations of the rig between controller and plant (the drives' delay and the
    wire's quantization): the engine's compiled one, and the direct device's, which the loop
    runs a classic law or a user's controller through. The paper's controller on both: the same
    trials, to the last bit."""
    from dataclasses import replace
    experiment = replace(paper, trials=3)
    records = []
    run_trials(experiment, DirectDevice(experiment, rig_model(experiment, rig)), 3, pace=False,
               on_trial=records.append)
    np.testing.assert_array_equal(np.array([r.metrics for r in records]), simulate(experiment, rig=rig).metrics)


def test_compare_in_simulation_writes_each_controller_the_table_and_the_figures(tmp_path, capsys):
    out = tmp_path / "cmp"
    kinds = ["pd", "learning", "ilc-pd", "noilc"]
    assert main(["compare", "configs/paper.yaml", "--controllers", ",".join(kinds), "--trials", "3",
                 "--out", str(out), "--no-progress"]) == 0
    summaries = {k: json.loads((out / k / "summary.json").read_text()) for k in kinds}
    assert {k: s["controller"] for k, s in summaries.items()} == {k: k for k in kinds}
    with open(out / "comparison.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["controller"], int(r["trial"])) for r in rows] == [(k, t) for k in kinds for t in (1, 2, 3)]
    for row in rows:        # the table is the controllers' own figures
        trial = summaries[row["controller"]]["trials"][int(row["trial"]) - 1]
        assert float(row["rms_error_rad_j1"]) == trial["rms_error_rad"][0]
        assert float(row["torque_hf_rms_nm_j2"]) == trial["torque_hf_rms_nm"][1]
    headline = json.loads((out / "compare.json").read_text())["controllers"]
    pd_rms = np.array(summaries["pd"]["trials"][-1]["rms_error_rad"])
    for kind in kinds:
        expected = pd_rms / np.array(summaries[kind]["trials"][-1]["rms_error_rad"])
        np.testing.assert_allclose(headline[kind]["improvement_over_pd"]["3"], expected)
    assert headline["learning"]["improvement_over_pd"]["3"][0] > 10      # learning beats PD by trial 3
    for png in ("rms_by_trial.png", "hf_torque_by_trial.png", "error_spectrum.png", "error_last_trial.png"):
        assert (out / png).read_bytes()[:8] == PNG
    assert "| noilc |" in capsys.readouterr().out


def test_compare_through_the_drives_gives_what_simulation_predicts(tmp_path):
    """Over the emulated drives (the virtual bus, the emulator on its sync clock), each
    controller's trials are the simulation's on the CAN rig model: the paper's (compiled there)
    and a classic law (through the loop there too)."""
    kinds = ["learning", "ilc-q"]
    for where, extra in (("bus", ["--rig", "can"]), ("sim", ["--rig-model", "can"])):
        assert main(["compare", "configs/paper.yaml", "--controllers", ",".join(kinds), "--trials", "2",
                     "--out", str(tmp_path / where), "--no-progress", *extra]) == 0
    for kind in kinds:
        bus, sim = (json.loads((tmp_path / where / kind / "summary.json").read_text()) for where in ("bus", "sim"))
        assert bus["rig"].startswith("virtual") or "can" in bus["rig"]
        np.testing.assert_allclose([t["rms_error_rad"] for t in bus["trials"]],
                                   [t["rms_error_rad"] for t in sim["trials"]], rtol=1e-9)
    assert (tmp_path / "bus" / "ilc-q" / "trial_0002.mcap").exists()       # the drives' runs are logged


@pytest.mark.parametrize("controllers, message", [("pd,nonsense", "--controllers"), ("pd,pd", "distinct")])
def test_unknown_or_repeated_controllers_are_one_line(tmp_path, capsys, controllers, message):
    assert main(["compare", "configs/paper.yaml", "--controllers", controllers, "--out", str(tmp_path / "x"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and not (tmp_path / "x" / "pd").exists()


def test_ctrl_c_in_a_simulation_through_the_loop_stops_the_command_not_only_its_run(paper, monkeypatch):
    """The loop turns Ctrl-C into its safe stop; a simulation through it has no run to report,
    so the interrupt is the caller's again: compare or a sweep does not go on to the next one."""
    from dataclasses import replace
    from scara_hil.control.ilc import ArimotoILC
    from scara_hil.sim.through_loop import through_loop
    step = ArimotoILC.step

    def interrupted(self, k, *args):
        if k == 50:
            raise KeyboardInterrupt
        return step(self, k, *args)
    monkeypatch.setattr(ArimotoILC, "step", interrupted)
    with pytest.raises(KeyboardInterrupt):
        through_loop(replace(paper, trials=2).with_controller("ilc-pd"))


def test_an_experiment_may_list_a_classic_law_among_its_runs(write_config, tmp_path, capsys):
    config = write_config({"runs": [{"name": "pd", "controller": "pd"}, {"name": "q", "controller": "ilc-q"}]})
    assert main(["experiment", str(config), "--trials", "2", "--out", str(tmp_path / "exp"), "--no-progress"]) == 0
    report = (tmp_path / "exp" / "report.md").read_text()
    assert "| q | ilc-q |" in report and "q: RMS error at trial 2 is" in report
    assert json.loads((tmp_path / "exp" / "q" / "summary.json").read_text())["controller"] == "ilc-q"


def test_the_error_figure_draws_each_controllers_last_trial_on_its_own_scale(tmp_path, monkeypatch):
    """error_last_trial.png: a row per controller, its q_d − q in degrees over the last trial. The
    curves' RMS is the summary's figure for that trial, and each row has its own scale: PD's
    error is orders of magnitude above the learning's and would flatten it on a shared axis."""
    from scara_hil.analysis import plots
    drawn = []
    draw = plots.plot_errors
    monkeypatch.setattr(plots, "plot_errors", lambda *args: drawn.append(draw(*args)) or drawn[-1])
    monkeypatch.setattr("os.cpu_count", lambda: 1)        # the figures drawn in this process
    out = tmp_path / "cmp"
    assert main(["compare", "configs/paper.yaml", "--controllers", "pd,learning", "--trials", "10",
                 "--out", str(out), "--no-progress"]) == 0
    assert (out / "error_last_trial.png").read_bytes()[:8] == PNG
    [figure] = drawn
    rows = np.reshape(figure.axes, (-1, 2))
    # the summary's RMS is of the error as the encoders measure it, the figure's of the plant's:
    # the two differ by less than one increment
    increment = rig_model(load_experiment("configs/paper.yaml"), "can").position_step
    spans = []
    for row, kind in zip(rows, ("pd", "learning")):
        rms = json.loads((out / kind / "summary.json").read_text())["trials"][-1]["rms_error_rad"]
        for j, ax in enumerate(row):
            [line] = ax.get_lines()
            e = np.radians(line.get_ydata())
            assert abs(np.sqrt(np.mean(e ** 2)) - rms[j]) < increment[j]
            assert ax.get_title().startswith(f"joint {j + 1}, {kind}, trial 10")
            spans.append(np.ptp(ax.get_ylim()))
    pd_spans, learning_spans = np.array(spans[:2]), np.array(spans[2:])
    assert np.all(pd_spans > 20 * learning_spans)           # by trial 10 the learning is 68-583x below PD


def test_a_controller_stopped_in_its_first_trial_is_a_row_of_the_comparison_not_its_end(tmp_path, capsys):
    """A tracking limit that the first trial of a classic law (through the loop, with the loop's
    limits) already crosses: that law's row says what stopped it, and the comparison, its table
    and figures are still made for the others."""
    config = tmp_path / "tight.yaml"
    config.write_text("extends: paper\nsafety:\n  soft_limits:\n    tracking_error: 0.01\n")
    out = tmp_path / "cmp"
    assert main(["compare", str(config), "--controllers", "pd,ilc-q", "--trials", "2", "--out", str(out),
                 "--no-progress"]) == 0
    headline = json.loads((out / "compare.json").read_text())["controllers"]
    assert headline["ilc-q"]["trials"] == 0 and headline["ilc-q"]["stopped_by"].startswith("limit: tracking error")
    assert headline["pd"]["trials"] == 2
    for png in ("rms_by_trial.png", "hf_torque_by_trial.png", "error_spectrum.png", "error_last_trial.png"):
        assert (out / png).read_bytes()[:8] == PNG
    assert "| ilc-q | – |" in capsys.readouterr().out


def test_the_table_shows_an_improvement_below_ten_with_its_digits(paper):
    """× PD: whole numbers from 10×, and below it the digits: 0.4 is a law 2.5× worse than PD."""
    from scara_hil.app.compare import report
    headline = {"pd": {"trials": 10, "stopped_by": None, "rms_error_rad": {10: [0.1, 0.1]},
                       "torque_hf_rms_nm": {10: [0.1, 0.1]}, "improvement_over_pd": {10: [1.0, 1.0]}},
                "x": {"trials": 10, "stopped_by": None, "rms_error_rad": {10: [0.25, 0.0002]},
                      "torque_hf_rms_nm": {10: [0.1, 0.1]}, "improvement_over_pd": {10: [0.4, 583.2]}}}
    assert "| x | 0.25, 0.0002 | 0.4, 583 |" in report(paper, headline, "simulation")


def test_the_conditions_are_those_of_the_rig_the_command_runs_on(tmp_path, capsys):
    """A Q-filter lead that contracts on the direct rig (the file's rig model) and not with the
    CAN drives' one-cycle delay: `compare --rig-model can` refuses it before any controller runs,
    naming the rig, where it used to run PD and then end in a traceback."""
    config = tmp_path / "lead1.yaml"
    config.write_text("extends: paper\nsimulation:\n  rig_model: direct\ncontroller:\n  ilc:\n    lead: 1\n")
    out = tmp_path / "cmp"
    assert main(["compare", str(config), "--controllers", "pd,ilc-q", "--trials", "1", "--out", str(out / "direct"),
                 "--no-progress"]) == 0
    assert main(["compare", str(config), "--controllers", "pd,ilc-q", "--trials", "1", "--rig-model", "can",
                 "--out", str(out / "can"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "controller.ilc" in err and "on the can rig" in err and "Traceback" not in err
    assert not (out / "can").exists()
