"""What every command makes of its arguments before its work: the experiment they name."""
from __future__ import annotations

import time
from dataclasses import replace

from ..config import ConfigError, Experiment, load_experiment


def experiment_from(args) -> Experiment:
    """args.config loaded, with --trials and the rig the command runs on (--rig, --rig-model)
    applied; only `experiment` makes the runs: list, every other command checks the one run it
    makes."""
    experiment = load_experiment(args.config, figure_runs=args.command == "experiment")
    if getattr(args, "trials", None) is not None:
        if args.trials < 1:
            raise ConfigError(str(args.config), "trials", f"--trials must be at least 1, got {args.trials}")
        experiment = replace(experiment, trials=args.trials)
    rig = getattr(args, "rig", None) or getattr(args, "rig_model", None)     # what the command runs on
    if rig is not None and rig != experiment.rig_model:
        experiment = experiment.on_rig(rig)
    return experiment


def command_time(args) -> str:
    """How long the command has taken so far (args.started: set by the CLI as it starts)."""
    return f"{time.monotonic() - args.started:.1f} s"
