"""Bad configurations are refused before anything runs, naming the file and the key."""
import subprocess
import sys

import pytest

from scara_hil.config import ConfigError
from scara_hil.config import config_files, load_experiment
from tests.conftest import PAPER


def refused(path, key, *fragments):
    with pytest.raises(ConfigError) as info:
        load_experiment(path)
    message = str(info.value)
    assert str(path) in message and f"{key}:" in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_paper_configuration_loads(paper):
    assert paper.samples_per_trial == 400
    assert paper.trials == 25
    assert paper.controller.Gamma.diagonal().tolist() == pytest.approx([24.6, 12.6])


def test_missing_key(write_config):
    refused(write_config({"controller.beta": None}), "controller.beta", "missing")


def test_wrong_type(write_config):
    refused(write_config({"controller.a": "three"}), "controller.a", "must be a number")
    refused(write_config({"trials": 2.5}), "trials", "integer")


def test_negative_mass(write_config):
    refused(write_config({"robot.link2.mass": -3.88}), "robot.link2.mass", "positive")


def test_gain_not_positive_definite(write_config):
    refused(write_config({"controller.L": [[40.0, 50.0], [50.0, 20.0]]}), "controller.L", "positive definite")
    refused(write_config({"controller.L": [40.0, -1.0]}), "controller.L", "positive definite")
    refused(write_config({"controller.S": [[1.0, 2.0], [3.0, 4.0]]}), "controller.S", "10 diagonal entries")


def test_lambda_out_of_range(write_config):
    refused(write_config({"controller.lambda": -0.1}), "controller.lambda")
    refused(write_config({"controller.lambda": 0.2}), "controller.lambda", "α", "remark 4")


@pytest.mark.parametrize("key, value, message", [
    ("learning_decay_after", -1, "must be at least 0"),
    ("learning_decay_after", 2.5, "must be an integer"),
    ("learning_decay_floor", 0.0, "must be positive"),
    ("learning_decay_floor", 1.5, "must be at most 1"),
])
def test_falling_gains_out_of_range(write_config, key, value, message):
    with pytest.raises(ConfigError, match=f"controller.{key}: .*{message}"):
        load_experiment(write_config({f"controller.{key}": value}))


def test_lbar_not_positive_definite_for_proposition_1(write_config):
    # 2λ/β D outweighs I + L when β is tiny: L̄ = I + L − (2λ/β) D fails.
    refused(write_config({"controller.lambda": 0.05, "controller.beta": 0.001}), "controller.L",
            "Proposition 1")


def test_lbar_not_positive_definite_for_proposition_2(write_config):
    # A fast adaptation (small S) makes Y_e S⁻¹ Y_eᵀ exceed I + L inside the checked error box.
    refused(write_config({"controller.kind": "adaptive", "controller.S": [0.01] * 10}), "controller.S",
            "Proposition 2")


def test_sigma0_too_small_when_lambda_positive(write_config):
    refused(write_config({"controller.lambda": 0.02, "controller.sigma0": 1.0}), "controller.sigma0", "σ0")


def test_misspelt_key(write_config):
    refused(write_config({"controller.betta": 0.6}), "controller.betta", "unknown key")


def test_trajectory_not_periodic(write_config):
    refused(write_config({"trajectory.frequency": 1.5}), "trajectory.kind", "not periodic")


