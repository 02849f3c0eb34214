"""The e-stop across packages, in one in-process graph: safety_node, smc_node and epv_node.

An e-stop through the service vents both pressure-commanding nodes on the arrival of the latched
``safety/state`` (not at their next period: no Position is sent in between), and epv_node keeps
the muscle vented even when a buggy controller goes on commanding pressure. Nothing asserts on
timing; the order of events is what is checked.
"""

from __future__ import annotations

import uuid

import pytest
import rclpy
from pam_graph import qos, stamps, topics
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure
from std_srvs.srv import Trigger

from pam_controller import translate
from pam_controller.safety_node import SafetyNode
from pam_controller.smc_node import SmcNode
from pam_hw_sim.epv_node import EpvNode
from pam_msgs.msg import ControllerState, Position, PressureCommand, TrackingReference
from pam_msgs.srv import SetEStop

F = ControllerState
TIMEOUT_S = 10.0


class Harness(Node):
    """Sensors and reference for the controller; a second, 'buggy' pressure_command publisher."""

    def __init__(self, namespace: str, context) -> None:
        super().__init__("harness", namespace=namespace, context=context)
        self.pub_position = self.create_publisher(Position, topics.POSITION, qos.STREAM)
        self.pub_pressure = self.create_publisher(FluidPressure, topics.PRESSURE, qos.STREAM)
        self.pub_reference = self.create_publisher(TrackingReference, topics.REFERENCE,
                                                   qos.STREAM)
        self.pub_command = self.create_publisher(PressureCommand, topics.PRESSURE_COMMAND,
                                                 qos.STREAM)
        self.commands: list[PressureCommand] = []
        self.muscle: list[FluidPressure] = []
        self.create_subscription(PressureCommand, topics.PRESSURE_COMMAND, self.commands.append,
                                 qos.STREAM)
        self.create_subscription(FluidPressure, topics.SIM_MUSCLE_PRESSURE, self.muscle.append,
                                 qos.STREAM)
        self.estop = self.create_client(SetEStop, topics.ESTOP_SERVICE)
        self.arm = self.create_client(Trigger, topics.ARM_SERVICE)

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def feed(self, x: float = 0.005, p: float = 150e3, xd: float = 0.03) -> None:
        now = self.now_ns()
        msg = FluidPressure()
        msg.header.stamp = stamps.from_ns(now)
        msg.header.frame_id = topics.GAUGE_PRESSURE_FRAME_ID
        msg.fluid_pressure = p
        self.pub_pressure.publish(msg)
        self.pub_reference.publish(translate.tracking_reference_msg(xd, 0.0, 0.0, now))
        pos = Position()
        pos.header.stamp = stamps.from_ns(now)
        pos.position_m = x
        self.pub_position.publish(pos)


@pytest.fixture
def chain():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    ns = "/t" + uuid.uuid4().hex[:8]
    harness = Harness(ns, ctx)
    supervisor = SafetyNode(namespace=ns, context=ctx,
                            parameter_overrides=[Parameter("start_armed", value=True)])
    controller = SmcNode(namespace=ns, context=ctx,
                         parameter_overrides=[Parameter("controller", value="smc")])
    epv = EpvNode(namespace=ns, context=ctx)
    nodes = [harness, supervisor, controller, epv]
    for node in nodes:
        executor.add_node(node)

    def spin_until(condition, timeout_s: float = TIMEOUT_S) -> bool:
        deadline = harness.now_ns() + int(timeout_s * 1e9)
        while not condition():
            if harness.now_ns() > deadline:
                return False
            executor.spin_once(timeout_sec=0.01)
        return True

    def call(client, request):
        assert spin_until(client.service_is_ready)
        future = client.call_async(request)
        assert spin_until(future.done)
        return future.result()

    for pub in (harness.pub_position, harness.pub_pressure, harness.pub_reference):
        assert spin_until(lambda p=pub: p.get_subscription_count() >= 1)
    assert spin_until(lambda: controller._safety is not None and epv._cmd_mon is not None)
    yield harness, supervisor, controller, epv, spin_until, call
    for node in nodes:
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=ctx)


def test_estop_vents_controller_and_epv_and_the_epv_holds_against_a_buggy_controller(chain):
    harness, supervisor, controller, epv, spin_until, call = chain
    # Running: the law commands pressure and the EPV follows.
    for _ in range(50):
        harness.feed()
        n = controller.commands
        assert spin_until(lambda n=n: controller.commands > n)
        if controller.last_command_pa > 50e3:
            break
    assert controller.last_command_pa > 50e3
    assert spin_until(lambda: epv._command_pa > 50e3)
    commands_before = controller.commands
    assert call(harness.estop, SetEStop.Request(engage=True, reason="test")).success
    # Both vent on the state's arrival: no Position was sent since the call.
    assert spin_until(lambda: epv.estop_engaged and controller.last_command_pa == 0.0)
    assert controller.commands == commands_before  # the vent was not a control step
    assert controller.last_flags & F.FAULT_ESTOP
    assert epv._command_pa == 0.0
    # A buggy controller commands 300 kPa: the EPV ignores it, the muscle pressure only falls.
    vented_ns = harness.now_ns()  # the EPV vents from before this instant on
    for _ in range(20):
        harness.pub_command.publish(translate.pressure_command_msg(300e3, harness.now_ns()))
        k = len(harness.muscle)
        assert spin_until(lambda k=k: len(harness.muscle) > k)
    assert spin_until(lambda: epv.estop_ignored >= 20)
    after = [m.fluid_pressure for m in harness.muscle if stamps.to_ns(m.header.stamp) > vented_ns]
    assert len(after) >= 10
    assert all(b <= a for a, b in zip(after, after[1:], strict=False)), after
    assert epv._command_pa == 0.0
    # Release: the EPV follows commands again, the controller stays vented until armed.
    assert call(harness.estop, SetEStop.Request(engage=False, reason="done")).success
    assert spin_until(lambda: not epv.estop_engaged and not controller._safety.estop_engaged)
    harness.feed()
    assert spin_until(lambda: controller.commands > commands_before)
    assert controller.last_command_pa == 0.0 and controller.last_flags & F.FAULT_NOT_ARMED
    # The supervisor has heard that the data is back (no stale faults): arming is granted.
    stale = F.FAULT_POSITION_STALE | F.FAULT_PRESSURE_STALE
    assert spin_until(lambda: not supervisor.supervisor.controller_faults & stale)
    assert call(harness.arm, Trigger.Request()).success
    assert spin_until(lambda: controller._safety.armed)
    for _ in range(50):
        harness.feed()
        n = controller.commands
        assert spin_until(lambda n=n: controller.commands > n)
        if controller.last_command_pa > 0.0:
            break
    assert controller.last_command_pa > 0.0 and not supervisor.supervisor.estop_engaged
