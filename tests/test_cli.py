"""The command line: what a user runs, and what it leaves on disk."""
import json

from scara_hil.cli import main


def test_simulate_writes_summary_and_plots(paper, tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "configs/paper.yaml", "--controller", "learning", "--trials", "3",
                 "--plot-trial", "2", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "learning" and summary["lambda"] == 0.0
    # the fix against chatter, as it ran: the CAN rig model, ε chosen for its delay, the Q-filter
    assert summary["rig_model"] == "can" and 0.1 < summary["boundary_layer"] < 0.11
    assert summary["learning_filter_hz"] == 60.0 and summary["hf_cutoff_hz"] == 20.0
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


def test_rig_example_configuration_is_valid():
    from scara_hil.config import load_experiment
    exp = load_experiment("configs/rig-socketcan.yaml")
    assert (exp.bus.interface, exp.bus.channel, exp.bus.nodes) == ("socketcan", "can0", (1, 2))
