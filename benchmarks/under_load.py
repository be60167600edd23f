"""The paced run idle and beside CPU hogs, with and without the real-time set-up: does the
400 Hz loop hold on a busy machine (issue 22)? Prints the machine's floor (cyclictest, in the
same run), then per configuration × load × real-time: runs completed of N, overruns and stale
cycles per trial (median, max), the loop's wake-up p99 and max, the largest cycle interval
(the host sends SYNC a fixed few µs after each wake-up: its largest SYNC gap), and trial N's
RMS error and torque above 20 Hz (medians over the runs).

    python benchmarks/under_load.py [--runs 5] [--trials 25] [--configs paper,rig-process,rig-geared]
                                    [--loads idle,hogs] [--realtime off,on] [--unpaced] [--udp]

Hogs: `stress-ng --cpu 2` where installed, else two busy Python processes. --unpaced adds
`run --no-pacing` of the paper beside the hogs; --udp adds rig-process on python-can's
udp_multicast (drives of their own, another process) beside the hogs. Every run's summary
line goes to logs/under_load/results.jsonl as it ends (nothing lost if interrupted).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
from scara_hil.app.bench import cyclictest  # noqa: E402

OFF = {"safety": {"realtime": {"priority": 0, "lock_memory": False}}}
UDP = {"bus": {"interface": "udp_multicast", "channel": "239.74.163.2", "feedback_timeout": 0.002}}


class Hogs:
    """Two CPU hogs for the block (none for idle)."""

    def __init__(self, load: str):
        self.load, self.procs = load, []

    def __enter__(self):
        if self.load == "hogs":
            if shutil.which("stress-ng"):
                self.procs = [subprocess.Popen(["stress-ng", "--cpu", "2", "--quiet"])]
            else:
                self.procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
            time.sleep(1.0)
        return self

    def __exit__(self, *exc):
        for p in self.procs:
            p.terminate()
            p.wait()


def config_file(folder: Path, name: str, overrides: list[dict]) -> Path:
    """CONFIG with the overrides, as a file that extends the bundled one."""
    path = folder / f"{name}-{len(list(folder.iterdir()))}.yaml"
    merged: dict = {"extends": str(ROOT / "configs" / f"{name}.yaml")}
    for o in overrides:
        for key, value in o.items():
            merged.setdefault(key, {}).update(value) if isinstance(value, dict) else merged.update({key: value})
    path.write_text(json.dumps(merged))      # JSON is YAML
    return path


def one_run(config: Path, trials: int, out: Path, pace: bool) -> dict:
    cmd = [sys.executable, "-m", "scara_hil.cli", "run", str(config), "--trials", str(trials), "--out", str(out),
           "--overwrite", "--no-progress", "--no-log"] + ([] if pace else ["--no-pacing"])
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    try:
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return {"completed": 0, "stopped_by": (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["?"]}
    t = summary["trials"]
    timing = [x["timing"] for x in t]
    return {"completed": len(t), "stopped_by": summary["stopped_by"],
            "overruns": [x["overruns"] for x in t], "stale": [x["stale_cycles"] for x in t],
            "wake_p99_us": float(np.median([x["latency_us"].get("p99", np.nan) for x in timing])) if t else None,
            "wake_max_us": max((x["latency_us"].get("max", 0.0) for x in timing), default=None),
            "largest_gap_ms": max((x["period_us"].get("max", 0.0) for x in timing), default=0.0) / 1e3,
            "rms_error": t[-1]["rms_error_rad"] if t else None, "hf_torque": t[-1]["torque_hf_rms_nm"] if t else None,
            "realtime": summary.get("realtime", {}).get("sched_fifo"), "exit": proc.returncode}


def cell_line(label: str, runs: list[dict], trials: int) -> str:
    done = sum(r["completed"] == trials and r.get("stopped_by") is None for r in runs)
    per = lambda key: [v for r in runs for v in r.get(key, [])]
    med_max = lambda xs: f"{np.median(xs):4.1f} / {max(xs):3d}" if xs else "   - /   -"
    ok = [r for r in runs if r.get("rms_error")]
    med = lambda key, i: float(np.median([r[key][i] for r in ok])) if ok else float("nan")
    p99 = np.median([r["wake_p99_us"] for r in ok]) if ok else float("nan")
    wmax = max((r["wake_max_us"] for r in ok), default=float("nan"))
    gap = max((r["largest_gap_ms"] for r in ok), default=float("nan"))
    line = (f"{label:<34} {done}/{len(runs)}  {med_max(per('overruns'))}  {med_max(per('stale'))}  "
            f"{p99:7.0f} {wmax:8.0f}  {gap:6.1f}  {med('rms_error', 0):.2e} {med('rms_error', 1):.2e}  "
            f"{med('hf_torque', 0):.3f} {med('hf_torque', 1):.3f}")
    stops = [r["stopped_by"] for r in runs if r.get("stopped_by")]
    return line + "".join(f"\n    stopped: {s}" for s in stops)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--trials", type=int, default=25)
    parser.add_argument("--configs", default="paper,rig-process,rig-geared")
    parser.add_argument("--loads", default="idle,hogs")
    parser.add_argument("--realtime", default="off,on")
    parser.add_argument("--unpaced", action="store_true")
    parser.add_argument("--udp", action="store_true")
    args = parser.parse_args()
    results = ROOT / "logs" / "under_load"
    results.mkdir(parents=True, exist_ok=True)
    journal = (results / "results.jsonl").open("a")
    print(f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; cyclictest -i 2500, 10 s:")
    for load in args.loads.split(","):
        with Hogs(load):
            for rt in ("off", "on"):
                f = cyclictest(400, 10, 80 if rt == "on" else 0) or {}
                print(f"  {load:<5} {'SCHED_FIFO 80' if rt == 'on' else 'SCHED_OTHER  '}  p50 {f.get('p50_us', 0):5.0f} "
                      f"p99 {f.get('p99_us', 0):6.0f} p99.9 {f.get('p99.9_us', 0):6.0f} max {f.get('max_us', 0):6.0f} µs")
    print(f"\n{'configuration × load × realtime':<34} done  overruns/trial  stale/trial  wake p99   max µs  gap ms  "
          f"RMS error j1 j2 (trial {args.trials})  HF N·m j1 j2")
    cells = [(c, load, rt, True, []) for c in args.configs.split(",") for load in args.loads.split(",")
             for rt in args.realtime.split(",")]
    if args.unpaced:
        cells.append(("paper", "hogs", "on", False, []))
    if args.udp:
        cells.append(("rig-process", "hogs", "on", True, [UDP]))
    with tempfile.TemporaryDirectory(prefix="under-load-") as tmp:
        tmp = Path(tmp)
        for name, load, rt, pace, extra in cells:
            config = config_file(tmp, name, ([OFF] if rt == "off" else []) + extra)
            runs = []
            with Hogs(load):
                for i in range(args.runs):
                    r = one_run(config, args.trials, tmp / f"run-{i}", pace)
                    r.update(config=name, load=load, realtime=rt, paced=pace, extra=extra)
                    journal.write(json.dumps(r) + "\n")
                    journal.flush()
                    runs.append(r)
            label = f"{name}{' udp' if extra else ''} {load} rt {rt}{'' if pace else ' unpaced'}"
            print(cell_line(label, runs, args.trials), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
