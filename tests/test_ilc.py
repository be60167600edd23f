"""The classic learning laws against their theory, on a linear plant where each one's trial-to-trial
error contraction is known in closed form: per harmonic ω of the period, in periodic operation,
    Arimoto PD-type   e⁺ = (1 − (Γp + Γd c) P e^{jωλ}) e       (c: the velocity's factor)
    Q-filtered        e⁺ = Q (1 − γ (c + a) P e^{jωλ}) e      inside Q's band
    norm-optimal      e⁺ = r / (|P|² + r) e                     (Amann, Owens, Rogers)
The laws' updates are checked there; that step() applies its law between trials, as the loop
calls it, is checked on its own."""
from dataclasses import replace

import numpy as np
import pytest

from scara_hil.config import ConfigError
from scara_hil.config.names import ILC_CONTROLLERS
from scara_hil.control.ilc import ArimotoILC, NormOptimalILC, QFilteredILC, make_ilc
from scara_hil.control.loop_model import LoopModel, loop_model

T = 0.0025


def first_order_plant(m: int, pole: float, gain: float, delay: int) -> LoopModel:
    """q = P u per joint, P(z) = gain z^-(1+delay) / (1 − pole z⁻¹), folded over the period; q̇
    the backward difference of q over T (so its factor is c = (1 − e^{−jω}) / T exactly)."""
    n = np.arange(m)
    h = np.zeros(m)
    h[1 + delay:] = gain * pole ** (n[1 + delay:] - 1 - delay)
    impulse = np.zeros((m, 2, 2))
    impulse[:, 0, 0], impulse[:, 1, 1] = h, 0.5 * h
    velocity = (impulse - np.roll(impulse, 1, axis=0)) / T
    return LoopModel(impulse, velocity, m * T, delay)


def drive(law, model: LoopModel, reference: np.ndarray, trials: int) -> list[np.ndarray]:
    """The law's trial-to-trial update against the linear plant in periodic operation: each
    trial's error e = reference − P u for that trial's u; the errors of every trial. (That
    step() applies exactly this update between trials is test_step_applies_the_update_...)."""
    m = model.samples
    lag = (np.arange(m)[:, None] - np.arange(m)[None, :]) % m
    p, pv = model.impulse[lag], model.velocity[lag]          # (m, m, 2, 2) circular convolutions
    ref_d = (reference - np.roll(reference, 1, axis=0)) / T
    u = np.zeros((m, 2))
    errors = []
    for _ in range(trials):
        e, ed = reference - np.einsum("jiab,ib->ja", p, u), ref_d - np.einsum("jiab,ib->ja", pv, u)
        errors.append(e)
        u = law.update(u, e, ed)
    return errors


def ratios(errors: list[np.ndarray], joint: int) -> np.ndarray:
    """Per harmonic: |e_{k+1}(ω)| / |e_k(ω)| for the last two trials."""
    a, b = (np.fft.rfft(errors[i][:, joint]) for i in (-2, -1))
    return np.abs(b) / np.abs(a)


@pytest.fixture
def linear(paper):
    """The paper's experiment with no initial feedforward and wide bounds, and a linear plant."""
    spec = replace(paper.controller, initial_feedforward="zero", feedforward_bound=np.full(2, 1e9))
    experiment = replace(paper, controller=spec)
    model = first_order_plant(experiment.samples_per_trial, pole=0.9, gain=2e-3, delay=1)
    m = experiment.samples_per_trial
    t = np.arange(m) * T
    reference = np.stack([1e-3 * np.sin(2 * np.pi * t) + 2e-4 * np.sin(2 * np.pi * 7 * t),
                          5e-4 * np.cos(2 * np.pi * 3 * t) + 1e-4 * np.sin(2 * np.pi * 25 * t)], axis=1)
    return experiment, model, reference


