"""Sliding-mode tracking control, SMC (eqs. 17-20) and SMCBNDO (eq. 31), batched over N.

Control law, per sample (all arrays (N,)):

* ``e = x - xd``, ``e' = x' - xd'``, ``s = e' + lambda e`` [m/s] (eq. 17);
* ``u = -f_hat + xd'' - lambda e' - d_hat / M`` [m/s^2] (the d_hat term only for SMCBNDO);
* ``k = (F* + B* |u| + Dmax / M + eta) / (1 - B*)`` [m/s^2] - the *minimum* gain satisfying eq. 19
  (SMC, Dmax = 0) or eq. 39 (SMCBNDO), with ``F* = max(f_star |f_hat|, floor)`` and
  ``Dmax = max(d_max |d_hat|, floor)`` as the paper scales them with |f_hat| and |d_hat|;
* ``P = (u - k sat(s / Gamma)) / b_hat`` [Pa] (eq. 20; eq. 31 prints sgn(s), the boundary layer is
  used for both as section 6 does), then clamped to ``[min_pressure_pa, max_pressure_pa]``.

f_hat and b_hat depend on the K branch, which depends on P: P is computed on both branches and the
consistent one is kept (:meth:`pam_controller.nominal.NominalModel.resolve_branch`, judged on the
clamped pressures, so ``k_branch`` is the branch of the command actually sent; if both are
consistent the tie rule decides; if neither, p_break is commanded, on branch 1 for s >= 0 and just
above it on branch 2 for s < 0, so that the reaching condition still holds). ``gain_mps2`` is the k
of the chosen branch.

Inflation/deflation (eqs. 10, 11, 14): the direction is the sign of the (estimated) velocity, held
where ``|x'| <= direction_deadband_mps``. Not the sign of the desired motion: for a step xd' is zero
except at the jump, so the reference says nothing about the direction of the transient, and during
overshoot or a disturbance the plant moves against the reference - the model would then use the
wrong damping line where it matters (large |x'|). The sign of a noisy velocity estimate is wrong
only where |x'| is of the order of the noise, and there the damping term ``B(P) x'`` that the
direction selects is itself of that order (|B_i - B_d| ~ 12 N s/m at 200 kPa: 1 cm/s of noise ->
0.12 N, against M g = 9.81 N), so the switch cannot move the command much. A deadband adds
hysteresis for very noisy estimates; the default 0 is the paper's rule (held only at x' = 0).

Units of s and Gamma - decision: **SI, the paper's Gamma values read as m/s** (Gamma = 2 m/s for
the steps, 10 m/s for the sine, 5 m/s in the experiments; ``PAPER_GAMMA_UNIT_MPS = 1``). Evidence:

1. Inside the layer the loop is ``s' = -(k / Gamma) s + delta`` (delta: the model error that is
   left, |delta| < k), so the static error is ``e = Gamma delta / (lambda k)`` and the layer's time
   constant is ``Gamma / k``. At a 15 mm step |f_hat| ~ 340 m/s^2, so k ~ 290 m/s^2 with the step
   parameters. Read in mm (Gamma = 0.002 m/s) the static error bound Gamma / lambda is 13 um and
   ``Gamma / k`` is 7 us, far below any sample time: the saturation would act as sgn(s) and the
   paper's statements that the boundary layer "significantly reduced" chattering and that "there
   was a static error which results from Gamma" (Fig. 10, visible on a 15 mm step) could not hold.
   Read in m/s, ``Gamma / k`` ~ 7 ms and the error is of the order of a millimetre.
2. Sine (eq. 45): with F* = 0.5|f_hat|, B* = 0.5 the paper reports unsatisfactory tracking that
   raising F*, B* to 0.9 (k ~9x larger) "reduced significantly", at the cost of chattering. In m/s,
   ``e ~ Gamma delta / (lambda k)`` falls as k grows and ``dt k / Gamma`` rises past the discrete
   stability limit - both claims follow. In mm, the layer is crossed within microseconds, the
   loop chatters at any practical sample time and k changes nothing (item 3).
3. Closed-loop simulation (``PlantBatch`` with friction, controller model = Table 1 "Evaluation",
   M = 1 kg, controller at 1 ms, true velocity; ``test_smc_paper.py`` checks the trend). C1, 15 mm
   step: Gamma = 0.002 m/s (mm reading) -> the command jumps ~100 kPa every sample (sgn-like
   chattering); Gamma = 0.5 / 2 / 5 / 10 m/s -> smooth pressure, static error 0.35 / 1.4 / 3.7 /
   8.0 mm, SMCBNDO < 0.01 mm (Fig. 10's "smaller static error"). C1, eq. 45 sine, Gamma = 10 m/s:
   SMC 3.1 mm rms with F* = B* = 0.5, 0.32 mm with 0.9, SMCBNDO 0.14 mm with 0.5 (Figs. 11-13);
   read in mm, every variant gives ~1.3 mm rms with ~110 kPa of per-sample chatter, whatever k
   and whether or not the observer is on - none of the paper's comparisons would show.
``paper_boundary_layer_mps`` converts a paper value under either reading.

Sampling caveat (not in the paper): with a zero-order-hold command the boundary-layer loop is a
double integrator under PD feedback, stable only for ``dt (lambda + k / Gamma) < 2``. With
lambda = 150 1/s that needs dt < 13 ms even at k = 0; at the paper's 8 ms and k ~ 290 m/s^2,
Gamma = 2 m/s sits past the limit: in the simulation above the C1 step command then oscillates by
~75 kPa per sample (Gamma >= 5 m/s is smooth), and the F* = B* = 0.9 sine chatters by ~120 kPa per
sample (the paper's "stronger chattering"). Hence the continuous-like 1 ms "paper mode".
docs/TUNING_125HZ.md derives the 125 Hz defaults from the linearised sampled loop
(:mod:`pam_controller.analysis`).

Options for the sampled loop with real hardware (all off by default: the paper's law):

* ``pressure_loop_gain`` L: the law's P is the *muscle* target, the valve gets ``P + L (P -
  P_meas)`` (:mod:`pam_controller.pressure_loop`), which cancels most of the EPV lag;
* ``reference_lead_s`` T: the reference is advanced by T (``xd + T xd' + T^2/2 xd''``), to offset
  the delay that is left (ZOH, valve, velocity estimate);
* ``state_prediction_s`` Tp: the law acts on the measured state predicted Tp ahead with the
  model, ``x + Tp x' + Tp^2/2 a``, ``x' + Tp a``, ``a = f_hat + b_hat P_meas + d_hat/M`` (a
  Smith-predictor-like correction of the known measurement -> valve delay; the reference lead
  only advances the reference, this also advances the feedback);
* ``break_aware``, the break-aware command. Where the plant's K jumps at the break, the lumped
  model error d differs on the two branches (by up to ~100 N for plants within +-20 %), and where
  the plant's acceleration jumps *up* across the break no static pressure holds the position (C2:
  22-46 mm). Then (1) the observer's d_hat is kept per branch - the estimate is attributed to the
  branch of the measured pressure, the other branch's candidate uses the last estimate seen on
  it, or, before that, the value that makes the plant's acceleration continuous at the break -
  and (2) when neither branch is consistent (the demand falls inside the acceleration jump), a
  first-order sigma-delta modulator chooses p_break (branch 1) or p_break + 1 Pa (branch 2) so
  that the *average* acceleration matches the demand, instead of the sign of s (which a
  per-sample branch toggle makes alternate by itself, through the velocity ripple it causes).
  With ``gap_lookahead`` (SMCBNDO only; it needs the sample time ``dt_s``, which the simulator and
  smc_node set from the controller period), (2) is replaced by a **look-ahead**: wherever the
  model's acceleration jumps *up* across the break (a_2 > a_1, the per-branch model errors below)
  and the law's demand lies within ``GAP_WINDOW`` jumps of it, the command is the first move of the
  H-sample plan (:func:`gap_lookahead`, H = 3) that minimises the predicted squared tracking error
  ``int e^2 dt`` (plus a tiny acceleration weight and the infinite-horizon cost-to-go) over all 2^H
  branch sequences, each sample's error acceleration restricted to its branch's side of the jump
  (``<= a_1 - xd''`` on branch 1: p_break or deeper; ``>= a_2 - xd''`` on branch 2). It may brake
  or push beyond the break pressures, so it can settle the symmetric period-2 cycle ``+-max(-a_1,
  a_2)`` that a hold in the gap needs at best
  (:func:`pam_controller.analysis.gap.periodic_hold_floor`). Its per-branch model errors are
  measured by the controller from the last sample's velocity increment against the model at the
  start of that sample (:meth:`SlidingModeController._sample_disturbance`; the observer's d_hat
  lags a per-sample branch toggle by ~20 % of the 60 N jump in model error on C2); the law's own
  d_hat is unchanged. docs/TUNING_125HZ.md section 6 gives the figures.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math

import numpy as np

from pam_controller.interfaces import ControlInput, ControlOutput, batch_vector, check_batch_size
from pam_controller.nominal import GAP_OFFSET_PA, NominalModel
from pam_controller.pressure_loop import pressure_loop_command
from pam_model import model

#: Multiply a Gamma printed in the paper by this to get m/s (the SI reading, module docstring).
PAPER_GAMMA_UNIT_MPS = 1.0

#: Gamma values printed in section 6 (paper units, read as m/s).
PAPER_GAMMA = {"step": 2.0, "sine": 10.0, "experiment": 5.0}

#: Smallest b_hat [m/(s^2 Pa)] used as a divisor. Physically b_hat ~ 1e-3 (F1 = 7.2e-4 N/Pa plus
#: the -K1 x and -B1 x' terms, which are positive or small); the floor only keeps a wild state
#: (e.g. a sensor fault far outside the stroke) from producing an infinite or sign-flipped command.
B_HAT_MIN = 1.0e-6

#: Look-ahead gap command (``SmcParams.gap_lookahead``, module docstring): horizon H [samples], the
#: activation window [-] (the law's demand within this many jumps a_2 - a_1 of the jump) and the
#: weight rho [s^4] on the squared acceleration in the cost (small: the error dominates; rho =
#: 1e-10 s^4 is 1 / omega^4 with omega = 316 rad/s, a near-deadbeat plan at 8 ms).
GAP_HORIZON_SAMPLES = 3
GAP_WINDOW = 4.0
GAP_WEIGHT_S4 = 1.0e-10


@functools.lru_cache(maxsize=16)
def lookahead_matrices(dt_s: float, horizon: int, weight_s4: float) -> tuple[np.ndarray, ...]:
    """Cost of an H-sample plan for the error double integrator ``e'' = alpha`` (ZOH, T = dt_s).

    The plan holds ``alpha_j`` [m/s^2] over sample j; its cost is ``J = sum_j int_0^T (e(t)^2 +
    rho alpha_j^2) dt + z_H' P z_H`` with ``z = (e [m], e' [m/s])``, rho = ``weight_s4`` [s^4]
    and P the infinite-horizon cost-to-go of the same sampled problem (discrete Riccati
    equation, solved by iteration). Exactly, per sample, ``int_0^T (e + e' t + alpha t^2 / 2)^2
    dt = (e, e', alpha) S (e, e', alpha)'`` with S = [[T, T^2/2, T^3/6], [T^2/2, T^3/3, T^4/8],
    [T^3/6, T^4/8, T^5/20]] (plus rho T on alpha^2). Hence ``J = alpha' G alpha + 2 alpha' F z0 +
    z0' W z0``.

    Returns ``(subsets, Pm, Qm, G, F, W)``: ``subsets`` (2^H, H) bool, every set of samples whose
    acceleration sits on its bound; for each, the minimiser of J with those fixed is ``alpha = Pm
    z0 + Qm bound`` (``Pm`` (2^H, H, 2), ``Qm`` (2^H, H, H)); ``G`` (H, H), ``F`` (H, 2), ``W``
    (2, 2) [SI: s, s^2, ...].
    """
    t = float(dt_s)
    stage = np.array([[t, t**2 / 2, t**3 / 6],
                      [t**2 / 2, t**3 / 3, t**4 / 8],
                      [t**3 / 6, t**4 / 8, t**5 / 20 + weight_s4 * t]])
    a = np.array([[1.0, t], [0.0, 1.0]])
    bv = np.array([t * t / 2, t])
    qs, ns, rs = stage[:2, :2], stage[:2, 2], stage[2, 2]
    pt = qs.copy()
    for _ in range(5000):  # Riccati recursion with the cross term N (converges geometrically)
        cross = ns + a.T @ pt @ bv
        nxt = qs + a.T @ pt @ a - np.outer(cross, cross) / (rs + bv @ pt @ bv)
        done = np.allclose(nxt, pt, rtol=1e-13, atol=0.0)
        pt = nxt
        if done:
            break
    h = int(horizon)
    w = np.zeros((2 + h, 2 + h))
    phi, gam = np.eye(2), np.zeros((2, h))  # z_j = phi z0 + gam alpha
    for j in range(h):
        sel = np.zeros((3, 2 + h))
        sel[:2, :2], sel[:2, 2:], sel[2, 2 + j] = phi, gam, 1.0
        w += sel.T @ stage @ sel
        gam = a @ gam
        gam[:, j] += bv
        phi = a @ phi
    end = np.hstack([phi, gam])
    w += end.T @ pt @ end
    g, fz = w[2:, 2:], w[2:, :2]
    subsets = np.array(list(itertools.product((False, True), repeat=h)))
    pm = np.zeros((len(subsets), h, 2))
    qm = np.zeros((len(subsets), h, h))
    for i, act in enumerate(subsets):
        free = ~act
        qm[i][np.ix_(act, act)] = np.eye(int(act.sum()))
        if free.any():
            inv = np.linalg.inv(g[np.ix_(free, free)])
            pm[i][free] = -inv @ fz[free]
            qm[i][np.ix_(free, act)] = -inv @ g[np.ix_(free, act)]
    return subsets, pm, qm, g, fz, w[:2, :2]


def gap_lookahead(error_m: np.ndarray, error_rate_mps: np.ndarray, upper_low_mps2: np.ndarray,
                  lower_high_mps2: np.ndarray, dt_s: float, horizon: int = GAP_HORIZON_SAMPLES,
                  weight_s4: float = GAP_WEIGHT_S4) -> tuple[np.ndarray, np.ndarray]:
    """The best first move of an H-sample plan across an acceleration jump, batched over N.

    Each sample the error acceleration alpha [m/s^2] (relative to xd'') is either on branch 1,
    ``alpha <= upper_low_mps2`` (p <= p_break), or on branch 2, ``alpha >= lower_high_mps2``
    (p > p_break); between the two no pressure gives it. Over all 2^H branch sequences, the plan
    minimising the cost of :func:`lookahead_matrices` from ``z0 = (e [m], e' [m/s])`` is found
    exactly (a convex QP per sequence with one-sided bounds, solved by enumerating its 2^H
    active sets: the minimum over the feasible candidates is the optimum). Inputs (N,).

    Returns ``(high, alpha)``: bool (N,), branch 2 for the first sample, and its alpha [m/s^2].
    """
    subsets, pm, qm, g, fz, _ = lookahead_matrices(float(dt_s), int(horizon), float(weight_s4))
    e = np.asarray(error_m, dtype=float)
    branches = np.array(list(itertools.product((False, True), repeat=int(horizon))))  # (B, H)
    z0 = np.stack([e, np.asarray(error_rate_mps, dtype=float)], axis=-1)  # (N, 2)
    bound = np.where(branches[:, None, :], np.asarray(lower_high_mps2, dtype=float)[None, :, None],
                     np.asarray(upper_low_mps2, dtype=float)[None, :, None])  # (B, N, H)
    alpha = (np.einsum("shk,nk->snh", pm, z0)[:, None]
             + np.einsum("shk,bnk->sbnh", qm, bound))  # (S, B, N, H)
    tol = 1e-9
    feasible = np.where(branches[None, :, None, :], alpha >= bound[None] - tol,
                        alpha <= bound[None] + tol).all(axis=-1)
    cost = (np.einsum("sbnh,hk,sbnk->sbn", alpha, g, alpha)
            + 2.0 * np.einsum("sbnh,hk,nk->sbn", alpha, fz, z0))
    cost = np.where(feasible & np.isfinite(cost), cost, np.inf).reshape(-1, e.shape[0])
    si, bi = np.unravel_index(np.argmin(cost, axis=0), (len(subsets), len(branches)))
    return branches[bi, 0], alpha[si, bi, np.arange(e.shape[0]), 0]


_READINGS = {"si": PAPER_GAMMA_UNIT_MPS, "mm": 1.0e-3}


def paper_boundary_layer_mps(gamma_paper: float, reading: str = "si") -> float:
    """A boundary layer printed in the paper, in m/s.

    ``reading="si"`` (the adopted one: the paper's numbers are m/s) or ``"mm"`` (the alternative:
    the authors worked in mm, so Gamma = 2 means 0.002 m/s).
    """
    if reading not in _READINGS:
        raise ValueError(f"reading: must be one of {tuple(_READINGS)}, got {reading!r}")
    return float(gamma_paper) * _READINGS[reading]


def _check(name: str, value: float, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise ValueError(f"{name}: must be {'>' if lo_open else '>='} {lo}, got {value}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise ValueError(f"{name}: must be {'<' if hi_open else '<='} {hi}, got {value}")


@dataclasses.dataclass(frozen=True)
class SmcParams:
    """Design parameters of SMC / SMCBNDO. Defaults: the paper's step simulations (section 6.1).

    lambda_per_s: slope lambda of the sliding surface (eq. 17) [1/s].
    boundary_layer_mps: Gamma of sat(s / Gamma) (eq. 20) [m/s] (module docstring for the unit).
    eta_mps2: eta of eq. 19 [m/s^2], > 0: the reaching rate outside the layer.
    f_star_fraction: F* = f_star_fraction |f_hat| (eq. 15) [-].
    f_star_floor_mps2: lower bound on F* [m/s^2].
    b_star: B* of eq. 16, in [0, 1) [-].
    d_max_fraction: Dmax = d_max_fraction |d_hat| (eq. 32) [-], SMCBNDO only.
    d_max_floor_n: lower bound on Dmax [N].
    min_pressure_pa, max_pressure_pa: command clamp [Pa] (the paper works up to 300 kPa).
    direction_deadband_mps: |x'| at or below which the inflation/deflation choice is held [m/s].
    pressure_loop_gain: L [-] of the inner pressure loop around a lagging valve,
        ``c = P + L (P - P_meas)`` (:mod:`pam_controller.pressure_loop`); 0 (default) = the plain
        law, the command is the pressure of eq. 20/31.
    reference_lead_s: T [s] by which the reference is advanced, ``xd + T xd' + T^2/2 xd''``,
        ``xd' + T xd''`` (xd'' kept), to offset the delay of the sampled loop with a lagging valve
        (docs/TUNING_125HZ.md); 0 (default) = the reference as given.
    state_prediction_s: Tp [s] over which the measured x, x' are predicted with the model
        before the law uses them (module docstring); 0 (default) = the measured state.
    break_aware: the break-aware command at the K break (module docstring, "Break-aware
        command"); False (default) = the plain law.
    gap_lookahead: with ``break_aware`` and the observer (SMCBNDO), the look-ahead gap command
        replaces the sigma-delta modulator (module docstring); False (default) = the modulator.
        The controller refuses it without ``dt_s`` > 0.
    dt_s: the sample time T [s] the law runs at (the look-ahead's model); as ``PidParams.dt_s``
        it is set from the controller period (``sim.controllers.build``, smc_node); 0 = unknown.
    """

    lambda_per_s: float = 150.0
    boundary_layer_mps: float = PAPER_GAMMA["step"] * PAPER_GAMMA_UNIT_MPS
    eta_mps2: float = 0.2
    f_star_fraction: float = 0.3
    f_star_floor_mps2: float = 0.0
    b_star: float = 0.3
    d_max_fraction: float = 0.1
    d_max_floor_n: float = 0.0
    min_pressure_pa: float = 0.0
    max_pressure_pa: float = 300.0e3
    direction_deadband_mps: float = 0.0
    pressure_loop_gain: float = 0.0
    reference_lead_s: float = 0.0
    state_prediction_s: float = 0.0
    break_aware: bool = False
    gap_lookahead: bool = False
    dt_s: float = 0.0

    def __post_init__(self) -> None:
        _check("lambda_per_s", self.lambda_per_s, 0.0, lo_open=True)
        _check("boundary_layer_mps", self.boundary_layer_mps, 0.0, lo_open=True)
        _check("eta_mps2", self.eta_mps2, 0.0, lo_open=True)
        _check("f_star_fraction", self.f_star_fraction, 0.0)
        _check("f_star_floor_mps2", self.f_star_floor_mps2, 0.0)
        _check("b_star", self.b_star, 0.0, 1.0, hi_open=True)
        _check("d_max_fraction", self.d_max_fraction, 0.0)
        _check("d_max_floor_n", self.d_max_floor_n, 0.0)
        _check("min_pressure_pa", self.min_pressure_pa, 0.0)
        _check("max_pressure_pa", self.max_pressure_pa, self.min_pressure_pa, 1.0e6, lo_open=True)
        _check("direction_deadband_mps", self.direction_deadband_mps, 0.0)
        _check("pressure_loop_gain", self.pressure_loop_gain, 0.0)
        _check("reference_lead_s", self.reference_lead_s, 0.0)
        _check("state_prediction_s", self.state_prediction_s, 0.0)
        _check("dt_s", self.dt_s, 0.0, 1.0)
        for name in ("break_aware", "gap_lookahead"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be true or false, got {getattr(self, name)!r}")

    def replace(self, **changes: float) -> SmcParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def paper_step(cls) -> SmcParams:
        """Section 6.1 steps: lambda 150, Gamma 2, eta 0.2, F* 0.3|f|, B* 0.3, Dmax 0.1|d|."""
        return cls()

    @classmethod
    def paper_sine(cls, high_gain: bool = False) -> SmcParams:
        """Section 6.1 sine (eq. 45): Gamma 10, F* = B* = 0.5 (Fig. 11) or 0.9 (Figs. 12-14)."""
        g = 0.9 if high_gain else 0.5
        return cls(boundary_layer_mps=PAPER_GAMMA["sine"] * PAPER_GAMMA_UNIT_MPS,
                   f_star_fraction=g, b_star=g)

    @classmethod
    def paper_experiment(cls) -> SmcParams:
        """Section 6.2 experiments: Gamma 5, F* 0.2|f|, B* 0.2, Dmax 0.1|d|."""
        return cls(boundary_layer_mps=PAPER_GAMMA["experiment"] * PAPER_GAMMA_UNIT_MPS,
                   f_star_fraction=0.2, b_star=0.2)


def sat(x: np.ndarray) -> np.ndarray:
    """Saturation: x clipped to [-1, 1]."""
    return np.clip(x, -1.0, 1.0)


class SlidingModeController:
    """N sliding-mode controllers: SMC (eq. 20) or, with ``use_observer``, SMCBNDO (eq. 31).

    ``nominal`` is the controller's model (f_hat, b_hat, M, K branch rule). With ``use_observer``
    every :class:`ControlInput` must carry ``disturbance_n`` (d_hat [N] from
    :class:`pam_controller.observer.NonlinearDisturbanceObserver`); without it, ``disturbance_n``
    is ignored. State: the held inflation/deflation direction and, with ``break_aware``, the
    per-branch estimates, the modulator and (``dt_s`` > 0) the last sample's x, x'.
    """

    def __init__(self, params: SmcParams, nominal: NominalModel, n: int = 1,
                 use_observer: bool = False) -> None:
        if not isinstance(params, SmcParams):
            raise TypeError(f"params: expected SmcParams, got {type(params).__name__}")
        if not isinstance(nominal, NominalModel):
            raise TypeError(f"nominal: expected NominalModel, got {type(nominal).__name__}")
        if params.gap_lookahead and not params.dt_s > 0.0:
            raise ValueError("gap_lookahead: needs the sample time dt_s > 0 s (set from the "
                             "controller period)")
        self.params = params
        self.nominal = nominal
        self.n = check_batch_size(n)
        self.use_observer = bool(use_observer)
        self._branches = np.array([[model.BRANCH_LOW], [model.BRANCH_HIGH]])  # (2, 1)
        self.reset()

    @property
    def name(self) -> str:
        """"smcbndo" with the observer, else "smc"."""
        return "smcbndo" if self.use_observer else "smc"

    @property
    def direction(self) -> np.ndarray:
        """The held inflation (+1) / deflation (-1) choice, shape (N,)."""
        return self._direction.copy()

    def reset(self) -> None:
        """Hold inflation (+1) as the initial direction; forget the break-aware state."""
        self._direction = np.full(self.n, model.INFLATION, dtype=int)
        self._branch_d_hat = np.zeros((2, self.n))  # last d_hat seen on each K branch [N]
        self._branch_seen = np.zeros((2, self.n), dtype=bool)
        self._modulator = np.zeros(self.n)  # sigma-delta accumulator in the gap [-]
        self._gap_d = np.zeros((2, self.n))  # per-sample model error seen on each branch [N]
        self._gap_seen = np.zeros((2, self.n), dtype=bool)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None  # (x, x') of the last sample

    def _branch_disturbance(self, d_hat: np.ndarray, p_meas: np.ndarray, f_break: np.ndarray,
                            mass: np.ndarray) -> np.ndarray:
        """(2, N) d_hat per K branch: the observer's estimate for the branch of the measured
        pressure, the last one seen on the other branch, or before it was ever seen the value that
        makes the plant's acceleration continuous at the break (``f_break``: the model
        acceleration at p_break per branch, (2, N))."""
        rows = np.arange(self.n)
        on = (self.nominal.branch(p_meas) == model.BRANCH_HIGH).astype(int)
        self._branch_d_hat[on, rows] = d_hat
        self._branch_seen[on, rows] = True
        other = 1 - on
        prior = d_hat + mass * (f_break[on, rows] - f_break[other, rows])
        unseen = ~self._branch_seen[other, rows]
        self._branch_d_hat[other, rows] = np.where(unseen, prior,
                                                   self._branch_d_hat[other, rows])
        return self._branch_d_hat.copy()

    def _modulate(self, in_gap: np.ndarray, high: np.ndarray, p_cmd: np.ndarray,
                  accel_break: np.ndarray, demand: np.ndarray, p_break: np.ndarray) -> tuple[
                      np.ndarray, np.ndarray]:
        """In the gap, pick the branch by a first-order sigma-delta modulator of the duty
        ``(a_demand - a_1) / (a_2 - a_1)``, a_b the model acceleration (with d_hat) at p_break on
        branch b and a_demand the law's acceleration ``xd'' - lambda e' - k sat(s / Gamma)``
        (mean of the two branches' k); elsewhere keep the choice. Returns (high, pressure)."""
        a1, a2 = accel_break[0], accel_break[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            duty = np.clip((np.mean(demand, axis=0) - a1) / (a2 - a1), 0.0, 1.0)
        duty = np.where(np.isfinite(duty) & (a2 > a1), duty, 0.5)
        accumulated = self._modulator + duty
        up = accumulated >= 0.5
        self._modulator = np.where(in_gap, accumulated - up, 0.0)
        high = np.where(in_gap, up, high)
        gap_pressure = np.where(up, p_break + GAP_OFFSET_PA, p_break)
        return high, np.where(in_gap, np.broadcast_to(gap_pressure, p_cmd.shape), p_cmd)

    def _sample_disturbance(self, x: np.ndarray, v: np.ndarray, p_meas: np.ndarray,
                            fallback: np.ndarray) -> np.ndarray:
        """(2, N) model error [N] per K branch for the look-ahead: ``w = M ((x'_k - x'_{k-1}) / T -
        a_hat(x_{k-1}, x'_{k-1}, P))``, the last sample's mean acceleration against the model's
        at its start (P = the measured pressure, held over the sample), attributed to P's branch
        and kept until that branch is used again (the observer's raw per-sample w, eq. 30 with
        a = infinity, measured against the start of the sample as the look-ahead predicts it);
        ``fallback`` (the per-branch d_hat) for a branch not seen yet."""
        rows = np.arange(self.n)
        on = (self.nominal.branch(p_meas) == model.BRANCH_HIGH).astype(int)
        if self._previous is not None:
            x0, v0 = self._previous
            start = self.nominal.acceleration(x0, v0, p_meas,
                                              model.motion_direction(v0, self._direction))
            w = np.asarray(self.nominal.mass_kg, dtype=float) * ((v - v0) / self.params.dt_s
                                                                 - start)
            self._gap_d[on, rows] = w
            self._gap_seen[on, rows] = True
        self._previous = (x.copy(), v.copy())
        return np.where(self._gap_seen, self._gap_d, fallback)

    def _lookahead(self, high: np.ndarray, p_cmd: np.ndarray, in_gap: np.ndarray, e: np.ndarray,
                   de: np.ndarray, ad: np.ndarray, f: np.ndarray, b: np.ndarray,
                   d_branch: np.ndarray, mass: np.ndarray, p_break: np.ndarray,
                   demand: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the model acceleration at the break jumps *up* (a_2 > a_1, ``d_branch`` per
        branch) and the law's demand (mean of the branches') is within ``GAP_WINDOW`` jumps of
        it, command the first move of :func:`gap_lookahead`: its alpha + xd'' inverted on its
        branch (``p_break + (a - a_b) / b_hat``, kept on that side of the break, clamped);
        elsewhere keep the law's (high, pressure). Returns (high, pressure, taken) with
        ``taken`` = the look-ahead (or the law's in-gap rule) set the command."""
        p = self.params
        rows = np.arange(self.n)
        a_break = f + b * p_break + d_branch / mass  # (2, N) model acceleration at p_break
        a1, a2 = a_break[0], a_break[1]
        jump = a2 - a1
        dem = np.mean(demand, axis=0)
        active = ((jump > 0.0) & (dem > a1 - GAP_WINDOW * jump) & (dem < a2 + GAP_WINDOW * jump))
        go_high, alpha = gap_lookahead(e, de, a1 - ad, a2 - ad, p.dt_s, GAP_HORIZON_SAMPLES,
                                       GAP_WEIGHT_S4)
        hb = go_high.astype(int)
        target = p_break + (alpha + ad - a_break[hb, rows]) / np.maximum(b[hb, rows], B_HAT_MIN)
        p_gap = np.where(go_high, np.maximum(target, p_break + GAP_OFFSET_PA),
                         np.minimum(target, p_break))
        p_gap = np.clip(p_gap, p.min_pressure_pa, p.max_pressure_pa)
        return (np.where(active, go_high, high), np.where(active, p_gap, p_cmd),
                active | in_gap)

    def update(self, inp: ControlInput) -> ControlOutput:
        """One sample of eq. 20 (SMC) or eq. 31 (SMCBNDO)."""
        n, p = self.n, self.params
        xd = batch_vector(inp.reference_m, n, "reference_m")
        vd = batch_vector(inp.reference_velocity_mps, n, "reference_velocity_mps")
        ad = batch_vector(inp.reference_acceleration_mps2, n, "reference_acceleration_mps2")
        x = batch_vector(inp.position_m, n, "position_m")
        v = batch_vector(inp.velocity_mps, n, "velocity_mps")
        p_meas = batch_vector(inp.pressure_pa, n, "pressure_pa")
        mass = np.asarray(self.nominal.mass_kg, dtype=float)
        if self.use_observer:
            if inp.disturbance_n is None:
                raise ValueError("disturbance_n: required by smcbndo (eq. 31), got None")
            d_hat = batch_vector(inp.disturbance_n, n, "disturbance_n")
        else:
            d_hat = np.zeros(n)

        x_meas, v_meas = x, v
        moving = np.abs(v) > p.direction_deadband_mps
        self._direction = model.motion_direction(np.where(moving, v, 0.0), self._direction)

        if p.state_prediction_s:
            # Model acceleration on the measured pressure's branch, plus the observer's force.
            tp = p.state_prediction_s
            acc = self.nominal.acceleration(x, v, p_meas, self._direction) + d_hat / mass
            x, v = x + tp * v + 0.5 * tp * tp * acc, v + tp * acc
        if p.reference_lead_s:
            lead = p.reference_lead_s
            xd, vd = xd + lead * vd + 0.5 * lead * lead * ad, vd + lead * ad
        e = x - xd
        de = v - vd
        s = de + p.lambda_per_s * e
        # Both K branches at once: arrays (2, N), row 0 = branch 1, row 1 = branch 2.
        f, b = self.nominal.drift_and_gain(x, v, self._branches, self._direction)
        p_break = np.asarray(self.nominal.break_pressure_pa, dtype=float)
        if p.break_aware and self.use_observer:
            d_hat = self._branch_disturbance(d_hat, p_meas, f + b * p_break, mass)
        u = -f + ad - p.lambda_per_s * de - d_hat / mass
        f_star = np.maximum(p.f_star_fraction * np.abs(f), p.f_star_floor_mps2)
        d_max = (np.maximum(p.d_max_fraction * np.abs(d_hat), p.d_max_floor_n)
                 if self.use_observer else 0.0)
        k = (f_star + p.b_star * np.abs(u) + d_max / mass + p.eta_mps2) / (1.0 - p.b_star)
        s_sat = sat(s / p.boundary_layer_mps)
        pressure = (u - k * s_sat) / np.maximum(b, B_HAT_MIN)
        clamped = np.clip(pressure, p.min_pressure_pa, p.max_pressure_pa)

        choice = self.nominal.resolve_branch(clamped[0], clamped[1], p_meas, s < 0.0)
        high = choice.branch == model.BRANCH_HIGH
        p_cmd = choice.pressure_pa
        in_gap = choice.in_gap
        if p.break_aware and p.gap_lookahead and self.use_observer:
            d_gap = self._sample_disturbance(x_meas, v_meas, p_meas, d_hat)
            high, p_cmd, in_gap = self._lookahead(high, p_cmd, in_gap, e, de, ad, f, b, d_gap,
                                                  mass, p_break,
                                                  ad - p.lambda_per_s * de - k * s_sat)
        elif p.break_aware:
            high, p_cmd = self._modulate(choice.in_gap, high, p_cmd, f + b * p_break + d_hat / mass,
                                         ad - p.lambda_per_s * de - k * s_sat, p_break)
        p_unsat = np.where(in_gap, p_cmd, np.where(high, pressure[1], pressure[0]))
        if p.pressure_loop_gain:
            # The law's pressure is the muscle target; the valve gets the inner loop's command.
            p_cmd, _ = pressure_loop_command(p_cmd, p_meas, p.pressure_loop_gain,
                                             p.min_pressure_pa, p.max_pressure_pa)
            p_unsat = p_unsat + p.pressure_loop_gain * (p_unsat - p_meas)
        return ControlOutput(
            pressure_pa=p_cmd,
            pressure_unsaturated_pa=p_unsat,
            error_m=e,
            error_rate_mps=de,
            sliding_variable_mps=s,
            gain_mps2=np.where(high, k[1], k[0]),
            boundary_layer_mps=np.full(n, p.boundary_layer_mps),
            inflating=self._direction > 0,
            k_branch=np.where(high, model.BRANCH_HIGH, model.BRANCH_LOW),
            saturated=p_cmd != p_unsat,
        )
