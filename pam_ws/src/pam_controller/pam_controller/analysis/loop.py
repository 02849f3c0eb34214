"""The linearised sampled loop of ``pam_controller.sim.closed_loop``: plant + ZOH (+ EPV lag) +
sensors + velocity estimator + observer + control law, as one matrix per design point.

State at a controller tick t_k (before sampling), deviations from an :class:`OperatingPoint`:

* plant: ``x, v`` and, with a valve, the muscle pressure ``P`` (``P' = (c - P) / tau``: the EPV of
  :mod:`pam_model.hardware.valve` without its slew limit, which binds only for steps larger than
  ``slew tau`` = 200 kPa); between ticks the command c is held (ZOH) and the plant is
  ``M x'' = -K x - B x' + (F1 - K1 x0) P`` (exactly discretised, :func:`zoh_discretise`);
* velocity estimator (hardware): the alpha-beta tracker's ``x_hat, v_hat``
  (:mod:`pam_controller.velocity`); ideal mode uses the true velocity;
* observer (SMCBNDO): ``d_hat`` and the previous sample ``x, x', P`` it differences
  (:mod:`pam_controller.observer`, exact discretisation: ``d_hat[k] = phi d_hat[k-1] + (1 - phi)
  M ((v[k] - v[k-1]) / dt - g_mean)``, ``phi = exp(-a dt)``, g_mean the trapezoid of the model
  acceleration ``f_hat + b_hat P`` linearised as ``-K_hat/M x - B_hat/M v + b_hat P``; ideal mode
  uses the pressure held over the last sample, i.e. the previous command);
* PID: its integral;
* the node graph's delays (``pam_controller.sim.closed_loop``): with a command delay D the previous
  command acts during the first D of each tick (state ``c_prev``), and the law may use the d_hat of
  n ticks before (states ``d_hat_1 .. d_hat_n``).

One tick: sample, estimate the velocity, update the observer, compute the command, hold it for dt.
The laws, linearised (``e = x`` as the reference is the operating point):

* SMC / SMCBNDO inside the boundary layer (eq. 20 / 31 with sat(s/Gamma) = s/Gamma, g = k/Gamma):
  ``M b_hat c = (K_hat - M lambda g) x + (B_hat - M (lambda + g)) v - d_hat`` (plus the
  reference terms ``M (xd'' + (lambda + g) e_d' + lambda g e_d)``);
* PID: ``c = P_ff'(xd) xd + kp (xd - x) + I - kd v``, ``I <- I + ki dt (xd - x)``;
* options of both (:mod:`pam_controller.pressure_loop`, :mod:`pam_controller.smc`): the inner
  pressure loop ``c <- c + L (c - P_meas)`` and the reference lead ``xd <- xd + T xd' + T^2/2
  xd''``, ``xd' <- xd' + T xd''``; SMC's state prediction ``x <- x + Tp x' + Tp^2/2 a``,
  ``x' <- x' + Tp a``, ``a = -K_hat/M x - B_hat/M x' + b_hat P_meas + d_hat/M``.

The loop is found by applying one tick to the unit vectors of the state and of the inputs
(:data:`INPUTS`: reference, a force on the mass, sensor noise; the tick is linear), for a whole
array of design points at once: ``z[k+1] = A z[k] + B u[k]`` (:func:`loop_system`).
:func:`spectral_radius` of A decides stability; :func:`sine_error_amplitude` is the steady-state
tracking error of a reference sine, :func:`noise_rms` the position noise from white sensor noise.
Quantisation, Coulomb friction, the K break, the direction switch of B and the clamps are not in
it: the simulator (``pam_controller.sim``) is the judge of those.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from pam_controller.analysis.linearise import OperatingPoint
from pam_controller.analysis.sampled import spectral_radius, zoh_discretise
from pam_controller.velocity import alpha_beta_gains


@dataclasses.dataclass(frozen=True)
class LoopSpec:
    """What sits in the loop besides the plant and the law.

    dt_s: controller sample time [s]. valve_time_constant_s: EPV lag tau [s] (0: ideal valve, the
    muscle pressure is the command). velocity_estimator: estimate x' from the sampled position
    (hardware) instead of using the true x' (ideal). velocity_bandwidth_hz: the tracker's bandwidth
    [Hz] (None: raw backward difference). observer_bandwidth_rad_s: a = c2 / M [1/s] (None: no
    observer). observer_pressure_held: the observer's pressure is the command held over the last
    sample (ideal simulation) instead of the sampled muscle pressure.
    """

    dt_s: float = 0.008
    valve_time_constant_s: float = 0.0
    velocity_estimator: bool = False
    velocity_bandwidth_hz: float | None = 10.0
    observer_bandwidth_rad_s: float | None = None
    observer_pressure_held: bool = True
    pressure_loop_gain: float = 0.0
    reference_lead_s: float = 0.0
    state_prediction_s: float = 0.0  # SMC's Tp [s] (pam_controller.smc)
    command_delay_s: float = 0.0
    disturbance_delay_ticks: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.command_delay_s < self.dt_s:
            raise ValueError(f"command_delay_s: must lie in [0, dt_s = {self.dt_s}) s, got "
                             f"{self.command_delay_s}")
        if self.command_delay_s and not self.has_valve:
            raise ValueError("command_delay_s: needs a valve (hardware mode), as the simulator")
        if int(self.disturbance_delay_ticks) != self.disturbance_delay_ticks or (
                self.disturbance_delay_ticks < 0):
            raise ValueError("disturbance_delay_ticks: must be a whole number >= 0, got "
                             f"{self.disturbance_delay_ticks}")

    @classmethod
    def ideal(cls, dt_s: float = 0.008,
              observer_bandwidth_rad_s: float | None = None) -> LoopSpec:
        """``scripts/simulate --ideal``: exact state, no valve, observer on the held command."""
        return cls(dt_s=dt_s, observer_bandwidth_rad_s=observer_bandwidth_rad_s)

    @classmethod
    def hardware(cls, dt_s: float = 0.008, valve_time_constant_s: float = 0.040,
                 velocity_bandwidth_hz: float | None = 10.0,
                 observer_bandwidth_rad_s: float | None = None,
                 pressure_loop_gain: float = 0.0, command_delay_s: float = 0.0,
                 disturbance_delay_ticks: int = 0) -> LoopSpec:
        """The default hardware models: EPV lag, velocity from the sampled position, the observer
        on the measured muscle pressure; optionally the node graph's command delay [s] and the age
        of d_hat [ticks] (``pam_controller.sim.closed_loop``)."""
        return cls(dt_s=dt_s, valve_time_constant_s=valve_time_constant_s,
                   velocity_estimator=True, velocity_bandwidth_hz=velocity_bandwidth_hz,
                   observer_bandwidth_rad_s=observer_bandwidth_rad_s,
                   observer_pressure_held=False, pressure_loop_gain=pressure_loop_gain,
                   command_delay_s=command_delay_s,
                   disturbance_delay_ticks=disturbance_delay_ticks)

    @property
    def has_valve(self) -> bool:
        return self.valve_time_constant_s > 0.0

    @property
    def has_observer(self) -> bool:
        return self.observer_bandwidth_rad_s is not None

    def state_names(self, law: str) -> tuple[str, ...]:
        """Names of the loop state, in matrix order (module docstring)."""
        names = ["x", "v"]
        if self.has_valve:
            names.append("P")
        if self.velocity_estimator:
            names += ["x_hat", "v_hat"]
        if law == "smc" and self.has_observer:
            names += ["d_hat", "x_prev", "v_prev", "p_prev"]
            names += [f"d_hat_{i}" for i in range(1, int(self.disturbance_delay_ticks) + 1)]
        if self.command_delay_s > 0.0 or (not self.has_valve and (
                (law == "smc" and self.has_observer and self.observer_pressure_held)
                or self.pressure_loop_gain)):
            names.append("c_prev")
        if law == "pid":
            names.append("integral")
        return tuple(names)


@dataclasses.dataclass(frozen=True)
class SmcLaw:
    """Sliding-mode law inside the boundary layer: lambda [1/s] and g = k / Gamma [1/s] (arrays
    broadcast together: one design point per element)."""

    lambda_per_s: ArrayLike
    gain_ratio_per_s: ArrayLike

    kind = "smc"


@dataclasses.dataclass(frozen=True)
class PidLaw:
    """PID gains: kp [Pa/m], ki [Pa/(m s)], kd [Pa s/m] (arrays broadcast together)."""

    kp_pa_per_m: ArrayLike
    ki_pa_per_m_s: ArrayLike
    kd_pa_s_per_m: ArrayLike

    kind = "pid"


def _plant_matrices(op: OperatingPoint, spec: LoopSpec,
                    duration_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma_d) of the plant (+ valve) over ``duration_s`` (default one sample); inputs: the
    command [Pa] and a force on the mass [N], both held."""
    M = op.mass_kg
    k, b, g = op.stiffness_n_per_m / M, op.damping_ns_per_m / M, op.gain_n_per_pa / M
    if spec.has_valve:
        tau = spec.valve_time_constant_s
        a = np.array([[0.0, 1.0, 0.0], [-k, -b, g], [0.0, 0.0, -1.0 / tau]])
        bu = np.array([[0.0, 0.0], [0.0, 1.0 / M], [1.0 / tau, 0.0]])
    else:
        a = np.array([[0.0, 1.0], [-k, -b]])
        bu = np.array([[0.0, 0.0], [g, 1.0 / M]])
    return zoh_discretise(a, bu, spec.dt_s if duration_s is None else duration_s)


