"""smc_node: the tracking controller (SMC eq. 20, SMCBNDO eq. 31, or the PID baseline) as a node.

Topics (relative to the namespace, ``pam_graph.topics``):

* in: ``position`` (pam_msgs/Position, m), ``pressure`` (sensor_msgs/FluidPressure, Pa gauge),
  ``reference`` (pam_msgs/TrackingReference), for smcbndo ``disturbance_estimate``
  (pam_msgs/DisturbanceEstimate, N) - all ``qos.STREAM``; ``safety/state`` (pam_msgs/SafetyState,
  ``qos.LATCHED``);
* out: ``pressure_command`` (pam_msgs/PressureCommand, Pa) and ``controller_state``
  (pam_msgs/ControllerState, ``measurement_stamp`` = the stamp of the Position used),
  ``qos.STREAM``;
* service ``safety/set_estop`` (pam_msgs/SetEStop) only if ``provide_estop_service`` is true
  (default false: safety_node owns it and publishes ``safety/state``; true is for running
  without a supervisor).

Reference. The latest reference sample is 0-8 ms older than the Position (the reference node's
timer is not in phase with the sensor); the law evaluates it at the Position's stamp
(``translate.reference_at_stamp``: second-order extrapolation with the message's xd', xd''), so
that x and xd are compared at the same instant, as in the offline simulator.

Pressure pairing. The LVDT and the pressure sensor sample the plant at the same instants (within
~1.5 ms) but their messages race: half of the time on a loaded machine the Position arrives first,
and the law then used the pressure of the *previous* period - 8 ms more delay in the inner pressure
loop (``pressure_loop_gain``), enough to make it chatter between 0 and the limit. So a Position
whose period's pressure (stamp within half a period before it, or newer) has not arrived waits for
it up to ``pressure_wait_s`` (2 ms, the p99 of the offset between the two samples plus a hop), and
runs when it comes - or, at the latest, after the wait or when the next Position arrives, with the
latest pressure.

Staleness (from the sample stamps). The reference, the pressure and d_hat are judged against the
Position's stamp, not the wall clock: a scheduling stall that delivers a queued Position late does
not make its inputs stale (a 24 ms stall used to vent the valve: -60 mm excursions). The Position
itself is refused (vent) when it is older than ``2 stale_periods`` periods by the wall clock, and
the watchdog vents ``stale_periods`` periods after the last Position, so losing the position
signal still vents within 24 ms.

Timing. The law runs *event-driven*, once in the callback of each accepted Position sample, with the
latest reference, pressure and d_hat: the command follows its measurement after one callback (no
timer phase to wait for), and the command period is the sensor's. The work per sample is one batch-
of-1 update of the library controller plus two messages.

SMCBNDO's d_hat: **the latest estimate, normally one sample (8 ms) old**, not the d_hat of the same
Position sample. observer_node and smc_node receive the same Position at the same time; waiting for
the observer's answer would add a second hop (observer callback + DDS delivery, about 0.3-1 ms on
this machine) to every command, against a latency budget of 1 ms at p50, and would couple a late
observer to a late command. The cost of using d_hat[k-1] is small: d_hat is the output of a first-
order filter of bandwidth c2/M = 30 rad/s (time constant 33 ms, observer.py), so one 8 ms sample
is a phase lag of 0.24 rad at its bandwidth and much less for the slow disturbances it is meant to
track (friction changing with the direction of motion, model error). ControllerState records the
d_hat used; its DisturbanceEstimate's measurement_stamp in the bag gives its age. No d_hat yet, or
one older than ``stale_periods`` periods: by default (``on_stale_estimate: vent``) the command is
0 Pa with FAULT_NOT_ARMED, latched if the law was running and the estimate is older than the
latch's threshold (``latch_after_s``, as for the measurements; the observer was lost: eq. 20 alone
does not hold plant C1 with the tuned set, the muscle ran away within 0.5 s in the graph);
``on_stale_estimate: fallback`` uses d_hat = 0 (eq. 31 falls back to eq. 20). /diagnostics counts
both.

Safety (logic in ``safety.py``; the supervisor is safety_node). The command is clamped to
``[0, max_pressure_pa]``. It is 0 Pa (vent) with ControllerState fault flags when:

* the e-stop is engaged (service, or ``safety/state.estop_engaged``): FAULT_ESTOP;
* a received SafetyState says ``armed = false`` (no SafetyState received: armed), or there is no
  reference fresher than ``stale_periods`` periods (nothing to track), or the controller is
  latched (below): FAULT_NOT_ARMED;
* the supervisor is lost: once a SafetyState came, none for ``safety_timeout_s`` (3.5 s, 3 of
  safety_node's 1 s heartbeats + margin; ``safety.SupervisorWatch``, a timer reset by each
  SafetyState): 0 Pa at once and latched (FAULT_NOT_ARMED) until a fresh arming, since nobody
  could e-stop the chain any more; counted on /diagnostics ("supervisor losses");
* the Position or the pressure is older than ``stale_periods`` periods: FAULT_POSITION_STALE /
  FAULT_PRESSURE_STALE. The event-driven law cannot run without Positions, so a watchdog timer,
  reset by every accepted Position, fires ``stale_periods`` periods after the last one (and
  before the first one) and then every ``stale_periods`` periods, each time commanding 0 Pa;
* the law's output is NaN: FAULT_BAD_INPUT. A refused input message sets FAULT_BAD_INPUT on the
  next state; the valve keeps the previous command until the position goes stale;
* the Position is implausible (``position_gate.*``, pam_controller/position_gate.py: an LVDT
  spike): FAULT_BAD_INPUT; the sample is not used (the velocity tracker keeps its state) and
  the law runs on the tracker's prediction instead (it coasts; holding the last command was
  measured worse, see position_gate.py); counted on /diagnostics. Positions refused for longer
  than ``stale_periods`` periods count as stale: vent (FAULT_POSITION_STALE).

Latch (``require_rearm``, default true; ``safety.RearmLatch``). When, after the law ran, the
Position stream had a gap (between accepted sample stamps) or the pressure sample is older (at the
Position's stamp) than ``stale_periods`` periods, or than ``latch_after_s`` if that is longer
(default 0: every stale vent latches, as issue 6 asks; scripts/run.sh sets 0.5 s for this
VM's whole-graph stalls; why, and why from the stamps: ``safety.RearmLatch``),
the controller latches: FAULT_NOT_ARMED with the live stale flags, 0 Pa
even when data comes back, until a fresh arming on ``safety/state``: armed, stamped after the latch
(safety_node stamps a state with the time it began, so only its arm service called after the latch
clears it, not a heartbeat). The vent itself does not wait for this (watchdog and stale checks
above). A latched controller without a supervisor stays latched (``require_rearm:=false`` restores
the old automatic recovery; ``latch_after_s:=0.5`` lets gaps up to 0.5 s resume by themselves).

Soft limit (``soft_limit.position_m``, 45 mm: 90 % of the 25 % maximum contraction of the 0.2 m
muscle; ``safety.SoftLimit``). A reference above it is replaced by the limit at rest, and while the
measured contraction lies above it the law's command is capped at the nominal static pressure that
holds the limit (eq. 5 inverted, computed once at start-up); both set FAULT_SOFT_LIMIT. Why not a
cap that ramps down with the position (it oscillated): ``safety.SoftLimit``. Per sample it costs
two comparisons (and the reference's evaluation at the Position's stamp, done for the state
message anyway).

After a vent or a gap in the position stream the controller restarts (PID integral, held
direction). Parameters: ``config/smc.yaml``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from pam_graph import qos, stamps, topics
from pam_graph.diagnostics import NodeDiagnostics
from pam_graph.node_main import main_for
from pam_graph.params import (
    ConfigError,
    declare_bool,
    declare_choice,
    declare_float,
    declare_int,
)
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from pam_controller import translate
from pam_controller.node_common import (
    declare_input_limits,
    declare_nominal,
    declare_period,
    declare_position_gate,
    declare_velocity,
    library,
)
from pam_controller.nominal import NominalModel
from pam_controller.pid import ANTI_WINDUP, PidController, PidParams
from pam_controller.position_gate import gated_velocity_one
from pam_controller.safety import (
    FAULT_NOT_ARMED,
    FAULT_SOFT_LIMIT,
    RearmLatch,
    SoftLimit,
    SupervisorWatch,
    fault_names,
)
from pam_controller.smc import SlidingModeController, SmcParams
from pam_model.model import equilibrium_pressure
from pam_msgs.msg import (
    ControllerState,
    DisturbanceEstimate,
    Position,
    PressureCommand,
    SafetyState,
    TrackingReference,
)
from pam_msgs.srv import SetEStop

NODE_NAME = "controller"
#: Valid values of the ``controller`` parameter (ControllerState.CONTROLLER_*).
CONTROLLERS = (ControllerState.CONTROLLER_SMC, ControllerState.CONTROLLER_SMCBNDO,
               ControllerState.CONTROLLER_PID)

# (name, unit, description, low, high) of the SmcParams / PidParams fields exposed as parameters.
_SMC_PARAMS = (
    ("lambda_per_s", "1/s", "slope lambda of the sliding surface s = e' + lambda e (eq. 17)",
     1.0e-3, 1.0e4),
    ("boundary_layer_mps", "m/s", "boundary layer Gamma of sat(s / Gamma) (eq. 20)", 1.0e-6, 1.0e3),
    ("eta_mps2", "m/s^2", "reaching margin eta (eq. 19)", 1.0e-6, 1.0e4),
    ("f_star_fraction", "-", "F* = f_star_fraction |f_hat| (eq. 15)", 0.0, 10.0),
    ("f_star_floor_mps2", "m/s^2", "lower bound on F*", 0.0, 1.0e4),
    ("b_star", "-", "gain uncertainty B* (eq. 16), below 1", 0.0, 0.99),
    ("d_max_fraction", "-", "Dmax = d_max_fraction |d_hat| (smcbndo, eq. 39)", 0.0, 10.0),
    ("d_max_floor_n", "N", "lower bound on Dmax (smcbndo)", 0.0, 1.0e4),
    ("direction_deadband_mps", "m/s", "|x'| at or below which inflation/deflation is held",
     0.0, 1.0),
    ("pressure_loop_gain", "-", "inner pressure loop c = P + L (P - P_meas); 0 = off", 0.0, 100.0),
    ("reference_lead_s", "s", "reference advanced by T: xd + T xd' + T^2/2 xd''; 0 = off",
     0.0, 1.0),
    ("state_prediction_s", "s", "measured x, x' predicted Tp ahead with the model; 0 = off",
     0.0, 1.0),
)
#: (name, description) of the bool SmcParams fields exposed as parameters.
_SMC_BOOL_PARAMS = (
    ("break_aware", "break-aware command at the K break (smc.py); false = the plain law"),
    ("gap_lookahead", "with break_aware (smcbndo): look-ahead command in the K gap instead of "
                      "the sigma-delta modulator (smc.py)"),
)
#: SmcParams / PidParams fields the node sets itself (from max_pressure_pa and period_s).
NODE_MANAGED_FIELDS = ("min_pressure_pa", "max_pressure_pa", "dt_s")
_PID_PARAMS = (
    ("kp_pa_per_m", "Pa/m", "proportional gain", 0.0, 1.0e10),
    ("ki_pa_per_m_s", "Pa/(m*s)", "integral gain", 0.0, 1.0e11),
    ("kd_pa_s_per_m", "Pa*s/m", "derivative gain (on measurement)", 0.0, 1.0e9),
    ("derivative_setpoint_weight", "-", "weight c of xd' in the D term", 0.0, 1.0),
    ("tracking_time_s", "s", "back-calculation anti-windup time constant", 1.0e-4, 100.0),
    ("pressure_loop_gain", "-", "inner pressure loop c = P + L (P - P_meas); 0 = off", 0.0, 100.0),
    ("reference_lead_s", "s", "reference advanced by T: xd + T xd' + T^2/2 xd''; 0 = off",
     0.0, 1.0),
)


class SmcNode(Node):
    """Tracking controller node; ``**kwargs`` go to rclpy's Node (namespace, overrides, ...)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.controller_name = declare_choice(self, "controller",
                                              ControllerState.CONTROLLER_SMCBNDO, CONTROLLERS,
                                              "control law")
        self.period_s = declare_period(self)
        stale_periods = declare_int(self, "stale_periods", 3, "periods",
                                    "an input older than this many periods is stale", 1, 1000)
        pressure_wait_s = declare_float(
            self, "pressure_wait_s", 0.002, "s",
            "a Position waits this long for the pressure sample of its period (0 = never)",
            0.0, 0.008)
        self.max_pressure_pa = declare_float(self, "max_pressure_pa", 300.0e3, "Pa",
                                             "upper limit of the pressure command", 1.0e3, 1.0e6)
        self.max_abs_position_m, self.min_pressure_pa, self.max_meas_pressure_pa = \
            declare_input_limits(self)
        self.max_abs_disturbance_n = declare_float(
            self, "input.max_abs_disturbance_n", 1.0e3, "N",
            "disturbance estimates beyond this are refused", 1.0, 1.0e6)
        provide_service = declare_bool(self, "provide_estop_service", False,
                                       "serve safety/set_estop here (false: safety_node does)")
        require_rearm = declare_bool(
            self, "require_rearm", True,
            "after a stale-input vent while running, 0 Pa until re-armed (false: resume when "
            "data is back)")
        latch_after_s = declare_float(
            self, "latch_after_s", 0.0, "s",
            "measurement data missing this long while running latches (0 = any stale gap)",
            0.0, 10.0)
        # Observer lost (smcbndo): the fallback to eq. 20 is the paper's SMC, which with the
        # tuned set does not hold plant C1 (sim: 30 mm RMS; graph: the muscle ran away within
        # 0.5 s, tests/test_fault_injection.py), so the safe default is to vent and latch.
        self.stale_estimate_vents = declare_choice(
            self, "on_stale_estimate", "vent", ("vent", "fallback"),
            "smcbndo without a d_hat fresher than stale_periods: vent (and latch if running) or "
            "fall back to d_hat = 0 (eq. 20)") == "vent"
        safety_timeout_s = declare_float(
            self, "safety_timeout_s", 3.5, "s",
            "no safety/state for this long, once one came: supervisor lost, vent and latch "
            "(3 of its 1 s heartbeats + margin)", 0.05, 60.0)
        nominal = declare_nominal(self)
        self._soft_limit = self._declare_soft_limit(nominal)
        self.velocity = declare_velocity(self, self.period_s)
        self.position_gate = declare_position_gate(self, self.period_s)
        self._last_used_ns: int | None = None  # stamp of the last Position the gate let through
        self.controller = self._declare_controller(nominal)
        self.use_observer = self.controller_name == ControllerState.CONTROLLER_SMCBNDO
        self.stale_ns = int(round(stale_periods * self.period_s * 1e9))
        self._latch = RearmLatch(require_rearm, self.stale_ns, round(latch_after_s * 1e9))
        self._supervisor = SupervisorWatch(round(safety_timeout_s * 1e9))
        # Wall-clock age of a Position beyond which it is not used (module docstring, Staleness).
        self.max_position_age_ns = 2 * self.stale_ns
        self.pressure_wait_ns = int(round(pressure_wait_s * 1e9))
        self._pair_window_ns = int(round(0.5 * self.period_s * 1e9))

        # Latest validated inputs.
        self._reference: translate.ReferenceSample | None = None
        self._pressure: translate.PressureSample | None = None
        self._disturbance: translate.DisturbanceSample | None = None
        self._safety: translate.SafetyInput | None = None
        self._last_position: translate.PositionSample | None = None  # the last one stepped
        self._pending: translate.PositionSample | None = None  # waiting for its pressure
        self._estop_service = False
        self._estop_reason = ""
        self._bad_input = False
        self._restart = True
        # Counters for /diagnostics.
        self.commands = 0
        self.vents = 0
        self.watchdog_vents = 0
        self.dhat_fallbacks = 0
        self.estimate_vents = 0
        self.soft_limit_steps = 0
        self.last_command_pa = translate.VENT_PRESSURE_PA
        self.last_flags = 0

        # One message object per publisher, refilled each step (publish serializes at once).
        self._command_msg = PressureCommand()
        self._state_msg = ControllerState()
        self._pub_command = self.create_publisher(PressureCommand, topics.PRESSURE_COMMAND,
                                                  qos.STREAM)
        self._pub_state = self.create_publisher(ControllerState, topics.CONTROLLER_STATE,
                                                qos.STREAM)
        self.create_subscription(Position, topics.POSITION, self._on_position, qos.STREAM)
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, qos.STREAM)
        self.create_subscription(TrackingReference, topics.REFERENCE, self._on_reference,
                                 qos.STREAM)
        if self.use_observer:
            self.create_subscription(DisturbanceEstimate, topics.DISTURBANCE_ESTIMATE,
                                     self._on_disturbance, qos.STREAM)
        self.create_subscription(SafetyState, topics.SAFETY_STATE, self._on_safety, qos.LATCHED)
        if provide_service:
            self.create_service(SetEStop, topics.ESTOP_SERVICE, self._on_set_estop)
        # Supervisor heartbeat watchdog: one-shot in effect, reset by every SafetyState (~1 Hz),
        # idle until the first one (no supervisor: not watched).
        self._safety_timer = self.create_timer(safety_timeout_s, self._on_safety_timeout)
        self._safety_timer.cancel()
        # Fires only when no Position was accepted for stale_periods periods (it is reset on each
        # one), then every stale_periods periods while none comes: no executor work while healthy.
        self._watchdog = self.create_timer(self.stale_ns * 1e-9, self._on_watchdog)
        # Runs a Position whose pressure sample did not come within pressure_wait_s; idle
        # (cancelled) otherwise.
        self._pair_timer = self.create_timer(max(pressure_wait_s, 1e-4), self._on_pair_timeout)
        self._pair_timer.cancel()

        rate_hz, stale_s = 1.0 / self.period_s, self.stale_ns * 1e-9
        self.diagnostics = NodeDiagnostics(self, "pam_controller", fault=self._fault_reason,
                                           extra=self._diag_values)
        self._mon_position = self.diagnostics.monitor("position", rate_hz, stale_s)
        self._mon_pressure = self.diagnostics.monitor("pressure", rate_hz, stale_s)
        self._mon_reference = self.diagnostics.monitor("reference", rate_hz, stale_s)
        self._mon_disturbance = (self.diagnostics.monitor("disturbance_estimate", rate_hz, stale_s)
                                 if self.use_observer else None)
        self.get_logger().info(f"controller {self.controller_name}, period {self.period_s} s, "
                               f"max pressure {self.max_pressure_pa:.0f} Pa")

    # --- set-up -------------------------------------------------------------------------------

    def _declare_soft_limit(self, nominal: NominalModel) -> SoftLimit:
        limit_m = declare_float(self, "soft_limit.position_m", 0.045, "m",
                                "references above are held here; above it the command is capped "
                                "at the nominal holding pressure", 0.0, 0.1)
        # The cap at the limit: the nominal static pressure that holds the mass there (eq. 5).
        hold = equilibrium_pressure(limit_m, nominal.model_coefficients, nominal.mass_kg)
        if not bool(hold.reachable):
            raise ConfigError(f"parameter 'soft_limit.position_m' of node '{self.get_name()}': "
                              f"{limit_m} m cannot be held at any pressure in the nominal model")
        return library(self, "soft_limit", lambda: SoftLimit(
            limit_m, min(float(hold.pressure_pa), self.max_pressure_pa)))

    def _declare_controller(self, nominal: NominalModel):
        smc_values = {name: declare_float(self, f"smc.{name}", getattr(SmcParams(), name), unit,
                                          what, low, high)
                      for name, unit, what, low, high in _SMC_PARAMS}
        smc_values.update({name: declare_bool(self, f"smc.{name}", getattr(SmcParams(), name), what)
                           for name, what in _SMC_BOOL_PARAMS})
        defaults = PidParams()
        pid_values: dict[str, Any] = {
            name: declare_float(self, f"pid.{name}", getattr(defaults, name), unit, what, low, high)
            for name, unit, what, low, high in _PID_PARAMS}
        pid_values["anti_windup"] = declare_choice(self, "pid.anti_windup", defaults.anti_windup,
                                                   ANTI_WINDUP, "integrator anti-windup")
        pid_values["feedforward"] = declare_bool(self, "pid.feedforward", defaults.feedforward,
                                                 "add the static pressure that holds xd (eq. 5)")
        if self.controller_name == ControllerState.CONTROLLER_PID:
            params = library(self, "pid", lambda: PidParams(
                dt_s=self.period_s, max_pressure_pa=self.max_pressure_pa, **pid_values))
            return PidController(params, nominal, n=1)
        params = library(self, "smc", lambda: SmcParams(
            max_pressure_pa=self.max_pressure_pa, dt_s=self.period_s, **smc_values))
        return SlidingModeController(
            params, nominal, n=1,
            use_observer=self.controller_name == ControllerState.CONTROLLER_SMCBNDO)

    # --- inputs -------------------------------------------------------------------------------

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _refuse(self, monitor, what: str, exc: Exception) -> None:
        monitor.reject()
        self._bad_input = True
        self.get_logger().warn(f"{what} refused: {exc}", throttle_duration_sec=1.0)

    def _on_reference(self, msg: TrackingReference) -> None:
        try:
            self._reference = translate.reference_sample(msg, self.max_abs_position_m)
        except translate.RejectedInputError as exc:
            self._refuse(self._mon_reference, "reference", exc)
            return
        self._mon_reference.arrived(self._now_ns() * 1e-9)

    def _on_pressure(self, msg: FluidPressure) -> None:
        try:
            self._pressure = translate.pressure_sample(msg, self.min_pressure_pa,
                                                       self.max_meas_pressure_pa)
        except translate.RejectedInputError as exc:
            self._refuse(self._mon_pressure, "pressure", exc)
            return
        now_ns = self._now_ns()
        self._mon_pressure.arrived(now_ns * 1e-9)
        if self._pending is not None and self._pressure_matches(self._pending):
            self._run_pending(now_ns)

    def _on_disturbance(self, msg: DisturbanceEstimate) -> None:
        try:
            self._disturbance = translate.disturbance_sample(msg, self.max_abs_disturbance_n)
        except translate.RejectedInputError as exc:
            self._refuse(self._mon_disturbance, "disturbance_estimate", exc)
            return
        self._mon_disturbance.arrived(self._now_ns() * 1e-9)

    def _on_safety(self, msg: SafetyState) -> None:
        back = self._supervisor.heard(self._now_ns())
        self._safety_timer.reset()  # after: it then fires no earlier than the timeout
        if back:
            self.get_logger().warn("safety/state heard again: the supervisor is back (still "
                                   "latched until armed)")
        was_engaged = self._estop()
        self._safety = translate.safety_input(msg)
        if self._latch.safety_state(self._safety.estop_engaged, self._safety.armed,
                                    stamps.to_ns(msg.header.stamp)):
            self.get_logger().info(f"re-armed by safety/state ({self._safety.reason!r}): the "
                                   "latch is cleared")
        if self._safety.estop_engaged and not was_engaged:
            self.get_logger().warn(f"e-stop engaged by safety/state: {self._safety.reason!r}")
            self._vent(self._now_ns())

    def _on_safety_timeout(self) -> None:
        """No safety/state for safety_timeout_s: the supervisor is lost (safety.SupervisorWatch):
        vent now and latch, since nobody could e-stop the chain any more."""
        now_ns = self._now_ns()
        if not self._supervisor.check(now_ns):
            return
        self._safety_timer.cancel()
        self._latch.latch(FAULT_NOT_ARMED, now_ns)
        self.get_logger().error(
            f"no safety/state for {self._supervisor.timeout_ns * 1e-9:g} s: supervisor lost, "
            "venting (0 Pa); latched until armed by a supervisor again")
        self._vent(now_ns)

    def _on_set_estop(self, request: SetEStop.Request,
                      response: SetEStop.Response) -> SetEStop.Response:
        self._estop_service = bool(request.engage)
        self._estop_reason = str(request.reason)
        if request.engage:
            self.get_logger().warn(f"e-stop engaged by service: {request.reason!r}")
            self._vent(self._now_ns())
            response.success, response.message = True, "e-stop engaged: commanding 0 Pa"
        elif self._safety is not None and self._safety.estop_engaged:
            response.success = False
            response.message = (f"released here, but safety/state still has the e-stop engaged "
                                f"({self._safety.reason!r}): still commanding 0 Pa")
        else:
            self.get_logger().info(f"e-stop released by service: {request.reason!r}")
            response.success, response.message = True, "e-stop released"
        return response

    # --- control step -------------------------------------------------------------------------

    def _estop(self) -> bool:
        return self._estop_service or (self._safety is not None and self._safety.estop_engaged)

    def _conditions(self, now_ns: int, position_stamp_ns: int | None,
                    inputs_at_ns: int | None = None,
                    position_limit_ns: int | None = None) -> translate.SafetyConditions:
        """Safety conditions at ``now_ns``; the reference and the pressure are judged against
        ``inputs_at_ns`` (default now; the law: the Position's stamp), the Position's wall-clock
        age against ``position_limit_ns`` (default ``stale_ns``)."""
        at_ns = now_ns if inputs_at_ns is None else inputs_at_ns
        reference = self._reference
        pressure = self._pressure
        no_reference = reference is None or translate.is_stale(at_ns, reference.stamp_ns,
                                                               self.stale_ns)
        return translate.SafetyConditions(
            estop=self._estop(),
            not_armed=(no_reference or self._latch.latched or self._supervisor.lost
                       or (self._safety is not None and not self._safety.armed)),
            position_stale=translate.is_stale(
                now_ns, position_stamp_ns,
                self.stale_ns if position_limit_ns is None else position_limit_ns),
            pressure_stale=pressure is None or translate.is_stale(at_ns, pressure.stamp_ns,
                                                                  self.stale_ns),
            bad_input=self._bad_input,
        )

    def _pressure_matches(self, sample: translate.PositionSample) -> bool:
        """True if the latest pressure is the sample of the Position's period (or newer)."""
        p = self._pressure
        return p is not None and p.stamp_ns >= sample.stamp_ns - self._pair_window_ns

    def _run_pending(self, now_ns: int | None = None) -> None:
        self._pair_timer.cancel()
        sample, self._pending = self._pending, None
        if sample is not None:
            self._step(sample, now_ns)

    def _on_pair_timeout(self) -> None:
        """The pressure of the pending Position did not come in time: run it with the latest."""
        self._run_pending()

    def _on_position(self, msg: Position) -> None:
        now_ns = self._now_ns()
        last = self._pending or self._last_position
        try:
            sample = translate.position_sample(msg, self.max_abs_position_m)
            if last is not None and sample.stamp_ns <= last.stamp_ns:
                raise translate.RejectedInputError(
                    f"position.header.stamp: {sample.stamp_ns} ns does not advance past "
                    f"{last.stamp_ns} ns")
        except translate.RejectedInputError as exc:
            self._refuse(self._mon_position, "position", exc)
            return
        self._mon_position.arrived(now_ns * 1e-9)
        self._watchdog.reset()
        if self._pending is not None:  # its pressure never came: run it with the latest first
            self._run_pending()
        if self.pressure_wait_ns <= 0 or self._pressure_matches(sample):
            self._step(sample, now_ns)
        else:
            self._pending = sample
            self._pair_timer.reset()

    def _step(self, sample: translate.PositionSample, now_ns: int | None = None) -> None:
        """One control step on the accepted Position ``sample``; ``now_ns``: the callback's clock
        reading if it has one (a clock read costs ~6 us of the latency budget)."""
        if now_ns is None:
            now_ns = self._now_ns()
        last = self._last_position
        if last is None or sample.stamp_ns - last.stamp_ns > self.stale_ns:
            self.velocity.reset()
            self.position_gate.forget()
            self._last_used_ns = None
            self._restart = True
        # The latch judges missing data from the sample stamps (safety.RearmLatch).
        pressure = self._pressure
        if self._latch.observe(sample.stamp_ns - last.stamp_ns if last else 0,
                               sample.stamp_ns - pressure.stamp_ns if pressure else 0, now_ns):
            self.get_logger().error(
                f"{fault_names(self._latch.latched_faults)} for over "
                f"{self._latch.threshold_ns * 1e-9:g} s while running: latched at 0 Pa until "
                "re-armed (safety/arm)")
        self._last_position = sample
        measured_m = sample.position_m  # the soft limit judges max(measured, prediction)
        velocity, plausible, predicted_m = gated_velocity_one(self.position_gate, self.velocity,
                                                              sample.position_m)
        if plausible:
            self._last_used_ns = sample.stamp_ns
        else:  # an implausible sample (position_gate.py): the law coasts on the prediction
            self._bad_input = True
            self._mon_position.reject()
            sample = translate.PositionSample(predicted_m, sample.stamp_ns)

        cond = self._conditions(now_ns, sample.stamp_ns, inputs_at_ns=sample.stamp_ns,
                                position_limit_ns=self.max_position_age_ns)
        if translate.is_stale(sample.stamp_ns, self._last_used_ns, self.stale_ns):
            # Refused for longer than the stale time: no usable position, vent.
            cond = dataclasses.replace(cond, position_stale=True)
        if self.use_observer and self.stale_estimate_vents and self._estimate_stale(
                sample.stamp_ns):
            self.estimate_vents += 1
            est = self._disturbance
            age_ns = sample.stamp_ns - est.measurement_stamp_ns if est is not None else None
            # Lost while the law ran, for longer than the latch's grace (as for the measurements,
            # safety.RearmLatch): latch, a re-arm resumes. A shorter gap only vents.
            if self._latch.running and (age_ns is None or age_ns > self._latch.threshold_ns):
                self._latch.latch(FAULT_NOT_ARMED, now_ns)
                self.get_logger().error("disturbance estimate stale while running (observer "
                                        "lost?): latched at 0 Pa until re-armed (safety/arm)")
            cond = dataclasses.replace(cond, not_armed=True)
        reference = self._reference
        d_hat = 0.0
        out = None
        if cond.estop or cond.not_armed or cond.position_stale or cond.pressure_stale:
            pressure_pa, flags = translate.safe_command(translate.VENT_PRESSURE_PA,
                                                        self.max_pressure_pa, cond)
            self._restart = True
        else:
            if self._restart:
                self.controller.reset()
                self._restart = False
            if self.use_observer:
                d_hat = self._latest_d_hat(sample.stamp_ns)
            soft = self._soft_limit
            reference_limited = soft.limits_reference(
                translate.reference_at_stamp(reference, sample.stamp_ns)[0])
            if reference_limited:  # the limit at rest instead (safety.SoftLimit)
                reference = translate.ReferenceSample(soft.soft_limit_m, 0.0, 0.0,
                                                      sample.stamp_ns)
            out = self.controller.update(translate.control_input(
                reference, sample, velocity, self._pressure, d_hat if self.use_observer else None))
            law_pa, soft_flag = soft.apply(float(out.pressure_pa[0]),
                                           max(sample.position_m, measured_m))
            pressure_pa, flags = translate.safe_command(
                law_pa, self.max_pressure_pa, cond, bool(out.saturated[0]))
            if reference_limited:
                soft_flag = FAULT_SOFT_LIMIT
            if soft_flag:
                flags |= soft_flag
                self.soft_limit_steps += 1
            self._latch.law_ran()
        stamp_ns = self._now_ns()
        # The command first: it is what the latency budget is about.
        self._pub_command.publish(translate.pressure_command_msg(pressure_pa, stamp_ns,
                                                                 self._command_msg))
        # The xd the law used: the reference evaluated at the Position's stamp (or the soft limit).
        xd = (translate.reference_at_stamp(reference, sample.stamp_ns)[0] if reference
              else float("nan"))
        self._pub_state.publish(translate.controller_state_msg(
            self.controller_name, out, xd, d_hat, pressure_pa, flags, stamp_ns, sample.stamp_ns,
            self._state_msg))
        self._bad_input = False
        self.commands += 1
        if out is None:
            self.vents += 1
        self.last_command_pa, self.last_flags = pressure_pa, flags

    def _estimate_stale(self, at_ns: int) -> bool:
        """True if there is no d_hat, or none fresher than ``stale_periods`` at ``at_ns``."""
        est = self._disturbance
        return est is None or translate.is_stale(at_ns, est.measurement_stamp_ns, self.stale_ns)

    def _latest_d_hat(self, at_ns: int) -> float:
        """The latest d_hat [N] (one sample old as a rule, see the module docstring); 0 if none
        or older than ``stale_periods`` periods at ``at_ns`` (the Position's stamp)."""
        est = self._disturbance
        if est is None or translate.is_stale(at_ns, est.measurement_stamp_ns, self.stale_ns):
            self.dhat_fallbacks += 1
            return 0.0
        return est.disturbance_n

    def _vent(self, now_ns: int) -> None:
        """Publish a 0 Pa command now (e-stop, watchdog) with the current fault flags."""
        last = self._last_position
        cond = self._conditions(now_ns, last.stamp_ns if last else None)
        pressure_pa, flags = translate.safe_command(translate.VENT_PRESSURE_PA,
                                                    self.max_pressure_pa, cond)
        reference = self._reference
        self._pub_command.publish(translate.pressure_command_msg(pressure_pa, now_ns,
                                                                 self._command_msg))
        self._pub_state.publish(translate.controller_state_msg(
            self.controller_name, None, reference.position_m if reference else float("nan"), 0.0,
            pressure_pa, flags, now_ns, last.stamp_ns if last else 0, self._state_msg))
        self._restart = True
        self.vents += 1
        self.last_command_pa, self.last_flags = pressure_pa, flags

    def _on_watchdog(self) -> None:
        """Vent while the position stream is missing or stale (the event-driven law cannot run)."""
        now_ns = self._now_ns()
        last = self._last_position
        if translate.is_stale(now_ns, last.stamp_ns if last else None, self.stale_ns):
            self._vent(now_ns)
            self.watchdog_vents += 1

    # --- diagnostics --------------------------------------------------------------------------

    def _fault_reason(self) -> str:
        if self._estop_service:
            return f"e-stop engaged (service: {self._estop_reason!r})"
        if self._safety is not None and self._safety.estop_engaged:
            return f"e-stop engaged (safety/state: {self._safety.reason!r})"
        if self._supervisor.lost:
            return (f"supervisor lost: no safety/state for "
                    f"{self._supervisor.timeout_ns * 1e-9:g} s; 0 Pa until armed again")
        if self._latch.latched:
            return (f"latched after {fault_names(self._latch.latched_faults)}: 0 Pa until "
                    "re-armed (safety/arm)")
        return ""

    def _diag_values(self) -> dict[str, str]:
        values = {"controller": self.controller_name,
                  "last command [Pa]": f"{self.last_command_pa:.0f}",
                  "last fault_flags": str(self.last_flags),
                  "commands": str(self.commands), "vents": str(self.vents),
                  "watchdog vents": str(self.watchdog_vents),
                  "latches": str(self._latch.latches),
                  "supervisor losses": str(self._supervisor.losses),
                  "stale recoveries (within latch_after_s)": str(self._latch.recoveries),
                  "soft limit steps": str(self.soft_limit_steps),
                  "positions refused (implausible)": str(int(self.position_gate.refused[0])),
                  "position gate restarts": str(int(self.position_gate.restarts[0]))}
        if self.use_observer:
            values["d_hat fallbacks to 0"] = str(self.dhat_fallbacks)
            values["vents on a stale d_hat"] = str(self.estimate_vents)
        return values


main = main_for(SmcNode)

if __name__ == "__main__":
    main()
