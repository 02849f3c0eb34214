"""``epv_node``: the simulated electric proportional valve (EPV) of one actuator.

Subscribes ``pressure_command`` (pam_msgs/PressureCommand, Pa gauge), runs
:class:`pam_model.hardware.ProportionalValve` (rate-limited first-order lag, supply cap) and
publishes the pressure inside the muscle on ``sim/muscle_pressure`` (sensor_msgs/FluidPressure,
Pa gauge, frame_id "gauge", stamp = the time the pressure is reached) at ``rate_hz``.

Timing. The valve is integrated *exactly* (the model solves its ODE in closed form over any step),
and a command acts from the instant it arrives (plus ``delay_s``), not from the next tick: on
arrival the valve is advanced to that instant under the old command, then switched. So the rate
only sets how finely the plant sees the pressure: the plant holds each published sample (zero-order
hold) until the next, i.e. it sees the muscle pressure on average ``1 / (2 rate_hz)`` late.

``rate_hz`` = 250 Hz by default, chosen against the CPU budget (the whole graph of ~8 rclpy nodes
below one core) and the tracking. Every sample costs a timer callback here, a subscription
callback in plant_node and one in the recorder. With the graph's EventsExecutor
(``PAM_EXECUTOR=events``, as scripts/run.sh runs it) 250 Hz costs ~5 % of a core more than
125 Hz (whole graph 65 % vs 61 %, 500 Hz: 82 %; 10 s runs on a loaded 2-core machine); with
rclpy's SingleThreadedExecutor it costs ~15 % more (epv 21 % vs 12 %, plant 24 % vs 19 %), and
there 125 Hz is the better choice. The tracking cost of the hold is small against the valve's
40 ms lag: in an offline closed loop (PID, eq. 45 sine, C1 plant, the hardware models, 2.5 ms of
transport delay) the RMS error grows by 2.6 % at 250 Hz and by 6.6 % on average over the phases
of a 125 Hz hold (8.2 % at the worst phase), both far inside the 1.5x allowed against the offline
simulator.

Safety (defense in depth behind the controller's limits): commands are clipped to
``[0, max_pressure_pa]``; NaN/inf commands are refused (counted, the last good command is kept);
when no good command arrived for ``command_timeout_s`` the valve vents (command 0) until commands
come back. Before the first command it vents as well.

E-stop (the second, independent line behind the controller): the node subscribes ``safety/state``
(pam_msgs/SafetyState, ``qos.LATCHED``, so an e-stop engaged before it started still reaches it).
When ``estop_engaged`` turns true it vents at once (command 0 Pa from that instant, queued commands
dropped) and then ignores every pressure command (counted) until a state with the e-stop released
arrives; after that it follows commands again (the controller stays vented until armed). So a
buggy controller cannot pressurise an e-stopped muscle.

Supervisor loss: once a SafetyState has arrived, none for ``safety_timeout_s`` (3.5 s: 3 of
safety_node's 1 s heartbeats + margin) means the supervisor is gone and nobody could e-stop the
chain: the valve vents and ignores commands (counted) until a SafetyState arrives again. A timer
reset by each SafetyState, not per-sample work; without a supervisor in the graph it never runs.

Faults (runtime parameters): ``fault_stuck`` freezes the muscle pressure, ``fault_slow_factor``
multiplies the time constant (the model's own fault switches).
"""

from __future__ import annotations

from collections import deque

from pam_graph import qos, topics
from pam_graph.diagnostics import NodeDiagnostics
from pam_graph.node_main import main_for
from pam_graph.params import declare_float
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure

from pam_hw_sim.common import config_error, guarded_callback, now_ns
from pam_hw_sim.faults import FaultParam, active_faults, declare_faults, fault_updates
from pam_hw_sim.translate import BadInputError, fluid_pressure_msg, pressure_command_to_pa
from pam_model.hardware import HardwareParamError, ProportionalValve, ValveParams
from pam_msgs.msg import PressureCommand, SafetyState

NODE_NAME = "epv"

FAULTS = (
    FaultParam("stuck", "muscle pressure frozen at its present value, whatever the command", False),
    FaultParam("slow_factor", "multiplies the valve time constant (1 = healthy, > 1 = slow valve)",
               1.0, "-", 0.0, 100.0),
)