#: Inputs of :func:`loop_system`, in matrix order: the reference sample (xd [m], xd' [m/s],
#: xd'' [m/s^2]) at the tick, a force [N] on the mass held over the sample, and additive noise on
#: the sampled position [m] and pressure [Pa].
INPUTS = ("xd", "vd", "ad", "force", "noise_x", "noise_p")


@dataclasses.dataclass(frozen=True)
class LoopSystem:
    """``z[k+1] = A z[k] + B u[k]``: A (..., n, n), B (..., n, len(INPUTS)), states and inputs by
    name (``state_names``, ``INPUTS``)."""

    a: np.ndarray
    b: np.ndarray
    state_names: tuple[str, ...]

    def state_index(self, name: str) -> int:
        return self.state_names.index(name)


def _design_gains(law: SmcLaw | PidLaw) -> tuple[tuple[int, ...], tuple[np.ndarray, ...]]:
    if law.kind == "smc":
        arrays = np.broadcast_arrays(np.asarray(law.lambda_per_s, dtype=float),
                                     np.asarray(law.gain_ratio_per_s, dtype=float))
    else:
        arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (
            law.kp_pa_per_m, law.ki_pa_per_m_s, law.kd_pa_s_per_m)))
    shape = arrays[0].shape
    return shape, tuple(a.reshape(-1, 1) for a in arrays)


