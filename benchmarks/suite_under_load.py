"""The test suite run several times beside CPU hogs (busy processes), failures counted per run:
a test that passes alone but fails here depends on the machine's scheduling.

    python benchmarks/suite_under_load.py [--runs 3] [--hogs 2] [-- PYTEST ARGS]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--hogs", type=int, default=2, help="busy processes beside the suite (default: 2)")
    args, pytest_args = parser.parse_known_args()
    pytest_args = [a for a in pytest_args if a != "--"]
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.hogs)]
    failures = []
    try:
        for run in range(1, args.runs + 1):
            start = time.monotonic()
            proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rfE", "-p", "no:cacheprovider", *pytest_args],
                                  cwd=ROOT, capture_output=True, text=True, env={**os.environ})
            failed = sorted(set(re.findall(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, re.M)))
            warned = "PytestUnhandledThreadExceptionWarning" in proc.stdout
            failures.append(len(failed))
            print(f"run {run}: exit {proc.returncode}, {len(failed)} failed, "
                  f"{'thread-exception warning' if warned else 'no thread-exception warning'}, "
                  f"{time.monotonic() - start:.0f} s", flush=True)
            for name in failed:
                print(f"  {name}", flush=True)
            if failed:
                (ROOT / "logs").mkdir(exist_ok=True)
                (ROOT / "logs" / f"suite_under_load_{run}.txt").write_text(proc.stdout + proc.stderr)
                print(f"  (output: logs/suite_under_load_{run}.txt)", flush=True)
    finally:
        for hog in hogs:
            hog.kill()
    print(f"failures per run beside {args.hogs} busy processes: {failures}")
    return 1 if any(failures) else 0


if __name__ == "__main__":
    sys.exit(main())
