"""SlidingModeController: gain law (eqs. 19, 39), reaching condition, K branch, clamp, batching."""

import dataclasses

import numpy as np
import pytest

from pam_controller.interfaces import ControlInput, Controller
from pam_controller.nominal import GAP_OFFSET_PA, NominalModel
from pam_controller.smc import (
    PAPER_GAMMA,
    SlidingModeController,
    SmcParams,
    paper_boundary_layer_mps,
)
from pam_model import model
from pam_model.coefficients import NOMINAL
from pam_model.plant import PlantBatch

RNG_SEED = 20100610


def random_inputs(rng, n, observer=True):
    """Random but physical samples: x in the stroke, pressures in the working range."""
    return ControlInput(
        reference_m=rng.uniform(0.0, 0.04, n),
        reference_velocity_mps=rng.uniform(-0.05, 0.05, n),
        reference_acceleration_mps2=rng.uniform(-1.0, 1.0, n),
        position_m=rng.uniform(0.0, 0.04, n),
        velocity_mps=rng.uniform(-0.2, 0.2, n),
        pressure_pa=rng.uniform(150e3, 300e3, n),
        disturbance_n=rng.uniform(-5.0, 5.0, n) if observer else None,
    )


def model_terms(nominal, inp, branch, direction):
    f, b = nominal.drift_and_gain(inp.position_m, inp.velocity_mps, branch, direction)
    return f, b


@pytest.mark.parametrize("use_observer", [False, True])
def test_gain_equals_the_bound_of_eq19_eq39(use_observer):
    rng = np.random.default_rng(RNG_SEED)
    n = 500
    params = SmcParams(f_star_floor_mps2=3.0, d_max_floor_n=0.5)
    nominal = NominalModel(NOMINAL)
    ctl = SlidingModeController(params, nominal, n, use_observer=use_observer)
    inp = random_inputs(rng, n)
    out = ctl.update(inp)
    direction = np.where(out.inflating, 1, -1)
    np.testing.assert_array_equal(direction, model.motion_direction(inp.velocity_mps))
    f, _ = model_terms(nominal, inp, out.k_branch, direction)
    e_rate = inp.velocity_mps - inp.reference_velocity_mps
    d_hat = inp.disturbance_n if use_observer else 0.0
    u = -f + inp.reference_acceleration_mps2 - params.lambda_per_s * e_rate - d_hat / 1.0
    f_star = np.maximum(params.f_star_fraction * np.abs(f), params.f_star_floor_mps2)
    d_max = np.maximum(0.1 * np.abs(d_hat), 0.5) if use_observer else 0.0
    k = (f_star + params.b_star * np.abs(u) + d_max + params.eta_mps2) / (1 - params.b_star)
    np.testing.assert_allclose(out.gain_mps2, k, rtol=1e-12)
    np.testing.assert_allclose(out.sliding_variable_mps,
                               e_rate + params.lambda_per_s * (inp.position_m - inp.reference_m))


@pytest.mark.parametrize("use_observer", [False, True])
def test_reaching_condition_holds_for_every_plant_within_the_bounds(use_observer):
    """Outside the layer, s s' <= -eta |s| for any f, b, d with |f - f_hat| <= F*,
    b = (1 + D) b_hat, |D| <= B*, |d - d_hat| <= Dmax (eqs. 15, 16, 32, 38-40)."""
    rng = np.random.default_rng(RNG_SEED + 1)
    n = 4000
    params = SmcParams(boundary_layer_mps=0.01, max_pressure_pa=1e6, min_pressure_pa=0.0)
    nominal = NominalModel(NOMINAL)
    ctl = SlidingModeController(params, nominal, n, use_observer=use_observer)
    inp = random_inputs(rng, n)
    out = ctl.update(inp)
    direction = np.where(out.inflating, 1, -1)
    f_hat, b_hat = model_terms(nominal, inp, out.k_branch, direction)
    f_star = params.f_star_fraction * np.abs(f_hat)
    f_true = f_hat + f_star * rng.choice([-1.0, 1.0], n) * rng.uniform(0.9, 1.0, n)
    b_true = b_hat * (1.0 + params.b_star * rng.choice([-1.0, 1.0], n) * rng.uniform(0.9, 1.0, n))
    d_hat = inp.disturbance_n if use_observer else 0.0
    d_max = 0.1 * np.abs(d_hat) if use_observer else 0.0
    d_true = d_hat + d_max * rng.uniform(-1.0, 1.0, n)
    e_rate = inp.velocity_mps - inp.reference_velocity_mps
    s = out.sliding_variable_mps
    s_rate = (f_true + b_true * out.pressure_unsaturated_pa + d_true
              - inp.reference_acceleration_mps2 + params.lambda_per_s * e_rate)
    outside = np.abs(s) >= params.boundary_layer_mps
    assert outside.mean() > 0.9
    assert np.all(out.pressure_unsaturated_pa[outside] > 0.0)  # no clamp in play
    margin = s[outside] * s_rate[outside] + params.eta_mps2 * np.abs(s[outside])
    assert np.all(margin <= 1e-9 * np.abs(s[outside]) * out.gain_mps2[outside])
    # ...and the bound is tight: with the worst-case plant the margin reaches zero.
    assert margin.max() > -0.2 * params.eta_mps2 * np.abs(s[outside]).max()


