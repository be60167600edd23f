"""scara-hil: simulate one controller, or run the paper's whole experiment."""
from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

# Only what the parser needs is imported here: `--help` and `--version` answer at once, and each
# command imports what it uses (numba, can, matplotlib, pandas … load in the command).
from .config.names import CONTROLLERS
from .errors import INTERRUPTED, NOT_READY, REFUSED, ScaraHilError, refusal


class UsageError(ScaraHilError, ValueError):
    """Arguments that do not go together or make no sense (after argparse's own checks)."""


CONFIG_HELP = "a configuration file (YAML), e.g. configs/paper.yaml"
NO_PROGRESS_HELP = "no progress bar (for logs and CI)"


def _command(commands, name: str, help: str) -> argparse.ArgumentParser:
    """A subcommand whose help page opens with what it does (its line in `scara-hil -h`)."""
    return commands.add_parser(name, help=help, description=help)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scara-hil", description=__doc__)
    parser.add_argument("--version", action="version", version=f"scara-hil {_version()}")
    commands = parser.add_subparsers(dest="command", required=True)

    init = _command(commands, "init", "editable copies of the bundled configurations and drive files in DIR "
                                      "(DIR/configs, DIR/drivers)")
    init.add_argument("dir", type=Path, help="where to write them (created)")
    init.add_argument("--overwrite", action="store_true", help="replace files of the same name")

    sim = _command(commands, "simulate", "one controller in simulation, no bus (by default the CAN rig's command "
                                              "delay and quantization are modelled; --rig-model direct for the plant alone)")
    sim.add_argument("config", type=Path, help=CONFIG_HELP)
    sim.add_argument("--controller", choices=CONTROLLERS, help="default: the configuration's")
    sim.add_argument("--trials", type=int, help="default: the configuration's")
    sim.add_argument("--lambda", dest="lam", type=float, help="λ ≥ 0 (α = e^(−λδ) ≥ 0.95)")
    sim.add_argument("--boundary-layer", type=float, help="ε of sat(z/ε); 0 = sgn(z)")
    sim.add_argument("--rig-model", choices=("can", "direct"),
                     help="the rig between controller and plant: can (the drives' command delay and wire "
                          "quantization) or direct; default: the configuration's (its bus: can)")
    sim.add_argument("--out", type=Path, help="default: logs/simulate/CONTROLLER (or -2, -3, … when taken)")
    sim.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    sim.add_argument("--plot-trial", type=int, action="append", default=[], metavar="K",
                     help="also plot the error over trial K (repeatable); first and last always")
    sim.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)

    run = _command(commands, "run", "the learning experiment through the device (CAN drives), "
                                          "paced by the wall clock")
    run.add_argument("config", type=Path, help=CONFIG_HELP)
    run.add_argument("--controller", choices=CONTROLLERS, help="default: the configuration's")
    run.add_argument("--trials", type=int, help="default: the configuration's")
    run.add_argument("--lambda", dest="lam", type=float, help="λ ≥ 0 (α = e^(−λδ) ≥ 0.95)")
    run.add_argument("--rig", choices=("can", "direct"), default="can",
                     help="can: the drives on the configuration's bus (virtual: emulated in-process); "
                          "direct: the plant stepped in this process")
    run.add_argument("--no-pacing", action="store_true", help="do not wait for the wall clock "
                     "(with the emulator's sync clock: as fast as the bus allows)")
    run.add_argument("--out", type=Path, help="the run's folder (trial_NNNN.mcap, summary.json); "
                                               "default: logs/RUN_ID, RUN_ID = UTC time and controller")
    run.add_argument("--overwrite", action="store_true", help="replace a run already in --out (refused otherwise)")
    run.add_argument("--no-log", action="store_true", help="no MCAP trial logs (summary.json only)")
    run.add_argument("--live", type=int, nargs="?", const=8765, metavar="PORT",
                     help="serve the log's channels to Foxglove while the run goes (ws://127.0.0.1:PORT, "
                          "default 8765; layout: scara_hil/viz/foxglove_layout.json)")
    run.add_argument("--park", action="store_true", help="after the last trial, move the arm to rest at "
                                                         "approach.park (logged as park.mcap)")
    run.add_argument("--dry-run", action="store_true", help="start-up to Operation Enabled, 1 s at zero "
                                                           "torque, and back to disabled; no trials")
    run.add_argument("--override-doctor", action="store_true", help="arm a rig even when `scara-hil doctor` "
                                                                    "fails (said in the output and summary.json)")
    run.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)

    rep = _command(commands, "replay", "a run's figures from its trial logs; export them; "
                                             "send its CAN frames again")
    rep.add_argument("path", type=Path, nargs="?", help="a trial file (.mcap, or the .part a crash left) "
                                                        "or a run folder")
    rep.add_argument("--report", type=Path, metavar="DIR", help="write summary.json and the plots to DIR")
    rep.add_argument("--overwrite", action="store_true", help="replace what --report, --csv or --candump wrote before")
    rep.add_argument("--compare", type=Path, nargs=2, metavar=("RUN_A", "RUN_B"), help="two runs side by side")
    rep.add_argument("--csv", type=Path, metavar="DIR", help="one CSV per channel in DIR")
    rep.add_argument("--candump", type=Path, metavar="FILE", help="the CAN frames in candump -L format")
    rep.add_argument("--candump-channel", default="can0", help="interface name written in the candump file")
    rep.add_argument("--can-out", metavar="INTERFACE:CHANNEL", help="send the logged frames onto this bus "
                                                                    "at their recorded timing")
    rep.add_argument("--speed", type=float, default=1.0, help="--can-out time scale (2 = twice as fast)")
    rep.add_argument("--direction", choices=("all", "rx", "tx"), default="all",
                     help="--can-out: all frames, those the host received (rx) or sent (tx)")
    rep.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)

    doc = _command(commands, "doctor", "is the rig ready to arm? interface, drives, heartbeats, limits, "
                                             "real-time set-up, each explained")
    doc.add_argument("config", type=Path, help=CONFIG_HELP)

    dbc = _command(commands, "dbc", "the rig's cyclic frames (SYNC, RPDOs, TPDOs) as a DBC file for "
                                          "CAN tools")
    dbc.add_argument("config", type=Path, help=CONFIG_HELP)
    dbc.add_argument("--out", type=Path, help="default: print it")
    dbc.add_argument("--units-from-drives", action="store_true", help="start the drives (as doctor does) and "
                     "scale the signals to joint units from what they report; default: wire units")

    bench = _command(commands, "bench", "the loop's timing against drives in-process and in their own "
                                        "process beside the machine's floor, the highest sustained rate, "
                                        "the log's cost, the bus load")
    bench.add_argument("config", type=Path, nargs="?", default=Path("paper"),
                       help=CONFIG_HELP + "; default: the bundled paper")
    bench.add_argument("--seconds", type=int, default=5, help="length of each paced run and floor measurement")
    bench.add_argument("--rates", type=_rates, default=[400, 1000, 2000], metavar="HZ,HZ,...",
                       help="the rates to try (default 400,1000,2000; each must give whole samples per trial)")
    bench.add_argument("--json", action="store_true", help="one JSON object instead of the table")

    swp = _command(commands, "sweep", "a study: the configured controller against PD in simulation at every point "
                                      "of a grid (and/or random samples) over configuration keys; resumable")
    swp.add_argument("config", type=Path, help=CONFIG_HELP)
    swp.add_argument("--grid", action="append", default=[], metavar="KEY=VALUES",
                     help="a key and its values: a,b,c (YAML each; [20,10],[40,20] is two lists), LOW:HIGH:COUNT "
                          "(evenly spaced), or xF,xG (the configured value times F, G); repeatable, every "
                          "combination is a point")
    swp.add_argument("--sample", action="append", default=[], metavar="KEY=LOW:HIGH",
                     help="a key drawn uniformly from [LOW, HIGH] at each of --samples draws (per grid point)")
    swp.add_argument("--samples", type=int, default=0, metavar="N", help="random draws of the --sample keys")
    swp.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    swp.add_argument("--rig-model", choices=("can", "direct"), help="as simulate's; default: the configuration's")
    swp.add_argument("--ray", metavar="ADDRESS", help="run the points as Ray tasks on the cluster at ADDRESS "
                                                      "(host:port, or auto); default: all local cores")
    swp.add_argument("--workers", type=int, help="local processes (default: one per core)")
    swp.add_argument("--chunk", type=int, help="points per task (default: about 4 tasks per worker, at most 25)")
    swp.add_argument("--out", type=Path, help="the study's folder (default: logs/sweep); a rerun into the same "
                                              "folder skips the points it finished")
    swp.add_argument("--retry-failed", action="store_true", help="on a rerun, run the points that failed again")
    swp.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)

    ide = _command(commands, "identify", "the arm's parameters (the identifiable combinations of θ, friction "
                                         "included) by least squares from a run's logs; writes a nominal: block")
    ide.add_argument("run", type=Path, help="a run folder (trial_NNNN.mcap)")
    ide.add_argument("--config", type=Path, help="the configuration whose robot the figures are compared with and "
                                                 "whose lengths the nominal block keeps (default: the run's own)")
    ide.add_argument("--cutoff", type=float, default=20.0, metavar="HZ",
                     help="zero-phase low-pass of q, q̇ and τ before differentiating (default 20 Hz)")
    ide.add_argument("--out", type=Path, help="the nominal: block (YAML, and the fit beside it as .png); "
                                              "default: RUN/identified.yaml")
    ide.add_argument("--overwrite", action="store_true", help="replace an earlier identification at --out")

    exp = _command(commands, "experiment", "every run of the configuration's `runs`, "
                                                 "the paper's figures 4–7 and a report")
    exp.add_argument("config", type=Path, help=CONFIG_HELP)
    exp.add_argument("--trials", type=int, help="default: the configuration's")
    exp.add_argument("--out", type=Path, help="default: logs/paper (or -2, -3, … when taken)")
    exp.add_argument("--overwrite", action="store_true", help="replace an experiment already in --out")
    exp.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)
    return parser