def loop_system(op: OperatingPoint, spec: LoopSpec, law: SmcLaw | PidLaw,
                feedforward: bool = True) -> LoopSystem:
    """The loop with its inputs (:data:`INPUTS`) for every design point of ``law``.

    ``feedforward`` (PID only): the static feed-forward P_ff(xd) of :mod:`pam_controller.pid`,
    linearised as ``K_hat / (M b_hat)`` Pa per m of xd."""
    shape, gains = _design_gains(law)
    names = spec.state_names(law.kind)
    n, m = len(names), len(INPUTS)
    count = int(np.prod(shape)) if shape else 1
    eye = np.eye(n + m)
    s = {name: np.broadcast_to(eye[i], (count, n + m))
         for i, name in enumerate((*names, *INPUTS))}
    new = _tick(op, spec, law.kind, gains, s, feedforward)
    out = np.stack([np.broadcast_to(new[name], (count, n + m)) for name in names], axis=1)
    out = out.reshape(*shape, n, n + m)
    return LoopSystem(out[..., :n], out[..., n:], names)


def loop_matrices(op: OperatingPoint, spec: LoopSpec, law: SmcLaw | PidLaw) -> np.ndarray:
    """The loop matrices A, shape (*design_shape, n, n), n = len(spec.state_names(law.kind))."""
    return loop_system(op, spec, law).a


