"""A researcher's own controller (controller.class) through the emulated CAN drives, under the
same limits and fault path as the paper's; examples/p_type_learning.py is the one shipped."""
from dataclasses import replace

import numpy as np
import pytest

from scara_hil.config import ConfigError, load_experiment
from scara_hil.control import TorqueComponents
from scara_hil.loop.cycles import run_trials
from tests.conftest import ROOT

EXAMPLE = ROOT / "examples" / "p_type_learning.yaml"


@pytest.fixture(autouse=True)
def from_the_root(monkeypatch):
    monkeypatch.chdir(ROOT)            # "importable from where scara-hil runs"


class Absurd:
    """Commands a million N·m, whatever happens."""

    def __init__(self, experiment, input_delay=0, torque=1e6):
        self.torque = np.array([torque, -torque])

    def step(self, k, q, qd, q_des, qd_des, qdd_des):
        zero = np.zeros(2)
        return TorqueComponents(self.torque, zero, zero, self.torque, zero)


def with_class(tmp_path, target, params="{}"):
    path = tmp_path / "c.yaml"
    path.write_text(f"extends: {ROOT / 'configs' / 'paper.yaml'}\ntrials: 1\n"
                    f"controller: {{class: \"{target}\", params: {params}}}\n")
    return load_experiment(path)


def test_the_example_controller_learns_over_the_emulated_drives(rig):
    r = rig(load_experiment(EXAMPLE))
    result = run_trials(r.experiment, r.device, 6, pace=False)
    assert result.fault is None
    rms = np.array([t.metrics[:2] for t in result.trials])
    assert np.all(rms[-1] < 0.5 * rms[0]), rms


def test_an_absurd_torque_from_a_users_controller_is_clamped_before_the_wire(rig, tmp_path):
    exp = with_class(tmp_path, "tests.integration.test_own_controller:Absurd")
    exp = exp.with_plant(safety=replace(exp.safety, soft_position=None, soft_velocity=None, max_tracking_error=0.05))
    r = rig(exp)
    result = run_trials(r.experiment, r.device, 1, pace=False)
    assert result.fault.kind == "limit"                     # the arm ran away: the tracking limit stopped it
    wire = {0: [], 1: []}                                   # every target torque the host sent, joint N·m
    rated = [d.scaling.rated_torque_nm for d in r.emulator.drives]
    while (msg := r.injector.recv(timeout=0)) is not None:
        if msg.arbitration_id in (0x201, 0x202):
            j = msg.arbitration_id - 0x201
            wire[j].append(int.from_bytes(msg.data[2:4], "little", signed=True) * rated[j] / 1000)
    for j in (0, 1):                                        # clamped to each joint's limit, and at it
        assert wire[j] and max(abs(t) for t in wire[j]) == pytest.approx(exp.torque_limit[j])
    assert all(d.applied_torque == 0 for d in r.emulator.drives)           # and the safe stop ran


def test_a_controller_class_that_cannot_be_imported_is_refused_by_name(tmp_path):
    with pytest.raises(ConfigError, match=r"controller\.class: cannot import 'no_such_package\.module'"):
        with_class(tmp_path, "no_such_package.module:Class")
    with pytest.raises(ConfigError, match=r"controller\.class: .* has no class 'Nope' with a step\(\) method"):
        with_class(tmp_path, "examples.p_type_learning:Nope")


def test_a_users_controller_reaches_simulate_and_run_from_the_command_line(tmp_path, capsys):
    from scara_hil.cli import main

    assert main(["simulate", str(EXAMPLE), "--trials", "3", "--out", str(tmp_path / "sim"), "--no-progress"]) == 0
    assert main(["run", str(EXAMPLE), "--trials", "2", "--no-pacing", "--out", str(tmp_path / "run"),
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "examples.p_type_learning:PTypeLearning over can" in out and "simulation: none for this controller" in out