def _load(args):
    from dataclasses import replace

    from .config import ConfigError, load_experiment

    # only `experiment` makes the runs: list; every other command checks the one run it makes
    experiment = load_experiment(args.config, figure_runs=args.command == "experiment")
    if getattr(args, "trials", None) is not None:
        if args.trials < 1:
            raise ConfigError(str(args.config), "trials", f"--trials must be at least 1, got {args.trials}")
        experiment = replace(experiment, trials=args.trials)
    return experiment


def cmd_simulate(args) -> int:
    from .analysis.drawing import Drawing
    with Drawing().start() as drawing:     # forked first: its workers import matplotlib while this one loads
        return _simulate(args, drawing)


def _simulate(args, drawing) -> int:
    from .app.output import output_folder
    from .app.simulate import run_custom, run_one
    from .config import ConfigError

    experiment = _load(args).with_controller(args.controller, args.lam, args.boundary_layer)
    spec = experiment.controller
    bad = [k for k in args.plot_trial if not 1 <= k <= experiment.trials]
    if bad:
        raise ConfigError(str(args.config), "trials", f"--plot-trial {bad[0]} is outside 1..{experiment.trials}")
    out = output_folder(args.out, Path("logs/simulate") / spec.name.rpartition(":")[2], args.overwrite)
    if spec.custom is not None:
        summary = run_custom(experiment, out, progress=not args.no_progress, drawing=drawing)
    else:
        summary, _ = run_one(experiment, out, progress=not args.no_progress, plot_trials=tuple(args.plot_trial),
                             rig=args.rig_model, drawing=drawing)
        drawing.draw()
    last = summary["trials"][-1]
    print(f"{spec.name}, λ = {spec.lam:g}, {summary['rig_model']} rig model: {len(summary['trials'])} trials "
          f"({summary['robot_time_s']:g} s of robot time) simulated in {summary['wall_time_s']:.3f} s "
          f"({summary['robot_time_s'] / summary['wall_time_s']:.0f}× real time), {_command_time()} for the command; "
          f"last trial RMS error {last['rms_error_rad'][0]:.3g}, {last['rms_error_rad'][1]:.3g} rad, torque above "
          f"{experiment.hf_cutoff_hz:g} Hz {last['torque_hf_rms_nm'][0]:.3g}, {last['torque_hf_rms_nm'][1]:.3g} N·m "
          f"-> {out}/summary.json")
    return 0


