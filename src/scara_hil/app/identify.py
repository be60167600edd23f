"""`scara-hil identify`: the identification's table against the configuration's arm, and the
nominal: block it gives."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from ..analysis.drawing import Drawing, lent
from ..analysis.identification import identify
from ..config import ConfigError, load_plant
from ..log import read_trial, trial_files
from ..model.parameters import LINK_KEYS
from .output import output_file


def report_identification(run: Path, config: Path | None, cutoff_hz: float, out: Path,
                          drawing: Drawing | None = None) -> str:
    """drawing: figure workers started early (they read the trial files, then draw the fit)."""
    with lent(drawing) as figures:
        return _report(run, config, cutoff_hz, out, figures)


def _report(run: Path, config: Path | None, cutoff_hz: float, out: Path, figures: Drawing) -> str:
    result = identify(run, cutoff_hz=cutoff_hz, workers=figures)
    if config is None:
        config = Path(read_trial(trial_files(run)[0]).metadata.get("config", ""))
        if not config.is_file():
            raise ConfigError(str(config), "", "the run's configuration is not here; give it with --config")
    arm = load_plant(config).robot
    truth = result.combination @ arm.theta()
    lines = [f"identified from {result.samples} cycles of {run} (command delay {result.input_delay} cycle, "
             f"low-pass {cutoff_hz:g} Hz, zero-phase); condition number {result.condition:.1f} (columns scaled); "
             f"torque residual RMS {result.residual_rms[0]:.3g}, {result.residual_rms[1]:.3g} N·m",
             f"{'base parameter':34s}{'estimate':>12s}{'std error':>12s}{config.name + ' (true)':>22s}{'error':>9s}"]
    for name, value, se, true in zip(result.names, result.estimate, result.std_error, truth):
        lines.append(f"{name:34s}{value:12.5g}{se:12.2g}{true:22.5g}{(value - true) / abs(true):9.2%}")
    if result.unidentifiable:
        lines.append(f"not identifiable on their own (only inside the combinations above): "
                     f"{', '.join(result.unidentifiable)}")
    if result.poorly_excited:
        lines.append(f"poorly excited by this trajectory (std error > 5 % of the value): "
                     f"{', '.join(result.poorly_excited)}")
    nominal = result.nominal(arm)
    block = {"nominal": {"scale": None, **{name: {key: float(np.round(getattr(link, key), 6)) for key in LINK_KEYS}
                                           for name, link in (("link1", nominal.link1), ("link2", nominal.link2))}}}
    header = (f"# identified by `scara-hil identify {run}` (base parameters: {'; '.join(result.names)});\n"
              f"# lengths and centres of mass kept from {config.name}: the torque does not tell them apart;\n"
              f"# scale: null removes a scale the configuration (or the one it extends) has\n")
    out.write_text(header + yaml.safe_dump(block, sort_keys=False))
    figure = out.with_suffix(".png")
    figures.add("plot_identification", figure, result, truth, f"identified from {run.name}: condition number "
                                                              f"{result.condition:.1f}, {result.samples} cycles")
    figures.draw()
    lines.append(f"-> {out} (a nominal: block for the configuration), {figure.name} (the fit)")
    return "\n".join(lines)


def command(args, drawing: Drawing) -> int:
    """`scara-hil identify`."""
    out = output_file(args.out or args.run / "identified.yaml", args.overwrite)
    output_file(out.with_suffix(".png"), args.overwrite)
    print(report_identification(args.run, args.config, args.cutoff, out, drawing))
    return 0
