"""Each subcommand's arguments and the function in app/ that does its work: cli.py builds its
parser from SUBCOMMANDS and calls COMMANDS' function. Here, beside the commands but importing
none of them, so that `scara-hil --help` and `--version` answer at once (~0.1 s): each command
imports what it uses (numba, can, matplotlib, pandas …) only when it runs."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..config.names import COMPARED, CONTROLLERS

CONFIG_HELP = "a configuration file (YAML), e.g. configs/paper.yaml"
NO_PROGRESS_HELP = "no progress bar (for logs and CI)"


def _rates(text: str) -> list[int]:
    try:
        rates = [int(r) for r in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected rates in Hz, e.g. 400,1000,2000") from None
    if not rates or min(rates) <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: rates must be positive")
    return rates


def _init_arguments(init: argparse.ArgumentParser) -> None:
    init.add_argument("dir", type=Path, help="where to write them (created)")
    init.add_argument("--overwrite", action="store_true", help="replace files of the same name")


def _simulate_arguments(sim: argparse.ArgumentParser) -> None:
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


def _run_arguments(run: argparse.ArgumentParser) -> None:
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


def _replay_arguments(rep: argparse.ArgumentParser) -> None:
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


def _doctor_arguments(doc: argparse.ArgumentParser) -> None:
    doc.add_argument("config", type=Path, help=CONFIG_HELP)


def _dbc_arguments(dbc: argparse.ArgumentParser) -> None:
    dbc.add_argument("config", type=Path, help=CONFIG_HELP)
    dbc.add_argument("--out", type=Path, help="default: print it")
    dbc.add_argument("--overwrite", action="store_true", help="replace an existing file at --out (refused otherwise)")
    dbc.add_argument("--units-from-drives", action="store_true", help="start the drives (as doctor does) and "
                     "scale the signals to joint units from what they report; default: wire units")


def _bench_arguments(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("config", type=Path, nargs="?", default=Path("paper"),
                       help=CONFIG_HELP + "; default: the bundled paper")
    bench.add_argument("--seconds", type=int, default=5, help="length of each paced run and floor measurement")
    bench.add_argument("--rates", type=_rates, default=[400, 1000, 2000], metavar="HZ,HZ,...",
                       help="the rates to try (default 400,1000,2000; each must give whole samples per trial)")
    bench.add_argument("--json", action="store_true", help="one JSON object instead of the table")


def _sweep_arguments(swp: argparse.ArgumentParser) -> None:
    swp.add_argument("config", type=Path, help=CONFIG_HELP)
    swp.add_argument("--grid", action="append", default=[], metavar="KEY=VALUES",
                     help="a key and its values: a,b,c (YAML each; [20,10],[40,20] is two lists), LOW:HIGH:COUNT "
                          "(evenly spaced), or xF,xG (the configured value times F, G); repeatable, every "
                          "combination is a point")
    swp.add_argument("--sample", action="append", default=[], metavar="KEY=LOW:HIGH",
                     help="a key drawn uniformly from [LOW, HIGH] at each of --samples draws (per grid point)")
    swp.add_argument("--samples", type=int, default=0, metavar="N", help="random draws of the --sample keys")
    swp.add_argument("--seed", type=int, default=0, help="seed of the random draws")
    swp.add_argument("--trials", type=int, metavar="N", help="trials at every point (default: the configuration's)")
    swp.add_argument("--rig-model", choices=("can", "direct"), help="as simulate's; default: the configuration's")
    swp.add_argument("--ray", metavar="ADDRESS", help="run the points as Ray tasks on the cluster at ADDRESS "
                                                      "(host:port, or auto); default: all local cores")
    swp.add_argument("--workers", type=int, help="local processes (default: one per core)")
    swp.add_argument("--chunk", type=int, help="points per task (default: about 4 tasks per worker, at most 25)")
    swp.add_argument("--out", type=Path, help="the study's folder (default: logs/sweep); a rerun into the same "
                                              "folder skips the points it finished")
    swp.add_argument("--retry-failed", action="store_true", help="on a rerun, run the points that failed again")
    swp.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)


def _identify_arguments(ide: argparse.ArgumentParser) -> None:
    ide.add_argument("run", type=Path, help="a run folder (trial_NNNN.mcap)")
    ide.add_argument("--config", type=Path, help="the configuration whose robot the figures are compared with and "
                                                 "whose lengths the nominal block keeps (default: the run's own)")
    ide.add_argument("--cutoff", type=float, default=20.0, metavar="HZ",
                     help="zero-phase low-pass of q, q̇ and τ before differentiating (default 20 Hz)")
    ide.add_argument("--out", type=Path, help="the nominal: block (YAML, and the fit beside it as .png); "
                                              "default: RUN/identified.yaml")
    ide.add_argument("--overwrite", action="store_true", help="replace an earlier identification at --out")


def _compare_arguments(cmp: argparse.ArgumentParser) -> None:
    cmp.add_argument("config", type=Path, help=CONFIG_HELP)
    cmp.add_argument("--controllers", default=",".join(COMPARED), metavar="KIND,KIND,...",
                     help=f"which, in order, among {', '.join(CONTROLLERS)} (default: {','.join(COMPARED)})")
    cmp.add_argument("--trials", type=int, help="default: the configuration's")
    where = cmp.add_mutually_exclusive_group()
    where.add_argument("--rig-model", choices=("can", "direct"), help="in simulation, as simulate's; default: the "
                                                                     "configuration's")
    where.add_argument("--rig", choices=("can",), help="through the drives on the configuration's bus instead, "
                                                      "unpaced (virtual: emulated in-process)")
    cmp.add_argument("--out", type=Path, help="default: logs/compare (or -2, -3, … when taken)")
    cmp.add_argument("--overwrite", action="store_true", help="replace a comparison already in --out")
    cmp.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)


def _experiment_arguments(exp: argparse.ArgumentParser) -> None:
    exp.add_argument("config", type=Path, help=CONFIG_HELP)
    exp.add_argument("--trials", type=int, help="default: the configuration's")
    exp.add_argument("--out", type=Path, help="default: logs/paper (or -2, -3, … when taken)")
    exp.add_argument("--overwrite", action="store_true", help="replace an experiment already in --out")
    exp.add_argument("--no-progress", action="store_true", help=NO_PROGRESS_HELP)


# name, its arguments, the line `scara-hil -h` gives it; in the order -h lists them
def _drive_info_arguments(info: argparse.ArgumentParser) -> None:
    info.add_argument("file", type=Path, help="a drive description (drivers/NAME.yaml) or a vendor's EDS or DCF")
    info.add_argument("--node", type=int, default=1, help="the node id the file's $NODEID defaults take, and the "
                      "drive read with --interface (default 1)")
    info.add_argument("--interface", help="python-can interface (socketcan, virtual, …): also read the same "
                      "from the live drive by SDO")
    info.add_argument("--channel", help="python-can channel, with --interface (e.g. can0)")


SUBCOMMANDS = [
    ("init", _init_arguments,
     "editable copies of the bundled configurations and drive files in DIR (DIR/configs, "
     "DIR/drivers)"),
    ("simulate", _simulate_arguments,
     "one controller in simulation, no bus (by default the CAN rig's command delay and "
     "quantization are modelled; --rig-model direct for the plant alone)"),
    ("run", _run_arguments,
     "the learning experiment through the device (CAN drives), paced by the wall clock"),
    ("replay", _replay_arguments,
     "a run's figures from its trial logs; export them; send its CAN frames again"),
    ("doctor", _doctor_arguments,
     "is the rig ready to arm? interface, drives, heartbeats, limits, real-time set-up, "
     "each explained"),
    ("drive-info", _drive_info_arguments,
     "what the host would take from a drive's file, offline: identity, the object behind each "
     "role, each unit and where it comes from, modes, default and cyclic mapping, what a "
     "profile must still supply"),
    ("dbc", _dbc_arguments,
     "the rig's cyclic frames (SYNC, RPDOs, TPDOs) as a DBC file for CAN tools"),
    ("bench", _bench_arguments,
     "the loop's timing against drives in-process and in their own process beside the "
     "machine's floor, the highest sustained rate, the log's cost, the bus load"),
    ("sweep", _sweep_arguments,
     "a study: the configured controller against PD in simulation at every point of a grid "
     "(and/or random samples) over configuration keys; resumable"),
    ("identify", _identify_arguments,
     "the arm's parameters (the identifiable combinations of θ, friction included) by "
     "least squares from a run's logs; writes a nominal: block"),
    ("experiment", _experiment_arguments,
     "every run of the configuration's `runs`, the paper's figures 4–7 and a report"),
    ("compare", _compare_arguments,
     "learning controllers side by side (the paper's and the classic ILC laws) on the same "
     "plant, disturbance and seed: a table per trial, the figures, a summary per controller"),
]


# name -> (module of app/, its function, figure workers forked before the module is imported:
# they import matplotlib while the command loads; None: none forked early, 0: one per CPU)
COMMANDS = {"init": ("init", "command", None), "simulate": ("simulate", "simulate_command", 0),
            "experiment": ("simulate", "experiment_command", 0), "run": ("run", "command", None),
            "replay": ("replay", "command", 0), "doctor": ("doctor", "command", None),
            "dbc": ("doctor", "dbc_command", None), "drive-info": ("drive_info", "command", None), "bench": ("bench", "command", None),
            "sweep": ("sweep", "command", 1), "identify": ("identify", "command", 0),
            "compare": ("compare", "command", 0)}
COMPILING = ("simulate", "run", "experiment", "sweep", "bench", "identify", "replay", "doctor", "dbc", "compare")   # load kernels