def harmonic_factor(model: LoopModel, joint: int) -> tuple[np.ndarray, np.ndarray]:
    """(P, c) per harmonic for one joint: the plant's response and the velocity's factor."""
    m = model.samples
    w = 2 * np.pi * np.arange(m // 2 + 1) / m
    return np.fft.rfft(model.impulse[:, joint, joint]), (1 - np.exp(-1j * w)) / T


HARMONICS = [1, 3, 7, 25]       # the reference's own: the only ones with error to measure


@pytest.mark.parametrize("gain_d", [[0.0, 0.0], [1.0, 0.5]], ids=["P-type", "PD-type"])
def test_p_and_pd_type_contract_each_harmonic_by_their_closed_form_factor(linear, gain_d):
    experiment, model, reference = linear
    law = ArimotoILC(experiment, input_delay=1, gain_p=[40.0, 20.0], gain_d=gain_d, lead=2)
    errors = drive(law, model, reference, 6)
    m = model.samples
    for joint in range(2):
        p, c = harmonic_factor(model, joint)
        n = np.arange(len(p))
        predicted = np.abs(1 - (law.gain_p[joint] + law.gain_d[joint] * c) * p * np.exp(2j * np.pi * n * 2 / m))
        measured = ratios(errors, joint)
        inside = [h for h in HARMONICS if np.abs(np.fft.rfft(reference[:, joint]))[h] > 1e-9]
        np.testing.assert_allclose(measured[inside], predicted[inside], rtol=1e-6)
        assert predicted[inside].max() < 1          # and these gains do contract there


def test_q_filtered_contracts_inside_its_band_by_the_closed_form_and_designs_a_contracting_gain(linear):
    experiment, model, reference = linear
    law = QFilteredILC(experiment, input_delay=1, cutoff_hz=10.0, model=model)
    assert law.design.contraction < 1
    errors = drive(law, model, reference, 6)
    m, a = model.samples, experiment.controller.a
    for joint in range(2):
        p, c = harmonic_factor(model, joint)
        n = np.arange(len(p))
        predicted = np.abs(1 - law.gain[joint] * (c + a) * p * np.exp(2j * np.pi * n * law.lead / m))
        measured = ratios(errors, joint)
        inside = [h for h in HARMONICS if h <= 10 and np.abs(np.fft.rfft(reference[:, joint]))[h] > 1e-9]
        outside = [h for h in HARMONICS if h > 10 and np.abs(np.fft.rfft(reference[:, joint]))[h] > 1e-9]
        np.testing.assert_allclose(measured[inside], predicted[inside], rtol=1e-6)
        np.testing.assert_allclose(measured[outside], 1.0, rtol=1e-9)      # Q learns nothing there
        assert predicted[inside].max() <= law.design.contraction + 1e-12


def test_norm_optimal_contracts_by_r_over_p_squared_plus_r_and_its_error_norm_never_grows(linear):
    experiment, model, reference = linear
    law = NormOptimalILC(experiment, input_delay=1, weight_change=[2e-4, 5e-5], model=model)
    errors = drive(law, model, reference, 4)
    norms = [np.linalg.norm(e) for e in errors]
    assert all(b < a for a, b in zip(norms, norms[1:]))
    assert norms[-1] < 0.5 * norms[0]
    for joint, r in enumerate(law.weight_change):
        p, _ = harmonic_factor(model, joint)
        predicted = r / (np.abs(p) ** 2 + r)
        inside = [h for h in HARMONICS if np.abs(np.fft.rfft(reference[:, joint]))[h] > 1e-9]
        np.testing.assert_allclose(ratios(errors, joint)[inside], predicted[inside], rtol=1e-6)


def test_the_loop_model_is_the_pd_loops_static_gain_and_decays_within_a_period(paper):
    """At 0 Hz the PD loop holds q = (Γ a)⁻¹ u; and the folded response has settled."""
    model = loop_model(paper, delay=1)
    spec = paper.controller
    np.testing.assert_allclose(model.frequency_response()[0].real, np.linalg.inv(spec.Gamma * spec.a), atol=1e-9)
    assert np.abs(model.frequency_response()[0].imag).max() < 1e-12


def test_a_q_filter_that_cannot_contract_is_refused_with_its_frequency(paper):
    """The paper's own learning gain β L with lead 2 and nothing filtered below 150 Hz: the CAN
    loop's phase past ~60 Hz makes the error there grow (what paper.yaml's Q-filter note
    measured as the torque's build-up)."""
    ilc = replace(paper.controller.ilc, gain=paper.controller.beta * np.diag(paper.controller.L), lead=2,
                  cutoff_hz=150.0)
    experiment = replace(paper, controller=replace(paper.controller, ilc=ilc))
    with pytest.raises(ConfigError, match=r"controller\.ilc.*≥ 1 at \d+ Hz"):
        experiment.with_controller("ilc-q")
    with pytest.raises(ConfigError, match=r"controller\.ilc.*≥ 1 at \d+ Hz.*binomial Q"):
        replace(experiment, controller=replace(experiment.controller, ilc=replace(ilc, lead=0))).with_controller("rc")


@pytest.mark.parametrize("kind", ILC_CONTROLLERS)       # every classic kind the command line offers
def test_each_kind_is_built_from_the_configuration(paper, kind):
    law = make_ilc(paper.with_controller(kind), input_delay=1)
    assert law.lead == (law.design.lead if kind in ("ilc-q", "rc") else 0 if kind == "noilc" else 2)
    if kind == "ilc-p":
        assert not law.gain_d.any()


@pytest.mark.parametrize("kind", ["ilc-pd", "ilc-q", "noilc"])
def test_step_applies_the_update_between_trials_to_what_it_was_fed(paper, kind):
    """Over trial 1 the law is fed errors; over trial 2 it puts out update(u₁, e₁, ė₁) within the
    feedforward bound, beside the PD feedback Γ(ė + a e) of each sample's own error."""
    law = make_ilc(paper.with_controller(kind), input_delay=1)
    m, table = paper.samples_per_trial, paper.trajectory.sampled(T)
    rng = np.random.default_rng(3)
    e, ed = rng.normal(0, 1e-3, (m, 2)), rng.normal(0, 1e-2, (m, 2))
    first = np.array([law.step(j, table[j, 0] - e[j], table[j, 1] - ed[j], *table[j]).tau_o for j in range(m)])
    expected = np.clip(law.update(first, e, ed), -law.bound, law.bound)
    for j in range(m):
        out = law.step(m + j, table[j, 0], table[j, 1], *table[j])
        np.testing.assert_allclose(out.tau_o, expected[j], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out.tau_fb, np.zeros(2), atol=1e-12)      # on the reference: no feedback
        np.testing.assert_allclose(out.total, out.tau_fb + out.tau_o)
    np.testing.assert_allclose(law.learning_state(5)[2], expected[5])


def run_on_the_can_rig_model(experiment, kind: str, trials: int):
    """The law through the loop on the direct device with the CAN rig model (the drives' delay
    and quantization): what `simulate` and `compare` run it on."""
    from scara_hil.device.direct import DirectDevice
    from scara_hil.loop.cycles import run_trials
    from scara_hil.sim.rig_model import rig_model
    variant = replace(experiment, trials=trials).with_controller(kind)
    records = []
    result = run_trials(variant, DirectDevice(variant, rig_model(variant, "can")), trials, pace=False,
                        on_trial=records.append)
    return result, np.array([r.metrics for r in records])


def test_p_type_learning_on_e_grows_as_its_factor_predicts_until_the_soft_limit_stops_it(paper):
    """On the CAN loop, q lags u by up to 180°: P-type learning on e has |1 − γ e^{jωλ} P| ≥ 1
    from 1 Hz on (1.07 there, the trajectory's own frequency), and the error grows from trial to
    trial until the tracking limit ends the run in the safe stop."""
    from scara_hil.control.ilc import QDesign
    from scara_hil.trial.columns import PEAK_TAU, RMS_E
    model = loop_model(paper, delay=1)
    law = make_ilc(paper.with_controller("ilc-p"), input_delay=1)
    with pytest.raises(ValueError, match=r"≥ 1 from 1 Hz"):
        QDesign(model.frequency_response(), model.harmonics_hz(), np.ones(len(model.harmonics_hz())), law.gain_p,
                law.lead, samples=model.samples)
    result, metrics = run_on_the_can_rig_model(paper, "ilc-p", 60)
    assert result.fault is not None and result.fault.kind == "limit" and len(metrics) < 60
    growth = metrics[3:, RMS_E] / metrics[2:-1, RMS_E]            # joint 1, trial over trial
    assert np.median(growth) > 1.05 and np.all(growth > 1.0)
    assert np.all(metrics[:, PEAK_TAU:PEAK_TAU + 2] <= paper.torque_limit + 1e-9)     # never past the limits


def test_the_q_filtered_law_keeps_its_torque_vibration_and_error_flat_over_1000_trials(paper):
    """Where P-type learning on e runs away (above), the Q-filtered law on the same CAN rig model
    keeps its torque above 20 Hz and its error where they were after trial 20, 1000 trials on."""
    from scara_hil.trial.columns import HF_TAU, RMS_E
    result, metrics = run_on_the_can_rig_model(paper, "ilc-q", 1000)
    assert result.fault is None and len(metrics) == 1000
    early, late = metrics[20:40], metrics[-20:]
    for column in (HF_TAU, HF_TAU + 1):
        assert np.median(late[:, column]) < 1.15 * np.median(early[:, column])
    for column in (RMS_E, RMS_E + 1):
        assert np.median(late[:, column]) < 1.5 * np.median(early[:, column])


def test_repetitive_control_contracts_each_period_by_q_times_its_factor(linear):
    """Repetitive control learns at every sample of one continuous motion, so it is driven
    through step() against the linear plant in time (its causal impulse response over the whole
    history of u): from one period to the next the error at each of the reference's strong
    harmonics falls by |Q(ω)(1 − γ e^{jωλ}(c + a) P)|, Q = cos²(ω/2) (a transient's leakage between
    harmonics leaves each period's ratio a few % off: the median over periods is taken)."""
    from scara_hil.control.ilc import RepetitiveControl
    experiment, model, reference = linear
    law = RepetitiveControl(experiment, input_delay=1, taps=1, model=model)
    m, periods, a = model.samples, 8, experiment.controller.a
    h = np.stack([model.impulse[:, 0, 0], model.impulse[:, 1, 1]], axis=1)      # causal, decayed in a period
    r = np.tile(reference, (periods, 1))
    u, e = np.zeros((periods * m, 2)), np.zeros((periods * m, 2))
    zero = np.zeros(2)
    for k in range(periods * m):
        past = u[max(0, k - m + 1):k][::-1]                  # u(k − 1), u(k − 2), …
        e[k] = r[k] - np.einsum("ij,ij->j", h[1:len(past) + 1], past)
        ed = (e[k] - e[k - 1]) / T if k > 0 else zero
        u[k] = law.step(k, zero - e[k], zero - ed, zero, zero, zero).tau_o
    spectra = np.abs(np.fft.rfft(e.reshape(periods, m, 2), axis=1))
    w = 2 * np.pi * np.arange(m // 2 + 1) / m
    for joint, strong in ((0, (1, 7)), (1, (3,))):
        p, c = harmonic_factor(model, joint)
        predicted = np.abs(np.cos(w / 2) ** 2 * (1 - law.gain[joint] * (c + a) * p * np.exp(1j * w * law.lead)))
        measured = np.median(spectra[3:, :, joint] / spectra[2:-1, :, joint], axis=0)
        np.testing.assert_allclose(measured[list(strong)], predicted[list(strong)], rtol=0.05)
        assert predicted[list(strong)].max() < 1


def test_the_lifted_model_along_a_reference_that_stands_still_is_the_loops_circulant_one(paper):
    """Two derivations of G: linearised sample by sample along the reference (derivatives of the
    inverse dynamics), and the constant-configuration loop's impulse response made circulant. On a
    reference at rest at one configuration they are the same matrix."""
    from types import SimpleNamespace
    from scara_hil.control.loop_model import lifted_along_reference
    m = paper.samples_per_trial
    still = np.zeros((m, 3, 2))
    still[:, 0] = [0.3, -0.6]
    resting = SimpleNamespace(trajectory=SimpleNamespace(sampled=lambda dt: still, period=paper.trajectory.period),
                              nominal=paper.nominal, controller=paper.controller, sample_period=paper.sample_period)
    along = lifted_along_reference(resting, delay=1)
    circulant = loop_model(resting, delay=1).lifted()
    np.testing.assert_allclose(along, circulant, atol=1e-9 * np.abs(circulant).max())
    moving = lifted_along_reference(paper, delay=1)          # and the paper's moving reference is not
    assert 1e-4 < np.linalg.norm(moving - loop_model(paper, delay=1).lifted()) / np.linalg.norm(moving) < 0.05


def test_the_command_line_offers_the_kinds_the_controllers_are():
    """config/names.py names them without imports (for --help); control/ is where they are."""
    from scara_hil.config.names import COMPILED_CONTROLLERS
    from scara_hil.control.controller import MODES
    from scara_hil.control.spec import COMPILED_KINDS
    assert COMPILED_CONTROLLERS == COMPILED_KINDS == tuple(MODES)


@pytest.mark.parametrize("samples", [125, 126])
def test_the_design_s_lead_phase_holds_for_a_period_of_odd_samples_too(samples):
    """A plant that is a pure delay of 20 samples, learned with lead 20 and γ = 1.9: the lead
    cancels the delay at every harmonic, so |1 − γ| = 0.9 exactly, for an odd period (a 0.5 s
    period at 4 ms: 125 samples) as for an even one. The rfft's length alone gives 124 for 125."""
    from scara_hil.control.ilc import QDesign
    n = np.arange(samples // 2 + 1)
    delay = np.exp(-2j * np.pi * n * 20 / samples)
    response = delay[:, None, None] * np.eye(2)[None]
    design = QDesign(response, n / 0.5, np.ones(len(n)), 1.9, 20, samples=samples)
    np.testing.assert_allclose(design.factors(design.gain, 20), 0.9, rtol=1e-12)
