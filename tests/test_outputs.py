"""Every writer keeps the README's promise: nothing is written over an earlier result unless
asked, nothing into a folder of somebody else's files, an overwritten folder holds only the new
result, and a replay's outputs are refused before the replay runs."""
import json
from pathlib import Path

import pytest

from scara_hil.analysis import log_replay as replay_module
from scara_hil.cli import main

RUN = ["run", "configs/paper.yaml", "--rig", "direct", "--no-progress"]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("outputs") / "run"
    assert main([*RUN, "--trials", "1", "--out", str(out)]) == 0
    return out


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_an_overwritten_run_folder_holds_only_the_new_runs_files(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*RUN, "--trials", "2", "--out", str(out)]) == 0
    assert main(["replay", str(out), "--report", str(out / "replay"), "--no-progress"]) == 0
    assert (out / "rms_by_trial.png").exists() and (out / "replay" / "summary.json").exists()
    stops_at_once = tmp_path / "stops.yaml"     # a run that stops on its first cycle writes no plot
    stops_at_once.write_text(f"extends: {Path('configs/paper.yaml').resolve()}\n"
                             "safety: {soft_limits: {tracking_error: 1.0e-6}}\n")
    assert main(["run", str(stops_at_once), "--rig", "direct", "--trials", "2", "--out", str(out), "--overwrite",
                 "--no-progress"]) == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped_by"] and summary["trials"] == []
    left = sorted(_files(out))
    assert "rms_by_trial.png" not in left and not any(name.startswith("replay/") for name in left), left
    assert "trial_0002.mcap" not in left


def test_a_folder_of_somebody_elses_files_is_refused_even_with_overwrite(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("lab book")
    for extra in ([], ["--overwrite"]):
        assert main([*RUN, "--trials", "1", "--out", str(out), *extra]) == 2
        assert "did not write (notes.txt)" in capsys.readouterr().err
    assert _files(out) == {"notes.txt": b"lab book"}


@pytest.mark.parametrize("command", [["simulate", "configs/paper.yaml", "--trials", "1", "--out"],
                                     ["replay", "RUN", "--report"]])
def test_overwrite_never_clears_a_folder_of_the_users_own_files_named_like_ours(run_folder, tmp_path, capsys,
                                                                                command):
    """A folder of the user's own YAML files is not an earlier result, although scara-hil also
    writes .yaml files: --overwrite replaces only a folder scara-hil wrote (its marker, or an
    earlier run's files), and this one is refused, every file kept."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "my-rig.yaml").write_text("bus: {interface: socketcan}\n")
    (mine / "park.yaml").write_text("approach: {park: [0, 0]}\n")
    before = _files(mine)
    args = [str(run_folder) if a == "RUN" else a for a in command]
    assert main([*args, str(mine), "--overwrite", "--no-progress"]) == 2
    assert "not a scara-hil result" in capsys.readouterr().err and _files(mine) == before


def test_a_csv_export_is_not_written_over_unless_asked(run_folder, tmp_path, capsys):
    csv = tmp_path / "csv"
    assert main(["replay", str(run_folder), "--csv", str(csv), "--no-progress"]) == 0
    before = _files(csv)
    assert before
    assert main(["replay", str(run_folder), "--csv", str(csv), "--no-progress"]) == 2
    assert "already holds" in capsys.readouterr().err and _files(csv) == before
    assert main(["replay", str(run_folder), "--csv", str(csv), "--overwrite", "--no-progress"]) == 0


def test_a_candump_file_and_an_identification_are_not_written_over_unless_asked(run_folder, tmp_path, capsys):
    dump = tmp_path / "frames.log"
    dump.write_text("earlier")
    assert main(["replay", str(run_folder), "--candump", str(dump), "--no-progress"]) == 2
    assert "exists" in capsys.readouterr().err and dump.read_text() == "earlier"
    identified = tmp_path / "identified.yaml"
    identified.write_text("earlier")
    assert main(["identify", str(run_folder), "--out", str(identified)]) == 2
    assert "exists" in capsys.readouterr().err and identified.read_text() == "earlier"


def test_a_study_is_not_mixed_into_a_run_folder(run_folder, capsys):
    before = _files(run_folder)
    assert main(["sweep", "configs/paper.yaml", "--grid", "controller.lambda=0,1", "--out", str(run_folder),
                 "--no-progress"]) == 2
    assert "holds a run" in capsys.readouterr().err and _files(run_folder) == before


@pytest.mark.parametrize("output, message", [
    (["--can-out", "bogus:x"], "'bogus' is not a python-can interface"),
    (["--can-out", "sockcan:vcan0"], "did you mean socketcan?"),
    (["--can-out", "virtual"], "INTERFACE:CHANNEL"),
    (["--csv", "/proc/nope"], "cannot write in /proc/nope"),
    (["--candump", "/proc/nope/x.log"], "cannot write in /proc/nope"),
])
def test_a_replays_outputs_are_refused_before_the_replay_runs(run_folder, monkeypatch, capsys, output, message):
    def replayed(*args, **kwargs):
        raise AssertionError("the replay ran before its output was checked")
    monkeypatch.setattr(replay_module, "replay", replayed)
    assert main(["replay", str(run_folder), *output, "--no-progress"]) == 2
    assert message in capsys.readouterr().err


def test_a_moves_file_exports_and_says_it_is_not_a_trial(tmp_path, capsys):
    """approach.mcap alone: no trial figures (and no traceback), its channels export as CSV."""
    config = tmp_path / "from_rest.yaml"
    config.write_text(f"extends: {Path('configs/paper.yaml').resolve()}\nsimulation: {{start_at_rest: true}}\n")
    run = tmp_path / "run"
    assert main(["run", str(config), "--trials", "1", "--out", str(run), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["replay", str(run / "approach.mcap"), "--csv", str(tmp_path / "csv"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "the approach move of run run" in out and "not a trial" in out
    header, first = (tmp_path / "csv" / "joint_state.csv").read_text().splitlines()[:2]
    assert header.startswith("segment,trial,cycle,") and first.startswith("approach,,-")
    assert main(["replay", str(run / "approach.mcap"), "--report", str(tmp_path / "report")]) == 2
    assert "give the run folder" in capsys.readouterr().err


def test_a_candump_into_a_new_folder_and_the_identifys_cutoff(run_folder, tmp_path, capsys):
    """replay makes the folder a --candump file goes into, as it makes --csv's and --report's;
    identify refuses a cutoff outside (0, half the sample rate) in one line, where scipy's
    filter design raised."""
    dump = tmp_path / "new" / "frames.log"
    assert main(["replay", str(run_folder), "--candump", str(dump), "--no-progress"]) == 0 and dump.is_file()
    for cutoff in ("-5", "300"):
        assert main(["identify", str(run_folder), "--cutoff", cutoff, "--out", str(tmp_path / "i.yaml")]) == 2
        err = capsys.readouterr().err
        assert "must lie inside (0, 200) Hz" in err and "Traceback" not in err


def test_a_runs_summary_is_simulates_plus(run_folder):
    """README: run's summary.json is simulate's plus the rig's figures: the rig model included."""
    summary = json.loads((run_folder / "summary.json").read_text())
    assert summary["rig_model"] == "direct" and summary["simulation_reference"] is not None
