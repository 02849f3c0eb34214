"""Issue 5's round trip: identify a drawn plant from an offline protocol bag, then SMCBNDO with the
fitted coefficients as its model tracks the sine (eq. 45) on that plant at least as well as with
the nominal ones.

Plants: draws 1 and 5 of ``scripts/identification_accuracy.py`` (+-20 % of nominal,
``default_rng(2025)``, one set at a time), the quick protocol offline with the default sensor noise
(noise seed 11), fitted from the bag as ``scripts/fit`` does. Tracking as ``scripts/simulate
--scenario sine --controller smcbndo --rate 125`` runs it in hardware mode (the EPV, the sensors,
the command delay, d_hat one tick old), seed 0.

The target holds on draw 1 and not on draw 5, where the *true* coefficients track worse than the
nominal ones too: draw 5's F1 is 16 % above nominal, so the nominal model underestimates the gain
b = (F1 - K1 x) / M (by 16 % at the sine's bottom, x = 0) and its feedback acts 16 % stronger, and
this tuning's sine error falls with the loop gain (docs/IDENTIFICATION.md, "Round trip"). The
tests check that mechanism (swapping the nominal F1 into the true set moves the error most of the
way to the nominal's) and keep draw 5's target, with the shipped tuning, as a strict xfail.

The lab's identify-then-tune workflow is tested beside it: the fitted coefficients with the SMCBNDO
set tuned for them (pam_controller.analysis.plant_tuning.tune_for_plant, certified by the
linearised delayed loop on the fitted set within the demonstrated identification accuracy) against
the nominal coefficients with the shipped set; it meets the target on both draws (draw 5 retuned
and better than with the shipped set).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pam_controller.analysis import plant_tuning
from pam_controller.nominal import NominalModel
from pam_controller.sim import closed_loop, defaults, scenarios
from pam_model.coefficients import NOMINAL, CoefficientBatch, PlantCoefficients, perturbed_batch
from pam_model.identification import offline
from pam_model.identification.fit import fit_bag
from pam_model.identification.protocol import quick_protocol
from pam_model.model import stiffness

DRAWS = (1, 5)  # indices of the +-20 % draws from default_rng(2025)


def _draws(indices: tuple[int, ...]) -> list[PlantCoefficients]:
    rng = np.random.default_rng(2025)
    sets = [perturbed_batch(NOMINAL, 1, 0.2, rng)[0] for _ in range(max(indices) + 1)]
    return [sets[i] for i in indices]


def _sine_rms_m(plants: list[PlantCoefficients], models: list[PlantCoefficients],
                tuned: bool = False) -> np.ndarray:
    """RMS sine-tracking error [m] per plant, SMCBNDO with ``models[i]`` on ``plants[i]``; with
    ``tuned`` each with the set ``plant_tuning.tune_for_plant(models[i])`` instead of the shipped
    one."""
    sim = defaults.load_defaults(defaults.HARDWARE_DEFAULTS).at_rate(125.0)
    spec = sim.controller_spec("smcbndo", "sine")
    if tuned:
        params = [plant_tuning.tune_for_plant(m, sim, spec).params for m in models]
        return plant_tuning.simulated_sine_rms(plants, models, sim, spec, params, seed=0)
    nominal = NominalModel(coefficients=CoefficientBatch.stack(models),
                           mass_kg=spec.nominal.mass_kg, k_model=spec.nominal.k_model,
                           tie_rule=spec.nominal.tie_rule)
    result = closed_loop.simulate(
        scenarios.make_scenario("sine", None, "nominal"), CoefficientBatch.stack(plants),
        dataclasses.replace(spec, nominal=nominal), controller_rate_hz=125.0,
        duration_s=scenarios.DEFAULT_DURATION_S["sine"], hardware=sim.hardware,
        mass_kg=sim.mass_kg, plant_rate_hz=sim.plant_rate_hz, plant_substeps=sim.plant_substeps,
        command_delay_s=sim.command_delay_s, disturbance_delay_ticks=sim.disturbance_delay_ticks,
        seed=0, record="none")
    return np.asarray(result.metrics.values["rms_error_m"], dtype=float)


@pytest.fixture(scope="module")
def trip(tmp_path_factory) -> dict[str, np.ndarray]:
    """RMS error [m] per draw with the nominal, fitted, true and true-with-nominal-F1 models (the
    shipped tuning), and the fitted ones with their own tuning ("fitted_tuned")."""
    plants = _draws(DRAWS)
    grid = np.linspace(150e3, 300e3, 1501)
    assert all(np.min(stiffness(grid, c)) > 0.0 for c in plants)  # the stable draws of the table
    out = tmp_path_factory.mktemp("round_trip")
    bags = [out / f"draw{i}" for i in DRAWS]
    offline.run_offline(quick_protocol(), plants, bags, seed=11, config=offline.OfflineConfig(),
                        plant_names=[b.name for b in bags])
    fitted = [fit_bag(b).coefficients for b in bags]
    models = {"nominal": [NOMINAL] * len(plants), "fitted": fitted, "true": plants,
              "true_nominal_f1": [dataclasses.replace(c, F1=NOMINAL.F1) for c in plants]}
    out = {name: _sine_rms_m(plants, m) for name, m in models.items()}
    out["fitted_tuned"] = _sine_rms_m(plants, fitted, tuned=True)
    return out


def test_fitted_model_tracks_like_the_true_one(trip):
    assert trip["fitted"] == pytest.approx(trip["true"], rel=0.03)


def test_fitted_tracks_at_least_as_well_as_nominal_on_draw_1(trip):
    assert trip["fitted"][0] <= trip["nominal"][0] * 1.001


@pytest.mark.xfail(strict=True, reason="draw 5's F1 is 16 % above nominal: the nominal model's "
                   "underestimated gain b_hat acts as 16 % more feedback, and the sine error of "
                   "this tuning falls with the loop gain; the true coefficients track worse than "
                   "the nominal ones as well (docs/IDENTIFICATION.md, Round trip)")
def test_fitted_tracks_at_least_as_well_as_nominal_on_draw_5(trip):
    assert trip["fitted"][1] <= trip["nominal"][1] * 1.001


def test_the_nominal_f1_explains_the_difference(trip):
    # Draw 1 (F1 11 % below nominal): the nominal F1 in the true set costs tracking, as the
    # whole nominal set does. Draw 5 (F1 16 % above): it gains most of the nominal set's lead.
    f1_ratio = np.array([c.F1 for c in _draws(DRAWS)]) / NOMINAL.F1
    assert f1_ratio[0] < 0.9 and f1_ratio[1] > 1.15
    assert trip["true_nominal_f1"][0] > 1.1 * trip["true"][0]
    assert trip["true"][1] > trip["nominal"][1] * 1.2
    gained = (trip["true"][1] - trip["true_nominal_f1"][1]) / (trip["true"][1] - trip["nominal"][1])
    assert gained >= 0.6


def test_identify_then_tune_tracks_at_least_as_well_as_nominal(trip):
    # The lab's workflow (module docstring), on both draws; with the shipped tuning draw 5 fails
    # (the strict xfail above), with the tuning for its fitted set it passes.
    assert np.all(trip["fitted_tuned"] <= trip["nominal"] * 1.001)
    assert trip["fitted_tuned"][1] < trip["fitted"][1]  # draw 5: retuned, better than shipped
