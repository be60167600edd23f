"""A damaged trial log, replayed: the note counts what was recovered and what was lost against
the trial's samples (never a flush interval's worth when more is gone), a partial trial is
marked as one, and a trial without a cycle is no row of zeros: marked, and when no trial has a
cycle the replay is a LogError (the CLI's exit status 2).

The logs are a real run's (the paper's experiment through the direct device, unpaced), written
with a flush after every batch so that each trial file holds many chunks; the damage is done
to the bytes afterwards: a cut at about half, a cut to a small prefix, garbage over a middle
chunk of a finished file."""
import io
import json
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from scara_hil.analysis.log_replay import replay, table
from scara_hil.control.controller import gains_for
from scara_hil.device.direct import DirectDevice
from scara_hil.log import LogError, RunLog, files, run_metadata
from scara_hil.loop.cycles import run_trials


CHUNK_BYTES = 16384         # uncompressed: ~25 chunks in a trial


def write_run(folder: Path, experiment, trials: int) -> int:
    """A real run's trial logs in chunks of CHUNK_BYTES; returns the cycles it ran. The damage
    below needs many small chunks in a trial: a chunk per writer batch made their number depend
    on how the threads were scheduled (two chunks in a trial, now and then)."""
    device = DirectDevice(experiment)
    metadata = run_metadata(experiment, folder.name, "direct", gains_for(experiment, device.input_delay))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(files, "CHUNK_BYTES", CHUNK_BYTES)
        with RunLog(folder, experiment.samples_per_trial, metadata, flush_interval=1e9, in_thread=True) as log:
            result = run_trials(experiment, device, trials, pace=False, log=log)
    return result.cycles


def chunks(path: Path) -> list[tuple[int, int, int]]:
    """(start, end offset, /error messages in it) of each chunk, read by mcap itself from the whole file."""
    data = path.read_bytes()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    error = next(c.id for c in summary.channels.values() if c.topic == "/error")
    out = []
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        start, end = index.chunk_start_offset, index.chunk_start_offset + index.chunk_length
        messages = 0
        try:
            for record in StreamReader(io.BytesIO(data[start:end]), skip_magic=True).records:
                messages += isinstance(record, Message) and record.channel_id == error
        except EndOfFile:               # the chunk alone: no footer after it
            pass
        out.append((start, end, messages))
    return out


def cycles_before(path: Path, offset: int) -> int:
    """What a reader in file order can give when the bytes from `offset` on are bad."""
    return sum(n for _, end, n in chunks(path) if end <= offset)


def first_cycles_chunk(path: Path) -> int:
    """An offset inside the first chunk that holds cycles (past its record header)."""
    return next(start for start, _, n in chunks(path) if n) + 40