def _tick(op: OperatingPoint, spec: LoopSpec, kind: str, gains: tuple[np.ndarray, ...],
          s: dict[str, np.ndarray], feedforward: bool = True) -> dict[str, np.ndarray]:
    """One controller tick applied to the state and input components ``s`` (module
    docstring)."""
    dt, M = spec.dt_s, op.mass_kg
    new: dict[str, np.ndarray] = {}
    xm = s["x"] + s["noise_x"]
    if spec.has_valve:
        pm = s["P"] + s["noise_p"]
    elif "c_prev" in s:
        pm = s["c_prev"]  # ideal: the muscle pressure is the command held over the last sample
    else:
        pm = None
    if spec.velocity_estimator:
        if spec.velocity_bandwidth_hz is None:
            alpha, beta = 1.0, 1.0
        else:
            alpha, beta = alpha_beta_gains(spec.velocity_bandwidth_hz, dt)
        predicted = s["x_hat"] + dt * s["v_hat"]
        residual = xm - predicted
        new["x_hat"] = predicted + alpha * residual
        new["v_hat"] = s["v_hat"] + (beta / dt) * residual
        vm = new["v_hat"]
    else:
        vm = s["v"]
    kh = op.nominal_stiffness_n_per_m / M
    bh = op.nominal_damping_ns_per_m / M
    gh = op.nominal_gain_n_per_pa / M  # b_hat [m/(s^2 Pa)]
    xd, vd, ad = s["xd"], s["vd"], s["ad"]
    lead = spec.reference_lead_s
    if lead:  # the reference advanced by the lead (pam_controller.smc / .pid)
        xd, vd = xd + lead * vd + 0.5 * lead * lead * ad, vd + lead * ad
    if kind == "smc":
        lam, gr = gains
        if spec.has_observer:
            a = float(spec.observer_bandwidth_rad_s)
            phi = math.exp(-a * dt)
            g_now = -kh * xm - bh * vm + gh * pm
            p_prev = pm if spec.observer_pressure_held else s["p_prev"]
            g_prev = -kh * s["x_prev"] - bh * s["v_prev"] + gh * p_prev
            w = M * ((vm - s["v_prev"]) / dt - 0.5 * (g_prev + g_now))
            d_hat = phi * s["d_hat"] + (1.0 - phi) * w
            new["d_hat"], new["x_prev"], new["v_prev"], new["p_prev"] = d_hat, xm, vm, pm
            lag = int(spec.disturbance_delay_ticks)
            if lag:  # the law uses the estimate of ``lag`` ticks before (the node graph: 1)
                chain = [d_hat] + [s[f"d_hat_{i}"] for i in range(1, lag + 1)]
                for i in range(1, lag + 1):
                    new[f"d_hat_{i}"] = chain[i - 1]
                d_hat = chain[lag]
        else:
            d_hat = 0.0
        tp = spec.state_prediction_s
        if tp:  # the law's state predicted Tp ahead with the model (pam_controller.smc)
            acc = -kh * xm - bh * vm + (0.0 if pm is None else gh * pm) + d_hat / M
            xm, vm = xm + tp * vm + 0.5 * tp * tp * acc, vm + tp * acc
        e, de = xm - xd, vm - vd
        # b_hat c = -f_hat + xd'' - lambda e' - (k/Gamma) s - d_hat/M, linearised (eqs. 20, 31).
        c = (kh * xm + bh * vm + ad - lam * de - gr * (de + lam * e) - d_hat / M) / gh
    else:
        kp, ki, kd = gains
        ff = (kh / gh) * xd if feedforward else 0.0
        c = ff + kp * (xd - xm) + s["integral"] - kd * vm
        new["integral"] = s["integral"] + ki * dt * (xd - xm)
    if spec.pressure_loop_gain:
        c = c + spec.pressure_loop_gain * (c - pm)
    if "c_prev" in s:
        new["c_prev"] = c
    plant = ["x", "v", "P"] if spec.has_valve else ["x", "v"]
    state = [s[name] for name in plant]
    # With a command delay D the previous command acts for D, this one for the rest of the tick.
    pieces = ((spec.command_delay_s, s.get("c_prev")), (spec.dt_s - spec.command_delay_s, c))
    for duration, command in pieces:
        if duration <= 0.0:
            continue
        phi_p, gam_p = _plant_matrices(op, spec, duration)
        state = [sum(phi_p[i, j] * state[j] for j in range(len(plant)))
                 + gam_p[i, 0] * command + gam_p[i, 1] * s["force"] for i in range(len(plant))]
    new.update(zip(plant, state, strict=True))
    return new