def test_chosen_branch_is_consistent_with_the_commanded_pressure():
    rng = np.random.default_rng(RNG_SEED + 2)
    n = 3000
    nominal = NominalModel(NOMINAL)
    params = SmcParams()
    ctl = SlidingModeController(params, nominal, n)
    inp = random_inputs(rng, n, observer=False)
    out = ctl.update(inp)
    np.testing.assert_array_equal(out.k_branch, nominal.branch(out.pressure_pa))
    assert {1, 2} <= set(np.unique(out.k_branch))
    # The command is eq. 20 evaluated on that branch, except in the gap where it is p_break.
    direction = np.where(out.inflating, 1, -1)
    e_rate = inp.velocity_mps - inp.reference_velocity_mps
    s = out.sliding_variable_mps
    candidates = []
    for branch in (1, 2):
        f, b = model_terms(nominal, inp, branch, direction)
        u = -f + inp.reference_acceleration_mps2 - params.lambda_per_s * e_rate
        k = (params.f_star_fraction * np.abs(f) + params.b_star * np.abs(u)
             + params.eta_mps2) / (1 - params.b_star)
        candidates.append((u - k * np.clip(s / params.boundary_layer_mps, -1, 1)) / b)
    p1, p2 = (np.clip(c, 0.0, 300e3) for c in candidates)
    pb = NOMINAL.p_break
    gap = (p1 > pb) & (p2 <= pb)
    assert 0 < gap.sum() < n // 10  # the gap exists but is rare
    on_branch = np.where(out.k_branch == 2, candidates[1], candidates[0])
    np.testing.assert_allclose(out.pressure_unsaturated_pa[~gap], on_branch[~gap], rtol=1e-10)
    np.testing.assert_array_equal(out.pressure_pa[~gap], np.clip(on_branch, 0.0, 300e3)[~gap])
    # In the gap: p_break on the side that errs towards s = 0.
    expected_gap = np.where(s[gap] < 0, pb + GAP_OFFSET_PA, pb)
    np.testing.assert_array_equal(out.pressure_pa[gap], expected_gap)
    np.testing.assert_array_equal(out.k_branch[gap], np.where(s[gap] < 0, 2, 1))


def _both_branches_case(nominal):
    """At x = xd = 20 mm, at rest, s = 0: P_j = (A - f_j) / b_j. Choose A inside the drop of the
    model acceleration at the break, where both branches have a consistent solution."""
    x = 0.02
    pb = NOMINAL.p_break
    a_at_break = []
    for branch in (1, 2):
        f, b = nominal.drift_and_gain(x, 0.0, branch, 1)
        a_at_break.append(f + b * pb)
    assert a_at_break[1] < a_at_break[0]  # K jumps up at the break: the acceleration drops
    demand = 0.5 * (a_at_break[0] + a_at_break[1])
    return x, demand


@pytest.mark.parametrize("measured, expected", [(120e3, 1), (290e3, 2)])
def test_both_branches_consistent_prefers_the_measured_branch(measured, expected):
    nominal = NominalModel(NOMINAL)
    x, demand = _both_branches_case(nominal)
    ctl = SlidingModeController(SmcParams(), nominal, 1)
    out = ctl.update(ControlInput(x, 0.0, demand, x, 0.0, measured))
    assert out.k_branch[0] == expected
    assert nominal.branch(out.pressure_pa)[0] == expected


