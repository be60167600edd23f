"""scara-hil identify: the arm's base parameters from a run over the CAN rig (the emulated
drives integrate the configuration's arm, an independent path from the regressor's), the
combinations a SCARA cannot tell apart, and a nominal block that gives back what was found."""
import numpy as np
import pytest
import yaml

from scara_hil.analysis.identification import identify
from scara_hil.cli import main
from scara_hil.config import load_experiment, load_plant
from tests.conftest import PAPER


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The paper's sinusoid over the virtual bus, disturbance off (it would be indistinguishable
    from the arm's own torque along a periodic motion)."""
    folder = tmp_path_factory.mktemp("identify")
    config = folder / "nodist.yaml"
    config.write_text(yaml.safe_dump({
        "extends": str(PAPER),
        "disturbance": {"periodic": {"cos": [[0.0, 0.0], [0.0, 0.0]], "sin": [[0.0, 0.0], [0.0, 0.0]]},
                        "bound": 0.0}}))
    assert main(["run", str(config), "--trials", "3", "--no-pacing", "--no-progress", "--out", str(folder / "run")]) == 0
    return config, folder / "run"


def test_the_base_parameters_match_the_emulated_arm(run):
    config, folder = run
    result = identify(folder)
    assert result.input_delay == 1                                  # CST: from the run's metadata
    assert result.names == ["m1·lc1² + m2·l1² + I1", "m2·lc2² + I2", "m2·l1·lc2", "k1", "k2", "p1", "p2"]
    assert result.unidentifiable == ["m2·l1²", "I1", "I2"]
    truth = result.combination @ load_plant(config).robot.theta()
    error = np.abs(result.estimate - truth) / np.abs(truth)
    assert np.all(error < 0.05), dict(zip(result.names, error.round(4)))
    assert np.all(error[[0, 2, 3, 5, 6]] < 0.01)        # the large ones: the inertia of joint 1, coupling, friction
    assert result.condition < 20 and np.all(result.residual_rms < 0.2)


def test_the_command_delay_matters_and_the_logged_one_fits_best(run):
    _, folder = run
    residuals = {d: identify(folder, input_delay=d).residual_rms.sum() for d in (0, 1, 2)}
    assert min(residuals, key=residuals.get) == 1 and residuals[0] > 2 * residuals[1]


def test_the_nominal_block_gives_back_the_identified_parameters(run, tmp_path, capsys):
    config, folder = run
    out = tmp_path / "identified.yaml"
    assert main(["identify", str(folder), "--config", str(config), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "m1·lc1² + m2·l1² + I1" in printed and "not identifiable on their own" in printed
    variant = tmp_path / "with-identified.yaml"
    variant.write_text(yaml.safe_dump({"extends": str(config), **yaml.safe_load(out.read_text())}))
    nominal = load_experiment(variant).nominal.theta()
    result = identify(folder)
    assert result.combination @ nominal == pytest.approx(result.estimate, rel=1e-4)
    # the fit's figure, drawn from the series the residual was computed on
    assert out.with_suffix(".png").stat().st_size > 10_000 and "identified.png (the fit)" in printed
    left = result.torque - result.predicted
    np.testing.assert_allclose(np.sqrt(np.mean(left ** 2, axis=0)), result.residual_rms, rtol=1e-12)
    assert len(result.t) == result.samples and np.all(np.diff(result.t) > 0)


def test_a_folder_without_logs_is_refused_in_one_line(tmp_path, capsys):
    assert main(["identify", str(tmp_path)]) == 2
    assert "no trial logs" in capsys.readouterr().err
