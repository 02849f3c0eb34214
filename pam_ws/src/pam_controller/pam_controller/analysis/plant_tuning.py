"""SMCBNDO tuned for one identified plant: the lab's identify-then-tune step
(docs/IDENTIFICATION.md, "Round trip"; the design rule of docs/TUNING_125HZ.md section 2, applied
to a narrower plant set).

The shipped 125 Hz hardware set (``config/sim_defaults_hardware.yaml``) is one design for every
plant within +-20 % of nominal. Once a plant is identified, its coefficients are known to within
the identification error, and a design can be chosen for *that* plant:

1. **Uncertainty set** (:class:`Uncertainty`): the model (the fitted coefficients) and ``samples``
   plants whose coefficients each differ from it by a uniform relative error within the bounds
   (default :data:`DEMONSTRATED`: F0/F1 0.5 %, K 1 %, B 10 %, the accuracy the identification
   showed with margin; :data:`IDENTIFICATION_TARGETS`, 2 / 5 / 25 %, certifies too little to
   help, docs/IDENTIFICATION.md; the break kept), drawn from
   ``default_rng(seed)``. Operating points: each of them at rest at 0, 5, ..., 30 mm, both damping
   lines, static pressure within the identified 150-300 kPa (:mod:`.linearise`), linearised with
   the *model* as the controller's nominal model.
2. **Certification** (:func:`certify`): on a (L, lambda, Gamma) grid, with the shipped k
   structure (eq. 39: F* = max(0.1 |f_hat|, floor), B*, Dmax) and the shipped observer, velocity
   estimator, EPV lag, command delay and d_hat age (:func:`loop_spec`), the worst spectral radius
   rho of the linearised sampled loop (:mod:`.loop`) over the set and the worst one with k/Gamma x
   ``gain_margin``. A design is certified when ``rho <= radius_max`` and the margin radius is
   ``< 1`` (the shipped design rule: 0.99 and x1.3).
3. **Choice** (:func:`tune_for_plant`): the reference lead T does not enter the loop matrix (it
   acts on the reference only), so it is chosen per design by simulation. The ``top`` certified
   designs of lowest predicted sine error (:func:`.loop.sine_error_amplitude` at the eq. 45 sine's
   midpoint, best lead of the grid) are simulated on the *model* as the plant (hardware mode as
   ``scripts/simulate --scenario sine --rate 125``, sensor-noise seed 0) with every lead of the
   grid; the lowest RMS wins if it is below the shipped set's RMS on the same model, otherwise the
   shipped set is kept (so the result is never predicted worse than the shipped set, and with no
   certified design it *is* the shipped set).

Only the model is used: the true plant enters nowhere (the round trip evaluates on it afterwards).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from pam_controller.analysis.linearise import (
    IDENTIFIED_PRESSURE_MAX_PA,
    OperatingPoint,
    operating_point,
    operating_points,
)
from pam_controller.analysis.loop import LoopSpec, SmcLaw, loop_matrices, sine_error_amplitude
from pam_controller.analysis.sampled import spectral_radius
from pam_controller.nominal import NominalModel
from pam_controller.sim import closed_loop, scenarios
from pam_controller.sim.controllers import ControllerSpec
from pam_controller.sim.defaults import SimDefaults
from pam_controller.smc import SmcParams
from pam_model.coefficients import FIELDS, CoefficientBatch, PlantCoefficients

ArrayLike1D = Sequence[float] | np.ndarray

#: Positions [m] of the certification: the stroke of the section 6 scenarios, 0-30 mm.
POSITIONS_M = tuple(float(x) for x in np.round(np.arange(0.0, 0.0301, 0.005), 4))


@dataclasses.dataclass(frozen=True)
class Uncertainty:
    """Relative bounds [-] on the coefficients of the plant around the model: ``force`` for F0, F1
    (eq. 8), ``stiffness`` for K01, K11, K02, K12 (eq. 9), ``damping`` for B0i, B1i, B0d, B1d
    (eqs. 10-11); ``samples`` plants drawn uniformly per coefficient from ``default_rng(seed)``
    (the break p_break is kept: its error, < 1 kPa, is not linearisable)."""

    force: float = 0.02
    stiffness: float = 0.05
    damping: float = 0.25
    samples: int = 32
    seed: int = 0

    def plants(self, model: PlantCoefficients) -> list[PlantCoefficients]:
        """The model followed by ``samples`` drawn plants."""
        rng = np.random.default_rng(self.seed)
        bound = {"F": self.force, "K": self.stiffness, "B": self.damping}
        out = [model]
        names = [f for f in FIELDS if f != "p_break"]
        for _ in range(self.samples):
            u = rng.uniform(-1.0, 1.0, len(names))
            out.append(model.replace(**{f: getattr(model, f) * (1.0 + bound[f[0]] * e)
                                        for f, e in zip(names, u, strict=True)}))
        return out


#: The identification targets (docs/IDENTIFICATION.md, "Accuracy") as the plant's uncertainty.
IDENTIFICATION_TARGETS = Uncertainty()
#: The accuracy the identification demonstrated, with margin (docs/IDENTIFICATION.md, "Accuracy":
#: worst over the stable draws, full and quick protocol, F 0.04 %, K 0.2 %, B0d 7.8 %, other B
#: 2.6 %).
DEMONSTRATED = Uncertainty(force=0.005, stiffness=0.01, damping=0.10)
#: The design population of the shipped set: every coefficient within +-20 % (section 6.1).
POPULATION = Uncertainty(force=0.2, stiffness=0.2, damping=0.2)


@dataclasses.dataclass(frozen=True)
class TuningGrid:
    """The designs searched: lambda [1/s], Gamma [m/s], pressure-loop gain L [-], lead T [s]."""

    lambdas_per_s: tuple[float, ...] = (20.0, 25.0, 30.0, 35.0, 40.0)
    gammas_mps: tuple[float, ...] = (6.0, 7.0, 8.0, 9.0, 10.0, 12.0, 14.0)
    loop_gains: tuple[float, ...] = (2.0, 3.0, 4.52)
    leads_s: tuple[float, ...] = (0.008, 0.018, 0.028, 0.038, 0.048)


@dataclasses.dataclass(frozen=True)
class Design:
    """One certified design: its parameters, worst rho over the set, worst rho at the gain margin,
    predicted and simulated (on the model) sine RMS [m] (nan: not simulated)."""

    params: SmcParams
    radius: float
    radius_margin: float
    predicted_rms_m: float
    simulated_rms_m: float = math.nan


@dataclasses.dataclass(frozen=True)
class PlantTuning:
    """Result of :func:`tune_for_plant`. ``params``: the chosen set (the shipped one when
    ``retuned`` is False); ``shipped_radius``/``shipped_radius_margin``: the shipped set's rho on
    the same set; ``shipped_rms_m``: its simulated sine RMS on the model [m]; ``simulated``: the
    designs simulated, best first; ``certified_count``: designs of the grid (without the lead)
    certified; ``reason``: one line."""

    params: SmcParams
    retuned: bool
    radius: float
    radius_margin: float
    shipped_radius: float
    shipped_radius_margin: float
    shipped_rms_m: float
    simulated: tuple[Design, ...]
    certified_count: int
    reason: str


def loop_spec(sim: SimDefaults, spec: ControllerSpec, pressure_loop_gain: float,
              reference_lead_s: float = 0.0) -> LoopSpec:
    """The linearised hardware loop of a defaults file (EPV lag, velocity estimator, observer
    bandwidth c2/M [rad/s], command delay [s], d_hat age [ticks]) with the given L and lead."""
    c2 = spec.observer_c2_ns_per_m
    return dataclasses.replace(LoopSpec.hardware(
        valve_time_constant_s=sim.hardware.valve.time_constant_s,
        observer_bandwidth_rad_s=None if c2 is None else c2 / sim.mass_kg,
        velocity_bandwidth_hz=spec.velocity_bandwidth_hz,
        pressure_loop_gain=pressure_loop_gain, command_delay_s=sim.command_delay_s,
        disturbance_delay_ticks=sim.disturbance_delay_ticks), reference_lead_s=reference_lead_s)


def _nominal(model: PlantCoefficients, spec: ControllerSpec, mass_kg: float) -> NominalModel:
    return NominalModel(coefficients=model, mass_kg=mass_kg, k_model=spec.nominal.k_model,
                        tie_rule=spec.nominal.tie_rule)


def uncertainty_points(model: PlantCoefficients, uncertainty: Uncertainty, spec: ControllerSpec,
                       mass_kg: float) -> list[OperatingPoint]:
    """The operating points of the certification (module docstring, step 1)."""
    plants = {f"u{i}": c for i, c in enumerate(uncertainty.plants(model))}
    return operating_points(plants, POSITIONS_M, nominal=_nominal(model, spec, mass_kg),
                            mass_kg=mass_kg, max_pressure_pa=IDENTIFIED_PRESSURE_MAX_PA)


def certify(ops: Sequence[OperatingPoint], sim: SimDefaults, spec: ControllerSpec,
            params: SmcParams, lambdas_per_s: ArrayLike1D, gammas_mps: ArrayLike1D,
            pressure_loop_gain: float, gain_margin: float = 1.3) -> tuple[np.ndarray, np.ndarray]:
    """(rho, rho_margin), each (len(lambdas), len(gammas)): the worst spectral radius of the loop
    over ``ops`` with k of eq. 39 from ``params`` at each point and g = k / Gamma, and with g x
    ``gain_margin`` (:func:`.loop.scaled_law`'s scaling)."""
    lam = np.asarray(lambdas_per_s, dtype=float)[:, None]
    gam = np.asarray(gammas_mps, dtype=float)[None, :]
    ls = loop_spec(sim, spec, pressure_loop_gain)
    rho = np.zeros((lam.size, gam.size))
    rho_m = np.zeros_like(rho)
    for op in ops:
        k = op.smc_gain_mps2(params, observer=True)
        rho = np.maximum(rho, spectral_radius(loop_matrices(op, ls, SmcLaw(lam, k / gam))))
        rho_m = np.maximum(rho_m, spectral_radius(
            loop_matrices(op, ls, SmcLaw(lam, gain_margin * k / gam))))
    return rho, rho_m



def predicted_sine_rms(model: PlantCoefficients, sim: SimDefaults, spec: ControllerSpec,
                       params: SmcParams) -> float:
    """RMS [m] of the linearised loop's steady-state error under the eq. 45 sine, at its midpoint
    on the model, both damping lines averaged (as scripts/tune_125hz.py predicts it)."""
    nominal = _nominal(model, spec, sim.mass_kg)
    ls = loop_spec(sim, spec, params.pressure_loop_gain, params.reference_lead_s)
    amps = []
    for d in (1, -1):
        op = operating_point(model, scenarios.SINE_AMPLITUDE_M, d, nominal=nominal,
                             mass_kg=sim.mass_kg)
        if op is None:
            return math.inf
        law = SmcLaw(params.lambda_per_s,
                     op.smc_gain_mps2(params, True) / params.boundary_layer_mps)
        amps.append(float(sine_error_amplitude(op, ls, law, scenarios.SINE_AMPLITUDE_M,
                                               scenarios.SINE_OMEGA_RAD_S)))
    return math.sqrt(float(np.mean(np.square(amps))) / 2.0)


def simulated_sine_rms(plants: Sequence[PlantCoefficients], models: Sequence[PlantCoefficients],
                       sim: SimDefaults, spec: ControllerSpec,
                       params: SmcParams | Sequence[SmcParams], seed: int = 0) -> np.ndarray:
    """RMS sine-tracking error [m] per plant: SMCBNDO with ``models[i]`` as its model on
    ``plants[i]``, in hardware mode as ``scripts/simulate --scenario sine --controller smcbndo
    --rate 125`` runs it (the defaults' hardware, command delay, d_hat age), sensor-noise
    ``seed``. ``params``: one set for all, or one per plant (then one run per plant)."""
    if isinstance(params, SmcParams):
        groups = [(list(range(len(plants))), params)]
    else:
        groups = [([i], p) for i, p in enumerate(params)]
    out = np.full(len(plants), math.nan)
    for rows, p in groups:
        nominal = NominalModel(coefficients=CoefficientBatch.stack([models[i] for i in rows]),
                               mass_kg=spec.nominal.mass_kg, k_model=spec.nominal.k_model,
                               tie_rule=spec.nominal.tie_rule)
        result = closed_loop.simulate(
            scenarios.make_scenario("sine", None, "nominal"),
            CoefficientBatch.stack([plants[i] for i in rows]),
            dataclasses.replace(spec, nominal=nominal, smc=p), controller_rate_hz=125.0,
            duration_s=scenarios.DEFAULT_DURATION_S["sine"], hardware=sim.hardware,
            mass_kg=sim.mass_kg, plant_rate_hz=sim.plant_rate_hz,
            plant_substeps=sim.plant_substeps, command_delay_s=sim.command_delay_s,
            disturbance_delay_ticks=sim.disturbance_delay_ticks, seed=seed, record="none")
        out[rows] = np.asarray(result.metrics.values["rms_error_m"], dtype=float)
    return out


def tune_for_plant(model: PlantCoefficients, sim: SimDefaults, spec: ControllerSpec,
                   uncertainty: Uncertainty = DEMONSTRATED,
                   grid: TuningGrid = TuningGrid(), *, radius_max: float = 0.99,
                   gain_margin: float = 1.3, top: int = 3) -> PlantTuning:
    """SMCBNDO parameters for the plant ``model`` (module docstring): ``sim`` the defaults (125 Hz
    hardware entry), ``spec`` its SMCBNDO sine spec (the shipped set ``spec.smc``, its k
    structure, observer and velocity estimator are kept; lambda, Gamma, L and the lead are
    chosen)."""
    shipped = spec.smc
    ops = uncertainty_points(model, uncertainty, spec, sim.mass_kg)
    lam = np.asarray(grid.lambdas_per_s, dtype=float)
    gam = np.asarray(grid.gammas_mps, dtype=float)
    s_rho, s_rho_m = certify(ops, sim, spec, shipped, [shipped.lambda_per_s],
                             [shipped.boundary_layer_mps], shipped.pressure_loop_gain, gain_margin)
    cands: list[Design] = []
    for gain in grid.loop_gains:
        rho, rho_m = certify(ops, sim, spec, shipped, lam, gam, gain, gain_margin)
        for i, j in zip(*np.nonzero((rho <= radius_max) & (rho_m < 1.0)), strict=True):
            base = shipped.replace(lambda_per_s=float(lam[i]), boundary_layer_mps=float(gam[j]),
                                   pressure_loop_gain=float(gain))
            pred = min((predicted_sine_rms(model, sim, spec, base.replace(reference_lead_s=t)), t)
                       for t in grid.leads_s)
            cands.append(Design(base.replace(reference_lead_s=pred[1]), float(rho[i, j]),
                                float(rho_m[i, j]), pred[0]))
    cands.sort(key=lambda d: d.predicted_rms_m)
    shipped_rms = float(simulated_sine_rms([model], [model], sim, spec, shipped)[0])
    simulated = []
    for d in cands[:top]:
        for t in grid.leads_s:
            p = d.params.replace(reference_lead_s=t)
            rms = float(simulated_sine_rms([model], [model], sim, spec, p)[0])
            simulated.append(dataclasses.replace(d, params=p, simulated_rms_m=rms,
                                                 predicted_rms_m=predicted_sine_rms(
                                                     model, sim, spec, p)))
    simulated.sort(key=lambda d: d.simulated_rms_m if np.isfinite(d.simulated_rms_m) else math.inf)
    common = dict(shipped_radius=float(s_rho[0, 0]), shipped_radius_margin=float(s_rho_m[0, 0]),
                  shipped_rms_m=shipped_rms, simulated=tuple(simulated),
                  certified_count=len(cands))
    if not simulated:
        return PlantTuning(shipped, False, float(s_rho[0, 0]), float(s_rho_m[0, 0]),
                           reason=f"no design of the grid has rho <= {radius_max:g} and rho < 1 "
                                  f"at x{gain_margin:g} on this set: the shipped set is kept",
                           **common)
    best = simulated[0]
    if not best.simulated_rms_m < shipped_rms:
        return PlantTuning(shipped, False, float(s_rho[0, 0]), float(s_rho_m[0, 0]),
                           reason="the best certified design simulates "
                                  f"{1e3 * best.simulated_rms_m:.3f} mm on the model, the "
                                  f"shipped set {1e3 * shipped_rms:.3f} mm: the shipped set is "
                                  "kept", **common)
    return PlantTuning(best.params, True, best.radius, best.radius_margin,
                       reason=f"certified (rho {best.radius:.3f}, {best.radius_margin:.3f} at "
                              f"x{gain_margin:g}); {1e3 * best.simulated_rms_m:.3f} mm on the "
                              f"model against the shipped set's {1e3 * shipped_rms:.3f} mm",
                       **common)
