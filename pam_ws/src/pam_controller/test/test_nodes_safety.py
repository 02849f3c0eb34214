"""safety_node and smc_node together in a small in-process graph: e-stop, release, re-arm after a
watchdog vent, soft limit.

A harness node plays sensors and reference and calls the services; the nodes under test spin in
the same executor. Waits are bounded by a generous timeout; nothing asserts on timing. The order
of events is what is checked: e.g. the vent on an e-stop is published on the arrival of the
safety/state, with no Position in between (so it does not wait for the next control period).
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
VENT = F.FAULT_ESTOP | F.FAULT_NOT_ARMED | F.FAULT_POSITION_STALE | F.FAULT_PRESSURE_STALE


class Harness(Node):
    """Publishes the controller's inputs, collects outputs, calls the supervisor's services."""

    def __init__(self, namespace: str, context) -> None:
        super().__init__("harness", namespace=namespace, context=context)
        self.pub_position = self.create_publisher(Position, topics.POSITION, qos.STREAM)
        self.pub_pressure = self.create_publisher(FluidPressure, topics.PRESSURE, qos.STREAM)
        self.pub_reference = self.create_publisher(TrackingReference, topics.REFERENCE, qos.STREAM)
        self.commands: list[PressureCommand] = []
        self.states: list[ControllerState] = []
        self.safety: list[SafetyState] = []
        self.create_subscription(PressureCommand, topics.PRESSURE_COMMAND, self.commands.append,
                                 qos.STREAM)
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE, self.states.append,
                                 qos.STREAM)
        self.create_subscription(SafetyState, topics.SAFETY_STATE, self.safety.append,
                                 qos.LATCHED)
        self.estop = self.create_client(SetEStop, topics.ESTOP_SERVICE)
        self.arm = self.create_client(Trigger, topics.ARM_SERVICE)

    def now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def send_inputs(self, p: float, xd: float) -> int:
        """Pressure and reference, stamped now; returns the stamp."""
        now = self.now_ns()
        msg = FluidPressure()
        msg.header.stamp = stamps.from_ns(now)
        msg.header.frame_id = topics.GAUGE_PRESSURE_FRAME_ID
        msg.fluid_pressure = p
        self.pub_pressure.publish(msg)
        self.pub_reference.publish(translate.tracking_reference_msg(xd, 0.0, 0.0, now))
        return now

    def send_position(self, x: float, stamp_ns: int) -> int:
        pos = Position()
        pos.header.stamp = stamps.from_ns(stamp_ns)
        pos.position_m = x
        self.pub_position.publish(pos)
        return stamp_ns


@pytest.fixture
def graph():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    ns = "/t" + uuid.uuid4().hex[:8]
    nodes: list[Node] = []

    class Graph:
        harness = Harness(ns, ctx)

        @staticmethod
        def add(cls, **params):
            node = cls(namespace=ns, context=ctx, parameter_overrides=[
                Parameter(k.replace("__", "."), value=v) for k, v in params.items()])
            if isinstance(node, SmcNode):
                Graph.controller = node
            nodes.append(node)
            executor.add_node(node)
            return node

        @staticmethod
        def remove(node) -> None:
            """Take ``node`` out of the graph (it dies: no more callbacks, no publishing)."""
            executor.remove_node(node)
            nodes.remove(node)
            node.destroy_node()

        @staticmethod
        def spin_until(condition, timeout_s: float = TIMEOUT_S) -> bool:
            deadline = Graph.harness.now_ns() + int(timeout_s * 1e9)
            while not condition():
                if Graph.harness.now_ns() > deadline:
                    return False
                executor.spin_once(timeout_sec=0.01)
            return True

        @staticmethod
        def call(client, request):
            assert Graph.spin_until(client.service_is_ready)
            future = client.call_async(request)
            assert Graph.spin_until(future.done)
            return future.result()

        @staticmethod
        def step(x: float = 0.005, p: float = 150e3, xd: float = 0.015) -> ControllerState:
            """One Position through the controller; the ControllerState of that Position."""
            h, ctrl = Graph.harness, Graph.controller
            seen = (ctrl._mon_pressure.count, ctrl._mon_reference.count)
            stamp = h.send_inputs(p, xd)
            # The Position only once the controller has its pressure and reference (the topics'
            # messages race).
            assert Graph.spin_until(lambda: ctrl._mon_pressure.count > seen[0]
                                    and ctrl._mon_reference.count > seen[1])
            h.send_position(x, stamp)
            assert Graph.spin_until(lambda: any(stamps.to_ns(s.measurement_stamp) == stamp
                                                for s in h.states))
            return next(s for s in h.states if stamps.to_ns(s.measurement_stamp) == stamp)

    executor.add_node(Graph.harness)
    nodes.append(Graph.harness)
    yield Graph
    for node in nodes:
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=ctx)


def _chain(g, start_armed: bool = True, controller: str = "smc", heartbeat_period_s: float = 1.0,
           **controller_params):
    """safety_node + smc_node, connected to the harness; returns (supervisor, controller)."""
    sup = g.add(SafetyNode, start_armed=start_armed, heartbeat_period_s=heartbeat_period_s)
    ctrl = g.add(SmcNode, controller=controller, **controller_params)
    h = g.harness
    for pub in (h.pub_position, h.pub_pressure, h.pub_reference):
        assert g.spin_until(lambda p=pub: p.get_subscription_count() >= 1)
    assert g.spin_until(lambda: ctrl._safety is not None and ctrl._safety.armed == start_armed)
    assert g.spin_until(lambda: sup._pub.get_subscription_count() >= 2)
    return sup, ctrl


def _running(g) -> ControllerState:
    """Steps until the law runs (the first steps may lack the pressure or reference)."""
    for _ in range(20):
        state = g.step()
        if not state.fault_flags & VENT:
            return state
    raise AssertionError(f"the law never ran: last fault_flags {state.fault_flags}")


def test_supervisor_publishes_latched_stamped_state_and_heartbeat(graph):
    sup = graph.add(SafetyNode, start_armed=False, heartbeat_period_s=0.05)
    h = graph.harness
    assert graph.spin_until(lambda: len(h.safety) >= 3)  # the first (latched) + heartbeats
    first = h.safety[0]
    assert not first.estop_engaged and not first.armed and first.fault_flags == F.FAULT_NOT_ARMED
    assert "arm" in first.reason
    # Stamped with the state's start: the heartbeats repeat it (no change happened).
    assert {stamps.to_ns(s.header.stamp) for s in h.safety} == {sup.supervisor.stamp_ns}
    assert sup.supervisor.stamp_ns > 0
    # No controller yet: arming is refused, saying why.
    answer = graph.call(h.arm, Trigger.Request())
    assert not answer.success and "controller" in answer.message
    assert sup.arm_refusals == 1


def test_estop_vents_at_once_keeps_venting_and_release_does_not_arm(graph):
    sup, ctrl = _chain(graph)
    h = graph.harness
    _running(graph)
    n_commands = len(h.commands)
    answer = graph.call(h.estop, SetEStop.Request(engage=True, reason="test"))
    assert answer.success
    # The vent comes from the safety/state callback itself: no Position was sent since.
    assert graph.spin_until(lambda: any(c.pressure_pa == 0.0 for c in h.commands[n_commands:]))
    assert graph.spin_until(lambda: any(s.fault_flags & F.FAULT_ESTOP for s in h.states))
    vent_state = next(s for s in h.states if s.fault_flags & F.FAULT_ESTOP)
    assert vent_state.pressure_pa == 0.0
    assert graph.spin_until(lambda: any(s.estop_engaged for s in h.safety))
    estop_state = next(s for s in h.safety if s.estop_engaged)
    assert not estop_state.armed and estop_state.fault_flags & F.FAULT_ESTOP
    assert "test" in estop_state.reason
    for _ in range(5):  # keeps venting, whatever the inputs ask for
        state = graph.step(x=0.0, xd=0.03)
        assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_ESTOP
    # Arming is refused while engaged.
    assert not graph.call(h.arm, Trigger.Request()).success
    assert graph.call(h.estop, SetEStop.Request(engage=False, reason="done")).success
    assert graph.spin_until(lambda: not ctrl._safety.estop_engaged)
    for _ in range(3):  # released, but not armed: still 0 Pa
        state = graph.step()
        assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_NOT_ARMED
        assert not state.fault_flags & F.FAULT_ESTOP
    assert not sup.supervisor.armed
    stale = F.FAULT_POSITION_STALE | F.FAULT_PRESSURE_STALE
    assert graph.spin_until(lambda: not sup.supervisor.controller_faults & stale)
    assert graph.call(h.arm, Trigger.Request()).success
    assert graph.spin_until(lambda: ctrl._safety.armed)
    assert not _running(graph).fault_flags & VENT


def test_rearm_is_needed_after_a_watchdog_vent(graph):
    sup, ctrl = _chain(graph)
    h = graph.harness
    _running(graph)
    last_stamp = ctrl._last_position.stamp_ns
    # The position stream stops: the watchdog vents.
    n_states = len(h.states)
    assert graph.spin_until(lambda: any(s.fault_flags & F.FAULT_POSITION_STALE
                                        for s in h.states[n_states:]))
    assert all(s.pressure_pa == 0.0 for s in h.states[n_states:])
    # The supervisor shows the controller's faults; arming is refused while they are stale.
    assert graph.spin_until(lambda: sup.supervisor.fault_flags & F.FAULT_POSITION_STALE)
    answer = graph.call(h.arm, Trigger.Request())
    assert not answer.success and "stale" in answer.message
    # Data comes back after more than latch_after_s (0.1 s) without: latched. Still 0 Pa, not
    # armed, however many samples arrive, although the supervisor's heartbeat says armed.
    assert graph.spin_until(lambda: h.now_ns() - last_stamp > 2 * ctrl._latch.threshold_ns)
    for _ in range(10):
        state = graph.step()
        assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_NOT_ARMED
    assert ctrl._latch.latched and ctrl._latch.latched_faults == F.FAULT_POSITION_STALE
    assert sup.supervisor.armed
    assert "latched" in ctrl.diagnostics.status().message
    stale = F.FAULT_POSITION_STALE | F.FAULT_PRESSURE_STALE
    assert graph.spin_until(lambda: not sup.supervisor.controller_faults & stale)
    answer = graph.call(h.arm, Trigger.Request())
    assert answer.success and answer.message == "re-armed"
    assert graph.spin_until(lambda: not ctrl._latch.latched)
    assert not _running(graph).fault_flags & VENT


def test_without_require_rearm_the_law_resumes_when_data_is_back(graph):
    # No supervisor: the pre-supervisor behaviour stays available.
    ctrl = graph.add(SmcNode, controller="smc", require_rearm=False)
    h = graph.harness
    for pub in (h.pub_position, h.pub_pressure, h.pub_reference):
        assert graph.spin_until(lambda p=pub: p.get_subscription_count() >= 1)
    _running(graph)
    n_states = len(h.states)
    assert graph.spin_until(lambda: any(s.fault_flags & F.FAULT_POSITION_STALE
                                        for s in h.states[n_states:]))
    assert not ctrl._latch.latched
    assert not _running(graph).fault_flags & VENT


def test_soft_limit_lowers_the_command_and_holds_the_reference(graph):
    # (fallback: the first steps run the law before the harness publishes a d_hat)
    _, ctrl = _chain(graph, controller="smcbndo", on_stale_estimate="fallback")
    h = graph.harness
    hold = ctrl._soft_limit.hold_pressure_pa
    assert 200e3 < hold < 300e3  # nominal static pressure at 45 mm (eq. 5)
    _running(graph)
    # Below the limit, a reference below it: untouched.
    below = graph.step(x=0.040, xd=0.044, p=hold)
    assert not below.fault_flags & F.FAULT_SOFT_LIMIT and below.reference_m == 0.044
    # A reference above the limit: the law tracks the limit at rest instead.
    held = graph.step(x=0.040, xd=0.049, p=hold)
    assert held.fault_flags & F.FAULT_SOFT_LIMIT and held.reference_m == 0.045
    # Above the limit with a large load pulling down (d_hat = -100 N): the law asks for more than
    # the holding pressure, and is capped at it.
    pub = h.create_publisher(DisturbanceEstimate, topics.DISTURBANCE_ESTIMATE, qos.STREAM)
    assert graph.spin_until(lambda: pub.get_subscription_count() >= 1)
    for _ in range(10):  # (the velocity estimate settles after the jump from 40 mm)
        n = ctrl._mon_disturbance.count
        pub.publish(translate.disturbance_estimate_msg(-100.0, 0.0, 0.0, h.now_ns(), h.now_ns()))
        assert graph.spin_until(lambda n=n: ctrl._mon_disturbance.count > n)
        above = graph.step(x=0.046, xd=0.046, p=hold)
        assert above.disturbance_estimate_n == -100.0
        assert above.fault_flags & F.FAULT_SOFT_LIMIT and above.reference_m == 0.045
        assert above.pressure_pa <= hold
    assert above.pressure_unsaturated_pa > hold  # the law wanted more: the limit lowered it
    assert above.pressure_pa == pytest.approx(hold)
    assert ctrl.soft_limit_steps == 11


def test_losing_the_supervisor_vents_latches_and_needs_a_fresh_arming(graph):
    # Heartbeat every 50 ms, supervisor lost after 0.3 s without one; latch_after_s long so that
    # the harness's own gaps between Positions cannot latch: only the supervisor's loss does.
    sup, ctrl = _chain(graph, heartbeat_period_s=0.05, safety_timeout_s=0.3, latch_after_s=10.0)
    h = graph.harness
    _running(graph)
    # Alive for longer than the timeout (its heartbeats keep coming): the law keeps running.
    t_end = h.now_ns() + int(0.5e9)
    while h.now_ns() < t_end:
        assert not graph.step().fault_flags & F.FAULT_NOT_ARMED
    assert not ctrl._supervisor.lost and ctrl._supervisor.losses == 0
    graph.remove(sup)  # the supervisor dies
    assert graph.spin_until(lambda: ctrl._supervisor.lost)
    assert ctrl._latch.latched and ctrl._latch.latched_faults == F.FAULT_NOT_ARMED
    assert h.commands[-1].pressure_pa == 0.0 and h.states[-1].fault_flags & F.FAULT_NOT_ARMED
    for _ in range(5):  # whatever the inputs: 0 Pa, not armed
        state = graph.step(x=0.0, xd=0.03)
        assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_NOT_ARMED
    assert "supervisor lost" in ctrl.diagnostics.status().message
    assert ctrl._diag_values()["supervisor losses"] == "1"
    # A supervisor again (restarted, disarmed): heard, but still latched until it arms.
    sup2 = graph.add(SafetyNode, start_armed=False, heartbeat_period_s=0.05)
    assert graph.spin_until(lambda: not ctrl._supervisor.lost)
    for _ in range(3):
        state = graph.step()
        assert state.pressure_pa == 0.0 and state.fault_flags & F.FAULT_NOT_ARMED
    assert ctrl._latch.latched
    assert graph.spin_until(lambda: sup2.supervisor.controller_heard_ns is not None)
    graph.step()  # a fresh controller_state for the arm check
    assert graph.call(h.arm, Trigger.Request()).success
    assert graph.spin_until(lambda: not ctrl._latch.latched)
    assert not _running(graph).fault_flags & VENT