def test_sample_period_not_dividing_the_period(write_config):
    refused(write_config({"sample_period": 0.003}), "sample_period", "whole number")


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_experiment(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_experiment(bad)


def test_cli_refuses_with_a_message_not_a_traceback(write_config, tmp_path):
    path = write_config({"robot.link1.mass": -1})
    proc = subprocess.run([sys.executable, "-m", "scara_hil.cli", "simulate", str(path),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "robot.link1.mass" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()     # refused before anything ran


def test_a_configuration_extends_another_and_keeps_its_relative_paths(tmp_path):
    (tmp_path / "sub").mkdir()
    derived = tmp_path / "sub" / "derived.yaml"
    derived.write_text(f"extends: {PAPER}\nsample_period: 0.005\nbus: {{channel: vcan9}}\ncontroller: {{beta: 0.3}}\n")
    exp = load_experiment(derived)
    base = load_experiment(PAPER)
    assert exp.sample_period == 0.005 and exp.bus.channel == "vcan9" and exp.controller.beta == 0.3
    assert exp.bus.interface == base.bus.interface and exp.controller.L.tolist() == base.controller.L.tolist()
    assert exp.bus.drives[0].description.path == base.bus.drives[0].description.path   # the base's ../drivers/…


def test_extends_a_missing_file_names_it(tmp_path):
    derived = tmp_path / "derived.yaml"
    derived.write_text("extends: nowhere.yaml\n")
    refused(derived, "extends", "'nowhere.yaml': no such file beside derived.yaml", "paper")


@pytest.mark.parametrize("name", ["paper", "paper.yaml"])
def test_a_users_file_anywhere_extends_a_bundled_configuration_by_name(tmp_path, name):
    mine = tmp_path / "my-rig.yaml"
    mine.write_text(f"extends: {name}\ntrials: 3\n")
    exp, base = load_experiment(mine), load_experiment(PAPER)
    assert exp.trials == 3 and exp.sample_period == base.sample_period
    assert exp.bus.drives[0].description.path == base.bus.drives[0].description.path    # the package's drivers/
    assert [p.name for p in config_files(mine)] == ["my-rig.yaml", "paper.yaml"]       # kept beside a run's logs


def test_a_drive_key_bus_defaults_cannot_take_is_refused_under_its_own_name(write_config):
    message = refused(write_config({"bus.defaults.mode_of_operation": 10}), "bus.defaults.mode_of_operation",
                      "unknown key", "drive, eds")
    assert "joints[0]" not in message


def test_drives_in_a_child_process_need_a_bus_two_processes_share(write_config):
    refused(write_config({"bus.emulator.spawn": True}), "bus.emulator.spawn",
            "the virtual bus does not cross processes", "udp_multicast")
    spawned = load_experiment(write_config({"bus.emulator.spawn": True, "bus.interface": "udp_multicast",
                                            "bus.channel": "ff11::1"}))
    assert spawned.bus.emulator.spawn and spawned.bus.emulator.process_id is None


@pytest.mark.parametrize("changes, fragments", [
    ({"trajectory.amplitude": [2.2, -0.3]}, ("spans [-2.2, 2.2] rad on joint 1", "soft_limits.position [-2, 2]")),
    ({"trajectory.amplitude": [1.5, -0.3]}, ("peaks at 9.42 rad/s on joint 1", "soft_limits.velocity 8")),
    ({"robot.torque_limit": [40.0, 200.0]}, ("on joint 1", "beyond torque_limit 40 N·m")),
])
def test_a_trajectory_beyond_the_limits_is_refused_by_name_not_by_a_controller_condition(write_config, changes,
                                                                                        fragments):
    """With the paper's runs: list (an adaptive run among them), the amplitude is blamed, not S."""
    refused(write_config(changes), "trajectory", *fragments)


def test_a_trajectory_beyond_the_limits_is_refused_by_simulate_doctor_and_run(write_config, capsys):
    from scara_hil.cli import main

    path = write_config({"trajectory.amplitude": [1.5, -0.3]})
    for command, status in (("simulate", 2), ("run", 2), ("doctor", 4)):
        assert main([command, str(path)]) == status
        assert "trajectory: the trajectory peaks at 9.42 rad/s" in capsys.readouterr().err


def test_a_misspelt_interface_is_a_configuration_error_with_the_nearest_name(write_config, capsys):
    from scara_hil.cli import main

    path = write_config({"bus.interface": "sockcan"})
    refused(path, "bus.interface", "'sockcan' is not one of", "did you mean socketcan?")
    assert main(["run", str(path)]) == 2 and "configuration refused" in capsys.readouterr().err
    assert main(["doctor", str(path)]) == 4
    err = capsys.readouterr().err
    assert "[FAIL] configuration" in err and "did you mean socketcan?" in err and "not ready to arm" in err


def test_a_bundled_name_is_read_even_beside_a_folder_of_that_name(tmp_path, monkeypatch):
    """`scara-hil simulate paper` where an earlier `--out paper` made ./paper: the bundled
    configuration, not 'cannot read: Is a directory'."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").mkdir()
    assert load_experiment("paper").trials == load_experiment(PAPER).trials


def test_a_unit_may_name_the_drives_own_object_and_one_not_in_its_eds_is_refused(write_config):
    from scara_hil.drive.profile import ObjectRef

    named = load_experiment(write_config({"bus.defaults.units": {"counts_per_rev": "0x608F:1"}}))
    assert all(d.units.counts_per_rev == ObjectRef(0x608F, 1) for d in named.bus.drives)
    refused(write_config({"bus.defaults.units": {"rated_torque_nm": "0x3001:5"}}), "rated_torque_nm",
            "'0x3001:5'", "an object of the drive's EDS")


def test_a_drives_max_torque_policy_is_read_and_a_wrong_one_named(tmp_path):
    config = tmp_path / "keep.yaml"
    config.write_text("extends: paper\nbus:\n  defaults: {max_torque: keep_lower}\n  emulator: {max_torque: [300, 20000]}\n")
    experiment = load_experiment(config, figure_runs=False)
    assert [p.max_torque for p in experiment.bus.drives] == ["keep_lower", "keep_lower"]
    assert experiment.bus.emulator.max_torque == (300, 20000)
    config.write_text("extends: paper\nbus:\n  defaults: {max_torque: lower}\n")
    with pytest.raises(ConfigError, match="max_torque: 'lower' is not one of write, keep_lower"):
        load_experiment(config, figure_runs=False)