def frequency_response(system: LoopSystem, omega_rad_s: float, dt_s: float,
                       input_weights: ArrayLike, output: str = "x") -> np.ndarray:
    """Complex gain from a sinusoidal input combination to a state, per design point.

    ``input_weights`` (len(INPUTS),): the complex amplitudes of the inputs per unit input (e.g.
    for a reference ``xd = sin(w t)``: ``(1, j w, -w^2, 0, 0, 0)``); the state's complex
    amplitude is ``e_out (z I - A)^-1 B u`` at ``z = exp(j w dt)``."""
    a, b = system.a, system.b
    n = a.shape[-1]
    z = np.exp(1j * omega_rad_s * dt_s)
    u = np.asarray(input_weights, dtype=complex)
    rhs = b @ u
    resp = np.linalg.solve(z * np.eye(n) - a, rhs[..., None])[..., 0]
    return resp[..., system.state_index(output)]


def reference_weights(omega_rad_s: float) -> np.ndarray:
    """Input weights of a reference ``xd = sin(w t)`` (with xd', xd''): see
    :func:`frequency_response`."""
    w = float(omega_rad_s)
    return np.array([1.0, 1j * w, -w * w, 0.0, 0.0, 0.0], dtype=complex)


def sine_error_amplitude(op: OperatingPoint, spec: LoopSpec, law: SmcLaw | PidLaw,
                         amplitude_m: float, omega_rad_s: float,
                         feedforward: bool = True) -> np.ndarray:
    """Amplitude [m] of the tracking error e = x - xd of the linearised loop under a reference
    sine of ``amplitude_m`` [m] at ``omega_rad_s`` [rad/s], per design point (the steady state
    of the sampled loop; its RMS is this / sqrt(2))."""
    system = loop_system(op, spec, law, feedforward)
    x = frequency_response(system, omega_rad_s, spec.dt_s, reference_weights(omega_rad_s))
    return np.abs(x - 1.0) * float(amplitude_m)


def discrete_lyapunov(a: np.ndarray, q: np.ndarray, iterations: int = 60) -> np.ndarray:
    """X = sum_k A^k Q (A^T)^k, the solution of ``X = A X A^T + Q`` for rho(A) < 1, by the
    doubling iteration (X <- X + A X A^T, A <- A A; quadratic convergence, no ill-conditioned
    linear solve); batched over leading axes."""
    x = np.array(q, dtype=float)
    p = np.array(a, dtype=float)
    for _ in range(iterations):
        step = p @ x @ np.swapaxes(p, -1, -2)
        x = x + step
        if np.all(np.abs(step) <= 1e-15 * np.maximum(np.abs(x), 1e-300)):
            break
        p = p @ p
    return x


def noise_rms(op: OperatingPoint, spec: LoopSpec, law: SmcLaw | PidLaw, input_name: str,
              std: float, output: str = "x", feedforward: bool = True) -> np.ndarray:
    """Steady-state RMS of ``output`` driven by white noise of std ``std`` on one input
    (``"noise_x"`` [m], ``"noise_p"`` [Pa], ``"force"`` [N]) per design point; inf where the loop
    is unstable (:func:`discrete_lyapunov`)."""
    system = loop_system(op, spec, law, feedforward)
    j = INPUTS.index(input_name)
    i = system.state_index(output)
    b = system.b[..., j]
    q = b[..., :, None] * b[..., None, :] * float(std) ** 2
    stable = spectral_radius(system.a) < 1.0
    a = np.where(stable[..., None, None], system.a, 0.0)
    variance = discrete_lyapunov(a, q)[..., i, i]
    return np.where(stable, np.sqrt(np.maximum(variance, 0.0)), np.inf)


