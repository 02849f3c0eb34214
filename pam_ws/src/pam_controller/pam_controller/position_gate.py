"""Plausibility gate on sampled position (LVDT spikes), batched over N; numpy, no rclpy.

A sample y is *refused* when its innovation against a constant-velocity prediction from the last
two used samples, ``r = y - (y1 + age (y1 - y0) / gap)`` (``age``, ``gap``: sample periods from y1
to y and from y0 to y1; both 1 without refusals), exceeds the bound ``bound_m``. A refused sample
is not used: neither the gate's history nor the velocity tracker take it
(:meth:`pam_controller.velocity.VelocityEstimator.update_gated` leaves the state as it was and
only counts the missed period), and the consumer does not run its law with it but with the
tracker's prediction (it coasts). The gate does not test against the alpha-beta tracker's own
prediction ``x_hat + dt v_hat``: under a sustained acceleration that prediction lags by up to
``a dt^2 / beta`` (6.4 a dt^2 at 10 Hz, 125 Hz), 3.3 mm at the start of plant C3's 30 mm step -
too close to the 5 mm spikes; the two-sample extrapolation misses a constant acceleration a by
exactly ``a dt^2``.

Bound, from the model ``M x'' = F(P) - K(P) x - B x' - M g``:

* Hard limit. The muscle only pulls: its tension ``T = F(P) - K(P) x`` lies in
  ``[0, F(P_max)]`` (largest at x = 0, P = P_max; K > 0 on both branches), and the damping only
  slows a motion, so ``-g <= x'' <= F(P_max) / M - g``: 210 m/s^2 at P_max = 450 kPa, M = 1 kg
  (NOMINAL), i.e. 13.5 mm of unpredicted motion per 8 ms period - more than the 5 mm spikes to
  be refused: the hard limit cannot be the gate.
* Plausible limit. The valve bounds how fast the tension can change (slew 5 MPa/s, 40 ms lag), so
  a muscle that tracks the device's references (<= 30 mm steps, eq. 45 sine, min-jerk exercise)
  accelerates far less: 21.5 m/s^2 at most in the closed-loop simulation (C3, 30 mm step, SMCBNDO,
  hardware mode; sine and exercise <= 6 m/s^2). The default plausible acceleration is
  ``DEFAULT_MAX_ACCELERATION_MPS2`` = 50 m/s^2 (2.3x that, a quarter of the hard limit).
* LVDT noise sigma: r carries ``sqrt(1 + 4 + 1) sigma = sqrt(6) sigma``; ``NOISE_SIGMAS`` = 6
  of it (0.15 mm at 10 um).

So ``bound_m = a_max dt^2 + 6 sqrt(6) sigma`` = 3.35 mm at 125 Hz (``default_bound_m``): a
5 mm spike on a clean motion (innovation <= 1.4 mm) is always refused. The bound does not grow
while samples are refused (the prediction then spans more periods): a fast real motion in that
time is refused too, and ends in a restart (below).

Observed motion widens it. A loop that really oscillates faster than a_max (a marginal tuning at
125 Hz: SMCBNDO on plant C2, PID on C1/C3; up to 300 m/s^2) must not be cut into pieces by the
gate - refusing its real samples adds delay and made those runs diverge. The bound is therefore
``max(bound_m, ENVELOPE_GAIN * envelope)``, the envelope being the peak of the *used* innovations
decaying by ``ENVELOPE_DECAY`` per sample: refused spikes never raise it, so on a clean loop the
bound stays at bound_m, while a fast oscillation that the gate keeps accepting keeps it open.

Re-acquisition. After ``max_consecutive`` refusals in a row the next implausible sample is
*accepted*: the gate's history continues from the last refused sample and the tracker restarts
at the sample with the velocity of that pair (``restarts``) - a real motion faster than the bound
(or a step of the sensor's offset) must not lock the loop out forever. Why no velocity kick
(pressure spike) follows: a restart needs max_consecutive + 1 implausible samples in a row (for
20 % random spikes 0.2^4 = 0.16 % of the samples with the default 3), its velocity comes from two
samples in the new track, not from the jump between the tracks (a 10 mm offset step restarts at
v = 0), and the command stays clamped. While samples are refused the consumer gets no fresh
position, so its position-stale watchdog vents the muscle if that outlasts its stale time (3
refusals = 24 ms at 125 Hz reach smc_node's 3-period stale limit): a vent is always safe.
Refusals, restarts and the longest run of refusals are counted.

Choices measured in the offline simulator, LVDT spikes of 5 mm at 0.2 per sample, SMCBNDO, eq. 45
sine, plant C1, 125 Hz, 10 s, seeds 0/1/2, true position range / RMS error: no gate -4..50 /
4.5, -4..43 / 4.5, -5..39 / 4.2 mm; the default (coasting, max_consecutive 3, envelope gain 4)
-4..50 / 3.0, -13..43 / 3.7, -0..39 / 1.0 mm. Holding the last command instead of coasting,
max_consecutive 1 or 2, or a bound growing with the refused periods gave excursions of -30..-70 /
+50..+170 mm (the loop, at the edge of its stability at 125 Hz, gets an extra delay), and without
the envelope the marginal runs above diverged. Clean runs (steps, sine, exercise on C1/C3) are
bit-identical with and without the gate.
"""