def cmd_experiment(args) -> int:
    from .app.output import output_folder
    from .app.simulate import run_experiment

    experiment = _load(args)
    out = output_folder(args.out, Path("logs/paper"), args.overwrite)
    run_experiment(experiment, out, progress=not args.no_progress)
    print((out / "report.md").read_text())
    print(f"wrote {out}/")
    return 0


def cmd_sweep(args) -> int:
    from .analysis.drawing import Drawing
    # one figure worker, forked first: it imports matplotlib while this one loads, and leaves the
    # CPUs to the sweep's own pool meanwhile
    with Drawing(workers=1).start() as drawing:
        return _sweep(args, drawing)


def _sweep(args, drawing) -> int:
    from .app.output import study_folder
    from .app.sweep import study_points, sweep
    from .config.bundled import bundled_config

    config = args.config if args.config.is_file() else bundled_config(str(args.config)) or args.config
    points = study_points(config, args.grid, args.sample, args.samples, args.seed)
    out = study_folder(args.out or Path("logs/sweep"))
    result = sweep(config, points, out, rig=args.rig_model, ray=args.ray, workers=args.workers, chunk=args.chunk,
                   retry_failed=args.retry_failed, progress=not args.no_progress, drawing=drawing)
    skipped = result.points - result.run
    pace = (f"on {result.where} with {result.workers} workers in {result.seconds:.1f} s "
            f"({result.points_per_s:.1f} points/s)" if result.run else "nothing left to run")
    print(f"sweep: {result.points} points ({skipped} finished before, {result.run} run, {result.failed} failed) "
          f"{pace} -> {', '.join(str(p) for p in result.tables)}, {result.report}")
    return 0


