"""The controller nodes in a small in-process graph: what they publish for given inputs.

A harness node plays sensors and reference; the nodes under test run in the same executor. Waits
are bounded by a generous timeout but nothing asserts on timing.
"""

from __future__ import annotations

import math
import uuid

import pytest
import rclpy
from pam_graph import qos, stamps, topics
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure

from pam_controller import translate
from pam_controller.observer_node import ObserverNode
from pam_controller.reference_node import ReferenceNode
from pam_controller.smc_node import SmcNode
from pam_msgs.msg import (
    ControllerState,
    DisturbanceEstimate,
    Position,
    PressureCommand,
    SafetyState,
    TrackingReference,
)
from pam_msgs.srv import SetEStop

F = ControllerState
TIMEOUT_S = 10.0


class Harness(Node):
    """Publishes the controller's inputs, collects its outputs."""

    def __init__(self, namespace: str, context) -> None:
        super().__init__("harness", namespace=namespace, context=context)
        self.pub_position = self.create_publisher(Position, topics.POSITION, qos.STREAM)
        self.pub_pressure = self.create_publisher(FluidPressure, topics.PRESSURE, qos.STREAM)
        self.pub_reference = self.create_publisher(TrackingReference, topics.REFERENCE, qos.STREAM)
        self.pub_disturbance = self.create_publisher(DisturbanceEstimate,
                                                     topics.DISTURBANCE_ESTIMATE, qos.STREAM)
        self.pub_safety = self.create_publisher(SafetyState, topics.SAFETY_STATE, qos.LATCHED)
        self.commands: list[PressureCommand] = []
        self.states: list[ControllerState] = []
        self.estimates: list[DisturbanceEstimate] = []
        self.references: list[TrackingReference] = []
        self.create_subscription(PressureCommand, topics.PRESSURE_COMMAND, self.commands.append,
                                 qos.STREAM)
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE, self.states.append,
                                 qos.STREAM)
        self.create_subscription(DisturbanceEstimate, topics.DISTURBANCE_ESTIMATE,
                                 self.estimates.append, qos.STREAM)
        self.create_subscription(TrackingReference, topics.REFERENCE, self.references.append,
                                 qos.STREAM)
        self.estop = self.create_client(SetEStop, topics.ESTOP_SERVICE)

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def send_position(self, x: float, stamp_ns: int | None = None) -> int:
        stamp_ns = self.now_ns() if stamp_ns is None else stamp_ns
        msg = Position()
        msg.header.stamp = stamps.from_ns(stamp_ns)
        msg.position_m = x
        self.pub_position.publish(msg)
        return stamp_ns

    def send_pressure(self, p: float) -> None:
        msg = FluidPressure()
        msg.header.stamp = stamps.from_ns(self.now_ns())
        msg.header.frame_id = topics.GAUGE_PRESSURE_FRAME_ID
        msg.fluid_pressure = p
        self.pub_pressure.publish(msg)

    def send_reference(self, x: float) -> None:
        self.pub_reference.publish(translate.tracking_reference_msg(x, 0.0, 0.0, self.now_ns()))


@pytest.fixture
def graph():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    ns = "/t" + uuid.uuid4().hex[:8]
    nodes: list[Node] = []

    class Graph:
        namespace = ns
        context = ctx
        harness = Harness(ns, ctx)

        @staticmethod
        def add(cls, **params):
            node = cls(namespace=ns, context=ctx, parameter_overrides=[
                Parameter(k.replace("__", "."), value=v) for k, v in params.items()])
            nodes.append(node)
            executor.add_node(node)
            return node

        @staticmethod
        def spin_until(condition, timeout_s: float = TIMEOUT_S) -> bool:
            deadline = Graph.harness.now_ns() + int(timeout_s * 1e9)
            while not condition():
                if Graph.harness.now_ns() > deadline:
                    return False
                executor.spin_once(timeout_sec=0.01)
            return True

        @staticmethod
        def connected(publisher, count: int = 1) -> bool:
            return Graph.spin_until(lambda: publisher.get_subscription_count() >= count)

    executor.add_node(Graph.harness)
    nodes.append(Graph.harness)
    yield Graph
    for node in nodes:
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=ctx)


def _ready(g, node) -> None:
    """Wait until the node under test hears the harness's inputs."""
    h = g.harness
    for pub in (h.pub_position, h.pub_pressure, h.pub_reference):
        assert g.connected(pub)


def _state_for(g, stamp_ns: int) -> ControllerState:
    assert g.spin_until(lambda: any(stamps.to_ns(s.measurement_stamp) == stamp_ns
                                    for s in g.harness.states))
    return next(s for s in g.harness.states if stamps.to_ns(s.measurement_stamp) == stamp_ns)


def _feed(g, node, x: float = 0.005, p: float = 150e3, xd: float = 0.015) -> int:
    """Send pressure and reference, wait until the node has both, then send one position;
    returns its stamp."""
    h = g.harness
    seen = (node._mon_pressure.count, node._mon_reference.count)
    h.send_pressure(p)
    h.send_reference(xd)
    assert g.spin_until(lambda: node._mon_pressure.count > seen[0]
                        and node._mon_reference.count > seen[1])
    return h.send_position(x)


