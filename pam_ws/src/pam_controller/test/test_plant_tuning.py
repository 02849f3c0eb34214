"""SMCBNDO tuned for one identified plant (pam_controller.analysis.plant_tuning): the uncertainty
set, the certification against the linearised loop, the fallback to the shipped set, and the choice
on draw 5 of scripts/identification_accuracy.py (its true coefficients as the model; the round trip
with the fitted ones is in test_identification_round_trip.py)."""

import numpy as np
import pytest

from pam_controller.analysis import plant_tuning as pt
from pam_controller.analysis.loop import SmcLaw, loop_radius
from pam_controller.sim import defaults
from pam_model.coefficients import FIELDS, NOMINAL, perturbed_batch


@pytest.fixture(scope="module")
def hw():
    sim = defaults.load_defaults(defaults.HARDWARE_DEFAULTS).at_rate(125.0)
    return sim, sim.controller_spec("smcbndo", "sine")


def _draw(i: int):
    rng = np.random.default_rng(2025)
    return [perturbed_batch(NOMINAL, 1, 0.2, rng)[0] for _ in range(i + 1)][i]


def test_uncertainty_plants_stay_within_their_bounds():
    unc = pt.Uncertainty(force=0.01, stiffness=0.03, damping=0.2, samples=20, seed=4)
    plants = unc.plants(NOMINAL)
    assert len(plants) == 21 and plants[0] == NOMINAL
    bound = {"F": 0.01, "K": 0.03, "B": 0.2}
    for c in plants[1:]:
        for f in FIELDS:
            rel = getattr(c, f) / getattr(NOMINAL, f) - 1.0
            assert abs(rel) <= (0.0 if f == "p_break" else bound[f[0]]) + 1e-12
    assert plants[1:] == unc.plants(NOMINAL)[1:]  # seeded


def test_certify_is_the_worst_radius_of_the_loop(hw):
    sim, spec = hw
    p = spec.smc
    ops = pt.uncertainty_points(_draw(5), pt.Uncertainty(samples=2), spec, sim.mass_kg)
    rho, rho_m = pt.certify(ops, sim, spec, p, [p.lambda_per_s], [p.boundary_layer_mps],
                            p.pressure_loop_gain, gain_margin=1.3)
    ls = pt.loop_spec(sim, spec, p.pressure_loop_gain)
    worst = max(float(loop_radius(op, ls, SmcLaw(p.lambda_per_s, op.smc_gain_mps2(p, True)
                                                 / p.boundary_layer_mps))) for op in ops)
    assert rho[0, 0] == pytest.approx(worst, rel=1e-12)
    assert rho_m[0, 0] > rho[0, 0]  # more gain, less stable here


def test_nominal_with_the_population_spread_keeps_the_shipped_set(hw):
    # +-20 %: no design of the grid is certified (the shipped set itself has rho 1.09 there), so
    # the step reduces to the shipped tuning.
    sim, spec = hw
    result = pt.tune_for_plant(NOMINAL, sim, spec, pt.POPULATION)
    assert not result.retuned and result.params == spec.smc
    assert result.certified_count == 0 and result.shipped_radius > 1.0


def test_draw_5_is_retuned_to_a_certified_design_that_tracks_better(hw):
    sim, spec = hw
    plant = _draw(5)
    result = pt.tune_for_plant(plant, sim, spec)
    assert result.retuned
    p = result.params
    ops = pt.uncertainty_points(plant, pt.DEMONSTRATED, spec, sim.mass_kg)
    rho, rho_m = pt.certify(ops, sim, spec, p, [p.lambda_per_s], [p.boundary_layer_mps],
                            p.pressure_loop_gain)
    assert rho[0, 0] <= 0.99 and rho_m[0, 0] < 1.0
    assert result.shipped_radius > 1.0  # the shipped set is not certified on this plant set
    tuned = pt.simulated_sine_rms([plant], [plant], sim, spec, p)[0]
    nominal = pt.simulated_sine_rms([plant], [NOMINAL], sim, spec, spec.smc)[0]
    assert tuned < result.shipped_rms_m and tuned <= nominal


def test_the_target_bounds_certify_too_little_on_draw_5(hw):
    # With the identification *targets* (B within 25 %) as the uncertainty, only low-gain designs
    # are certified on draw 5, none tracks better than the shipped set: the shipped set is kept.
    sim, spec = hw
    result = pt.tune_for_plant(_draw(5), sim, spec, pt.IDENTIFICATION_TARGETS)
    assert not result.retuned and result.params == spec.smc
