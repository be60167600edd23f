"""scara-hil sweep: the points a grid means, each point's figures as simulate computes them,
failures recorded without ending the study, a killed study resumed without redoing a point,
and the same table from a real local Ray cluster as from the local cores."""
import csv
import json
import os
import pickle
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scara_hil.analysis.drawing import Drawing

from scara_hil.cli import main
from scara_hil.config import ConfigError, load_experiment
from scara_hil.config.yaml_reader import read_configuration
from scara_hil.sim import simulate
from scara_hil.trial.columns import RMS_E
from scara_hil.study import executors, grid, report
from scara_hil.analysis.claims import TARGET_IMPROVEMENT
from tests.conftest import PAPER, ROOT


def test_grid_values_lists_ranges_factors_and_refusals():
    assert grid.grid_values("k", "0.05,0.1,0.2", None) == [0.05, 0.1, 0.2]
    assert grid.grid_values("k", "[20,10],[40,20]", None) == [[20, 10], [40, 20]]
    assert grid.grid_values("k", "1:10:10", None) == list(range(1, 11))
    assert grid.grid_values("k", "0.5:1.5:3", None) == [0.5, 1.0, 1.5]
    assert grid.grid_values("k", "x0.5,x2", [40.0, 20.0]) == [[20.0, 10.0], [80.0, 40.0]]
    assert len(grid.points({"a": [1, 2], "b": [3, 4, 5]}, {}, 0, 0)) == 6
    drawn = grid.points({"a": [1, 2]}, {"c": (0.0, 1.0)}, 4, seed=3)
    assert len(drawn) == 8 and [p["c"] for p in drawn[:4]] == [p["c"] for p in drawn[4:]]
    assert all(0 <= p["c"] <= 1 for p in drawn)
    assert [p["c"] for p in drawn[:4]] != [p["c"] for p in grid.points({"a": [1, 2]}, {"c": (0.0, 1.0)}, 4, 4)[:4]]
    for bad, message in (("k", "expected KEY=VALUES"), ("k=1:2:0", "whole COUNT"), ("k=x2", "configured value"),
                         ("k=a:b:3", "of numbers")):
        with pytest.raises(grid.GridError, match=message):
            key, values = grid.parse_assignment(bad)
            grid.grid_values(key, values, None)
    assert grid.point_id({"a": 1, "b": 2}) == grid.point_id({"b": 2, "a": 1})


@pytest.fixture
def study_config(write_config):
    return write_config({"trials": 4})


def sweep(config, out, *extra):
    return main(["sweep", str(config), "--out", str(out), "--no-progress", *extra])


def without_seconds(table: list[dict]) -> list[dict]:
    """A table's rows but for the one figure that depends on the machine."""
    return [{k: v for k, v in row.items() if k != "seconds"} for row in table]


def rows(out) -> list[dict]:
    with open(out / "points.csv") as f:
        return list(csv.DictReader(f))


def test_a_sweep_gives_each_point_the_figures_simulate_gives_it(study_config, tmp_path, capsys):
    out = tmp_path / "study"
    assert sweep(study_config, out, "--grid", "controller.beta=0.05,0.2", "--grid", "nominal.scale=0.7,0.9",
                 "--workers", "2") == 0
    assert "4 points (0 finished before, 4 run, 0 failed)" in capsys.readouterr().out
    table = rows(out)
    assert [(r["set:controller.beta"], r["set:nominal.scale"]) for r in table] == [
        ("0.05", "0.7"), ("0.05", "0.9"), ("0.2", "0.7"), ("0.2", "0.9")]
    for row in table:     # against the simulator called directly on the same configuration
        exp = load_experiment(study_config, {"controller.beta": float(row["set:controller.beta"]),
                                             "nominal.scale": float(row["set:nominal.scale"])})
        learning, pd = simulate(exp, record=False).metrics, simulate(exp.with_controller("pd"), record=False).metrics
        assert float(row["rms_error_rad_j2"]) == learning[-1, RMS_E + 1]
        assert float(row["improvement_j1"]) == pd[-1, RMS_E] / learning[-1, RMS_E]
    assert (out / "report.md").exists() and (out / "improvement_by_controller_beta.png").stat().st_size > 10_000
    assert (out / "heatmap_controller_beta_nominal_scale.png").exists()
    counts = report_counts((out / "report.md").read_text(), "controller.beta")   # the report says what the table holds
    for beta, (at_last, at_some) in counts.items():
        group = [r for r in table if r["set:controller.beta"] == beta]
        assert at_last == sum(min(float(r["improvement_j1"]), float(r["improvement_j2"])) >= TARGET_IMPROVEMENT
                              for r in group)
        assert at_some == sum(r["trials_to_100x"] != "" for r in group)
    assert set(counts) == {"0.05", "0.2"}