def middle_chunk_end(path: Path) -> int:
    """Just past the end of a chunk in the middle of those with cycles (at least one before, one after)."""
    ends = [end for _, end, n in chunks(path) if n]
    assert len(ends) >= 3
    return ends[len(ends) // 2 - 1] + 10


@pytest.fixture(scope="module")
def logs(tmp_path_factory, paper):
    """Two full trials, and a run stopped by a fault inside its first trial (tracking error limit)."""
    full = tmp_path_factory.mktemp("full")
    assert write_run(full, paper, 2) == 2 * paper.samples_per_trial
    stopping = paper.with_plant(safety=replace(paper.safety, max_tracking_error=0.02))
    stopped = tmp_path_factory.mktemp("stopped")
    ran = write_run(stopped, stopping, 2)
    assert 0 < ran < paper.samples_per_trial
    return full, stopped, ran


def damaged_copy(source: Path, into: Path, trial: int, damage) -> Path:
    """A copy of the run folder whose trial file `trial` has its bytes changed by damage(bytes)."""
    shutil.copytree(source, into)
    path = into / f"trial_{trial:04d}.mcap"
    path.write_bytes(damage(path.read_bytes()))
    return path


def note_numbers(note: str) -> tuple[int, int, int, float]:
    """(recovered, of, lost, lost seconds) from a recovery note."""
    got = re.search(r"recovered (\d+) of (\d+) cycles", note)
    lost = re.search(r"; (\d+) cycles? \(([\d.]+) s\) lost", note)
    assert got and lost, note
    return int(got[1]), int(got[2]), int(lost[1]), float(lost[2])


def replay_cli(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scara_hil.cli", "replay", "--no-progress", str(path)],
                          capture_output=True, text=True, timeout=120)


def test_a_file_cut_at_half_says_how_many_cycles_of_the_trial_were_lost(logs, tmp_path, paper):
    full, _, _ = logs
    m, period = paper.samples_per_trial, paper.sample_period
    original = full / "trial_0002.mcap"
    cut = len(original.read_bytes()) * 2 // 5
    recovered = cycles_before(original, cut)
    assert 0 < recovered < m - 0.5 / period          # more than a flush interval's worth is gone
    damaged_copy(full, tmp_path / "run", 2, lambda data: data[:cut])
    result = replay(tmp_path / "run")
    [note] = [n for n in result.notes if n.startswith("trial_0002.mcap")]
    assert note_numbers(note) == (recovered, m, m - recovered, round((m - recovered) * period, 2))
    assert "at most" not in note and "partial trial" in note
    [row] = result.summary["partial_trials"]
    assert (row["index"], row["cycles"], row["expected_cycles"]) == (2, recovered, m)
    assert [t["index"] for t in result.summary["trials"]] == [1]
    assert table(result.summary)[-1].endswith(f"partial: {recovered} of {m} cycles")


def test_garbage_over_a_middle_chunk_loses_the_rest_and_the_note_says_so(logs, tmp_path, paper):
    """The file's summary section survives at its end: it says the file held every cycle."""
    full, _, _ = logs
    m, period = paper.samples_per_trial, paper.sample_period
    original = full / "trial_0001.mcap"
    at = middle_chunk_end(original)
    recovered = cycles_before(original, at)
    damaged_copy(full, tmp_path / "run", 1, lambda data: data[:at] + b"\x5a" * 2000 + data[at + 2000:])
    result = replay(tmp_path / "run")
    [note] = [n for n in result.notes if n.startswith("trial_0001.mcap")]
    assert note_numbers(note) == (recovered, m, m - recovered, round((m - recovered) * period, 2))
    assert "never ran" not in note
    assert [t["index"] for t in result.summary["trials"]] == [2]


def test_a_damaged_trial_of_a_stopped_run_tells_lost_cycles_from_those_never_run(logs, tmp_path, paper):
    _, stopped, ran = logs
    m = paper.samples_per_trial
    original = stopped / "trial_0001.mcap"
    at = middle_chunk_end(original)
    recovered = cycles_before(original, at)
    damaged_copy(stopped, tmp_path / "run", 1, lambda data: data[:at] + b"\x5a" * 2000 + data[at + 2000:])
    [note] = replay(tmp_path / "run").notes
    assert note_numbers(note)[:3] == (recovered, m, ran - recovered)
    assert f"the run stopped after {ran} cycles of this trial: the other {m - ran} never ran" in note


def test_a_trial_cut_before_its_first_cycle_is_marked_not_given_a_row_of_zeros(logs, tmp_path, paper):
    full, _, _ = logs
    original = full / "trial_0002.mcap"
    cut = first_cycles_chunk(original)
    assert cycles_before(original, cut) == 0
    damaged_copy(full, tmp_path / "run", 2, lambda data: data[:cut])
    result = replay(tmp_path / "run")
    [row] = result.summary["partial_trials"]
    assert row["cycles"] == 0 and "rms_error_rad" not in row
    [note] = [n for n in result.notes if n.startswith("trial_0002.mcap")]
    assert f"recovered 0 of {paper.samples_per_trial} cycles" in note and "no cycle: not a result" in note
    last = table(result.summary)[-1]
    assert last.split()[:2] == ["2", "0"] and "no cycle" in last and "not a result" in last
    assert not re.search(r"\b0\s+0\s+0\b", last)
    json.dumps(result.summary)                        # still a summary.json


def test_a_replay_without_a_single_cycle_is_a_log_error_and_exit_status_2(logs, tmp_path):
    full, _, _ = logs
    only = tmp_path / "only"
    only.mkdir()
    data = (full / "trial_0002.mcap").read_bytes()
    cut = first_cycles_chunk(full / "trial_0002.mcap")
    (only / "trial_0002.mcap").write_bytes(data[:cut])
    with pytest.raises(LogError, match=r"nothing to replay: not one cycle in its trial logs \(trial_0002.mcap: "
                                       r"damaged before its first cycle"):
        replay(only)
    result = replay_cli(only)
    assert result.returncode == 2 and "nothing to replay" in result.stderr and "Traceback" not in result.stderr
    assert result.stdout == ""


def test_the_replay_table_states_its_units(logs):
    full, _, _ = logs
    heading, units, *_ = table(replay(full).summary)
    names = heading.split()
    assert names[:2] == ["trial", "cycles"] and "RMS" in names
    assert units.split() == ["rad", "rad", "rad", "rad/s", "N·m", "N·m", "cycles", "cycles", "cycles"]
    assert heading.index("max|z|") + len("max|z|") == units.index("rad/s") + len("rad/s")   # right under it