from __future__ import annotations

import math

import numpy as np

from pam_controller.interfaces import check_batch_size
from pam_controller.velocity import VelocityEstimator

#: Plausible acceleration of the tracking muscle [m/s^2] (module docstring).
DEFAULT_MAX_ACCELERATION_MPS2 = 50.0
#: LVDT noise std the default bound allows for [m] (pam_model.hardware.lvdt default).
DEFAULT_NOISE_STD_M = 10e-6
#: Noise margin of the bound [std of the innovation's noise].
NOISE_SIGMAS = 6.0
#: Refusals in a row after which the next implausible sample restarts the tracker [-].
DEFAULT_MAX_CONSECUTIVE = 3
#: The bound widens to ENVELOPE_GAIN x the decaying peak of the used innovations [-] ...
ENVELOPE_GAIN = 4.0
#: ... which decays by this factor per sample [-] (10 samples: 80 ms, over a 20 Hz cycle).
ENVELOPE_DECAY = 0.9
#: Standard gravity [m/s^2].
G_MPS2 = 9.81


def default_bound_m(dt_s: float, max_acceleration_mps2: float = DEFAULT_MAX_ACCELERATION_MPS2,
                    noise_std_m: float = DEFAULT_NOISE_STD_M) -> float:
    """Innovation bound [m] without refusals: ``a_max dt^2 + 6 sqrt(6) sigma`` (module
    docstring); 3.35 mm at dt = 8 ms with the defaults."""
    return max_acceleration_mps2 * dt_s * dt_s + NOISE_SIGMAS * math.sqrt(6.0) * noise_std_m


def hard_acceleration_limit_mps2(tension_max_n: float, mass_kg: float) -> float:
    """Largest |x''| [m/s^2] the model allows when the tension lies in [0, ``tension_max_n``]
    (F(P_max) [N]) and the mass is ``mass_kg`` [kg]: max(g, T_max / M - g)."""
    return max(G_MPS2, tension_max_n / mass_kg - G_MPS2)


