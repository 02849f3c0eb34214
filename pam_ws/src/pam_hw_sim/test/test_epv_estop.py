"""epv_node honours the e-stop of ``safety/state`` on its own (callbacks called directly, no
spinning): it vents at once, ignores pressure commands while the e-stop is engaged, and follows
them again after the release."""

from __future__ import annotations

import time

import pytest
from rclpy.parameter import Parameter

from pam_hw_sim import translate as tr
from pam_hw_sim.epv_node import EpvNode
from pam_msgs.msg import SafetyState


def _epv(context, namespace) -> EpvNode:
    # No lag and (almost) no slew limit: the pressure follows the command at once.
    return EpvNode(context=context, namespace=namespace, parameter_overrides=[
        Parameter("time_constant_s", value=0.0), Parameter("slew_rate_pa_per_s", value=1.0e10)])


def _pressure(node: EpvNode) -> float:
    node._tick()
    return float(node.valve.pressure_pa[0])


def test_estop_vents_at_once_and_ignores_commands_until_released(context, namespace):
    node = _epv(context, namespace)
    node._on_command(tr.pressure_command_msg(2.0e5, 0))
    assert _pressure(node) == pytest.approx(2.0e5)
    node._on_safety(SafetyState(estop_engaged=True, armed=False, reason="test"))
    # Vented from the e-stop on, without waiting for a command or the command timeout.
    assert node.estop_engaged and node._command_pa == 0.0 and not node._queue
    time.sleep(0.002)
    assert _pressure(node) == 0.0
    # A buggy controller keeps commanding: ignored, counted; the muscle stays vented.
    for _ in range(5):
        node._on_command(tr.pressure_command_msg(3.0e5, 0))
        assert _pressure(node) == 0.0
    assert node.estop_ignored == 5 and node._cmd_mon.count == 1
    assert node._diag_values()["e-stop engaged"] == "True"
    # A repeated state (the supervisor's heartbeat) changes nothing.
    node._on_safety(SafetyState(estop_engaged=True, armed=False, reason="heartbeat"))
    assert node.estop_engaged and node._command_pa == 0.0
    node._on_safety(SafetyState(estop_engaged=False, armed=False, reason="released"))
    node._on_command(tr.pressure_command_msg(1.0e5, 0))
    assert not node.estop_engaged and _pressure(node) == pytest.approx(1.0e5)
    node.destroy_node()


def test_estop_drops_delayed_commands_already_queued(context, namespace):
    node = EpvNode(context=context, namespace=namespace,
                   parameter_overrides=[Parameter("delay_s", value=0.05)])
    node._on_command(tr.pressure_command_msg(2.5e5, 0))
    assert node._queue  # due 50 ms later
    node._on_safety(SafetyState(estop_engaged=True))
    assert not node._queue and node._command_pa == 0.0
    time.sleep(0.06)
    node._tick()
    assert node._command_pa == 0.0
    node.destroy_node()


def test_supervisor_loss_vents_and_ignores_commands_until_a_safety_state_arrives(context,
                                                                                 namespace):
    node = EpvNode(context=context, namespace=namespace, parameter_overrides=[
        Parameter("time_constant_s", value=0.0), Parameter("slew_rate_pa_per_s", value=1.0e10),
        Parameter("safety_timeout_s", value=0.05)])
    # No supervisor heard yet: not watched, the timer has nothing to say.
    node._on_command(tr.pressure_command_msg(2.0e5, 0))
    time.sleep(0.06)
    node._on_safety_timeout()
    assert not node.supervisor_lost and _pressure(node) == pytest.approx(2.0e5)
    node._on_safety(SafetyState(estop_engaged=False, armed=True, reason="armed"))
    node._on_command(tr.pressure_command_msg(2.0e5, 0))
    node._on_safety_timeout()  # within the timeout: nothing
    assert not node.supervisor_lost
    time.sleep(0.06)
    node._on_safety_timeout()  # 60 ms without safety/state (timeout 50 ms): lost
    assert node.supervisor_lost and node.supervisor_losses == 1
    assert node._command_pa == 0.0 and not node._queue
    time.sleep(0.002)
    assert _pressure(node) == 0.0
    for _ in range(3):  # the controller (or anyone) keeps commanding: ignored, counted
        node._on_command(tr.pressure_command_msg(3.0e5, 0))
        assert _pressure(node) == 0.0
    assert node.lost_ignored == 3 and node._diag_values()["supervisor lost"] == "True"
    # A SafetyState again (a restarted supervisor): commands followed again.
    node._on_safety(SafetyState(estop_engaged=False, armed=False, reason="restarted"))
    node._on_command(tr.pressure_command_msg(1.0e5, 0))
    assert not node.supervisor_lost and _pressure(node) == pytest.approx(1.0e5)
    node.destroy_node()