class EpvNode(Node):
    """Simulated EPV; see the module docstring. ``kwargs`` go to ``rclpy.node.Node``."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.rate_hz = declare_float(self, "rate_hz", 250.0, "Hz",
                                     "rate at which the muscle pressure is published", 10.0, 2000.0,
                                     read_only=True)
        self.max_pressure_pa = declare_float(
            self, "max_pressure_pa", 4.5e5, "Pa",
            "commands are clipped to [0, this] gauge (muscle pressure limit)", 0.0, 1.0e6,
            read_only=True)
        self.command_timeout_s = declare_float(
            self, "command_timeout_s", 0.1, "s",
            "vent (command 0) when no valid command arrived for this long", 0.001, 10.0,
            read_only=True)
        self.safety_timeout_s = declare_float(
            self, "safety_timeout_s", 3.5, "s",
            "no safety/state for this long (once one came): vent and ignore commands until one "
            "arrives", 0.05, 60.0, read_only=True)
        expected_hz = declare_float(self, "expected_command_rate_hz", 125.0, "Hz",
                                    "command rate expected by /diagnostics (0 = not checked)",
                                    0.0, 10000.0, read_only=True)
        delay_s = declare_float(self, "delay_s", 0.0, "s",
                                "transport delay between a command's arrival and its effect",
                                0.0, 0.1, read_only=True)
        params = {
            "time_constant_s": declare_float(self, "time_constant_s", 0.040, "s",
                                             "first-order lag of the muscle pressure", 0.0, 1.0,
                                             read_only=True),
            "slew_rate_pa_per_s": declare_float(self, "slew_rate_pa_per_s", 5.0e6, "Pa/s",
                                                "largest |dP/dt| (choked flow)", 1.0e3, 1.0e10,
                                                read_only=True),
            "supply_pressure_pa": declare_float(self, "supply_pressure_pa", 6.0e5, "Pa",
                                                "supply pressure (gauge), caps the muscle pressure",
                                                1.0e3, 1.0e7, read_only=True),
        }
        self._faults = declare_faults(self, FAULTS)
        try:
            self.valve = ProportionalValve(1, ValveParams(**params, delay_steps=0))
            self.valve.faults.set(**self._faults)
        except HardwareParamError as exc:
            raise config_error(self, "valve parameters", exc) from None

        self._delay_ns = round(delay_s * 1e9)
        self._timeout_ns = round(self.command_timeout_s * 1e9)
        self._queue: deque[tuple[int, float]] = deque()  # (effective time ns, command Pa), in order
        self._command_pa = 0.0  # command acting on the valve now (0 = vent)
        self._venting = True  # no valid command yet, or timed out
        self._t_ns = now_ns(self)  # time up to which the valve has been integrated
        self._last_good_ns: int | None = None
        self.clamped = 0
        self.timeouts = 0
        self.estop_engaged = False
        self.estop_ignored = 0  # commands ignored while the e-stop is engaged
        self.supervisor_lost = False  # no safety/state for safety_timeout_s (once one came)
        self.supervisor_losses = 0
        self.lost_ignored = 0  # commands ignored while the supervisor is lost
        self._safety_heard_ns: int | None = None

        self._diag = NodeDiagnostics(self, "pam_hw_sim/epv", extra=self._diag_values)
        self._cmd_mon = self._diag.monitor(topics.PRESSURE_COMMAND, expected_hz,
                                           self.command_timeout_s)
        self._out_mon = self._diag.monitor(f"{topics.SIM_MUSCLE_PRESSURE} (published)",
                                           self.rate_hz, 0.5)
        self._pub = self.create_publisher(FluidPressure, topics.SIM_MUSCLE_PRESSURE, qos.STREAM)
        self.create_subscription(PressureCommand, topics.PRESSURE_COMMAND, self._on_command,
                                 qos.STREAM)
        self.create_subscription(SafetyState, topics.SAFETY_STATE, self._on_safety, qos.LATCHED)
        self.add_on_set_parameters_callback(guarded_callback(self._apply_parameters))
        self._timer = self.create_timer(1.0 / self.rate_hz, self._tick)
        # Reset by every SafetyState; idle until the first one.
        self._safety_timer = self.create_timer(self.safety_timeout_s, self._on_safety_timeout)
        self._safety_timer.cancel()
        self.get_logger().info(
            f"EPV at {self.rate_hz:g} Hz, tau {params['time_constant_s']:g} s, commands clipped "
            f"to [0, {self.max_pressure_pa:g}] Pa, vent after {self.command_timeout_s:g} s "
            "without one")

    # --- valve integration ------------------------------------------------------------------
    def _step_to(self, t_ns: int) -> None:
        """Integrate the valve up to ``t_ns`` under the present command."""
        if t_ns > self._t_ns:
            self.valve.step(self._command_pa, (t_ns - self._t_ns) * 1e-9)
            self._t_ns = t_ns

    def _advance(self, t_ns: int) -> None:
        """Apply the commands due by ``t_ns`` at their own times, then step to ``t_ns``."""
        while self._queue and self._queue[0][0] <= t_ns:
            effective_ns, command = self._queue.popleft()
            self._step_to(effective_ns)
            self._command_pa = command
        self._step_to(t_ns)

    # --- callbacks ---------------------------------------------------------------------------
    def _vent_now(self, now: int) -> None:
        """From ``now`` [ns] on: command 0 Pa, queued commands dropped."""
        self._queue.clear()
        self._step_to(now)
        self._command_pa = 0.0

    def _on_safety(self, msg: SafetyState) -> None:
        self._safety_heard_ns = now_ns(self)
        self._safety_timer.reset()  # after: it then fires no earlier than the timeout
        if self.supervisor_lost:
            self.supervisor_lost = False
            self.get_logger().info("safety/state heard again: commands followed again")
        engaged = bool(msg.estop_engaged)
        if engaged == self.estop_engaged:
            return
        self.estop_engaged = engaged
        if engaged:
            self._vent_now(now_ns(self))
            self._venting = True  # already vented: the command timeout has nothing to add
            self.get_logger().warn(f"e-stop engaged ({msg.reason!r}): venting, commands ignored")
        else:
            self.get_logger().info(f"e-stop released ({msg.reason!r}): commands followed again")

    def _on_safety_timeout(self) -> None:
        """No safety/state for safety_timeout_s: the supervisor is lost; vent, ignore commands."""
        now = now_ns(self)
        heard = self._safety_heard_ns
        if (self.supervisor_lost or heard is None
                or now - heard < round(self.safety_timeout_s * 1e9)):
            return
        self._safety_timer.cancel()
        self.supervisor_lost = True
        self.supervisor_losses += 1
        self._vent_now(now)
        self._venting = True
        self.get_logger().error(f"no safety/state for {self.safety_timeout_s:g} s: supervisor "
                                "lost, venting and ignoring commands until it is back")

    def _on_command(self, msg: PressureCommand) -> None:
        if self.estop_engaged:
            self.estop_ignored += 1
            return
        if self.supervisor_lost:
            self.lost_ignored += 1
            return
        now = now_ns(self)
        try:
            command = pressure_command_to_pa(msg, self.max_pressure_pa)
        except BadInputError as exc:
            self._cmd_mon.reject()
            self.get_logger().warn(f"command refused: {exc}", throttle_duration_sec=1.0)
            return
        self._cmd_mon.arrived(now * 1e-9)
        if command.clamped:
            self.clamped += 1
        if self._venting and self._last_good_ns is not None:
            self.get_logger().info("commands are back: valve follows them again")
        self._venting = False
        self._last_good_ns = now
        self._queue.append((now + self._delay_ns, command.pressure_pa))
        self._advance(now)

    def _tick(self) -> None:
        now = now_ns(self)
        if (not self._venting and self._last_good_ns is not None
                and now - self._last_good_ns > self._timeout_ns):
            self._venting = True
            self.timeouts += 1
            self._vent_now(now)
            self.get_logger().warn(f"no valid pressure command for {self.command_timeout_s:g} s: "
                                   "venting")
        self._advance(now)
        self._pub.publish(fluid_pressure_msg(float(self.valve.pressure_pa[0]), now))
        self._out_mon.arrived(now * 1e-9)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        updates = fault_updates(FAULTS, params)
        if updates:
            self._advance(now_ns(self))  # the fault acts from now on, not retroactively
            self.valve.faults.set(**updates)
            self._faults.update(updates)
            self.get_logger().warn(f"injected faults: {active_faults(FAULTS, self._faults)}")

    def _diag_values(self) -> dict[str, str]:
        return {
            "command [Pa]": f"{self._command_pa:.0f}",
            "muscle pressure [Pa]": f"{float(self.valve.pressure_pa[0]):.0f}",
            "venting": str(self._venting),
            "commands clamped": str(self.clamped),
            "command timeouts": str(self.timeouts),
            "e-stop engaged": str(self.estop_engaged),
            "commands ignored (e-stop)": str(self.estop_ignored),
            "supervisor lost": str(self.supervisor_lost),
            "supervisor losses": str(self.supervisor_losses),
            "commands ignored (supervisor lost)": str(self.lost_ignored),
            "injected faults": active_faults(FAULTS, self._faults),
        }


main = main_for(EpvNode)