def report_counts(text: str, key: str) -> dict[str, tuple[int, int]]:
    """The report's table for `key`: value → (points at the target at the last trial, at some trial)."""
    section = text.split(f"## {key}\n", 1)[1].split("\n## ", 1)[0]
    header, _, *lines = [line for line in section.splitlines() if line.startswith("|")]
    columns = [c.strip() for c in header.strip("|").split("|")]
    last, some = columns.index("≥ 100× at the last trial"), columns.index("≥ 100× at some trial")
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    return {c[0]: (int(c[last]), int(c[some])) for c in cells}


def study_row(beta: float, improvement: tuple[float, float], first_trial_at_100x: int | None) -> dict:
    return {"point": f"beta={beta}/{improvement}", "status": "ok", "set:controller.beta": beta,
            "improvement_j1": improvement[0], "improvement_j2": improvement[1],
            "trials_to_100x": first_trial_at_100x}


def test_the_report_says_at_which_trial_a_point_is_at_100x(tmp_path):
    """A point that was at 100× at some trial but is at 54× on joint 2 at its last is counted at
    some trial, not at the last, and its value is not among those where every point is at 100×."""
    rows = [study_row(0.1, (300.0, 150.0), 8), study_row(0.1, (250.0, 120.0), 10),      # at the last trial
            study_row(0.2, (300.0, 150.0), 8), study_row(0.2, (200.0, 54.0), 12),       # joint 2 fell back
            study_row(0.4, (80.0, 40.0), None), study_row(0.4, (90.0, 30.0), None)]     # never
    with Drawing() as drawing:
        text = report.write(tmp_path, rows, ["controller.beta"], None, drawing).read_text()
        drawing.draw()
    assert (tmp_path / "improvement_by_controller_beta.png").stat().st_size > 0
    assert "reached" not in text          # the word that did not say at which trial
    counts = report_counts(text, "controller.beta")
    for beta in (0.1, 0.2, 0.4):
        group = [r for r in rows if r["set:controller.beta"] == beta]
        assert counts[f"{beta:g}"] == (sum(min(r["improvement_j1"], r["improvement_j2"]) >= TARGET_IMPROVEMENT
                                           for r in group),
                                       sum(r["trials_to_100x"] is not None for r in group))
    assert counts["0.2"][0] < counts["0.2"][1]
    assert "At the last trial, every point is ≥ 100× on both joints for controller.beta in {0.1}." in text
    assert ("For controller.beta in {0.2}, each joint of every point was ≥ 100× at some trial, but not every "
            "point still is at the last trial.") in text


def test_a_point_that_fails_is_recorded_and_the_study_goes_on(study_config, tmp_path, capsys):
    out = tmp_path / "study"
    assert sweep(study_config, out, "--grid", "controller.beta=0.1,-1,0.2", "--workers", "1") == 0
    assert "1 failed" in capsys.readouterr().out
    status = {r["set:controller.beta"]: (r["status"], r["error"]) for r in rows(out)}
    assert status["0.1"][0] == status["0.2"][0] == "ok"
    assert status["-1"][0] == "failed" and "controller.beta" in status["-1"][1]
    assert "## Failed points" in (out / "report.md").read_text()
    # Run again: its failure is the point's result; --retry-failed runs it again (and it fails again).
    assert sweep(study_config, out, "--grid", "controller.beta=0.1,-1,0.2", "--workers", "1") == 0
    assert "3 finished before, 0 run, 0 failed) nothing left to run" in capsys.readouterr().out
    assert sweep(study_config, out, "--grid", "controller.beta=0.1,-1,0.2", "--workers", "1", "--retry-failed") == 0
    assert "2 finished before, 1 run, 1 failed" in capsys.readouterr().out


def test_a_first_point_the_configuration_refuses_is_a_failed_row_naming_its_value(study_config, tmp_path, capsys):
    """The README's own sweep starts at nominal.scale = 0.2, which the sampled-loop check refuses:
    that point is a failed row, as documented, and the study runs the others."""
    out = tmp_path / "study"
    assert sweep(study_config, out, "--grid", "nominal.scale=0.2,0.7", "--workers", "1") == 0
    status = {r["set:nominal.scale"]: (r["status"], r["error"]) for r in rows(out)}
    assert status["0.7"][0] == "ok"
    assert status["0.2"][0] == "failed" and "ConfigError at nominal.scale = 0.2:" in status["0.2"][1]


def test_a_misspelt_key_or_a_bad_grid_is_refused_before_anything_runs(study_config, tmp_path, capsys):
    assert sweep(study_config, tmp_path / "a", "--grid", "controller.betta=0.1,0.2") == 2
    assert "controller.betta" in capsys.readouterr().err
    assert sweep(study_config, tmp_path / "b", "--grid", "controller.beta") == 2
    assert "expected KEY=VALUES" in capsys.readouterr().err
    assert not (tmp_path / "a" / "points.jsonl").exists()


