"""observer_node: the non-linear disturbance observer (eq. 30) as a node.

Subscribes ``position`` (pam_msgs/Position, m) and ``pressure`` (sensor_msgs/FluidPressure, Pa
gauge), publishes ``disturbance_estimate`` (pam_msgs/DisturbanceEstimate, N) once per accepted
Position sample, with ``measurement_stamp`` = that sample's stamp. The velocity comes from a
:class:`~pam_controller.velocity.VelocityEstimator` on the position stream (the same estimator,
with the same parameters, as smc_node's), the pressure is the latest measured one (eq. 30's
f_hat + b_hat P needs the pressure in the muscle, not the valve command).

No estimate is published while the pressure is missing or older than ``stale_periods`` periods;
after such a gap, or a gap in the position stream, the velocity estimator and the observer restart
(their recursions assume one sample per ``period_s``). Refused inputs (NaN, inf, out of range,
wrong frame, stamps that do not advance) are counted and reported on /diagnostics. An implausible
Position (``position_gate.*``, pam_controller/position_gate.py: an LVDT spike) is not used: the
velocity tracker keeps its state and the observer runs on the tracker's prediction instead, as in
smc_node and the offline simulator; counted.

Parameters: ``config/observer.yaml``.
"""

from __future__ import annotations

from typing import Any

from pam_graph import qos, topics
from pam_graph.diagnostics import NodeDiagnostics
from pam_graph.node_main import main_for
from pam_graph.params import declare_bool, declare_choice, declare_float, declare_int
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
from pam_controller.observer import (
    DEFAULT_BANDWIDTH_RAD_S,
    DEFAULT_C1_N_PER_M,
    METHODS,
    NonlinearDisturbanceObserver,
)
from pam_controller.position_gate import gated_velocity_one
from pam_msgs.msg import DisturbanceEstimate, Position

NODE_NAME = "observer"


class ObserverNode(Node):
    """Disturbance observer node; ``**kwargs`` go to rclpy's Node (namespace, overrides, ...)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.period_s = declare_period(self)
        nominal = declare_nominal(self)
        self.max_abs_position_m, self.min_pressure_pa, self.max_pressure_pa = \
            declare_input_limits(self)
        self.max_abs_disturbance_n = declare_float(
            self, "input.max_abs_disturbance_n", 1.0e3, "N",
            "an estimate beyond this is not published (the observer restarts)", 1.0, 1.0e6)
        stale_periods = declare_int(self, "stale_periods", 3, "periods",
                                    "an input older than this many periods is stale", 1, 1000)
        c1 = declare_float(self, "observer.c1_n_per_m", DEFAULT_C1_N_PER_M, "N/m",
                           "c1 of p(X) = c1 x + c2 x' (eq. 30); cancels out of d_hat", 0.0, 1.0e6)
        c2 = declare_float(self, "observer.c2_ns_per_m",
                           DEFAULT_BANDWIDTH_RAD_S * float(nominal.mass_kg), "N*s/m",
                           "c2 of p(X) (eq. 30); c2 / model.mass_kg is the bandwidth in rad/s",
                           1.0e-6, 1.0e6)
        method = declare_choice(self, "observer.method", "exact", METHODS,
                                "discretisation of eq. 30")
        pressure_held = declare_bool(self, "observer.pressure_held", False,
                                     "evaluate f_hat, b_hat on the newest pressure over a step")
        self.velocity = declare_velocity(self, self.period_s)
        self.position_gate = declare_position_gate(self, self.period_s)
        self.observer = library(self, "observer", lambda: NonlinearDisturbanceObserver(
            c1, c2, self.period_s, nominal, n=1, method=method, pressure_held=pressure_held))
        self.stale_ns = int(round(stale_periods * self.period_s * 1e9))

        self._pressure: translate.PressureSample | None = None
        self._last_position_ns: int | None = None
        self._restart = True
        self.published = 0
        self.skipped_no_pressure = 0
        self.restarts = 0
        self.last_d_hat_n = float("nan")

        self._msg = DisturbanceEstimate()  # refilled for each estimate (publish serializes it)
        self._pub = self.create_publisher(DisturbanceEstimate, topics.DISTURBANCE_ESTIMATE,
                                          qos.STREAM)
        self.create_subscription(Position, topics.POSITION, self._on_position, qos.STREAM)
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, qos.STREAM)
        rate_hz = 1.0 / self.period_s
        stale_s = self.stale_ns * 1e-9
        self.diagnostics = NodeDiagnostics(self, "pam_controller", extra=self._diag_values)
        self._mon_position = self.diagnostics.monitor("position", rate_hz, stale_s)
        self._mon_pressure = self.diagnostics.monitor("pressure", rate_hz, stale_s)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_pressure(self, msg: FluidPressure) -> None:
        try:
            sample = translate.pressure_sample(msg, self.min_pressure_pa, self.max_pressure_pa)
        except translate.RejectedInputError as exc:
            self._mon_pressure.reject()
            self.get_logger().warn(f"pressure refused: {exc}", throttle_duration_sec=1.0)
            return
        self._pressure = sample
        self._mon_pressure.arrived(self._now_ns() * 1e-9)

    def _on_position(self, msg: Position) -> None:
        now_ns = self._now_ns()
        try:
            sample = translate.position_sample(msg, self.max_abs_position_m)
            if self._last_position_ns is not None and sample.stamp_ns <= self._last_position_ns:
                raise translate.RejectedInputError(
                    f"position.header.stamp: {sample.stamp_ns} ns does not advance past "
                    f"{self._last_position_ns} ns")
        except translate.RejectedInputError as exc:
            self._mon_position.reject()
            self.get_logger().warn(f"position refused: {exc}", throttle_duration_sec=1.0)
            return
        self._mon_position.arrived(now_ns * 1e-9)
        gap = (self._last_position_ns is not None
               and sample.stamp_ns - self._last_position_ns > self.stale_ns)
        self._last_position_ns = sample.stamp_ns
        pressure = self._pressure
        if pressure is None or translate.is_stale(sample.stamp_ns, pressure.stamp_ns,
                                                  self.stale_ns):
            self.skipped_no_pressure += 1
            self._restart = True
            return
        if gap or self._restart:
            self.velocity.reset()
            self.position_gate.forget()
            self.observer.reset()
            self.restarts += 1
            self._restart = False
        v, plausible, predicted_m = gated_velocity_one(self.position_gate, self.velocity,
                                                       sample.position_m)
        x = sample.position_m
        if not plausible:  # an LVDT spike (position_gate.py): coast on the prediction, as smc_node
            self._mon_position.reject()
            x = predicted_m
        d = float(self.observer.update(x, v, pressure.pressure_pa)[0])
        if not abs(d) <= self.max_abs_disturbance_n:  # also catches NaN
            self.get_logger().warn(f"d_hat = {d} N beyond input.max_abs_disturbance_n: restarting",
                                   throttle_duration_sec=1.0)
            self._restart = True
            return
        self.last_d_hat_n = d
        self._pub.publish(translate.disturbance_estimate_msg(
            d, v, float(self.observer.z[0]), self._now_ns(), sample.stamp_ns,
            self._msg))
        self.published += 1

    def _diag_values(self) -> dict[str, str]:
        return {"d_hat [N]": f"{self.last_d_hat_n:.4f}", "published": str(self.published),
                "skipped (no fresh pressure)": str(self.skipped_no_pressure),
                "restarts": str(self.restarts),
                "positions refused (implausible)": str(int(self.position_gate.refused[0])),
                "position gate restarts": str(int(self.position_gate.restarts[0]))}


main = main_for(ObserverNode)

if __name__ == "__main__":
    main()