def cmd_identify(args) -> int:
    from .analysis.drawing import Drawing
    from .app.output import output_file

    out = output_file(args.out or args.run / "identified.yaml", args.overwrite)
    output_file(out.with_suffix(".png"), args.overwrite)
    with Drawing().start() as drawing:   # forked first: its workers read the trial files and draw the fit
        from .app.identify import report_identification
        print(report_identification(args.run, args.config, args.cutoff, out, drawing))
    return 0


def cmd_run(args) -> int:
    from .rig import drives_running

    experiment = _load(args).with_controller(args.controller, args.lam)
    if args.rig == "direct":
        return _run(args, experiment)
    with drives_running(experiment) as experiment:     # one child process for doctor and run alike
        bus = experiment.bus
        if bus.emulator.process_id:
            print(f"drives: firmware-sim process {bus.emulator.process_id} on {bus.interface}:{bus.channel} "
                  f"{bus.options}", flush=True)
        return _run(args, experiment)


def _run(args, experiment) -> int:
    from .app.output import output_folder
    from .app.run import run_and_report

    out = None if args.dry_run else output_folder(
        args.out, Path("logs") / f"{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{experiment.controller.kind}",
        args.overwrite)
    doctor = None
    if args.rig == "can" and experiment.bus.interface != "virtual":
        from .app.doctor import diagnose
        checks = diagnose(experiment)
        failed = [c for c in checks if not c.ok]
        doctor = {"passed": not failed, "overridden": bool(failed and args.override_doctor),
                  "checks": [c.__dict__ for c in checks]}
        if failed:
            print("scara-hil doctor:\n" + "\n".join(c.line() for c in checks), file=sys.stderr)
            if not args.override_doctor:
                print("scara-hil: not arming: the rig failed its checks (--override-doctor to arm anyway)",
                      file=sys.stderr)
                return NOT_READY
            print("scara-hil: WARNING: arming although doctor failed (--override-doctor)", file=sys.stderr)
    if args.live is not None and args.no_log:
        print("scara-hil: --live serves the log's channels: drop --no-log", file=sys.stderr)
        return REFUSED
    if args.dry_run:
        from .app.doctor import dry_run
        changes = dry_run(experiment)
        print("dry run: start-up, units, the approach (planned, not made), Operation Enabled at zero torque "
              "for 1 s, disabled:\n  " + "\n  ".join(changes))
        return 0
    with contextlib.ExitStack() as stack:
        live = None
        if args.live is not None:
            try:
                from .log.live import LiveServer
            except ModuleNotFoundError as exc:
                print(f"scara-hil: --live needs {exc.name}: pip install 'scara-hil[live]'", file=sys.stderr)
                return REFUSED
            from .viz.layout import LAYOUT_FILE
            live = stack.enter_context(LiveServer(args.live))
            print(f"live: {live.url} (Foxglove: {live.server.app_url()}; layout {LAYOUT_FILE})", flush=True)
        summary = run_and_report(experiment, out, rig=args.rig, pace=not args.no_pacing,
                                 progress=not args.no_progress, log=not args.no_log, doctor=doctor, park=args.park,
                                 live=live)
    trials = summary["trials"]
    if trials:
        last, ref = trials[-1], summary["simulation_reference"]
        predicted = f"{ref['rms_error_rad'][0]:.3g}, {ref['rms_error_rad'][1]:.3g}" if ref else "none for this controller"
        done = (f"{len(trials)} trials" if not summary["stopped_by"] else
                f"only {len(trials)} of {experiment.trials} trials before the stop below")
        print(f"{summary['controller']} over {summary['rig']}: {done}; last trial RMS error "
              f"{last['rms_error_rad'][0]:.3g}, {last['rms_error_rad'][1]:.3g} rad (simulation: {predicted}); frames sent "
              f"{sum(t['frames_sent'] for t in trials)}, received {sum(t['frames_received'] for t in trials)}, "
              f"stale cycles {sum(t['stale_cycles'] for t in trials)} -> {out}/summary.json")
    if summary["stopped_by"]:
        print(f"scara-hil: run stopped safely (zero torque, quick stop, drives disabled) after "
              f"{summary['cycles']} cycles: {summary['stopped_by']}", file=sys.stderr)
        return summary["exit_code"]
    return 0