def test_a_killed_sweep_resumes_without_redoing_a_finished_point(study_config, tmp_path):
    out = tmp_path / "study"
    args = [sys.executable, "-m", "scara_hil.cli", "sweep", str(study_config), "--out", str(out), "--no-progress",
            "--grid", "disturbance.seed=1:24:24", "--workers", "2", "--chunk", "1"]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    journal = out / "points.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and first.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) >= 6:
            break
        time.sleep(0.05)
    os.killpg(first.pid, signal.SIGKILL)            # the sweep and its workers, mid-study
    first.wait()
    finished = [row["point"] for row in journal_rows(journal)]
    assert 6 <= len(finished) < 24, "the sweep was not killed halfway"
    second = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    assert f"24 points ({len(finished)} finished before, {24 - len(finished)} run, 0 failed)" in second.stdout
    points = [row["point"] for row in journal_rows(journal)]
    assert len(points) == 24 == len(set(points))     # none redone, none lost
    assert len(rows(out)) == 24


def journal_rows(path) -> list[dict]:
    """The journal's complete lines (a kill mid-write may leave the last one cut: it is redone)."""
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return rows


def test_a_line_cut_by_a_kill_is_dropped_and_its_point_done_again(study_config, tmp_path, capsys):
    out = tmp_path / "study"
    grid_args = ["--grid", "controller.beta=0.05,0.1,0.2", "--workers", "1", "--chunk", "1"]
    assert sweep(study_config, out, *grid_args) == 0
    journal = out / "points.jsonl"
    lines = journal.read_text().splitlines()
    journal.write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])      # the last write cut short
    capsys.readouterr()
    assert sweep(study_config, out, *grid_args) == 0
    assert "3 points (2 finished before, 1 run, 0 failed)" in capsys.readouterr().out
    assert [json.loads(line)["point"] for line in journal.read_text().splitlines()] == \
        [json.loads(line)["point"] for line in lines]


def test_a_task_builds_its_points_from_the_configuration_as_read_not_from_its_files(tmp_path):
    """What a Ray node gets: the configuration read on the driver, files it extends included,
    so a node without them (no shared file system) computes the same rows."""
    base = tmp_path / "base.yaml"
    base.write_text(PAPER.read_text().replace("../drivers/", str(ROOT / "drivers") + "/"))
    study = tmp_path / "study.yaml"
    study.write_text("extends: base.yaml\ntrials: 3\ncontroller: {beta: 0.3}\n")
    chunk = [("p1", {"disturbance.seed": 2}), ("p2", {"nominal.scale": 0.9})]
    from_files = executors.run_points(read_configuration(study), chunk, None)
    read = pickle.loads(pickle.dumps(read_configuration(study)))       # as it travels to a node
    base.unlink(), study.unlink()
    assert without_seconds(executors.run_points(read, chunk, None)) == without_seconds(from_files)
    assert all(row["status"] == "ok" for row in from_files), from_files
    with pytest.raises(ConfigError, match="study.yaml: cannot read"):
        load_experiment(study)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_same_study_on_a_local_ray_cluster_gives_the_same_table(study_config, tmp_path, capsys, monkeypatch):
    """A real cluster: `ray start --head` on loopback with two worker CPUs, token authentication
    on (Ray's default since 2.61) with a token of the test's own, as a lab's cluster would."""
    ray = Path(sys.executable).with_name("ray")
    port = free_port()
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(16))
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    env = dict(os.environ)
    started = subprocess.run([str(ray), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                              "--num-cpus", "2", "--include-dashboard", "false", "--disable-usage-stats"],
                             capture_output=True, text=True, timeout=180, env=env)
    assert started.returncode == 0, started.stderr
    try:
        grid_args = ["--grid", "controller.beta=0.05,0.1,0.2", "--grid", "disturbance.seed=1,2"]
        assert sweep(study_config, tmp_path / "ray", *grid_args, "--ray", f"127.0.0.1:{port}") == 0
        assert "on 127.0.0.1" in capsys.readouterr().out
    finally:
        subprocess.run([str(ray), "stop", "--force"], capture_output=True, timeout=120, env=env)
    assert sweep(study_config, tmp_path / "local", *grid_args, "--workers", "2") == 0
    assert without_seconds(rows(tmp_path / "ray")) == without_seconds(rows(tmp_path / "local"))


def test_trials_is_given_as_to_the_other_commands(study_config, tmp_path, capsys):
    """`--trials N` runs every point for N trials, as simulate's does; with --grid trials=... as
    well, or below 1, it is one line."""
    out = tmp_path / "study"
    assert sweep(study_config, out, "--grid", "controller.beta=0.05,0.2", "--trials", "2") == 0
    assert [r["trials"] for r in rows(out)] == ["2", "2"]
    for extra in (["--grid", "trials=3", "--trials", "2"], ["--trials", "0"]):
        assert sweep(study_config, tmp_path / "refused", *extra) == 2
        assert "--trials" in capsys.readouterr().err
    assert not (tmp_path / "refused").exists()
