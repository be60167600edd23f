"""Shared fixtures: the paper's configuration and helpers to write variants of it."""
import os
import re
import threading
from pathlib import Path

import pytest
import yaml

from scara_hil.config import load_experiment

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper.yaml"
# tests/vcan/ needs a kernel SocketCAN interface: .ci/vcan-stage sets SCARA_HIL_VCAN and runs it.
collect_ignore = [] if os.environ.get("SCARA_HIL_VCAN") else ["vcan"]


@pytest.fixture(scope="session")
def paper():
    return load_experiment(PAPER)


@pytest.fixture
def write_config(tmp_path):
    """Write the paper's configuration with some keys changed; returns its path.

    changes: {"controller.beta": 0.1, "robot.link1.mass": None (delete), ...}
    """
    def write(changes: dict, name: str = "variant.yaml") -> Path:
        data = yaml.safe_load(PAPER.read_text())
        data.setdefault("bus", {}).setdefault("defaults", {})["drive"] = str(ROOT / "drivers" / "scara_joint_drive.yaml")
        for dotted, value in changes.items():
            *parents, leaf = dotted.split(".")
            node = data
            for key in parents:
                node = node[key]
            if value is None:
                del node[leaf]
            else:
                node[leaf] = value
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data))
        return path
    return write


def children_of(pid: int) -> list[int]:
    """The processes whose parent is `pid` now (from /proc), to follow them after it dies."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            children.append(int(stat.parent.name))
    return children


def wait_gone(pids, timeout: float) -> bool:
    """Whether every pid has exited (or is a zombie) within `timeout` s."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = []
        for pid in pids:
            try:
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if state != "Z":
                alive.append(pid)
        if not alive:
            return True
        time.sleep(0.01)
    return False


WRITER_REPORT = re.compile(r"log writer: the host is gone; (\d+) cycles in (\d+) trial files finished")


def logs_after_host_kill(folder: Path, host_stderr: str, cycles_run: int, samples_per_trial: int) -> int:
    """A SIGKILLed host's logs once its writer is gone: every file finished, holding exactly the
    cycles the writer says it finished. What the host had not handed over yet (its records go
    out in each cycle's slack, so how many depends on the scheduler) is lost with it: less than
    a trial. Returns the cycles logged."""
    from scara_hil.analysis.log_replay import replay
    told = WRITER_REPORT.search(host_stderr)
    assert told, f"the writer did not report the files it finished: {host_stderr[-2000:]}"
    summary = replay(folder).summary
    files = summary["trials"] + summary["partial_trials"]
    logged = sum(t["cycles"] for t in files)
    assert not list(folder.glob("*.part"))
    assert (logged, len(files)) == (int(told[1]), int(told[2]))
    assert cycles_run - samples_per_trial < logged <= cycles_run
    return logged


def fifo_granted() -> bool:
    """This user may put a thread on SCHED_FIFO (root, CAP_SYS_NICE or RLIMIT_RTPRIO)."""
    def probe(out):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            out.append(True)
        except OSError:
            out.append(False)
    out = []
    t = threading.Thread(target=probe, args=(out,))
    t.start()
    t.join()
    return out[0]