def test_continuous_k_model_on_the_surface_needs_no_tie_rule():
    """With K continuous and s = 0 the model acceleration is continuous and increasing in P, so
    exactly one branch is consistent: the measured pressure (the tie rule) cannot matter."""
    nominal = NominalModel(NOMINAL, k_model="continuous")
    rng = np.random.default_rng(RNG_SEED + 3)
    n = 4000
    x = rng.uniform(0.0, 0.04, n)
    v = rng.uniform(-0.2, 0.2, n)
    ad = rng.uniform(-400.0, 400.0, n)  # demands spread over the whole pressure range
    outs = []
    for measured in (100e3, 290e3):
        ctl = SlidingModeController(SmcParams(), nominal, n)
        outs.append(ctl.update(ControlInput(x, v, ad, x, v, measured)))
        np.testing.assert_array_equal(outs[-1].sliding_variable_mps, 0.0)
        np.testing.assert_array_equal(outs[-1].k_branch, nominal.branch(outs[-1].pressure_pa))
    assert np.sum(np.abs(outs[0].pressure_pa - nominal.break_pressure_pa) < 10e3) > 50
    np.testing.assert_array_equal(outs[0].pressure_pa, outs[1].pressure_pa)
    # The paper's discontinuous K has ties there: the measured pressure decides some commands.
    paper = [SlidingModeController(SmcParams(), NominalModel(NOMINAL), n).update(
        ControlInput(x, v, ad, x, v, measured)) for measured in (100e3, 290e3)]
    assert np.any(paper[0].pressure_pa != paper[1].pressure_pa)


def test_clamp_and_saturated_flag():
    ctl = SlidingModeController(SmcParams(max_pressure_pa=280e3), NominalModel(NOMINAL), 3)
    out = ctl.update(ControlInput(0.01, 0.0, [2000.0, -2000.0, 0.0], 0.01, 0.0, 200e3))
    assert out.pressure_unsaturated_pa[0] > 280e3 and out.pressure_pa[0] == 280e3
    assert out.pressure_unsaturated_pa[1] < 0.0 and out.pressure_pa[1] == 0.0
    assert 0.0 < out.pressure_pa[2] < 280e3
    assert out.pressure_pa[2] == out.pressure_unsaturated_pa[2]
    np.testing.assert_array_equal(out.saturated, [True, True, False])


def test_batch_of_n_equals_n_single_controllers_over_several_samples():
    rng = np.random.default_rng(RNG_SEED + 4)
    n, steps = 6, 5
    nominal = NominalModel(NOMINAL)
    batch = SlidingModeController(SmcParams(), nominal, n, use_observer=True)
    singles = [SlidingModeController(SmcParams(), nominal, 1, use_observer=True) for _ in range(n)]
    for _ in range(steps):
        inp = random_inputs(rng, n)
        inp = dataclasses.replace(inp, velocity_mps=np.where(rng.random(n) < 0.3, 0.0,
                                                             inp.velocity_mps))
        out = batch.update(inp)
        for i, single in enumerate(singles):
            one = single.update(ControlInput(*(getattr(inp, f.name)[i]
                                               for f in dataclasses.fields(inp))))
            for name, value in out.as_dict().items():
                np.testing.assert_array_equal(value[i], getattr(one, name)[0], err_msg=name)


def test_direction_is_held_at_zero_velocity_and_by_the_deadband():
    ctl = SlidingModeController(SmcParams(direction_deadband_mps=0.01), NominalModel(), 1)
    seq = [(-0.05, False), (0.0, False), (0.005, False), (0.02, True), (-0.009, True)]
    for v, inflating in seq:
        out = ctl.update(ControlInput(0.01, 0.0, 0.0, 0.01, v, 200e3))
        assert bool(out.inflating[0]) is inflating


def test_names_protocol_and_observer_requirement():
    smc = SlidingModeController(SmcParams(), NominalModel())
    smcbndo = SlidingModeController(SmcParams(), NominalModel(), use_observer=True)
    assert (smc.name, smcbndo.name) == ("smc", "smcbndo")
    assert isinstance(smc, Controller)
    with pytest.raises(ValueError, match="disturbance_n"):
        smcbndo.update(ControlInput(0.01, 0.0, 0.0, 0.0, 0.0, 200e3))
    with pytest.raises(ValueError, match="position_m"):
        SlidingModeController(SmcParams(), NominalModel(), 2).update(
            ControlInput(0.01, 0.0, 0.0, np.zeros(3), 0.0, 200e3))


