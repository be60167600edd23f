"""`scara-hil replay`: a run's figures from its trial logs, and its exports (CSV, candump, the
frames resent on a bus), every output checked before the replay starts."""
from __future__ import annotations

import contextlib
import sys

import can

from ..analysis import log_replay as R
from ..analysis.drawing import Drawing
from ..config.yaml_reader import did_you_mean
from ..errors import UsageError
from ..log import run_paths
from .output import output_file, output_folder


def command(args, drawing: Drawing) -> int:
    """`scara-hil replay`: its workers read the trial files, then draw the report."""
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
        raise UsageError("replay: give a trial file or run folder, or --compare RUN_A RUN_B")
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
            from ..log.export import write_csv
            written = write_csv(paths, args.csv, progress=progress)
            print(f"wrote {len(written)} CSV files to {args.csv}/")
        if args.candump:
            from ..log.export import write_candump
            count = write_candump(paths, args.candump, args.candump_channel, progress=progress)
            print(f"wrote {count} frames to {args.candump}")
        if bus is not None:
            from ..log.resend import resend
            sent = resend(paths, bus, speed=args.speed, direction=args.direction, progress=progress)
            print(f"sent {sent['frames_sent']} frames to {args.can_out} (latest {sent['max_late_s'] * 1e3:.1f} ms "
                  f"behind the recorded timing)")
    return 0


def _replay_outputs(args, stack: contextlib.ExitStack):
    """Refuse a replay's outputs before the replay runs (minutes for a long run): the report and
    CSV folders, the candump file, and the --can-out bus, opened here (returned, or None)."""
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
        known = sorted(can.interfaces.VALID_INTERFACES)
        raise UsageError(f"--can-out: {interface!r} is not a python-can interface"
                         + (did_you_mean(interface, known) or f" ({', '.join(known)})"))
    if args.speed <= 0:
        raise UsageError(f"--speed must be positive, got {args.speed:g}")
    return stack.enter_context(can.Bus(interface=interface, channel=channel))
