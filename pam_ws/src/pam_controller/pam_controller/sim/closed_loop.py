"""Offline closed-loop simulation of N PMA plants under one controller design (numpy, no rclpy).

Timing. The plants (:class:`pam_model.plant.PlantBatch`, RK4) advance at ``plant_rate_hz`` (default
1 kHz); the controller runs every ``ratio = plant_rate_hz / controller_rate_hz`` plant steps (an
integer) and its pressure command is held between its ticks (zero-order hold). Per controller tick
at t_j = j T_c:

1. sample: ideal mode - the true x, x' and muscle pressure; hardware mode - ``LvdtSensor`` x (a
   dropped sample holds the last one), ``PressureSensor`` P, and x' from ``VelocityEstimator`` on
   the sampled x behind the plausibility gate (:mod:`pam_controller.position_gate`, as smc_node
   and observer_node): a refused sample is not used - the tracker keeps its state and the
   observer and the law get the tracker's prediction ``x_hat + age dt v_hat`` and ``v_hat``
   instead (coasting, as smc_node);
2. SMCBNDO only: ``NonlinearDisturbanceObserver.update(x, x', P_measured)`` -> d_hat (eq. 30);
3. ``controller.update(ControlInput(xd, xd', xd'', x, x', P, d_hat))`` -> P_cmd, held until t_{j+1};
4. ``ratio`` plant steps: hardware mode - ``ProportionalValve.step(P_cmd)`` gives the muscle
   pressure for each plant step; ideal mode - the muscle pressure is P_cmd.

Command delay (hardware mode only, ``command_delay_s`` D, default 0). The node graph does not apply
a command at the instant of its measurement: the measurement travels sensor -> controller, the law
runs, the command travels to the EPV node (DDS hops, about 1 ms), and the EPV node publishes the
muscle pressure at its own rate (250 Hz: the plant holds each sample, 2 ms late on average). D
lumps these: the command computed at t_j reaches the valve at t_j + D exactly (any D >= 0, also
longer than a controller period and between plant steps - the valve's exact solution is split at
the switching instant), the previous command acting until then. Before the first command arrives
the valve holds the starting pressure. ``--ideal`` has no delay (the paper's loop).

d_hat delay (``disturbance_delay_ticks`` n, default 0): SMCBNDO uses the observer's d_hat of n ticks
before (0 N before the first). In the node graph observer_node and smc_node receive each Position at
the same time, so the controller normally has the estimate of the previous sample (n = 1).

Start: every plant at rest at x = 0 with the muscle at the pressure that holds it there (eq. 5; the
valve is reset to it), observer at d_hat = 0, velocity estimator at (0, 0). The plant's true
disturbance is the friction of eq. 44 (``PlantBatch(friction=True)``), opposing the motion.

Recording. ``record="full"`` keeps the time series (plant-rate signals at every plant sample,
controller signals at every tick) as (N, T) arrays; ``record="none"`` keeps only the online metrics
(:class:`pam_controller.sim.metrics.MetricsAccumulator`), for Monte Carlo batches.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from pam_controller.interfaces import ControlInput, Controller
from pam_controller.observer import NonlinearDisturbanceObserver
from pam_controller.position_gate import (
    DEFAULT_MAX_ACCELERATION_MPS2,
    DEFAULT_MAX_CONSECUTIVE,
    PositionGate,
    gated_velocity,
)
from pam_controller.sim.controllers import ControllerSpec, build
from pam_controller.sim.metrics import BatchMetrics, MetricsAccumulator
from pam_controller.sim.scenarios import Reference
from pam_controller.velocity import VelocityEstimator
from pam_model.coefficients import CoefficientBatch, PlantCoefficients, as_batch
from pam_model.hardware import (
    HardwareConfig,
    LvdtSensor,
    PressureSensor,
    ProportionalValve,
    rate_limited_lag,
)
from pam_model.model import equilibrium_pressure
from pam_model.plant import PlantBatch

#: Default plant integration rate [Hz].
PLANT_RATE_HZ = 1000.0

RECORD_MODES = ("full", "none")

#: Controller ticks per block handed to the metrics (memory: N x BLOCK_TICKS x ratio floats).
BLOCK_TICKS = 32

# Relative tolerance when checking that the controller rate divides the plant rate.
_RATIO_TOL = 1e-9


def controller_ratio(plant_rate_hz: float, controller_rate_hz: float) -> int:
    """Plant steps per controller tick; ValueError unless ``controller_rate_hz`` divides the plant
    rate (the error lists the valid rates)."""
    if not (math.isfinite(controller_rate_hz) and controller_rate_hz > 0.0):
        raise ValueError(
            f"rate: must be a positive number of Hz, got {controller_rate_hz!r}; "
            f"valid: {valid_rates_text(plant_rate_hz)}"
        )
    ratio = plant_rate_hz / controller_rate_hz
    k = round(ratio)
    if k < 1 or abs(ratio - k) > _RATIO_TOL * ratio:
        raise ValueError(
            f"rate: {controller_rate_hz:g} Hz does not divide the plant rate "
            f"{plant_rate_hz:g} Hz; valid: {valid_rates_text(plant_rate_hz)}"
        )
    return int(k)


def valid_rates(plant_rate_hz: float) -> list[float]:
    """Controller rates [Hz] that divide an integer plant rate, fastest first."""
    f = int(round(plant_rate_hz))
    return [f / k for k in range(1, f + 1) if f % k == 0]


def valid_rates_text(plant_rate_hz: float) -> str:
    return ", ".join(f"{r:g}" for r in valid_rates(plant_rate_hz)) + " Hz"


@dataclasses.dataclass
class SimulationResult:
    """What :func:`simulate` returns. Arrays are (N, T) for per-plant signals, (T,) for shared ones;
    ``None`` when not recorded (``record="none"``).

    Plant rate (T = K + 1 samples at ``t_s``, K plant steps): ``reference_m`` x_d [m],
    ``position_m`` true x [m], ``velocity_mps`` true x' [m/s], ``pressure_command_pa`` the command
    in force from t_k on [Pa] (changes only at controller ticks), ``pressure_muscle_pa`` muscle
    pressure at t_k [Pa], ``disturbance_n`` true d [N] (eq. 44 friction).

    Controller rate (J ticks at ``tick_t_s``): ``measured_position_m`` [m], ``measured_pressure_pa``
    [Pa], ``velocity_used_mps`` the x' given to the controller [m/s], ``disturbance_estimate_n``
    d_hat [N] (NaN without observer), and the controller's outputs ``command_pa``,
    ``command_unsaturated_pa`` [Pa], ``error_m`` e = x - x_d [m] (on the measured x),
    ``sliding_variable_mps`` s [m/s], ``gain_mps2`` k [m/s^2], ``saturated`` (bool), ``k_branch``.
    """

    metrics: BatchMetrics
    n: int
    plant_rate_hz: float
    controller_rate_hz: float
    duration_s: float
    ideal: bool
    t_s: np.ndarray | None = None
    reference_m: np.ndarray | None = None
    position_m: np.ndarray | None = None
    velocity_mps: np.ndarray | None = None
    pressure_command_pa: np.ndarray | None = None
    pressure_muscle_pa: np.ndarray | None = None
    disturbance_n: np.ndarray | None = None
    tick_t_s: np.ndarray | None = None
    measured_position_m: np.ndarray | None = None
    measured_pressure_pa: np.ndarray | None = None
    velocity_used_mps: np.ndarray | None = None
    disturbance_estimate_n: np.ndarray | None = None
    command_pa: np.ndarray | None = None
    command_unsaturated_pa: np.ndarray | None = None
    error_m: np.ndarray | None = None
    sliding_variable_mps: np.ndarray | None = None
    gain_mps2: np.ndarray | None = None
    saturated: np.ndarray | None = None
    k_branch: np.ndarray | None = None
    #: Position samples refused / tracker restarts by the plausibility gate, per plant (N,)
    #: (hardware mode; None in ideal mode).
    gate_refused: np.ndarray | None = None
    gate_restarts: np.ndarray | None = None


_PLANT_SIGNALS = (
    "position_m",
    "velocity_mps",
    "pressure_command_pa",
    "pressure_muscle_pa",
    "disturbance_n",
)
_STATE_SIGNALS = ("position_m", "velocity_mps", "pressure_muscle_pa", "disturbance_n")
_TICK_SIGNALS = (
    "measured_position_m",
    "measured_pressure_pa",
    "velocity_used_mps",
    "disturbance_estimate_n",
    "command_pa",
    "command_unsaturated_pa",
    "error_m",
    "sliding_variable_mps",
    "gain_mps2",
)


def simulate(
    reference: Reference,
    plant: PlantCoefficients | CoefficientBatch,
    controller: ControllerSpec | Controller,
    *,
    controller_rate_hz: float = 125.0,
    duration_s: float = 5.0,
    n: int | None = None,
    hardware: HardwareConfig | None = None,
    observer: NonlinearDisturbanceObserver | None = None,
    mass_kg: float = 1.0,
    plant_rate_hz: float = PLANT_RATE_HZ,
    plant_substeps: int = 1,
    command_delay_s: float = 0.0,
    disturbance_delay_ticks: int = 0,
    seed: int | None = 0,
    gate_max_acceleration_mps2: float = DEFAULT_MAX_ACCELERATION_MPS2,
    gate_max_consecutive: int = DEFAULT_MAX_CONSECUTIVE,
    record: str = "full",
    progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """Simulate N plants tracking ``reference`` for ``duration_s`` [s].

    plant: one coefficient set (repeated ``n`` times, default 1) or a batch (N plants).
    controller: a :class:`ControllerSpec` (built here for N plants), or a ready controller of batch
        size N; then ``observer`` is the SMCBNDO observer (required if the controller needs d_hat).
    hardware: ``None`` = ideal mode (exact state, no valve, no noise, true velocity); a
        :class:`HardwareConfig` puts its valve between command and muscle and its LVDT and pressure
        sensor in the feedback, with the velocity estimated from the sampled position.
    mass_kg: the plants' moving mass M [kg]. command_delay_s: D [s] >= 0 from a controller tick to
        the valve receiving its command (hardware mode only; module docstring).
    disturbance_delay_ticks: n >= 0, SMCBNDO uses the d_hat of n ticks before (module docstring).
        seed: sensor noise (LVDT and pressure sensor get independent child streams; per-row
        streams, see ``pam_model.hardware._streams``).
    gate_max_acceleration_mps2: the position gate's plausible acceleration [m/s^2] (hardware
        mode; ``math.inf`` = no gate); gate_max_consecutive: refusals in a row before it
        restarts the tracker [-] (``pam_controller.position_gate``; smc_node's defaults).
    record: ``"full"`` or ``"none"`` (module docstring). progress: called with the fraction done
        (0..1) about every 5 % of the run.
    """
    if record not in RECORD_MODES:
        raise ValueError(f"record: must be one of {RECORD_MODES}, got {record!r}")
    coeffs = as_batch(plant, n)
    n = coeffs.size
    ratio = controller_ratio(plant_rate_hz, controller_rate_hz)
    dt = 1.0 / plant_rate_hz
    dt_c = ratio * dt
    n_ticks = int(round(duration_s * plant_rate_hz / ratio))
    if n_ticks < 1:
        raise ValueError(
            f"duration_s: {duration_s} s is shorter than one controller period {dt_c} s"
        )
    n_steps = n_ticks * ratio
    duration = n_steps * dt
    ideal = hardware is None
    delay = CommandDelay(command_delay_s, dt_c, dt)
    if isinstance(disturbance_delay_ticks, bool) or not (
        isinstance(disturbance_delay_ticks, int) and disturbance_delay_ticks >= 0
    ):
        raise ValueError(
            f"disturbance_delay_ticks: must be a whole number >= 0, got {disturbance_delay_ticks!r}"
        )
    d_hat_queue: list[np.ndarray] = [np.zeros(n)] * disturbance_delay_ticks
    if ideal and delay.delay_s > 0.0:
        raise ValueError(
            f"command_delay_s: {command_delay_s} s needs the hardware models (ideal mode applies "
            "each command at once)"
        )

    if isinstance(controller, ControllerSpec):
        spec = controller
        ctrl, obs = build(spec, n, dt_c, observer_pressure_held=ideal)
        velocity_bw = spec.velocity_bandwidth_hz
    else:
        ctrl, obs = controller, observer
        velocity_bw = ControllerSpec().velocity_bandwidth_hz
    needs_observer = getattr(ctrl, "use_observer", False)
    if needs_observer and obs is None:
        raise ValueError("observer: the controller needs d_hat (smcbndo) but no observer was given")

    t = np.arange(n_steps + 1) * dt
    xd, vd, ad = reference.sample(t)
    metrics = MetricsAccumulator(n, duration, reference.step_amplitude_m, reference.t_step_s)

    plants = PlantBatch(coeffs, mass_kg=mass_kg, friction=True, x0=0.0, v0=0.0)
    p0 = equilibrium_pressure(0.0, coeffs, mass_kg).pressure_pa
    p0 = np.where(np.isfinite(p0), p0, 0.0)
    muscle = p0.copy()
    if ideal:
        valve = lvdt = psensor = velocity = None
        slow_valve = False
    else:
        root = np.random.SeedSequence(seed)
        valve = ProportionalValve(
            n, hardware.valve, pressure_pa=np.clip(p0, 0.0, hardware.valve.supply_pressure_pa)
        )
        muscle = valve.pressure_pa
        lvdt = LvdtSensor(
            n, hardware.lvdt, seed=np.random.SeedSequence(root.entropy, spawn_key=(0,))
        )
        psensor = PressureSensor(
            n, hardware.pressure_sensor, seed=np.random.SeedSequence(root.entropy, spawn_key=(1,))
        )
        velocity = VelocityEstimator(dt_c, n, bandwidth_hz=velocity_bw)
        velocity.reset(position_m=0.0, velocity_mps=0.0)
        gate = PositionGate(dt_c, gate_max_acceleration_mps2,
                            max_consecutive=gate_max_consecutive, n=n)
        # Per-step valve.step only when a delay queue or a fault needs it (see valve_trajectory).
        slow_valve = hardware.valve.delay_steps > 0 or bool(valve.faults.active().any())
        if slow_valve and hardware.valve.delay_steps > 0 and delay.split_fraction > 0.0:
            raise ValueError(
                f"command_delay_s: {command_delay_s} s must be a whole number of plant steps "
                f"({dt} s) with hardware.valve.delay_steps > 0 (its queue advances per step)"
            )
        delay.reset(_finite(valve.pressure_pa))
    ctrl.reset()
    if obs is not None:
        obs.reset(0.0)

    rec = _Recorder(n, n_steps, n_ticks, ratio) if record == "full" else None
    x = plants.position
    v = plants.velocity
    last_xm = x.copy()
    nan = np.full(n, np.nan)
    metrics.add_tracking(t[:1], x[:, None], xd[:1])
    # The metrics take blocks of BLOCK_TICKS ticks (positions at the plant rate, commands per tick)
    # so that their per-call overhead is paid once per block, not once per tick.
    block = min(BLOCK_TICKS, n_ticks)
    positions = np.empty((n, block * ratio))
    commands = np.empty((n, block))
    j_block = 0
    if rec is not None:
        rec.plant(0, x, v, muscle, plants.disturbance_n)

    with np.errstate(all="ignore"):  # a diverging plant must not stop the others (metrics flag it)
        for j in range(n_ticks):
            k0 = j * ratio
            if ideal:
                xm, pm, vm = x, muscle, v
                x_used = xm
            else:
                # A diverged plant (inf/NaN, already flagged by the metrics) must not stop the
                # sensors of the others, which refuse non-finite input: it reads as 0.
                xm = lvdt.measure(_finite(x))
                xm = np.where(np.isnan(xm), last_xm, xm)  # dropout: hold the last sample
                last_xm = xm
                pm = psensor.measure(_finite(muscle), dt_s=dt_c)
                predicted = velocity.predicted_position()
                vm, accepted = gated_velocity(gate, velocity, xm)
                x_used = np.where(accepted, xm, predicted)  # a refused sample reaches nothing
            d_hat = obs.update(x_used, vm, pm) if obs is not None else None
            if d_hat is not None and d_hat_queue:
                d_hat_queue.append(d_hat)
                d_hat = d_hat_queue.pop(0)
            out = ctrl.update(ControlInput(xd[k0], vd[k0], ad[k0], x_used, vm, pm, d_hat))
            command = out.pressure_pa
            b = j - j_block
            commands[:, b] = command
            if rec is not None:
                rec.tick(j, xm, pm, vm, nan if d_hat is None else d_hat, out)
                rec.p["pressure_command_pa"][:, k0 : k0 + ratio + 1] = command[:, None]
            old = command
            if not ideal:
                command = _finite(command)  # the valve refuses NaN; the metrics saw the NaN above
                # Before the switch at t_j + offset the valve keeps the older command.
                old, command = delay.push(command)
            held = (
                None
                if ideal or slow_valve
                else delay.trajectory(valve, old, command, muscle, ratio)
            )
            for i in range(ratio):
                if ideal:
                    muscle = command
                elif slow_valve:
                    muscle = delay.step(valve, old, command, i)
                else:
                    muscle = held[:, i]
                plants.step(muscle, dt, plant_substeps)
                positions[:, b * ratio + i] = plants.position
                if rec is not None:
                    rec.plant(
                        k0 + i + 1, plants.position, plants.velocity, muscle, plants.disturbance_n
                    )
            x = positions[:, (b + 1) * ratio - 1].copy()
            if ideal:
                v = plants.velocity
            if b + 1 == block or j + 1 == n_ticks:  # flush the block to the metrics
                k_a, k_b = j_block * ratio, (j + 1) * ratio
                metrics.add_commands(t[k_a:k_b:ratio], commands[:, : b + 1])
                metrics.add_tracking(
                    t[k_a + 1 : k_b + 1], positions[:, : (b + 1) * ratio], xd[k_a + 1 : k_b + 1]
                )
                j_block = j + 1
            if progress is not None and (20 * (j + 1)) // n_ticks > (20 * j) // n_ticks:
                progress((j + 1) / n_ticks)

    result = SimulationResult(
        metrics.result(), n, float(plant_rate_hz), float(plant_rate_hz / ratio), duration, ideal
    )
    if rec is not None:
        rec.fill(result, t, xd, t[::ratio][:n_ticks])
    if not ideal:
        result.gate_refused, result.gate_restarts = gate.refused.copy(), gate.restarts.copy()
    return result


def _finite(values: np.ndarray) -> np.ndarray:
    """``values`` with non-finite entries replaced by 0."""
    return np.where(np.isfinite(values), values, 0.0)


class CommandDelay:
    """The command the valve sees with a delay of ``delay_s`` D [s] >= 0 (module docstring).

    With ``m = floor(D / dt_c)`` and ``offset = D - m dt_c``, during controller tick j the valve
    gets command j-m-1 until ``t_j + offset`` and command j-m from then on: at every tick exactly
    one switch, at plant step ``split_step`` (``split_fraction`` of that step, in [0, 1), later).
    """

    #: Relative tolerance on D when rounding it to plant steps and ticks (float noise).
    _TOL = 1e-9

    def __init__(self, delay_s: float, dt_c: float, dt: float) -> None:
        if isinstance(delay_s, bool) or not (
            isinstance(delay_s, int | float) and math.isfinite(delay_s) and delay_s >= 0.0
        ):
            raise ValueError(f"command_delay_s: must be a finite number >= 0 s, got {delay_s!r}")
        self.delay_s, self.dt = float(delay_s), dt
        steps = self.delay_s / dt
        if abs(steps - round(steps)) <= self._TOL * max(1.0, steps):
            steps = float(round(steps))  # a whole number of plant steps: no split
        ratio = int(round(dt_c / dt))
        self.ticks = int(steps // ratio)  # m
        offset_steps = steps - self.ticks * ratio
        self.split_step = int(math.floor(offset_steps))
        self.split_fraction = offset_steps - self.split_step
        self.offset_s = offset_steps * dt
        self._queue: list[np.ndarray] = []

    def reset(self, pressure_pa: np.ndarray) -> None:
        """Before any command: the valve holds ``pressure_pa`` (its starting state)."""
        self._queue = [np.asarray(pressure_pa, dtype=float).copy()] * (self.ticks + 1)

    def push(self, command_pa: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Command of this tick in; (command before the switch, command after it) out."""
        self._queue.append(np.asarray(command_pa, dtype=float).copy())
        old = self._queue.pop(0)
        return old, self._queue[0]

    def step(
        self, valve: ProportionalValve, old: np.ndarray, new: np.ndarray, i: int
    ) -> np.ndarray:
        """Plant step i of the tick through ``valve.step`` (split at the switch if needed)."""
        if i < self.split_step:
            return valve.step(old, self.dt)
        if i == self.split_step and self.split_fraction > 0.0:
            valve.step(old, self.split_fraction * self.dt)
            return valve.step(new, (1.0 - self.split_fraction) * self.dt)
        return valve.step(new, self.dt)

    def trajectory(
        self,
        valve: ProportionalValve,
        old: np.ndarray,
        new: np.ndarray,
        pressure_pa: np.ndarray,
        steps: int,
    ) -> np.ndarray:
        """:func:`valve_trajectory` with the switch from ``old`` to ``new`` at ``offset_s``."""
        if self.offset_s == 0.0:
            return valve_trajectory(valve, new, pressure_pa, self.dt, steps)
        before = valve_pressures(valve, old, pressure_pa, self.dt * np.arange(1, steps + 1))
        p_switch = valve_pressures(valve, old, pressure_pa, np.array([self.offset_s]))[:, 0]
        elapsed = self.dt * np.arange(1, steps + 1) - self.offset_s
        after = valve_pressures(valve, new, p_switch, np.maximum(elapsed, 0.0))
        return np.where(elapsed[None, :] > 0.0, after, before)


def valve_pressures(
    valve: ProportionalValve, command_pa: np.ndarray, pressure_pa: np.ndarray, elapsed_s: np.ndarray
) -> np.ndarray:
    """Muscle pressures [Pa], (N, len(elapsed_s)), ``elapsed_s`` [s] after ``pressure_pa`` with
    ``command_pa`` held (the valve's exact solution; no delay queue, no faults)."""
    c = valve.clamp(command_pa)[:, None]
    tau = np.full((1, 1), valve.params.time_constant_s)
    return rate_limited_lag(
        np.asarray(pressure_pa, dtype=float)[:, None],
        c,
        np.asarray(elapsed_s, dtype=float)[None, :],
        tau,
        valve.params.slew_rate_pa_per_s,
    )


def valve_trajectory(
    valve: ProportionalValve,
    command_pa: np.ndarray,
    pressure_pa: np.ndarray,
    dt_s: float,
    steps: int,
) -> np.ndarray:
    """Muscle pressures [Pa], (N, steps), after each of ``steps`` plant steps of ``dt_s`` [s] with
    ``command_pa`` held, starting from ``pressure_pa``: what ``steps`` calls of ``valve.step`` give
    for a valve without delay or faults, in one vectorised call of the valve's exact solution
    (``pam_model.hardware.rate_limited_lag`` does not depend on the step size, so evaluating it at
    the elapsed times is the same as stepping). Saves the per-step call overhead; the equality with
    ``valve.step`` is tested."""
    c = valve.clamp(command_pa)[:, None]
    elapsed = dt_s * np.arange(1, steps + 1)[None, :]
    tau = np.full((1, 1), valve.params.time_constant_s)
    return rate_limited_lag(
        np.asarray(pressure_pa, dtype=float)[:, None],
        c,
        elapsed,
        tau,
        valve.params.slew_rate_pa_per_s,
    )


class _Recorder:
    """Preallocated (N, T) buffers of a full record."""

    def __init__(self, n: int, n_steps: int, n_ticks: int, ratio: int) -> None:
        self.p = {name: np.empty((n, n_steps + 1)) for name in _PLANT_SIGNALS}
        self.c = {name: np.empty((n, n_ticks)) for name in _TICK_SIGNALS}
        self.saturated = np.empty((n, n_ticks), dtype=bool)
        self.k_branch = np.empty((n, n_ticks), dtype=int)

    def plant(
        self, k: int, x: np.ndarray, v: np.ndarray, muscle: np.ndarray, d: np.ndarray
    ) -> None:
        """Sample k of the plant-rate signals (the command is written per tick)."""
        for name, value in zip(_STATE_SIGNALS, (x, v, muscle, d), strict=True):
            self.p[name][:, k] = value

    def tick(
        self, j: int, xm: np.ndarray, pm: np.ndarray, vm: np.ndarray, d_hat: np.ndarray, out: object
    ) -> None:
        values = (
            xm,
            pm,
            vm,
            d_hat,
            out.pressure_pa,
            out.pressure_unsaturated_pa,
            out.error_m,
            out.sliding_variable_mps,
            out.gain_mps2,
        )
        for name, value in zip(_TICK_SIGNALS, values, strict=True):
            self.c[name][:, j] = value
        self.saturated[:, j] = out.saturated
        self.k_branch[:, j] = out.k_branch

    def fill(
        self, result: SimulationResult, t: np.ndarray, xd: np.ndarray, ticks: np.ndarray
    ) -> None:
        result.t_s, result.reference_m, result.tick_t_s = t, xd, ticks
        for name, arr in {**self.p, **self.c}.items():
            setattr(result, name, arr)
        result.saturated, result.k_branch = self.saturated, self.k_branch
