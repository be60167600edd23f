"""scara-hil: simulate one controller, or run the paper's whole experiment."""
from __future__ import annotations

import argparse
import gc
import sys
import time
from importlib import import_module

# Only what the parser needs is imported here: `--help` and `--version` answer at once, and each
# command imports what it uses (numba, can, matplotlib, pandas … load in the command).
from .app.parsers import COMMANDS, COMPILING, SUBCOMMANDS
from .errors import INTERRUPTED, refusal


def _command(commands, name: str, help: str) -> argparse.ArgumentParser:
    """A subcommand whose help page opens with what it does (its line in `scara-hil -h`)."""
    return commands.add_parser(name, help=help, description=help)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scara-hil", description=__doc__)
    parser.add_argument("--version", action="version", version=f"scara-hil {_version()}")
    commands = parser.add_subparsers(dest="command", required=True)
    for name, arguments, help in SUBCOMMANDS:
        arguments(_command(commands, name, help))
    return parser


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("scara-hil")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def main(argv: list[str] | None = None) -> int:
    started = time.monotonic()
    args = _parser().parse_args(argv)
    args.started = started
    if args.command in COMPILING:
        from ._numba_cache import announce_cold_cache
        announce_cold_cache()
    from .analysis.drawing import Drawing

    module, function, early_workers = COMMANDS[args.command]
    try:
        with Drawing(early_workers or None) as drawing:
            if early_workers is not None:
                drawing.start()
            command = getattr(import_module(f".app.{module}", __package__), function)
            return command(args, drawing)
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


def command_line() -> int:
    """The console script: main(), then the heap is left to the process's exit, whose last
    collections would walk numba's and matplotlib's objects once more (~0.1 s after every
    command). Not in main(), which a test or a notebook calls in a process that goes on."""
    status = main()
    gc.freeze()
    return status


if __name__ == "__main__":
    sys.exit(command_line())