def _positive(name: str, value: float, unit: str, zero_ok: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and not math.isnan(value)
    if not ok or value < 0.0 or (value == 0.0 and not zero_ok):
        raise ValueError(f"{name}: must be a number {'>=' if zero_ok else '>'} 0 {unit}, got "
                         f"{value!r}")
    return float(value)


class PositionGate:
    """Refuses implausible position samples of N rows at a sample period ``dt_s`` [s] (module
    docstring).

    max_acceleration_mps2: plausible acceleration a_max [m/s^2] (> 0; ``math.inf`` = never
    refuse). noise_std_m: LVDT noise sigma [m] (>= 0). max_consecutive: refusals in a row before
    the next implausible sample restarts the tracker [-], >= 0 (0: every implausible sample
    restarts it).
    """

    def __init__(self, dt_s: float, max_acceleration_mps2: float = DEFAULT_MAX_ACCELERATION_MPS2,
                 noise_std_m: float = DEFAULT_NOISE_STD_M,
                 max_consecutive: int = DEFAULT_MAX_CONSECUTIVE, n: int = 1) -> None:
        self.dt_s = _positive("dt_s", dt_s, "s")
        self.max_acceleration_mps2 = _positive("max_acceleration_mps2", max_acceleration_mps2,
                                               "m/s^2")
        self.noise_std_m = _positive("noise_std_m", noise_std_m, "m", zero_ok=True)
        if isinstance(max_consecutive, bool) or not (
                isinstance(max_consecutive, int) and max_consecutive >= 0):
            raise ValueError(f"max_consecutive: must be a whole number >= 0, got "
                             f"{max_consecutive!r}")
        self.max_consecutive = max_consecutive
        self.n = check_batch_size(n)
        self.bound_m = default_bound_m(self.dt_s, self.max_acceleration_mps2, self.noise_std_m)
        self.reset()

    def reset(self) -> None:
        """Forget the history (the next two samples are used) and zero the counters."""
        self.forget()
        self.consecutive = np.zeros(self.n, dtype=int)  # current run of refusals per row
        self.refused = np.zeros(self.n, dtype=int)  # total refusals per row
        self.restarts = np.zeros(self.n, dtype=int)  # re-acquisitions per row
        self.longest_run = np.zeros(self.n, dtype=int)

    def forget(self) -> None:
        """Forget the history (after a gap in the stream: the next two samples are used); the
        counters are kept."""
        self._y1 = np.full(self.n, np.nan)  # last used sample [m]
        self._y0 = np.full(self.n, np.nan)  # the one before it [m]
        self._age = np.ones(self.n)  # periods from y1 to the coming sample
        self._gap = np.ones(self.n)  # periods from y0 to y1
        self._refused_y = np.full(self.n, np.nan)  # the last refused sample [m] (NaN: none)
        self._envelope = np.zeros(self.n)  # decaying peak of the used innovations [m]
        self.consecutive = np.zeros(self.n, dtype=int)

    def track_velocity(self) -> np.ndarray:
        """Velocity [m/s] of the history's two samples (after a restart: the refused run's)."""
        return (self._y1 - self._y0) / (self._gap * self.dt_s)

    def decide(self, position_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(use, restart) bool (N,) for the samples ``position_m`` [m]. Without two used samples
        yet a finite sample is used; a non-finite one is refused (and never restarts the
        tracker). Updates the history and the counters."""
        y = position_m
        predicted = self._y1 + (self._age / self._gap) * (self._y1 - self._y0)
        finite = np.isfinite(y)
        innovation = np.abs(y - predicted)
        with np.errstate(invalid="ignore"):  # NaN prediction (no history yet): use
            plausible = finite & ~(innovation > np.maximum(self.bound_m,
                                                           ENVELOPE_GAIN * self._envelope))
            self._envelope = np.where(plausible & np.isfinite(innovation),
                                      np.maximum(innovation, ENVELOPE_DECAY * self._envelope),
                                      ENVELOPE_DECAY * self._envelope)
        restart = finite & ~plausible & (self.consecutive >= self.max_consecutive)
        refuse = ~plausible & ~restart
        taken = plausible | restart
        # A restart continues the track of the refused run (the last refused sample, one period
        # before): a real fast motion is not refused again at the next sample.
        previous = np.where(np.isnan(self._refused_y), y, self._refused_y)
        self._y0 = np.where(restart, previous, np.where(taken, self._y1, self._y0))
        self._gap = np.where(restart, 1.0, np.where(taken, self._age, self._gap))
        self._refused_y = np.where(refuse & finite, y, np.where(taken, np.nan, self._refused_y))
        self._y0 = np.where(np.isnan(self._y0) & taken, y, self._y0)  # first sample: v = 0
        self._y1 = np.where(taken, y, self._y1)
        self._age = np.where(taken, 1.0, self._age + 1.0)
        self.consecutive = np.where(refuse, self.consecutive + 1, 0)
        self.refused += refuse
        self.restarts += restart
        self.longest_run = np.maximum(self.longest_run, self.consecutive)
        return plausible, restart


def gated_velocity(gate: PositionGate, velocity: VelocityEstimator, position_m: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Gate one batch of samples [m] and update the tracker with the taken ones: (v_hat [m/s],
    accepted bool) per row, accepted = used or restarted at."""
    use, restart = gate.decide(position_m)
    v = velocity.update_gated(position_m, use, restart, gate.track_velocity())
    return v, use | restart


def gated_velocity_one(gate: PositionGate, velocity: VelocityEstimator, position_m: float
                       ) -> tuple[float, bool, float]:
    """:func:`gated_velocity` for one plant (a node): (v_hat [m/s], accepted, the tracker's
    prediction for this sample [m], NaN before the first sample) - what the law coasts on when
    the sample is refused."""
    predicted = float(velocity.predicted_position()[0])
    v, accepted = gated_velocity(gate, velocity, np.array([position_m], dtype=float))
    return float(v[0]), bool(accepted[0]), predicted