def cmd_replay(args) -> int:
    from .analysis.drawing import Drawing
    # forked before the heavy imports; its workers read the trial files, then draw the report
    drawing = Drawing().start() if args.path is not None or args.compare else Drawing()
    from .analysis import replay as R
    from .app.output import output_folder
    from .log import run_paths

    progress = not args.no_progress
    if args.compare:
        with drawing:
            a, b = (R.replay(p, progress=progress, workers=drawing) for p in args.compare)
        for note in a.notes + b.notes:
            print(f"note: {note}", file=sys.stderr)
        report = output_folder(args.report, args.report, args.overwrite) if args.report else None
        print("\n".join(R.compare(a, b, tuple(p.name for p in args.compare), report)))
        return 0
    if args.path is None:
        print("scara-hil replay: give a trial file or run folder, or --compare RUN_A RUN_B", file=sys.stderr)
        return REFUSED
    with contextlib.ExitStack() as stack:
        stack.enter_context(drawing)
        move = R.move_of(args.path)
        if move and args.report:
            raise UsageError(f"--report: {args.path} is the {move.metadata['segment']} move, not a trial: give the "
                             f"run folder (its summary.json reports the move)")
        bus = _replay_outputs(args, stack)        # every output checked (the bus opened) before the replay
        if move:
            print(f"{args.path}: the {move.metadata['segment']} move of run {move.metadata['run_id']}, {move.cycles} "
                  f"cycles ({move.cycles * float(move.metadata['sample_period']):.2f} s): not a trial, so no trial "
                  f"figures; --csv, --candump and --can-out export it")
        else:
            result = R.replay(args.path, progress=progress, workers=drawing)
            for note in result.notes:
                print(f"note: {note}", file=sys.stderr)
            summary = result.summary
            print(f"{summary['controller']} (λ = {summary['lambda']:g}) run {summary['run_id']} on {summary['rig']}, "
                  f"git {summary['git_revision'][:12]}")
            print("\n".join(R.table(summary)))
            if args.report:
                R.write_report(result, args.report, summary["controller"], drawing)
                print(f"wrote {args.report}/summary.json and plots")
        paths = run_paths(args.path)
        if args.csv:
            from .log.export import write_csv
            written = write_csv(paths, args.csv, progress=progress)
            print(f"wrote {len(written)} CSV files to {args.csv}/")
        if args.candump:
            from .log.export import write_candump
            count = write_candump(paths, args.candump, args.candump_channel, progress=progress)
            print(f"wrote {count} frames to {args.candump}")
        if bus is not None:
            from .log.resend import resend
            sent = resend(paths, bus, speed=args.speed, direction=args.direction, progress=progress)
            print(f"sent {sent['frames_sent']} frames to {args.can_out} (latest {sent['max_late_s'] * 1e3:.1f} ms "
                  f"behind the recorded timing)")
    return 0