@pytest.fixture
def smc(graph):
    def make(controller: str = "smc", **params):
        node = graph.add(SmcNode, controller=controller, **params)
        _ready(graph, node)
        assert graph.connected(node._pub_state) and graph.connected(node._pub_command)
        return node
    return make


@pytest.mark.parametrize("controller", ["smc", "pid"])
def test_command_is_computed_from_the_position_it_names(graph, smc, controller):
    node = smc(controller)
    stamp = _feed(graph, node)
    state = _state_for(graph, stamp)
    assert state.controller == controller
    assert state.fault_flags & ~F.FAULT_SATURATED == 0
    assert state.reference_m == 0.015 and state.error_m == pytest.approx(0.005 - 0.015)
    assert 0.0 <= state.pressure_pa <= 300e3
    # The command of that step carries the same stamp as its state.
    assert graph.spin_until(lambda: any(c.header.stamp == state.header.stamp
                                        for c in graph.harness.commands))
    command = next(c for c in graph.harness.commands if c.header.stamp == state.header.stamp)
    assert command.pressure_pa == state.pressure_pa
    assert stamps.to_ns(state.header.stamp) >= stamp
    assert node.commands >= 1


def test_missing_pressure_vents(graph, smc):
    node = smc("smc")
    graph.harness.send_reference(0.015)
    assert graph.spin_until(lambda: node._mon_reference.count == 1)
    state = _state_for(graph, graph.harness.send_position(0.005))
    assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_PRESSURE_STALE
    assert math.isnan(state.sliding_variable_mps)


def test_no_reference_vents_as_not_armed(graph, smc):
    node = smc("smc")
    graph.harness.send_pressure(150e3)
    assert graph.spin_until(lambda: node._mon_pressure.count == 1)
    state = _state_for(graph, graph.harness.send_position(0.005))
    assert state.pressure_pa == 0.0 and state.fault_flags == F.FAULT_NOT_ARMED


def test_watchdog_vents_without_positions(graph, smc):
    smc("smc")
    assert graph.spin_until(lambda: len(graph.harness.states) >= 2)
    for state in graph.harness.states:
        assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_POSITION_STALE
    assert all(c.pressure_pa == 0.0 for c in graph.harness.commands)


def test_estop_service_vents_until_released(graph, smc):
    node = smc("smc", provide_estop_service=True)  # without a supervisor (safety_node)
    h = graph.harness
    assert graph.spin_until(lambda: h.estop.service_is_ready())
    future = h.estop.call_async(SetEStop.Request(engage=True, reason="test"))
    assert graph.spin_until(future.done) and future.result().success
    state = _state_for(graph, _feed(graph, node))
    assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_ESTOP
    assert "e-stop" in node.diagnostics.status().message
    future = h.estop.call_async(SetEStop.Request(engage=False, reason="done"))
    assert graph.spin_until(future.done) and future.result().success
    state = _state_for(graph, _feed(graph, node))
    assert state.fault_flags & F.FAULT_ESTOP == 0


def test_latched_safety_state_engages_the_estop(graph, smc):
    h = graph.harness
    h.pub_safety.publish(SafetyState(estop_engaged=True, armed=True, reason="supervisor"))
    node = smc("smc")  # started after the e-stop: the latched state still reaches it
    assert graph.spin_until(lambda: node._safety is not None)
    state = _state_for(graph, _feed(graph, node))
    assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_ESTOP
    h.pub_safety.publish(SafetyState(estop_engaged=False, armed=False, reason="released"))
    assert graph.spin_until(lambda: not node._safety.estop_engaged)
    state = _state_for(graph, _feed(graph, node))
    assert state.fault_flags == F.FAULT_NOT_ARMED  # released but not armed: still vents


def test_bad_position_is_refused_counted_and_flagged(graph, smc):
    node = smc("smc")
    stamp = _feed(graph, node)
    _state_for(graph, stamp)
    graph.harness.send_position(float("nan"))
    assert graph.spin_until(lambda: node._mon_position.rejected == 1)
    state = _state_for(graph, graph.harness.send_position(0.006))
    assert state.fault_flags & F.FAULT_BAD_INPUT
    assert "rejected" in "".join(v.key for v in node.diagnostics.status().values)


def test_smcbndo_without_an_estimate_vents_by_default(graph, smc):
    """on_stale_estimate: vent (default): no d_hat yet -> 0 Pa, FAULT_NOT_ARMED, counted; the law
    runs once an estimate fresher than stale_periods comes."""
    node = smc("smcbndo")
    h = graph.harness
    assert graph.connected(h.pub_disturbance)
    first = _state_for(graph, _feed(graph, node))
    assert first.pressure_pa == 0.0 and first.fault_flags & F.FAULT_NOT_ARMED
    assert node.estimate_vents >= 1
    stamp = _feed(graph, node)
    h.pub_disturbance.publish(translate.disturbance_estimate_msg(2.5, 0.0, 0.0, h.now_ns(), stamp))
    assert graph.spin_until(lambda: node._mon_disturbance.count == 1)
    state = _state_for(graph, _feed(graph, node))
    assert not state.fault_flags & F.FAULT_NOT_ARMED and state.disturbance_estimate_n == 2.5