def loop_radius(ops: list[OperatingPoint] | OperatingPoint, spec: LoopSpec,
                law: SmcLaw | PidLaw) -> np.ndarray:
    """Spectral radius of the loop, the worst (largest) over the operating points, per design
    point (shape of the law's broadcast arrays)."""
    ops = [ops] if isinstance(ops, OperatingPoint) else ops
    worst = None
    for op in ops:
        rho = spectral_radius(loop_matrices(op, spec, law))
        worst = rho if worst is None else np.maximum(worst, rho)
    return worst


def smc_radius_for_design(ops: list[OperatingPoint], spec: LoopSpec, lambda_per_s: ArrayLike,
                          boundary_layer_mps: ArrayLike, params_gain) -> np.ndarray:
    """Worst spectral radius over ``ops`` on a (lambda, Gamma) grid, where each point's k is that
    of its own operating point: ``params_gain(op) -> k [m/s^2]`` (e.g. ``lambda op:
    op.smc_gain_mps2(params, observer=True)``). Arrays broadcast."""
    lam, gamma = np.broadcast_arrays(np.asarray(lambda_per_s, dtype=float),
                                     np.asarray(boundary_layer_mps, dtype=float))
    worst = np.zeros(lam.shape)
    for op in ops:
        k = float(params_gain(op))
        rho = spectral_radius(loop_matrices(op, spec, SmcLaw(lam, k / gamma)))
        worst = np.maximum(worst, rho)
    return worst


def stability_limit(radius_of: Callable[[float], float], start: float, stop: float,
                    iterations: int = 24) -> float:
    """The multiplier m between ``start`` (stable) and ``stop`` where ``radius_of(m)`` reaches 1,
    by geometric bisection (one crossing assumed); ``stop`` if still stable there, ``nan`` if not
    stable at ``start``. ``stop`` may lie above or below ``start`` (upper or lower margin)."""
    if not radius_of(start) < 1.0:
        return math.nan
    if radius_of(stop) < 1.0:
        return stop
    a, b = start, stop
    for _ in range(iterations):
        m = math.sqrt(a * b)
        if radius_of(m) < 1.0:
            a = m
        else:
            b = m
    return a


def scaled_law(law: SmcLaw | PidLaw, factor: float) -> SmcLaw | PidLaw:
    """The law with its loop gain scaled by ``factor``: k/Gamma for SMC (lambda kept: the k of
    eqs. 19/39 grows with |u| in transients), all three gains for PID."""
    if law.kind == "smc":
        return SmcLaw(law.lambda_per_s, np.asarray(law.gain_ratio_per_s) * factor)
    return PidLaw(np.asarray(law.kp_pa_per_m) * factor, np.asarray(law.ki_pa_per_m_s) * factor,
                  np.asarray(law.kd_pa_s_per_m) * factor)


@dataclasses.dataclass(frozen=True)
class Margins:
    """Robustness of one design over a set of operating points (all multipliers [-]).

    radius: worst spectral radius; gain_up / gain_down: factors on the loop gain
    (:func:`scaled_law`) that keep every point stable; plant_gain_up / plant_gain_down: the same
    for the true plant's input gain b (eq. 15, b = (1 + D) b_hat); ``nan`` = unstable already.
    """

    radius: float
    gain_up: float
    gain_down: float
    plant_gain_up: float
    plant_gain_down: float


def margins(ops: list[OperatingPoint], spec: LoopSpec,
            law_of: Callable[[OperatingPoint], SmcLaw | PidLaw], limit: float = 10.0) -> Margins:
    """:class:`Margins` of one design (scalar law per operating point, ``law_of(op)``), searched
    up to ``limit`` times up and down."""

    def worst(laws_and_ops) -> float:
        return max(float(spectral_radius(loop_matrices(o, spec, lw))) for o, lw in laws_and_ops)

    base = [(op, law_of(op)) for op in ops]

    def gain(m: float) -> float:
        return worst([(o, scaled_law(lw, m)) for o, lw in base])

    def plant(m: float) -> float:
        return worst([(o.with_plant_gain(m), lw) for o, lw in base])

    return Margins(
        radius=worst(base),
        gain_up=stability_limit(gain, 1.0, limit),
        gain_down=stability_limit(gain, 1.0, 1.0 / limit),
        plant_gain_up=stability_limit(plant, 1.0, limit),
        plant_gain_down=stability_limit(plant, 1.0, 1.0 / limit),
    )
