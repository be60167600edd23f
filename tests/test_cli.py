"""The command line: what a user runs, and what it leaves on disk."""
import json
import subprocess
import sys

import pytest
import yaml

from scara_hil.cli import main
from scara_hil.config import ConfigError, load_experiment
from tests.conftest import PAPER, ROOT


def test_simulate_writes_summary_and_plots(paper, tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "configs/paper.yaml", "--controller", "learning", "--trials", "3",
                 "--plot-trial", "2", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "learning" and summary["lambda"] == 0.0
    # the fix against chatter, as it ran: the CAN rig model, ε chosen for its delay, the Q-filter
    assert summary["rig_model"] == "can" and 0.1 < summary["boundary_layer"] < 0.11
    assert summary["learning_filter_hz"] == 60.0 and summary["hf_cutoff_hz"] == 20.0
    assert summary["learning_decay"] == {"after_trials": 25, "floor": 0.1}
    assert [t["index"] for t in summary["trials"]] == [1, 2, 3]
    trial = summary["trials"][0]
    assert set(trial) >= {"index", "rms_error_rad", "max_error_rad", "max_abs_z", "peak_torque_nm",
                          "saturated_samples"}
    assert len(trial["rms_error_rad"]) == 2 and isinstance(trial["saturated_samples"], int)
    # learning reduces the error from trial 1 to trial 3
    assert summary["trials"][2]["rms_error_rad"][0] < summary["trials"][0]["rms_error_rad"][0]
    for png in ("trial_001.png", "trial_002.png", "trial_003.png", "rms_by_trial.png", "hf_torque_by_trial.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "summary.json" in capsys.readouterr().out


def test_simulate_lambda_option(tmp_path):
    out = tmp_path / "lam"
    assert main(["simulate", "configs/paper.yaml", "--lambda", "0.02", "--trials", "2", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["lambda"] == 0.02 and abs(summary["alpha"] - 0.9802) < 1e-4


def test_simulate_refuses_lambda_out_of_range(tmp_path, capsys):
    assert main(["simulate", "configs/paper.yaml", "--lambda", "1.0", "--out", str(tmp_path / "x")]) == 2
    assert "controller.lambda" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_experiment_writes_every_run_the_figures_and_a_report(tmp_path):
    out = tmp_path / "paper"
    assert main(["experiment", "configs/paper.yaml", "--trials", "2", "--out", str(out), "--no-progress"]) == 0
    for name in ("pd", "learning", "adaptive", "alpha-0.98", "alpha-0.95"):
        assert json.loads((out / name / "summary.json").read_text())["trials"]
    for png in ("figure4_pd.png", "figure5_learning_trial1.png", "figure6_learning_trial2.png",
                "figure7_lambda.png", "rms_by_trial.png"):
        assert (out / png).stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "× below PD" in report and "envelope" in report
    rows = {line.split(" | ")[0].strip("| "): line for line in report.splitlines() if line.startswith("| ")}
    assert "25/n after trial 25" in rows["learning"] and "constant" in rows["alpha-0.98"]   # off when λ > 0


def test_rig_example_configuration_is_valid():
    from scara_hil.config import load_experiment
    exp = load_experiment("configs/rig-socketcan.yaml")
    assert (exp.bus.interface, exp.bus.channel, exp.bus.nodes) == ("socketcan", "can0", (1, 2))


# -- what a user gets for a mistake --------------------------------------------------------------
def write(tmp_path, text, name="c.yaml"):
    path = tmp_path / name
    path.write_text(f"extends: {PAPER}\n" + text)
    return path


@pytest.mark.parametrize("text, message", [
    ("controller: {betta: 0.6}\n", "controller.betta: unknown key (did you mean beta?)"),
    ("controller: {boundry_layer: auto}\n", "controller.boundry_layer: unknown key (did you mean boundary_layer?)"),
    ("disturbance: {periodic: {cos: [[1.0], [0.2, 0.0]]}}\n",
     "disturbance.periodic.cos: must be two rows of numbers of the same length"),
])
def test_a_mistake_in_a_configuration_is_named_with_its_fix(tmp_path, capsys, text, message):
    assert main(["simulate", str(write(tmp_path, text)), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_misspelt_required_key_is_reported_as_the_misspelling(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    data["controller"]["betta"] = data["controller"].pop("beta")
    data["bus"]["defaults"]["drive"] = str(PAPER.parent.parent / "drivers" / "scara_joint_drive.yaml")
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"controller\.betta: unknown key \(did you mean beta\?\)"):
        load_experiment(path)


def test_an_output_folder_that_cannot_be_written_is_not_a_bus_error(capsys):
    assert main(["simulate", "configs/paper.yaml", "--trials", "1", "--out", "/proc/scara-hil", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "cannot write in /proc/scara-hil" in err and "bus" not in err


def test_a_folder_that_holds_a_run_is_never_overwritten_unless_asked(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["run", "configs/paper.yaml", "--rig", "direct", "--out", str(out), "--no-progress"]
    assert main([*args, "--trials", "2"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert main([*args, "--trials", "1"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before     # nothing lost
    assert main([*args, "--trials", "1", "--overwrite"]) == 0
    assert not (out / "trial_0002.mcap").exists() and len(json.loads((out / "summary.json").read_text())["trials"]) == 1


@pytest.mark.parametrize("command", [["simulate", "configs/paper.yaml", "--trials", "1"],
                                     ["experiment", "configs/paper.yaml", "--trials", "1"]])
def test_every_writing_command_refuses_a_held_folder(tmp_path, capsys, command):
    out = tmp_path / "held"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    assert main([*command, "--out", str(out), "--no-progress"]) == 2
    assert "already holds a run" in capsys.readouterr().err and (out / "summary.json").read_text() == "{}"


def test_a_replay_report_refuses_a_held_folder(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["run", "configs/paper.yaml", "--rig", "direct", "--trials", "1", "--out", str(run), "--no-progress"]) == 0
    report = tmp_path / "report"
    report.mkdir()
    (report / "summary.json").write_text("{}")
    assert main(["replay", str(run), "--report", str(report), "--no-progress"]) == 2
    assert (report / "summary.json").read_text() == "{}"


def test_the_default_folder_when_taken_is_written_beside(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert main(["simulate", str(ROOT / "configs" / "paper.yaml"), "--trials", "1", "--no-progress"]) == 0
    assert (tmp_path / "logs/simulate/learning/summary.json").exists()
    assert (tmp_path / "logs/simulate/learning-2/summary.json").exists()


def test_each_subcommand_help_says_what_it_does(capsys):
    for command in ("simulate", "run", "replay", "doctor", "dbc", "bench", "experiment"):
        with pytest.raises(SystemExit):
            main([command, "-h"])
        page = capsys.readouterr().out
        description = page.split("\n\n")[1]
        assert not description.startswith(("positional", "options")), command
        assert "  config " not in page or "a configuration file" in page


def test_replay_says_how_much_the_error_fell_in_two_digits():
    from scara_hil.analysis.log_replay import _change

    assert _change(0.048, 0.035) == "fell 1.4×" and _change(0.186, 6.87e-5) == "fell 2707×"
    assert _change(0.035, 0.048) == "rose 1.4×"


def test_simulate_wall_time_leaves_out_the_kernels_compilation(monkeypatch, tmp_path):
    """The timed call is not the first: the first one (one trial) compiles or loads the kernels."""
    from scara_hil.app import simulate as app

    calls = []
    real = app.simulate
    monkeypatch.setattr(app, "simulate", lambda exp, trials=None, **kw: calls.append(trials) or real(exp, trials, **kw))
    monkeypatch.setattr(app.time, "perf_counter", lambda: calls.append("clock") or 0.0)
    app.run_one(load_experiment(PAPER), tmp_path, progress=False)
    assert calls[:3] == [1, "clock", None]


def test_plots_return_their_figure_and_leave_the_backend_alone(tmp_path):
    """A notebook gets the Figure to show; nothing switches matplotlib's backend on import."""
    import subprocess
    import sys

    code = ("import matplotlib; before = matplotlib.get_backend(); import scara_hil.analysis.plots; "
            "import sys; sys.exit(0 if matplotlib.get_backend() == before else 1)")
    env = {"MPLBACKEND": "svg", "PATH": "/usr/bin:/bin"}
    assert subprocess.run([sys.executable, "-c", code], env=env).returncode == 0
    from matplotlib.figure import Figure

    from scara_hil.analysis import plots

    summary = {"trials": [{"rms_error_rad": [1e-3, 2e-3]}, {"rms_error_rad": [1e-4, 3e-4]}]}
    fig = plots.plot_rms(tmp_path / "rms.png", {"run": summary})
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert (tmp_path / "rms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_measures_both_rigs_against_the_floor(tmp_path):
    """`bench --json` at one rate, one second each: every key the README's "Timing" quotes, the
    bus load from the frames' worst-case bits (2 × 4-byte RPDOs, SYNC, 4 × 6-byte TPDOs: 705 bits
    a cycle at 1 Mbit/s), and cyclictest's floor where rt-tests is installed (CI installs it).
    The runs are paced on this machine's clock: a loaded machine may stop one on its overrun
    policy, so their figures are checked for what they must be, not for a value."""
    import math
    import shutil
    import statistics

    proc = subprocess.run([sys.executable, "-m", "scara_hil.cli", "bench", "--json", "--seconds", "1",
                           "--rates", "400"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    f = json.loads(proc.stdout)
    assert 0 < f["host_cycle_us"] < f["period_us"]
    phases = f["host_phases"]         # the loop's phases add up to its whole cycle, canopen's path beside it
    parts = [phases[f"{name}_us"] for name in ("wire", "state", "controller", "checks", "log")]
    assert all(p > 0 for p in parts) and phases["canopen_pdo_path_us"] > 0
    assert 0.7 * phases["whole_us"] < sum(parts) < 1.3 * phases["whole_us"]      # medians of parts, not of sums
    assert math.isclose(phases["whole_over_canopen"], phases["whole_us"] / phases["canopen_pdo_path_us"])
    for where in ("in_process", "own_process"):
        run = f[where]["400"]
        assert run["sustained"] == (run["fault"] is None and run["cycles"] == 400 and run["overruns"] == 0), run
        if run["cycles"]:
            assert 0 < run["latency_p50_us"] <= run["latency_p99_us"] <= run["latency_max_us"]
    assert 0 < f["floor"]["400"]["p50_us"] <= f["floor_p99_us"]["400"] <= f["floor"]["400"]["max_us"]
    own = f["latency_p99_us"]["400"]
    assert own == f["own_process"]["400"]["latency_p99_us"] or math.isnan(own)
    assert f["latency_over_floor"]["400"] == pytest.approx(own / f["floor_p99_us"]["400"], nan_ok=True)
    assert f["bus_load"]["400"] == pytest.approx(705 * 400 / 1e6)
    assert f["max_rate_hz"] == (400 if f["own_process"]["400"]["sustained"] else 0)
    pairs = f["log_pairs"]["400"]
    assert len(pairs) == 3 and f["log_overhead_p99"] == pytest.approx(statistics.median(
        p["with"]["latency_p99_us"] / p["without"]["latency_p99_us"] for p in pairs), nan_ok=True)
    if shutil.which("cyclictest"):
        assert 0 < f["floor"]["400"]["cyclictest"]["p99_us"] and f["floor"]["400"]["cyclictest"]["samples"] > 300


def test_an_unpaced_run_on_a_plant_that_keeps_the_wall_clock_is_refused_before_anything_starts(tmp_path, capsys):
    """Unpaced, the reference would run ahead of an arm that moves in wall time and the tracking
    limit would stop the run as if the arm ran away: said up front, no drive process started."""
    status = main(["run", "rig-process", "--no-pacing", "--out", str(tmp_path / "run")])
    assert status == 2
    err = capsys.readouterr().err
    assert "--no-pacing: the emulated drives' plant keeps the wall clock (bus.emulator.clock: realtime" in err
    assert not (tmp_path / "run").exists()


def test_a_simulation_its_limits_stop_says_so_and_exits_as_a_stopped_run(tmp_path, capsys):
    """A classic law simulates through the loop, whose tracking limit stops it as it stops a run:
    the command says after how many whole trials and why, and exits 3, as `run` does; one stopped
    in its first trial has no last trial to quote and still writes its summary."""
    config = tmp_path / "tight.yaml"
    config.write_text("extends: paper\nsafety:\n  soft_limits:\n    tracking_error: 0.01\n")
    assert main(["simulate", str(config), "--controller", "ilc-q", "--trials", "2", "--out", str(tmp_path / "s"),
                 "--no-progress"]) == 3
    err = capsys.readouterr().err
    assert "ilc-q stopped after 0 whole trials: limit: tracking error" in err and "Traceback" not in err
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["trials"] == [] and summary["stopped_by"].startswith("limit:")


@pytest.mark.parametrize("args, says", [
    (["run", "paper", "--trials", "1", "--no-pacing", "--park"], "approach.park"),
    (["drive-info", str(ROOT / "drivers" / "scara_joint_drive.eds"), "--node", "200"], "1..127"),
])
def test_plainly_wrong_input_is_one_line_before_anything_runs(tmp_path, capsys, args, says):
    """Found by trying the README as a new user: each of these was a traceback, or (--park with
    no pose to park at) a safe stop after the drives had started, with a log left behind."""
    assert main([*args, "--no-progress", "--out", str(tmp_path / "out")] if args[0] != "drive-info" else args) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_firmware_sim_refuses_a_period_that_does_not_divide_the_trajectorys(capsys):
    from firmware_sim.cli import main as firmware_sim
    for period in ("-1", "0", "0.003"):
        assert firmware_sim(["configs/paper.yaml", "--period", period]) == 2
        assert "--period refused" in capsys.readouterr().err


def test_dbc_keeps_an_existing_file_unless_asked(tmp_path, capsys):
    out = tmp_path / "new" / "scara.dbc"           # its folder made, as an output folder is
    assert main(["dbc", "paper", "--out", str(out)]) == 0
    out.write_text("earlier")
    assert main(["dbc", "paper", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "earlier"
    assert main(["dbc", "paper", "--out", str(out), "--overwrite"]) == 0 and "BO_ " in out.read_text()


def test_a_command_that_asks_for_more_memory_than_there_is_is_one_line(tmp_path, capsys, monkeypatch):
    """`simulate --trials 100000000` asked numpy for 596 GiB of records: a traceback. Provoked
    here with an allocation no address space holds, so that no kernel's overcommit policy lets
    it through."""
    import numpy as np
    from scara_hil.sim import simulator

    class Numpy:
        def __getattr__(self, name):
            return getattr(np, name)

        @staticmethod
        def zeros(shape, *args, **kwargs):
            if np.prod(shape) > 10**7:      # as the records of 10^8 trials: more than any address space
                return np.zeros((2 ** 58,))
            return np.zeros(shape, *args, **kwargs)
    monkeypatch.setattr(simulator, "np", Numpy())
    assert main(["simulate", "paper", "--trials", "100000", "--no-progress", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "not enough memory for what was asked: Unable to allocate" in err and "Traceback" not in err
