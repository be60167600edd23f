"""What the user waits for: each command's wall time from a warm start (kernels compiled, files
cached), the compute it reports doing, and their ratio, as medians of several runs.

    python benchmarks/bench_commands.py [--runs 5] [--src DIR] [--only NAME,NAME] [--cold]

--src DIR runs another checkout's sources (PYTHONPATH=DIR/src:DIR, firmware_sim too) with this interpreter: the same
table for a revision before a change (`git worktree add /tmp/before REV`). --cold adds a first
`simulate paper --trials 3` into an empty kernel cache (one run: it is the once-per-machine
case). Each command's output goes to a folder of its own under a temporary directory.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commands(work: Path) -> dict[str, tuple[list[str], str | None]]:
    """name -> (arguments after `scara-hil`, the summary.json whose wall_time_s is the compute)."""
    run = work / "run"
    return {
        "--version": (["--version"], None),
        "simulate paper": (["simulate", "paper", "--out", str(work / "sim"), "--overwrite", "--no-progress"],
                           "sim/summary.json"),
        "simulate paper --trials 200": (["simulate", "paper", "--trials", "200", "--out", str(work / "sim200"),
                                         "--overwrite", "--no-progress"], "sim200/summary.json"),
        "run paper --no-pacing": (["run", "paper", "--no-pacing", "--out", str(run), "--overwrite", "--no-progress"],
                                  "run/summary.json"),
        "replay RUN": (["replay", str(run), "--report", str(work / "replay"), "--overwrite", "--no-progress"],
                       None),
        "experiment paper": (["experiment", "paper", "--out", str(work / "experiment"), "--overwrite", "--no-progress"],
                             None),
        "identify RUN": (["identify", str(run), "--out", str(work / "identified.yaml"), "--overwrite"], None),
        "sweep 4 points": (["sweep", "paper", "--grid", "controller.beta=0.3,0.45,0.6,0.75", "--out",
                            str(work / "sweep"), "--no-progress"], None),
        "sweep 40 points": (["sweep", "paper", "--grid", "nominal.scale=0.4:1.6:40", "--out",
                             str(work / "sweep"), "--no-progress"], None),
    }


def timed(args: list[str], env: dict, cwd: Path) -> tuple[float, int, str]:
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "scara_hil.cli", *args], env=env, cwd=cwd, capture_output=True,
                          text=True)
    return time.monotonic() - started, proc.returncode, proc.stderr.strip().splitlines()[-1:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--src", type=Path, default=ROOT, help="the checkout whose sources run (default: this one)")
    parser.add_argument("--only", help="comma-separated command names (default: all)")
    parser.add_argument("--cold", action="store_true", help="also a first run into an empty kernel cache")
    args = parser.parse_args()
    env = {**os.environ, "PYTHONPATH": f"{args.src.resolve() / 'src'}:{args.src.resolve()}", "MPLBACKEND": "agg"}
    # the sources' bytecode, as an installed wheel (or `make`) has it: with PYTHONDONTWRITEBYTECODE
    # no command writes it, and each would compile the package again (~0.3 s)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(args.src / "src"), str(args.src / "firmware_sim")],
                   check=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        table = commands(work)
        names = args.only.split(",") if args.only else list(table)
        print(f"{'command':32s} {'median s':>9s} {'min':>7s} {'max':>7s} {'compute s':>10s} {'wall/compute':>13s}"
              f"   ({args.runs} runs each, warm; sources {args.src})")
        for name in names:
            argv, summary = table[name]
            timed(argv, env, work)               # warm-up: kernels, caches, the files replay reads
            walls, computes = [], []
            for _ in range(args.runs):
                if name.startswith("sweep"):         # a sweep resumes: each run gets an empty folder
                    shutil.rmtree(work / "sweep", ignore_errors=True)
                wall, status, last = timed(argv, env, work)
                if status != 0:
                    print(f"{name:32s} exit {status}: {last}")
                    break
                walls.append(wall)
                if summary:
                    computes.append(json.loads((work / summary).read_text())["wall_time_s"])
            if not walls:
                continue
            compute = statistics.median(computes) if computes else None
            wall = statistics.median(walls)
            print(f"{name:32s} {wall:9.2f} {min(walls):7.2f} {max(walls):7.2f} "
                  f"{'' if compute is None else f'{compute:.3f}':>10s} "
                  f"{'' if compute is None else f'{wall / compute:.0f}×':>13s}")
        if args.cold:
            cold_env = {**env, "XDG_CACHE_HOME": str(work / "cold-cache")}
            cold_env.pop("NUMBA_CACHE_DIR", None)
            wall, status, last = timed(["simulate", "paper", "--trials", "3", "--out", str(work / "cold"),
                                        "--no-progress"], cold_env, work)
            print(f"{'cold simulate paper --trials 3':32s} {wall:9.2f}   (one run, empty kernel cache; exit {status})")


if __name__ == "__main__":
    main()
