"""Where the learned torque's vibration over the bus comes from: one small experiment per cause.

    python benchmarks/study_torque_vibration.py [--trials N] [--no-bus]

Each row changes one thing against the CAN rig model of configs/paper.yaml (simulate with the
drives' one-cycle command delay and wire quantization) and prints, at the last trial, the RMS
error and the RMS of the commanded torque above 20 Hz per joint, with τ_o's part of it. Joint
2's floor of ~0.25 N·m is not vibration: it is the Coulomb friction step at each velocity
reversal (a square wave of 1.73 N·m has 0.25 N·m RMS above 20 Hz), which the controller must
produce. The stale-cycle row runs over the virtual bus with the emulator dropping TPDOs, since
only the CAN device predicts a stale state. README, "Interpretations", quotes this output.
"""
import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from scara_hil.config import FaultSpec, load_experiment
from scara_hil.sim import simulate
from scara_hil.trial.columns import trial_rows
from scara_hil.sim.rig_model import rig_model

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"


def controller(exp, **changes):
    return replace(exp, controller=replace(exp.controller, **changes))


def row(name, metrics, width=58):
    """One line: the last trial's figures (metrics: the engine's array, or summary.json's trials)."""
    last = metrics[-1] if isinstance(metrics, list) else trial_rows(metrics[-1:])[0]
    e, hf, hf_o = last["rms_error_rad"], last["torque_hf_rms_nm"], last["tau_o_hf_rms_nm"]
    print(f"{name:{width}s} {e[0]:9.2e} {e[1]:9.2e} {hf[0]:7.3f} {hf[1]:7.3f} {hf_o[0]:7.3f} {hf_o[1]:7.3f}")


def bus_row(name, exp, faults, trials):
    """The same over the virtual bus, unpaced on the emulator's sync clock (deterministic: a
    dropped TPDO is a stale cycle after the unpaced feedback timeout), no policy stopping it."""
    from scara_hil.app.run import run_and_report

    emulator = replace(exp.bus.emulator, faults=tuple(FaultSpec.from_dict(f) for f in faults))
    no_policy = replace(exp.safety, stale_consecutive=0, stale_max=0, overrun_consecutive=0, overrun_max=0)
    run = replace(exp.with_plant(bus=replace(exp.bus, emulator=emulator), safety=no_policy), trials=trials)
    with tempfile.TemporaryDirectory() as out:
        trials = run_and_report(run, Path(out), pace=False, log=False)["trials"]
    row(f"{name} ({sum(t['stale_cycles'] for t in trials)} stale cycles)", trials)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=25)
    parser.add_argument("--no-bus", action="store_true", help="skip the stale-cycle rows (virtual bus)")
    args = parser.parse_args()
    exp = replace(load_experiment(CONFIG), trials=args.trials)
    old = controller(exp, boundary_layer=0.03, learning_filter_hz=0.0)     # main before the fix
    unfiltered = controller(exp, learning_filter_hz=0.0)
    can, direct = rig_model(exp, "can"), rig_model(exp, "direct")
    exact = dict(torque_step=np.zeros(2), position_step=np.zeros(2), velocity_step=np.zeros(2))
    print(f"trial {args.trials}, last trial: {'':34s} RMS e1    RMS e2    HF τ1   HF τ2  HF τo1  HF τo2")
    print("-- the cause (ε = 0.03 rad/s, as before the fix)")
    row("CAN model: one cycle of delay + quantization", simulate(old, record=False, rig="can").metrics)
    row("direct: neither", simulate(old, record=False, rig="direct").metrics)
    row("delay alone (exact wire)", simulate(old, record=False, rig=can._replace(**exact)).metrics)
    row("torque quantization alone (0.1 % of rated)", simulate(
        old, record=False, rig=direct._replace(torque_step=can.torque_step)).metrics)
    row("encoder quantization alone (2^20 counts/rev)", simulate(old, record=False, rig=direct._replace(
        position_step=can.position_step, velocity_step=can.velocity_step)).metrics)
    print("-- the robust term's gain ρ/ε beside Γ (CAN model, no Q-filter)")
    for d0 in (0.0, 0.1, 0.3, 1.0):
        row(f"d̂0 bound {d0:g} N·m, ε = 0.03 (gain ≤ {d0 / 0.03:.0f})",
            simulate(controller(old, d0_bound=d0), record=False, rig="can").metrics)
    for eps in (0.0, 0.01, 0.03, 0.1, 0.3, 1.0):
        row(f"ε = {eps:g} rad/s", simulate(controller(old, boundary_layer=eps), record=False, rig="can").metrics)
    print("-- the feedback Γ (CAN model, auto ε, no Q-filter)")
    for scale in (0.5, 1.0, 1.5, 2.0):
        row(f"Γ × {scale:g}", simulate(controller(unfiltered, Gamma=exp.controller.Gamma * scale), record=False,
                                       rig="can").metrics)
    print("-- the fix: auto ε (0.10 rad/s over CAN, 0.031 direct) and the Q-filter (60 Hz)")
    row("CAN model, auto ε, no Q-filter", simulate(unfiltered, record=False, rig="can").metrics)
    row("CAN model, ε = 0.03, Q-filter", simulate(controller(old, learning_filter_hz=60.0), record=False,
                                                  rig="can").metrics)
    row("CAN model, auto ε, Q-filter (paper.yaml)", simulate(exp, record=False, rig="can").metrics)
    row("direct, auto ε, Q-filter (paper.yaml)", simulate(exp, record=False, rig="direct").metrics)
    if not args.no_bus:
        print("-- stale-cycle prediction (virtual bus, unpaced; TPDOs dropped by the emulator)")
        tpdos = [0x180 + n for n in exp.bus.nodes] + [0x280 + n for n in exp.bus.nodes]
        for label, model in (("ε = 0.03", old), ("auto ε", exp)):
            bus_row(f"{label}, no drops", model, [], args.trials)
            bus_row(f"{label}, 0.5 % of TPDOs dropped", model,
                    [{"kind": "drop", "ids": tpdos, "rate": 0.005, "seed": 3}], args.trials)


if __name__ == "__main__":
    main()