def _replay_outputs(args, stack: contextlib.ExitStack):
    """Refuse a replay's outputs before the replay runs (minutes for a long run): the report and
    CSV folders, the candump file, and the --can-out bus, opened here (returned, or None)."""
    import can

    from .app.output import output_file, output_folder
    if args.report:
        output_folder(args.report, args.report, args.overwrite)
    if args.csv:
        output_folder(args.csv, args.csv, args.overwrite)
    if args.candump:
        output_file(args.candump, args.overwrite)
    if not args.can_out:
        return None
    interface, _, channel = args.can_out.partition(":")
    if not channel:
        raise UsageError(f"--can-out wants INTERFACE:CHANNEL (e.g. socketcan:vcan0), got {args.can_out!r}")
    if interface not in can.interfaces.VALID_INTERFACES:
        from .config.reader import did_you_mean
        known = sorted(can.interfaces.VALID_INTERFACES)
        raise UsageError(f"--can-out: {interface!r} is not a python-can interface"
                         + (did_you_mean(interface, known) or f" ({', '.join(known)})"))
    if args.speed <= 0:
        raise UsageError(f"--speed must be positive, got {args.speed:g}")
    return stack.enter_context(can.Bus(interface=interface, channel=channel))


def cmd_doctor(args) -> int:
    from .app.doctor import Check, diagnose
    from .config import ConfigError

    from .rig import drives_running

    try:
        experiment = _load(args)
    except ConfigError as exc:           # the first check a rig fails: said as doctor says any other
        print(f"scara-hil doctor {args.config}:\n{Check('configuration', False, str(exc)).line()}\n"
              f"the configuration is refused: not ready to arm", file=sys.stderr)
        return NOT_READY
    with drives_running(experiment) as experiment:
        checks = diagnose(experiment)
    print(f"scara-hil doctor {args.config} ({experiment.bus.interface}:{experiment.bus.channel}):")
    print("\n".join(c.line() for c in checks))
    failed = [c for c in checks if not c.ok]
    print(f"{len(failed)} of {len(checks)} checks failed: not ready to arm" if failed else "ready to arm")
    return NOT_READY if failed else 0


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("scara-hil")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def cmd_init(args) -> int:
    from .config.bundled import CONFIGS, DRIVERS, copy_bundled

    clashes = [args.dir / source.name / p.name for source in (CONFIGS, DRIVERS) for p in source.iterdir()
               if (args.dir / source.name / p.name).exists()]
    if clashes and not args.overwrite:
        print(f"scara-hil init: {clashes[0]} exists (and {len(clashes) - 1} more); --overwrite to replace them",
              file=sys.stderr)
        return REFUSED
    written = copy_bundled(args.dir)
    print(f"wrote {len(written)} files into {args.dir}/configs and {args.dir}/drivers; try:\n"
          f"  scara-hil simulate {args.dir / 'configs' / 'paper.yaml'}")
    return 0


