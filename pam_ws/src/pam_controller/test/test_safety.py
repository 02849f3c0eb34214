"""The pure safety logic (pam_controller.safety): soft limit, re-arm latch, supervisor.

Known answers for each rule, and property tests over random event sequences: whatever happens, the
command composed as smc_node composes it never exceeds the limit, and it is 0 Pa while the e-stop
is engaged or the controller is latched.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pam_controller import safety, translate
from pam_controller.nominal import NominalModel
from pam_controller.safety import (
    FAULT_ESTOP,
    FAULT_NOT_ARMED,
    FAULT_POSITION_STALE,
    FAULT_PRESSURE_STALE,
    FAULT_SATURATED,
    FAULT_SOFT_LIMIT,
    RearmLatch,
    SoftLimit,
    Supervisor,
    SupervisorWatch,
)
from pam_model.model import equilibrium_position
from pam_msgs.msg import ControllerState, SafetyState

MS = 1_000_000  # ns


def test_fault_bits_are_the_message_constants():
    for name in ("POSITION_STALE", "PRESSURE_STALE", "ESTOP", "BAD_INPUT", "SOFT_LIMIT",
                 "SATURATED", "NOT_ARMED"):
        value = getattr(safety, f"FAULT_{name}")
        assert value == getattr(ControllerState, f"FAULT_{name}")
        assert value == getattr(SafetyState, f"FAULT_{name}")


# --- soft limit ---------------------------------------------------------------------------------

def test_soft_limit_known_answers():
    s = SoftLimit(0.045, 240e3)
    assert s.apply(449e3, 0.045) == (449e3, 0)  # at the limit: untouched
    assert s.apply(290e3, 0.0451) == (240e3, FAULT_SOFT_LIMIT)  # above: the holding pressure
    assert s.apply(50e3, 0.0475) == (50e3, FAULT_SOFT_LIMIT)  # never raises a lower command
    assert s.apply(-1.0, 0.07) == (-1.0, FAULT_SOFT_LIMIT)  # (safe_command clamps at 0)
    assert math.isnan(s.apply(math.nan, 0.046)[0])  # NaN passes on: safe_command vents it
    assert s.limits_reference(0.0451) and not s.limits_reference(0.045)


def test_soft_limit_cap_is_the_nominal_holding_pressure():
    nominal = NominalModel()
    from pam_model.model import equilibrium_pressure

    hold = float(equilibrium_pressure(0.045, nominal.model_coefficients, 1.0).pressure_pa)
    # The nominal model holds 45 mm at this pressure (eq. 5 both ways).
    assert float(equilibrium_position(hold, nominal.model_coefficients, 1.0)) == \
        pytest.approx(0.045, abs=1e-6)
    assert SoftLimit(0.045, hold).apply(300e3, 0.046)[0] == hold


@pytest.mark.parametrize("field, kwargs", [
    ("hold_pressure_pa", {"soft_limit_m": 0.04, "hold_pressure_pa": 0.0}),
    ("soft_limit_m", {"soft_limit_m": math.nan, "hold_pressure_pa": 1e5}),
])
def test_soft_limit_refuses_bad_settings_naming_the_field(field, kwargs):
    with pytest.raises(ValueError, match=field):
        SoftLimit(**kwargs)


def test_soft_limit_property_never_raises_and_caps_above_the_limit():
    rng = np.random.default_rng(1)
    s = SoftLimit(0.045, 240e3)
    for _ in range(2000):
        p = float(rng.uniform(-1e5, 1e6))
        x = float(rng.uniform(-0.01, 0.08))
        out, flag = s.apply(p, x)
        assert out <= p
        assert (flag == FAULT_SOFT_LIMIT) == (x > 0.045)
        assert out == (min(p, 240e3) if x > 0.045 else p)


# --- latch --------------------------------------------------------------------------------------

def test_missing_data_while_running_latches_until_a_fresh_arming():
    latch = RearmLatch(stale_ns=24 * MS)  # no grace: any stale gap latches
    latch.safety_state(False, True, 1 * MS)
    assert not latch.observe(500 * MS, 0, 2 * MS)  # not running yet: start-up
    latch.law_ran()
    assert not latch.observe(8 * MS, 3 * MS, 10 * MS)  # healthy
    assert not latch.observe(24 * MS, 24 * MS, 11 * MS)  # at the limit: not beyond
    assert latch.observe(25 * MS, 0, 40 * MS)
    assert latch.latched and latch.latched_faults == FAULT_POSITION_STALE
    assert latch.latched_ns == 40 * MS
    assert not latch.observe(8 * MS, 0, 48 * MS) and latch.latched  # data back: still latched
    # The heartbeat of the arming before the latch (stamped when it began) does not clear it.
    assert not latch.safety_state(False, True, 1 * MS)
    assert not latch.safety_state(False, True, 40 * MS)  # not *after* the latch
    assert not latch.safety_state(True, False, 50 * MS)  # e-stop
    assert not latch.safety_state(False, False, 51 * MS)  # released, not armed
    assert latch.latched
    assert latch.safety_state(False, True, 52 * MS)  # armed after the latch
    assert not latch.latched and latch.latches == 1
    assert not latch.observe(500 * MS, 0, 60 * MS)  # re-armed, not running until the law runs


def test_grace_time_recovers_short_gaps_and_latches_long_ones():
    latch = RearmLatch(stale_ns=24 * MS, latch_after_ns=100 * MS)
    assert latch.threshold_ns == 100 * MS
    latch.law_ran()
    assert not latch.observe(60 * MS, 5 * MS, 1 * MS)  # a 60 ms gap: vented, recovered
    assert latch.recoveries == 1 and not latch.latched
    assert latch.observe(8 * MS, 101 * MS, 2 * MS)  # the pressure sample is 101 ms old
    assert latch.latched_faults == FAULT_PRESSURE_STALE
    latch.safety_state(False, True, 3 * MS)
    latch.law_ran()
    assert latch.observe(150 * MS, 150 * MS, 4 * MS)
    assert latch.latched_faults == FAULT_POSITION_STALE | FAULT_PRESSURE_STALE


def test_latch_refuses_negative_times():
    with pytest.raises(ValueError, match="latch_after_ns"):
        RearmLatch(latch_after_ns=-1)


def test_a_disarm_ends_the_run_and_without_require_rearm_nothing_latches():
    latch = RearmLatch(stale_ns=24 * MS)
    latch.law_ran()
    latch.safety_state(True, False, 3 * MS)  # e-stop: the run ends
    assert not latch.running and not latch.observe(1000 * MS, 0, 4 * MS)
    latch = RearmLatch(require_rearm=False, stale_ns=24 * MS)
    latch.law_ran()
    assert not latch.observe(1000 * MS, 1000 * MS, 1 * MS) and not latch.latched


# --- supervisor heartbeat ------------------------------------------------------------------------

def test_supervisor_watch_is_lost_after_the_timeout_once_heard_and_back_on_a_state():
    watch = SupervisorWatch(timeout_ns=3500 * MS)
    assert not watch.check(10_000 * MS)  # never heard (no supervisor in the graph): not watched
    assert not watch.heard(1000 * MS)
    assert not watch.check(4499 * MS)  # 3.499 s of silence: not yet
    assert watch.check(4500 * MS) and watch.lost and watch.losses == 1
    assert not watch.check(9000 * MS) and watch.lost  # reported once, stays lost
    assert watch.heard(9500 * MS) and not watch.lost  # a state again: back
    assert not watch.heard(10_500 * MS)  # the next heartbeat is just a heartbeat
    assert not watch.check(13_999 * MS) and watch.check(14_000 * MS) and watch.losses == 2


def test_supervisor_watch_refuses_a_zero_timeout():
    with pytest.raises(ValueError, match="timeout_ns"):
        SupervisorWatch(0)


def test_supervisor_loss_latches_whether_running_or_not_until_a_fresh_arming():
    latch = RearmLatch(stale_ns=24 * MS)
    latch.safety_state(False, True, 1 * MS)
    latch.law_ran()
    latch.latch(FAULT_NOT_ARMED, 5000 * MS)
    assert latch.latched and latch.latched_faults == FAULT_NOT_ARMED and not latch.running
    latch.latch(FAULT_POSITION_STALE, 5001 * MS)  # latched already: the first cause is kept
    assert latch.latched_faults == FAULT_NOT_ARMED and latch.latches == 1
    # The dead supervisor's last heartbeat (its arming before the loss) does not clear it; a
    # restarted one, disarmed at start, neither; its arming after the loss does.
    assert not latch.safety_state(False, True, 1 * MS)
    assert not latch.safety_state(False, False, 6000 * MS)
    assert latch.safety_state(False, True, 6001 * MS) and not latch.latched
    idle = RearmLatch(stale_ns=24 * MS)  # not running (disarmed, no reference): latches too
    idle.latch(FAULT_NOT_ARMED, 1 * MS)
    assert idle.latched
    free = RearmLatch(require_rearm=False)  # the old automatic behaviour: no latch
    free.latch(FAULT_NOT_ARMED, 1 * MS)
    assert not free.latched


# --- supervisor ---------------------------------------------------------------------------------

def _sup(start_armed: bool = True) -> Supervisor:
    return Supervisor(start_armed, 0, controller_timeout_ns=500 * MS, min_interval_ns=100 * MS)


def test_release_does_not_arm_and_arm_is_refused_under_estop():
    s = _sup()
    s.controller_state(0, 0)
    assert s.set_estop(True, "test", 1 * MS).success
    assert s.estop_engaged and not s.armed and s.stamp_ns == 1 * MS
    assert s.fault_flags & FAULT_ESTOP and s.fault_flags & FAULT_NOT_ARMED
    answer = s.arm(2 * MS)
    assert not answer.success and "e-stop" in answer.message
    assert s.set_estop(False, "done", 3 * MS).success
    assert not s.estop_engaged and not s.armed  # released, still not armed
    assert s.arm(4 * MS).success and s.armed and s.stamp_ns == 4 * MS


def test_arm_refused_while_the_controller_reports_stale_inputs_or_is_silent():
    s = _sup(start_armed=False)
    assert "never" in s.arm(0).message
    s.controller_state(FAULT_POSITION_STALE | FAULT_NOT_ARMED, 10 * MS)
    answer = s.arm(11 * MS)
    assert not answer.success and "position stale" in answer.message
    s.controller_state(FAULT_NOT_ARMED, 20 * MS)  # data back, controller latched
    assert not s.arm(600 * MS).success  # 580 ms without a controller_state
    assert s.arm(30 * MS).success


def test_stamp_is_the_start_of_the_state_and_rearming_renews_it():
    s = _sup()
    assert s.stamp_ns == 0
    s.controller_state(FAULT_NOT_ARMED | FAULT_POSITION_STALE, 5 * MS)  # flags alone: same stamp
    assert s.stamp_ns == 0 and s.fault_flags == FAULT_NOT_ARMED | FAULT_POSITION_STALE
    s.controller_state(FAULT_NOT_ARMED, 6 * MS)
    answer = s.arm(7 * MS)
    assert answer.success and answer.message == "re-armed" and s.stamp_ns == 7 * MS
    assert s.arm(7 * MS).success and s.stamp_ns == 7 * MS + 1  # strictly increasing


def test_controller_fault_changes_are_rate_limited():
    s = _sup()
    s.published(0)
    s.controller_state(FAULT_SOFT_LIMIT, 10 * MS)
    assert s.fault_flags & FAULT_SOFT_LIMIT and not s.due(10 * MS)
    assert s.due(100 * MS)
    s.published(100 * MS)
    assert not s.due(300 * MS)
    s.controller_state(FAULT_SOFT_LIMIT | FAULT_SATURATED, 310 * MS)  # saturation: not a fault
    assert not s.due(500 * MS)
    assert s.set_estop(True, "", 501 * MS).success and s.due(501 * MS)  # a change: at once


# --- property: the composed command ---------------------------------------------------------------

def test_random_event_sequences_never_exceed_the_limit_nor_pressurise_when_forbidden():
    """smc_node's composition (RearmLatch + SoftLimit + translate.safe_command) fed by a
    Supervisor, over random sequences of e-stops, arms, data gaps, NaN and huge law outputs."""
    rng = np.random.default_rng(6)
    max_pa = 300e3
    soft = SoftLimit(0.045, 240e3)
    for _ in range(200):
        sup = _sup(start_armed=bool(rng.integers(2)))
        latch = RearmLatch(stale_ns=24 * MS, latch_after_ns=int(rng.choice([0, 100 * MS])))
        t = 0
        for _ in range(60):
            event = rng.integers(8)
            gap = int(rng.choice([8, 8, 8, 30, 120, 1000])) * MS  # between Position stamps
            t += gap
            if event == 0:
                sup.set_estop(bool(rng.integers(2)), "random", t)
            elif event == 1:
                sup.arm(t)
            # safety/state reaches the controller (stamped with the state's start).
            latch.safety_state(sup.estop_engaged, sup.armed, sup.stamp_ns)
            pressure_age = int(rng.choice([0, 4, 30, 150])) * MS
            was_running = latch.running
            latch.observe(gap, pressure_age, t)
            law = float(rng.choice([np.nan, np.inf, -1e6, 1e9, rng.uniform(-1e5, 5e5)]))
            x = float(rng.uniform(0.0, 0.06))
            cond = translate.SafetyConditions(
                estop=sup.estop_engaged, not_armed=latch.latched or not sup.armed,
                pressure_stale=pressure_age > 24 * MS)
            if cond.estop or cond.not_armed or cond.pressure_stale:
                command, flags = translate.safe_command(0.0, max_pa, cond)
            else:
                capped, soft_flag = soft.apply(law, x)
                command, flags = translate.safe_command(capped, max_pa, cond)
                flags |= soft_flag
                latch.law_ran()
            sup.controller_state(flags, t)
            assert 0.0 <= command <= max_pa
            if sup.estop_engaged or latch.latched or not sup.armed:
                assert command == 0.0
            if x > 0.045:
                assert command <= 240e3
            if latch.latched:  # only an arming after the latch can clear it
                assert sup.stamp_ns <= latch.latched_ns or not sup.armed
            if was_running and max(gap, pressure_age) > latch.threshold_ns:
                assert command == 0.0  # data missing too long while running: no resuming
            assert not (sup.armed and sup.estop_engaged)
