"""What a trial file says about its run, for a reader without the configuration at hand."""
from __future__ import annotations

import json
from pathlib import Path


def run_metadata(experiment, run_id: str, rig: str, gains, input_delay: int | None = None,
                 paced: bool | None = None) -> dict[str, str]:
    """What a reader needs to interpret a trial without the configuration at hand (input_delay:
    the cycles the rig holds a command back, for `identify`; paced: whether its cycles had
    deadlines, for replay's overruns)."""
    from importlib import metadata as importlib_metadata

    spec = experiment.controller
    versions = {}
    for package in ("scara-hil", "numpy", "numba", "python-can", "canopen", "mcap"):
        try:
            versions[package] = importlib_metadata.version(package)
        except importlib_metadata.PackageNotFoundError:
            versions[package] = "not installed"
    gain_values = {name: (value.tolist() if hasattr(value, "tolist") else value)
                   for name, value in gains._asdict().items() if name != "q_filter"}   # learning_filter_hz says it
    return {
        "run_id": run_id, "rig": rig, "controller": spec.name, "lambda": repr(float(spec.lam)),
        "alpha": repr(gains.alpha), "samples_per_trial": str(experiment.samples_per_trial),
        "sample_period": repr(experiment.sample_period), "trajectory_period": repr(experiment.trajectory.period),
        "torque_limit": json.dumps([float(x) for x in experiment.torque_limit]),
        "gains": json.dumps(gain_values), "git_revision": _git_revision(), "versions": json.dumps(versions),
        "config": experiment.source, "hf_cutoff_hz": repr(float(experiment.hf_cutoff_hz)),
        "learning_filter_hz": repr(float(spec.learning_filter_hz)),
        **({"input_delay": str(input_delay)} if input_delay is not None else {}),
        **({"paced": json.dumps(paced)} if paced is not None else {}),
    }


def _git_revision() -> str:
    import subprocess  # only when a run starts

    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (out.stdout.strip() + ("-dirty" if dirty else "")) if out.returncode == 0 else "unknown"