@pytest.mark.parametrize("field, value", [
    ("lambda_per_s", 0.0), ("boundary_layer_mps", -1.0), ("eta_mps2", 0.0), ("b_star", 1.0),
    ("f_star_fraction", -0.1), ("d_max_floor_n", float("nan")), ("max_pressure_pa", 0.0),
])
def test_invalid_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SmcParams(**{field: value})


def test_paper_boundary_layer_conversion():
    assert paper_boundary_layer_mps(PAPER_GAMMA["step"]) == 2.0
    assert paper_boundary_layer_mps(2.0, reading="mm") == pytest.approx(0.002)
    assert SmcParams.paper_sine(high_gain=True).boundary_layer_mps == 10.0
    assert SmcParams.paper_experiment().b_star == 0.2
    with pytest.raises(ValueError, match="reading"):
        paper_boundary_layer_mps(2.0, reading="in")


def test_sliding_variable_reaches_the_boundary_layer_in_finite_time_and_stays():
    """Closed loop, 0.5 ms, plants within the F*, B* bounds, friction as the unknown disturbance:
    |s| <= Gamma is reached before (|s0| - Gamma) / eta and kept (eqs. 19, 20)."""
    plants = [NOMINAL.scaled({"F1": 1.05, "K01": 0.95}),
              NOMINAL.scaled({"F1": 0.95, "B0i": 1.2, "K11": 1.05}),
              NOMINAL.scaled({"F0": 1.05, "B0d": 0.8, "K12": 0.9})]
    n, dt = len(plants), 0.0005
    params = SmcParams(boundary_layer_mps=0.5)
    nominal = NominalModel(NOMINAL)
    ctl = SlidingModeController(params, nominal, n)
    p0 = np.array([float(model.equilibrium_pressure(0.0, c, 1.0).pressure_pa) for c in plants])
    plant = PlantBatch(plants, mass_kg=1.0, friction=True)
    for _ in range(400):  # settle at x ~ 0 under the equilibrium pressure
        plant.step(p0, dt, 2)
    target = 0.008
    p, s_hist = p0, []
    for _ in range(int(1.0 / dt)):
        x, v = plant.position, plant.velocity
        out = ctl.update(ControlInput(target, 0.0, 0.0, x, v, p))
        s_hist.append(out.sliding_variable_mps)
        p = out.pressure_pa
        plant.step(p, dt, 2)
    s = np.array(s_hist)  # (T, N)
    gamma = params.boundary_layer_mps
    assert np.all(np.abs(s[0]) > gamma)
    bound_steps = (np.abs(s[0]) - gamma) / params.eta_mps2 / dt
    inside = np.abs(s) <= gamma
    first = inside.argmax(axis=0)
    assert np.all(inside.any(axis=0)) and np.all(first < bound_steps)
    for i in range(n):
        assert np.all(np.abs(s[first[i]:, i]) <= gamma * 1.001)


# --- options for the 125 Hz hardware loop (docs/TUNING_125HZ.md); all off by default ---------

def test_125hz_options_default_off():
    p = SmcParams()
    assert (p.pressure_loop_gain, p.reference_lead_s, p.break_aware) == (0.0, 0.0, False)
    assert p.state_prediction_s == 0.0


def test_pressure_loop_commands_target_plus_gain_times_pressure_error():
    rng = np.random.default_rng(RNG_SEED + 20)
    inp = random_inputs(rng, 64)
    plain = SlidingModeController(SmcParams(max_pressure_pa=1e6), NominalModel(NOMINAL), 64,
                                  use_observer=True).update(inp)
    looped = SlidingModeController(SmcParams(max_pressure_pa=1e6, pressure_loop_gain=3.0),
                                   NominalModel(NOMINAL), 64, use_observer=True).update(inp)
    want = np.clip(plain.pressure_pa + 3.0 * (plain.pressure_pa - inp.pressure_pa), 0.0, 1e6)
    np.testing.assert_allclose(looped.pressure_pa, want, rtol=1e-12)
    np.testing.assert_array_equal(looped.k_branch, plain.k_branch)  # the target's branch