def _rates(text: str) -> list[int]:
    try:
        rates = [int(r) for r in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected rates in Hz, e.g. 400,1000,2000") from None
    if not rates or min(rates) <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: rates must be positive")
    return rates


def cmd_dbc(args) -> int:
    from .app.doctor import drive_scalings
    from .can.dbc import cyclic_database

    experiment = _load(args)
    scalings = drive_scalings(experiment) if args.units_from_drives else None
    text = cyclic_database(experiment.bus.drives, scalings).as_dbc_string()
    if args.out:
        args.out.write_text(text)
        print(f"wrote {args.out}")
    else:
        print(text)
    return 0


def cmd_bench(args) -> int:
    import json

    from .app.bench import bench
    from .loop.realtime import describe_realtime

    progress = None if args.json else (lambda text: print(f"bench: {text} …", file=sys.stderr, flush=True))
    f = bench(_load(args), args.seconds, tuple(args.rates), progress)
    if args.json:
        print(json.dumps(f, indent=1, default=str))
        return 0
    phases = f["host_phases"]
    print(f"host work per cycle {f['host_cycle_us']:.1f} µs ({f['ratios_to_period']['host_cycle_us']:.3f} of "
          f"{f['period_us']:.0f} µs): " + ", ".join(f"{name} {phases[name + '_us']:.1f}" for name in
                                                   ("wire", "state", "controller", "checks", "log"))
          + f"; canopen's PDO path for the wire alone {phases['canopen_pdo_path_us']:.1f} µs, whole / canopen "
          f"{phases['whole_over_canopen']:.2f}; controller step {f['controller_step_us']:.1f} µs; medians")
    print("wake-up latency, µs (p50 and p99: median over the 1-s trials); floor: the same clock with no work")
    print(f"{'rate':>7} {'drives':<12} {'overruns':>8} {'stale':>6} {'p50':>6} {'p99':>6} {'max':>7} "
          f"{'floor p99':>9} {'ratio':>6} {'cyclictest p99':>14} {'bus load':>8}")
    for rate in args.rates:
        floor = f["floor"][rate]
        cyclic = floor.get("cyclictest", {}).get("p99_us")
        for where in ("in_process", "own_process"):
            r = f[where][rate]
            if not r["cycles"]:
                print(f"{rate:>4} Hz {where.replace('_', ' '):<12} stopped before its first trial ended: {r['fault']}")
                continue
            print(f"{rate:>4} Hz {where.replace('_', ' '):<12} {r['overruns']:>8} {r['stale_cycles']:>6} "
                  f"{r['latency_p50_us']:>6.0f} {r['latency_p99_us']:>6.0f} {r['latency_max_us']:>7.0f} "
                  f"{floor['p99_us']:>9.0f} {r['latency_p99_us'] / floor['p99_us']:>6.2f} "
                  f"{'' if cyclic is None else f'{cyclic:.0f}':>14} {f['bus_load'][rate]:>8.1%}"
                  + (f"  stopped: {r['fault']}" if r["fault"] else "" if r["sustained"] else "  not sustained"))
    print(f"highest rate sustained with drives in their own process (≤ 0.1 % overruns, no fault): "
          f"{f['max_rate_hz']} Hz; the floor alone wakes a period late or more in "
          + ", ".join(f"{f['floor'][rate]['late_share']:.2%} of cycles at {rate} Hz" for rate in args.rates))
    print(f"logging: p99 {f['log_overhead_p99']:.2f}× at {args.rates[0]} Hz (drives in their own process; median of "
          f"{len(f['log_pairs'][args.rates[0]])} pairs of runs without and with the log)")
    print(f"real-time set-up: {describe_realtime(f['own_process'][args.rates[0]]['realtime'])}")
    return 0


_STARTED = time.monotonic()
COMPILING = ("simulate", "run", "experiment", "sweep", "bench", "identify", "replay", "doctor", "dbc")   # load kernels


def _command_time() -> str:
    return f"{time.monotonic() - _STARTED:.1f} s"


def main(argv: list[str] | None = None) -> int:
    global _STARTED
    _STARTED = time.monotonic()
    args = _parser().parse_args(argv)
    if args.command in COMPILING:
        from ._numba_cache import announce_cold_cache
        announce_cold_cache()
    try:
        return {"init": cmd_init, "simulate": cmd_simulate, "experiment": cmd_experiment, "run": cmd_run, "replay": cmd_replay,
                "doctor": cmd_doctor, "dbc": cmd_dbc, "bench": cmd_bench, "sweep": cmd_sweep,
                "identify": cmd_identify}[args.command](args)
    except KeyboardInterrupt:
        print("scara-hil: interrupted", file=sys.stderr)
        return INTERRUPTED
    except Exception as exc:
        said = refusal(exc)
        if said is None:
            raise                        # not a refusal: a defect, shown whole
        status, line = said
        print(f"scara-hil: {line}", file=sys.stderr)
        return status


if __name__ == "__main__":
    sys.exit(main())