def test_smcbndo_uses_the_latest_estimate(graph, smc):
    node = smc("smcbndo", on_stale_estimate="fallback")
    h = graph.harness
    assert graph.connected(h.pub_disturbance)
    stamp = _feed(graph, node)
    first = _state_for(graph, stamp)
    assert first.disturbance_estimate_n == 0.0 and node.dhat_fallbacks == 1  # none yet
    h.pub_disturbance.publish(translate.disturbance_estimate_msg(2.5, 0.0, 0.0, h.now_ns(), stamp))
    assert graph.spin_until(lambda: node._mon_disturbance.count == 1)
    state = _state_for(graph, _feed(graph, node))
    assert state.controller == "smcbndo" and state.disturbance_estimate_n == 2.5


def test_observer_publishes_one_estimate_per_position_with_its_stamp(graph):
    node = graph.add(ObserverNode)
    h = graph.harness
    assert graph.connected(h.pub_position) and graph.connected(h.pub_pressure)
    assert graph.connected(node._pub)
    h.send_pressure(180e3)
    assert graph.spin_until(lambda: node._mon_pressure.count == 1)
    t0 = h.now_ns()  # 1 ms apart, so that all lie within stale_periods of the pressure sample
    sent = [h.send_position(0.01 + 1e-5 * k, t0 + k * 1_000_000) for k in range(5)]
    assert graph.spin_until(lambda: len(h.estimates) == len(sent))
    assert [stamps.to_ns(e.measurement_stamp) for e in h.estimates] == sent
    assert all(math.isfinite(e.disturbance_n) for e in h.estimates)
    h.send_position(float("inf"), t0 + 5 * 1_000_000)
    assert graph.spin_until(lambda: node._mon_position.rejected == 1)
    assert len(h.estimates) == len(sent)


def test_reference_node_publishes_the_scenario(graph):
    node = graph.add(ReferenceNode, scenario="step", amplitude_m=0.01, start_delay_s=0.0)
    assert graph.spin_until(lambda: len(graph.harness.references) >= 3)
    ref = graph.harness.references[-1]
    t = (stamps.to_ns(ref.header.stamp) - node.t0_ns) * 1e-9
    assert t >= 0.0 and ref.position_m == 0.01 and ref.velocity_mps == 0.0


# --- pairing and staleness from the sample stamps (callbacks called directly: no spinning, so no
# timer can interfere) ---------------------------------------------------------------------------

def _position_msg(x: float, stamp_ns: int) -> Position:
    msg = Position()
    msg.header.stamp = stamps.from_ns(stamp_ns)
    msg.position_m = x
    return msg


def _pressure_msg(p: float, stamp_ns: int) -> FluidPressure:
    msg = FluidPressure()
    msg.header.stamp = stamps.from_ns(stamp_ns)
    msg.header.frame_id = topics.GAUGE_PRESSURE_FRAME_ID
    msg.fluid_pressure = p
    return msg


def test_a_position_waits_for_the_pressure_of_its_period(graph):
    node = graph.add(SmcNode, controller="smc")
    t = node.get_clock().now().nanoseconds
    node._on_reference(translate.tracking_reference_msg(0.015, 0.0, 0.0, t - 8_000_000))
    node._on_pressure(_pressure_msg(150e3, t - 8_000_000))  # the previous period's sample
    node._on_position(_position_msg(0.010, t))
    assert node.commands == 0 and node._pending is not None  # waits for its pressure
    node._on_pressure(_pressure_msg(160e3, t + 500_000))  # this period's (0.5 ms later)
    assert node.commands == 1 and node._pending is None and node.last_flags == 0
    # A pressure sample that never comes: the next Position runs the waiting one first.
    node._on_position(_position_msg(0.010, t + 8_000_000))
    node._on_position(_position_msg(0.010, t + 16_000_000))
    assert node.commands == 2 and node._pending is not None


def test_inputs_are_judged_at_the_position_stamp_not_the_wall_clock(graph):
    node = graph.add(SmcNode, controller="smc", pressure_wait_s=0.0)  # no pairing wait
    t = node.get_clock().now().nanoseconds - 30_000_000  # delivered 30 ms late (a stall)
    node._on_reference(translate.tracking_reference_msg(0.015, 0.0, 0.0, t))
    node._on_pressure(_pressure_msg(150e3, t))
    node._on_position(_position_msg(0.010, t))
    assert node.commands == 1 and node.last_flags == 0  # not vented: the samples are consistent
    # The pressure stream stops: stale relative to later Positions, whatever the wall clock.
    node._on_position(_position_msg(0.010, t + 32_000_000))
    assert node.commands == 2 and node.last_flags & F.FAULT_PRESSURE_STALE
