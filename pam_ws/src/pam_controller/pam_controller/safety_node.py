"""safety_node: the safety supervisor of one actuator chain (node name ``safety``).

Owns the chain's e-stop and arming state (logic: :class:`pam_controller.safety.Supervisor`):

* service ``safety/set_estop`` (pam_msgs/SetEStop): engage (the chain vents at once and keeps
  venting) or release; releasing does not arm (SetEStop.srv);
* service ``safety/arm`` (std_srvs/Trigger): arm, or re-arm after a latched fault; refused, with
  the reason in the message, while the e-stop is engaged, while the controller reports stale
  inputs, or when no ``controller_state`` was heard for ``controller_timeout_s``;
* publishes ``safety/state`` (pam_msgs/SafetyState, ``qos.LATCHED``) at once on every change of the
  e-stop or arming state, within ``min_publish_interval_s`` on a change of the controller's
  reported faults alone, and as a heartbeat every ``heartbeat_period_s``; ``header.stamp`` = the
  time the present e-stop / arming state began (ROS clock; the heartbeat repeats it), so that a
  latched controller can tell an arming after its latch from an older one (``safety.RearmLatch``).
  ``fault_flags`` = own (FAULT_ESTOP, FAULT_NOT_ARMED) | the controller's latest faults (without
  FAULT_SATURATED): armed with FAULT_NOT_ARMED = the supervisor permits, the controller is not
  armed (latched after stale inputs, or no reference): call the arm service;
* subscribes ``controller_state`` (``qos.STREAM``) for those faults and for the arm check.

Who honours ``safety/state``: smc_node (vents while the e-stop is engaged or not armed) and, as a
second, independent line, epv_node (vents and ignores commands while the e-stop is engaged).
The heartbeat is also this node's sign of life: once they have heard a state, both vent when none
came for their ``safety_timeout_s`` (3.5 s; smc_node then latches until armed again), so a dead
supervisor, which could no longer e-stop the chain, does not leave it running.

Starting disarmed. ``start_armed`` is false (``config/safety.yaml``): a device on a patient's hand
is armed by a deliberate step (``ros2 service call /thumb/safety/arm std_srvs/srv/Trigger``).
``scripts/run.sh`` makes that step itself: its start-up probe calls ``safety/arm`` in every chain
once all nodes are up (``tools/run_graph.py wait``, phase ``arm``), so a scenario runs with no
manual action. ``start_armed:=true`` arms at start-up (then a supervisor restarted while a
controller is latched re-arms it: its start counts as an arming). Parameters:
``config/safety.yaml``.
"""

from __future__ import annotations

from typing import Any

from pam_graph import qos, topics
from pam_graph.diagnostics import NodeDiagnostics
from pam_graph.node_main import main_for
from pam_graph.params import declare_bool, declare_float
from rclpy.node import Node
from std_srvs.srv import Trigger

from pam_controller import translate
from pam_controller.safety import Supervisor, fault_names
from pam_msgs.msg import ControllerState, SafetyState
from pam_msgs.srv import SetEStop

NODE_NAME = "safety"


class SafetyNode(Node):
    """Safety supervisor node; ``**kwargs`` go to rclpy's Node (namespace, overrides, ...)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        start_armed = declare_bool(self, "start_armed", False,
                                   "armed from the start (false: the arm service arms)",
                                   read_only=True)
        heartbeat_s = declare_float(self, "heartbeat_period_s", 1.0, "s",
                                    "safety/state is republished this often", 0.01, 60.0,
                                    read_only=True)
        controller_timeout_s = declare_float(
            self, "controller_timeout_s", 0.5, "s",
            "arming is refused when no controller_state was heard for this long", 0.01, 60.0,
            read_only=True)
        min_interval_s = declare_float(
            self, "min_publish_interval_s", 0.1, "s",
            "a change of the controller's faults alone is published at most this often",
            0.0, 10.0, read_only=True)
        self.supervisor = Supervisor(start_armed, self._now_ns(), round(controller_timeout_s * 1e9),
                                     round(min_interval_s * 1e9))
        self.published_states = 0
        self.arm_refusals = 0
        self._pub = self.create_publisher(SafetyState, topics.SAFETY_STATE, qos.LATCHED)
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                 self._on_controller_state, qos.STREAM)
        self.create_service(SetEStop, topics.ESTOP_SERVICE, self._on_set_estop)
        self.create_service(Trigger, topics.ARM_SERVICE, self._on_arm)
        self._heartbeat = self.create_timer(heartbeat_s, self._publish)
        self.diagnostics = NodeDiagnostics(self, "pam_controller/safety", fault=self._fault_reason,
                                           extra=self._diag_values)
        self._mon_state = self.diagnostics.monitor(topics.CONTROLLER_STATE, 0.0,
                                                   controller_timeout_s)
        self._publish()  # the initial state, latched for every later subscriber
        self.get_logger().info(f"safety supervisor: {self.supervisor.reason}")

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _publish(self) -> None:
        """Publish the current state (a change or the heartbeat), stamped with its start."""
        s = self.supervisor
        now = self._now_ns()
        msg = SafetyState(estop_engaged=s.estop_engaged, armed=s.armed,
                          fault_flags=s.fault_flags, reason=s.reason)
        translate.set_stamp(msg.header.stamp, s.stamp_ns)
        self._pub.publish(msg)
        s.published(now)
        self.published_states += 1

    def _publish_if_due(self) -> None:
        if self.supervisor.due(self._now_ns()):
            self._publish()

    def _on_controller_state(self, msg: ControllerState) -> None:
        now = self._now_ns()
        self._mon_state.arrived(now * 1e-9)
        self.supervisor.controller_state(int(msg.fault_flags), now)
        self._publish_if_due()

    def _on_set_estop(self, request: SetEStop.Request,
                      response: SetEStop.Response) -> SetEStop.Response:
        answer = self.supervisor.set_estop(bool(request.engage), str(request.reason),
                                           self._now_ns())
        # Two call sites: rclpy refuses one call site logging at two severities.
        text = f"set_estop(engage={bool(request.engage)}, {request.reason!r}): {answer.message}"
        if request.engage:
            self.get_logger().warn(text)
        else:
            self.get_logger().info(text)
        self._publish_if_due()
        response.success, response.message = answer.success, answer.message
        return response

    def _on_arm(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        answer = self.supervisor.arm(self._now_ns(), "arm service")
        if answer.success:
            self.get_logger().info(f"arm: {answer.message}")
        else:
            self.arm_refusals += 1
            self.get_logger().warn(f"arm: {answer.message}")
        self._publish_if_due()
        response.success, response.message = answer.success, answer.message
        return response

    def _fault_reason(self) -> str:
        return f"e-stop engaged ({self.supervisor.reason})" if self.supervisor.estop_engaged else ""

    def _diag_values(self) -> dict[str, str]:
        s = self.supervisor
        return {"e-stop engaged": str(s.estop_engaged), "armed": str(s.armed),
                "fault_flags": f"{s.fault_flags} ({fault_names(s.fault_flags)})",
                "reason": s.reason, "states published": str(self.published_states),
                "arm refusals": str(self.arm_refusals)}


main = main_for(SafetyNode)

if __name__ == "__main__":
    main()
