"""Fault-reaction measurements (tools/fault_report.py) and the injector's pure helpers, on
synthetic data with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pam_controller.fault_plan import Action
from pam_controller.tools import fault_plan as tool
from pam_controller.tools import fault_report as fr


def chain(**over) -> fr.ChainData:
    t = np.arange(0.0, 1.0, 0.008) + 100.0
    base = dict(namespace="/thumb", marker_s=np.array([100.5]), marker_id=["fault:rearm"],
                command_s=t, command_pa=np.where(t < 100.523, 2.0e5, 0.0), state_s=t,
                flags=np.where(t < 100.523, 0, 1 | 64), muscle_s=t,
                muscle_pa=np.where(t < 100.6, 2.0e5, 2.0e5 * np.exp(-(t - 100.6) / 0.04)),
                true_s=t, true_x_m=np.full(t.size, 0.011), true_p_pa=np.full(t.size, 2.0e5),
                xd_m=np.full(t.size, 0.010), position_s=t, position_m=np.full(t.size, 0.011),
                pressure_s=t, pressure_pa=np.full(t.size, 2.1e5))
    base.update(over)
    return fr.ChainData(**base)


def test_vent_delay_fall_and_running_windows():
    c = chain()
    a = c.marker("fault:rearm")
    assert fr.first_vent_delay(c, a) == pytest.approx(0.028, abs=1e-6)  # first sample >= 100.523
    assert fr.max_command(c, a, a + 0.01) == 2.0e5 and fr.max_command(c, a + 0.03, 101) == 0.0
    assert fr.flags_in(c, a, 101.0) == 1 | 64 and fr.flag_names(65) == "position_stale,not_armed"
    # Half of 200 kPa: 40 ms * ln 2 after the fall starts at 100.6, on the 8 ms sample grid.
    assert 0.1 + 0.04 * math.log(2) <= fr.fall_delay(c, a) < 0.1 + 0.04 * math.log(2) + 0.008
    assert fr.running(c, np.array([99.0, 100.5, 100.6])).tolist() == [False, True, False]
    rms, worst = fr.tracking_error(c, 100.0, 101.0)
    assert rms == pytest.approx(0.001) and worst == pytest.approx(0.001)
    assert fr.tracking_error(c, 100.0, 101.0, running_only=True)[0] == pytest.approx(0.001)
    assert fr.sensor_error(c, 100.0, 101.0, "pressure") == pytest.approx(1.0e4)
    with pytest.raises(KeyError, match="fault:rearm"):
        c.marker("fault:kill:epv")
    assert c.next_marker_after(a) == c.end_s


def test_valve_fall_time_is_the_models_lag_or_slew():
    # Pure first-order lag: tau ln 2.
    assert fr.valve_fall_time(1.0e5, 0.5, 0.04, 1.0e12) == pytest.approx(0.04 * math.log(2),
                                                                         abs=2e-4)
    # 500 kPa at 2 MPa/s with tau 40 ms: slew-limited while P / tau > slew, i.e. down to 80 kPa,
    # so the half (250 kPa) comes after (5e5 - 2.5e5) / 2e6 = 0.125 s.
    assert fr.valve_fall_time(5.0e5, 0.5, 0.04, 2.0e6) == pytest.approx(0.125, abs=2e-4)


def test_injector_helpers():
    text = json.dumps({"nodes": [{"name": "/thumb/epv", "pid": 12}, {"name": "/recorder",
                                                                    "pid": "7"}]})
    assert tool.pids_from_run_json(text) == {"/thumb/epv": 12, "/recorder": 7}
    only = Action(t_s=1.0, kind="kill", node="epv", actuators=("fingers",))
    assert tool.targets(only, ["/thumb", "/fingers"]) == ["/fingers"]
    assert tool.targets(Action(t_s=1.0, kind="rearm"), ["/thumb", "/fingers"]) == [
        "/thumb", "/fingers"]


def test_check_exits_2_naming_the_entry(tmp_path, capsys):
    plan = tmp_path / "p.yaml"
    plan.write_text("actions:\n  - {t_s: 1.0, node: lvdt, set: {fault_stuck: 1}}\n")
    assert tool.main(["check", str(plan)]) == 2
    err = capsys.readouterr().err
    assert "p.yaml" in err and "actions[0]" in err and "fault_stuck" in err
    plan.write_text("actions:\n  - {t_s: 1.0, node: lvdt, set: {fault_stuck: true}}\n")
    assert tool.main(["check", str(plan), "--duration", "5"]) == 0