def test_reference_lead_is_the_law_at_the_advanced_reference():
    rng = np.random.default_rng(RNG_SEED + 21)
    inp = random_inputs(rng, 64)
    lead = 0.01
    led = SlidingModeController(SmcParams(reference_lead_s=lead), NominalModel(NOMINAL), 64,
                                use_observer=True).update(inp)
    xd, vd, ad = inp.reference_m, inp.reference_velocity_mps, inp.reference_acceleration_mps2
    advanced = dataclasses.replace(inp, reference_m=xd + lead * vd + 0.5 * lead**2 * ad,
                                   reference_velocity_mps=vd + lead * ad)
    plain = SlidingModeController(SmcParams(), NominalModel(NOMINAL), 64,
                                  use_observer=True).update(advanced)
    np.testing.assert_allclose(led.pressure_pa, plain.pressure_pa, rtol=1e-12)


def test_state_prediction_is_the_law_at_the_model_predicted_state():
    """Tp ahead with a = f_hat + b_hat P_meas + d_hat / M on the measured pressure's branch."""
    rng = np.random.default_rng(RNG_SEED + 23)
    n, tp = 64, 0.008
    inp = random_inputs(rng, n)
    nominal = NominalModel(NOMINAL)
    predicted = SlidingModeController(SmcParams(state_prediction_s=tp), nominal, n,
                                      use_observer=True).update(inp)
    x, v = inp.position_m, inp.velocity_mps
    acc = (nominal.acceleration(x, v, inp.pressure_pa, np.sign(v))
           + inp.disturbance_n / nominal.mass_kg)
    ahead = dataclasses.replace(inp, position_m=x + tp * v + 0.5 * tp**2 * acc,
                                velocity_mps=v + tp * acc)
    plain = SlidingModeController(SmcParams(), nominal, n, use_observer=True).update(ahead)
    same = np.sign(ahead.velocity_mps) == np.sign(v)  # the direction comes from the measured x'
    assert same.sum() > n // 2
    np.testing.assert_allclose(predicted.pressure_pa[same], plain.pressure_pa[same], rtol=1e-12)
    off = SlidingModeController(SmcParams(), nominal, n, use_observer=True).update(inp)
    assert np.all(np.abs(off.error_m - predicted.error_m) > 0.0)


def test_break_aware_changes_nothing_away_from_the_break():
    rng = np.random.default_rng(RNG_SEED + 22)
    plain = SlidingModeController(SmcParams(), NominalModel(NOMINAL), 32, use_observer=True)
    aware = SlidingModeController(SmcParams(break_aware=True), NominalModel(NOMINAL), 32,
                                  use_observer=True)
    for _ in range(20):
        inp = dataclasses.replace(random_inputs(rng, 32), reference_m=rng.uniform(0, 0.01, 32),
                                  position_m=rng.uniform(0, 0.01, 32),
                                  pressure_pa=rng.uniform(150e3, 200e3, 32))
        a, b = plain.update(inp), aware.update(inp)
        far = (a.pressure_pa < 230e3) & ~a.saturated  # both candidates far below the break
        np.testing.assert_array_equal(a.pressure_pa[far], b.pressure_pa[far])


def test_break_aware_modulates_the_gap_to_the_average_acceleration():
    """A model whose K jumps down at the break (C2's lines) at 26 mm, at rest on the surface:
    no static pressure gives the demanded acceleration 0; the sigma-delta modulator alternates
    p_break and p_break + 1 Pa with the duty -a_1 / (a_2 - a_1) of the model's accelerations."""
    from pam_model.coefficients import C2

    nominal = NominalModel(C2)
    ctl = SlidingModeController(SmcParams(break_aware=True), nominal)
    inp = ControlInput(0.026, 0.0, 0.0, 0.026, 0.0, 240e3)
    highs = [ctl.update(inp).pressure_pa[0] > C2.p_break for _ in range(400)]
    a1 = float(model.acceleration(0.026, 0.0, C2.p_break, C2, 1.0))
    a2 = float(model.acceleration(0.026, 0.0, C2.p_break + GAP_OFFSET_PA, C2, 1.0))
    assert a1 < 0.0 < a2
    assert np.mean(highs) == pytest.approx(-a1 / (a2 - a1), abs=0.01)
    plain = SlidingModeController(SmcParams(), nominal)
    assert len({plain.update(inp).pressure_pa[0] for _ in range(5)}) == 1  # sign of s only
