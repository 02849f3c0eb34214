"""The K break of eq. 9 in a sampled loop: where a plant cannot be held, and what 125 Hz costs.

At the break p_b the stiffness jumps from ``K_1(p_b)`` to ``K_2(p_b)``. At rest at x > 0 the
acceleration just below and just above the break is

    a_1(x) = (F(p_b) - M g - K_1(p_b) x) / M,     a_2(x) = (F(p_b) - M g - K_2(p_b) x) / M

(:func:`break_accelerations`). Where ``a_1 < 0 < a_2`` (K jumps *down*, as on C2) no pressure holds
the position: below the break the mass falls, above it rises (:func:`gap_interval`; C2: about 22
to 46 mm). A loop can only hold the *average* position there by switching the branch, and with a
zero-order hold every sample moves the velocity by at least ``m dt``, ``m = min(-a_1, a_2)``: over
each sample the velocity error ramps by ``>= m dt``, so its RMS is at least ``m dt / (2 sqrt 3)``
(:func:`velocity_ripple_bound`, rigorous). How much position error that leaves depends on the
switching pattern the required duty ``-a_1 / (a_2 - a_1)`` forces; :func:`hold_ripple_lookahead`
measures what an exhaustive H-step look-ahead over the two break pressures with the *exact* plant
model reaches (an achievable reference, not a lower bound; restricted to p_b and p_b + 1 Pa it
cannot brake or push beyond the break, and it is far above :func:`periodic_hold_floor`, the
symmetric period-2 cycle that :func:`pam_controller.smc.gap_lookahead` approaches).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import ArrayLike

from pam_model import model
from pam_model.coefficients import CoefficientBatch, PlantCoefficients
from pam_model.plant import PlantBatch

#: Offset above the break [Pa] used for "just above" (as pam_controller.nominal.GAP_OFFSET_PA).
ABOVE_PA = 1.0


def break_accelerations(c: PlantCoefficients, position_m: ArrayLike,
                        mass_kg: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(a_1, a_2) [m/s^2]: the acceleration at rest at x [m] just below and just above the
    break (module docstring)."""
    x = np.asarray(position_m, dtype=float)
    below = model.acceleration(x, 0.0, c.p_break, c, mass_kg)
    above = model.acceleration(x, 0.0, c.p_break + ABOVE_PA, c, mass_kg)
    return np.asarray(below, dtype=float), np.asarray(above, dtype=float)


def gap_interval(c: PlantCoefficients, mass_kg: float = 1.0, x_max_m: float = 0.05,
                 step_m: float = 1e-4) -> tuple[float, float] | None:
    """(x_lo, x_hi) [m]: the positions in [0, x_max] that no pressure holds (eq. 5 has no
    solution), on a grid of ``step_m``; None if every position can be held."""
    xs = np.arange(0.0, x_max_m + 0.5 * step_m, step_m)
    unreachable = ~model.equilibrium_pressure(xs, c, mass_kg).reachable
    if not unreachable.any():
        return None
    return float(xs[unreachable].min()), float(xs[unreachable].max())


def velocity_ripple_bound(c: PlantCoefficients, position_m: ArrayLike, dt_s: float,
                          mass_kg: float = 1.0) -> np.ndarray:
    """Lower bound [m/s] on the RMS velocity error of any ZOH loop holding x [m] inside the gap:
    ``min(-a_1, a_2) dt / (2 sqrt 3)``; 0 where the position can be held statically."""
    a1, a2 = break_accelerations(c, position_m, mass_kg)
    in_gap = (a1 < 0.0) & (a2 > 0.0)
    return np.where(in_gap, np.minimum(-a1, a2) * float(dt_s) / (2.0 * math.sqrt(3.0)), 0.0)


#: RMS of e over the symmetric period-2 cycle e'' = +-A (one sample each), in units of A dt^2:
#: ``sqrt(8/15) / 8`` (:func:`periodic_hold_floor`).
PERIOD2_RMS_FACTOR = math.sqrt(8.0 / 15.0) / 8.0


def periodic_hold_floor(c: PlantCoefficients, position_m: ArrayLike, dt_s: float,
                        mass_kg: float = 1.0) -> np.ndarray:
    """RMS position error [m] of the best periodic hold of x [m] inside the gap found: the
    symmetric period-2 cycle, error acceleration ``+A`` on branch 2 and ``-A`` on branch 1 for one
    sample each, ``A = max(-a_1, a_2)`` (the larger side must be matched on the other to keep the
    mean velocity zero), so ``e`` runs between ``-A dt^2 / 8`` and ``+A dt^2 / 8`` and its RMS is
    ``sqrt(8/15) / 8 * A dt^2`` (``PERIOD2_RMS_FACTOR``); 0 where x can be held statically.

    Not a proven bound: a numerical search over every branch pattern of period 2 to 6 with the
    accelerations optimised (each within its branch's half-line, zero mean) found nothing better
    for C2 at 23-30 mm (docs/TUNING_125HZ.md section 6). The per-sample bound ``min(-a_1, a_2)^2
    dt^4 / 720`` on the mean-square error is rigorous but ~3x lower."""
    a1, a2 = break_accelerations(c, position_m, mass_kg)
    in_gap = (a1 < 0.0) & (a2 > 0.0)
    return np.where(in_gap, PERIOD2_RMS_FACTOR * np.maximum(-a1, a2) * float(dt_s) ** 2, 0.0)


def hold_ripple_lookahead(c: PlantCoefficients, position_m: float, dt_s: float = 0.008,
                          horizon: int = 5, ticks: int = 150, plant_rate_hz: float = 1000.0,
                          mass_kg: float = 1.0, settle_ticks: int = 50) -> float:
    """RMS position error [m] of holding ``position_m`` by choosing, every sample of ``dt_s``,
    the branch (p_b or p_b + 1 Pa) whose best continuation over ``horizon`` samples (all 2^H
    branch sequences, simulated with the exact plant and friction) keeps the position closest
    to the target; errors at the plant rate after ``settle_ticks`` samples."""
    sub = int(round(dt_s * plant_rate_hz))
    h = 1.0 / plant_rate_hz
    seqs = np.array(list(itertools.product((0, 1), repeat=horizon)))
    pressures = np.where(seqs == 0, c.p_break, c.p_break + ABOVE_PA)
    plant = PlantBatch(c, mass_kg=mass_kg, friction=True, x0=position_m)
    copies = CoefficientBatch.stack([c] * len(seqs))
    errors = []
    for tick in range(ticks):
        trial = PlantBatch(copies, mass_kg=mass_kg, friction=True,
                           x0=plant.position[0], v0=plant.velocity[0])
        cost = np.zeros(len(seqs))
        for j in range(horizon):
            for _ in range(sub):
                trial.step(pressures[:, j], h)
                cost += (trial.position - position_m) ** 2
        best = pressures[int(np.argmin(cost)), 0]
        for _ in range(sub):
            plant.step(best, h)
            if tick >= settle_ticks:
                errors.append(float(plant.position[0]) - position_m)
    return float(np.sqrt(np.mean(np.square(errors))))
