"""Fault plans (pam_controller/fault_plan.py): parsing, validation, segment ids; pure."""

from __future__ import annotations

import pytest

from pam_controller.fault_plan import PlanError, load_plan, parse_plan

#: As the params files of pam_hw_sim give them (the defaults give the types).
SETTABLE = {"lvdt": {"fault_stuck": False, "fault_dropout_probability": 0.0},
            "epv": {"fault_slow_factor": 1.0}}


def parse(actions, duration_s=None, rearm=True, actuators=("thumb", "fingers")):
    return parse_plan({"actions": actions}, "plan.yaml", SETTABLE, list(actuators), duration_s,
                      rearm_available=rearm)


def test_actions_come_in_time_order_with_their_segment_ids():
    plan = parse([{"t_s": 3, "kill": "controller"},
                  {"t_s": 1.0, "node": "lvdt", "set": {"fault_dropout_probability": 1}},
                  {"t_s": 1.0, "estop": True, "reason": "test"},
                  {"t_s": 2.0, "node": "lvdt", "set": {"fault_stuck": False}},
                  {"t_s": 2.5, "rearm": True, "actuators": ["fingers"]}])
    assert [a.t_s for a in plan] == [1.0, 1.0, 2.0, 2.5, 3.0]
    assert [a.segment_id() for a in plan] == [
        "fault:lvdt:fault_dropout_probability=1.0",  # an int becomes the float the node wants
        "fault:estop:engage=true", "fault:lvdt:fault_stuck=false", "fault:rearm",
        "fault:kill:controller"]
    assert plan[3].applies_to("fingers") and not plan[3].applies_to("thumb")
    assert plan[0].applies_to("thumb")


@pytest.mark.parametrize(("entry", "words"), [
    ({"t_s": -1, "kill": "epv"}, ["actions[0]", "t_s", ">= 0"]),
    ({"t_s": True, "kill": "epv"}, ["t_s"]),
    ({"t_s": 1, "kill": "valve"}, ["kill", "valve", "controller"]),
    ({"t_s": 1, "node": "plant", "set": {"fault_stuck": True}}, ["plant", "valid: epv, lvdt"]),
    ({"t_s": 1, "node": "lvdt", "set": {"noise_std_m": 1.0}}, ["noise_std_m", "fault_stuck"]),
    ({"t_s": 1, "node": "lvdt", "set": {"fault_stuck": 1}}, ["fault_stuck", "true or false"]),
    ({"t_s": 1, "node": "epv", "set": {"fault_slow_factor": True}}, ["a number"]),
    ({"t_s": 1, "node": "epv", "set": {"fault_slow_factor": float("nan")}}, ["finite"]),
    ({"t_s": 1, "estop": "yes"}, ["estop", "true (engage)"]),
    ({"t_s": 1, "estop": True, "kill": "epv"}, ["exactly one", "estop, kill"]),
    ({"t_s": 1}, ["exactly one", "none"]),
    ({"t_s": 1, "kill": "epv", "when": 2}, ["unknown key", "when"]),
    ({"t_s": 1, "kill": "epv", "actuators": ["index"]}, ["index", "valid: thumb, fingers"]),
    ({"t_s": 1, "kill": "recorder", "actuators": ["thumb"]}, ["one for the whole run"]),
    ("kill epv", ["actions[0]", "mapping"]),
])
def test_a_bad_entry_is_refused_naming_it(entry, words):
    with pytest.raises(PlanError) as info:
        parse([entry])
    for word in ["plan.yaml", *words]:
        assert word in str(info.value), str(info.value)


def test_rearm_needs_an_arm_service_and_actions_must_fit_the_run():
    with pytest.raises(PlanError, match="no arm service"):
        parse([{"t_s": 1, "rearm": True}], rearm=False)
    with pytest.raises(PlanError, match=r"actions\[1\].*--duration 5"):
        parse([{"t_s": 1, "kill": "epv"}, {"t_s": 5.0, "kill": "lvdt"}], duration_s=5)
    with pytest.raises(PlanError, match=r"actions\[1\].*killed already by actions\[0\]"):
        parse([{"t_s": 1, "kill": "epv", "actuators": ["thumb"]}, {"t_s": 2, "kill": "epv"}])
    assert len(parse([{"t_s": 1, "kill": "epv", "actuators": ["thumb"]},
                      {"t_s": 2, "kill": "epv", "actuators": ["fingers"]}])) == 2


def test_no_estop_or_rearm_in_a_chain_once_its_supervisor_is_killed():
    with pytest.raises(PlanError, match=r"actions\[1\].*supervisor of fingers.*actions\[0\]"):
        parse([{"t_s": 1, "kill": "safety", "actuators": ["fingers"]}, {"t_s": 2, "rearm": True}])
    with pytest.raises(PlanError, match=r"actions\[1\].*estop.*supervisor of thumb"):
        parse([{"t_s": 1, "kill": "safety"}, {"t_s": 1, "estop": True}])  # same time, after
    plan = parse([{"t_s": 1, "rearm": True}, {"t_s": 1, "kill": "safety", "actuators": ["fingers"]},
                  {"t_s": 2, "rearm": True, "actuators": ["thumb"]}])
    assert [a.segment_id() for a in plan] == ["fault:rearm", "fault:kill:safety", "fault:rearm"]


@pytest.mark.parametrize("data", [None, [], {"actions": []}, {"actions": [{}], "extra": 1},
                                  {"faults": [{"t_s": 1, "kill": "epv"}]}])
def test_a_plan_is_one_non_empty_actions_list(data):
    with pytest.raises(PlanError, match="plan.yaml"):
        parse_plan(data, "plan.yaml", SETTABLE, ["thumb"])


def test_load_plan_names_the_file(tmp_path):
    with pytest.raises(PlanError, match="cannot read"):
        load_plan(tmp_path / "missing.yaml", SETTABLE, ["thumb"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("actions: [ {t_s: 1\n", encoding="utf-8")
    with pytest.raises(PlanError, match="bad.yaml: not valid YAML"):
        load_plan(bad, SETTABLE, ["thumb"])
