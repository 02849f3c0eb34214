"""The graph with the other core fully loaded (issue 6, item 8), checked from its bag.

A busy-loop process at normal priority runs from before ``scripts/run.sh`` starts the graph to its
end, as ``scripts/bench_graph.py --stress 1`` does. What must hold whatever the machine does:

* no command outside [0, the controller's clamp], no muscle pressure above the EPV's clamp;
* every command flagged stale, unarmed or e-stopped is exactly 0 Pa (a fault ends in venting);
* nothing lost between the nodes and the bag, and every node exits 0;
* the chain is not starved: at least 90 % of the scenario's 125 Hz commands are in the bag (the
  host holding this VM's CPUs, 5-200 ms at a time, costs ~1-2 % of a 10 s run);
* with the chain at real-time priority, the control period's p99 within 8 +- 2 ms.

The largest gap (<= 24 ms) is not asserted here: on this VM the host's holds exceed it in
most loaded minutes (docs/BENCHMARKS.md, "fourth session", where scripts/sched_trace.py
shows each such gap to be a held virtual CPU); it is printed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from pam_controller.tools import run_graph
from pam_model.bag_io import read_topics
from pam_msgs.msg import ControllerState as F

REPO_ROOT = Path(__file__).resolve().parents[1]
RUN_SH = REPO_ROOT / "scripts" / "run.sh"
EPV_YAML = REPO_ROOT / "pam_ws" / "src" / "pam_hw_sim" / "config" / "epv_node.yaml"
RUN_TIMEOUT_S = 240  # a guard against a hang, not a timing assertion
DURATION_S = 10.0
RATE_HZ = 125.0
_PLAN = run_graph.plan("sine", "smcbndo", "C1")
COMMAND_LIMIT_PA = float(_PLAN["overrides"]["controller"]["max_pressure_pa"])
_EPV = {**yaml.safe_load(EPV_YAML.read_text())["/**"]["ros__parameters"],
        **_PLAN["overrides"]["epv"]}
EPV_LIMIT_PA = min(float(_EPV["max_pressure_pa"]), float(_EPV["supply_pressure_pa"]))
VENTING_FLAGS = (F.FAULT_POSITION_STALE | F.FAULT_PRESSURE_STALE | F.FAULT_NOT_ARMED
                 | F.FAULT_ESTOP)


def run_env() -> dict[str, str]:
    """As tests/test_graph_integration.py: run.sh claims a private ROS domain of its own."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.fixture(scope="module")
def loaded_run(tmp_path_factory):
    """(run.sh's JSON report, its bag) of a run beside a busy process."""
    bag = tmp_path_factory.mktemp("load") / "bag"
    stress = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        result = subprocess.run(
            [str(RUN_SH), "--duration", str(DURATION_S), "--seed", "3", "--bag", str(bag),
             "--json"], env=run_env(), capture_output=True, text=True, timeout=RUN_TIMEOUT_S,
            check=False)
    finally:
        stress.kill()
        stress.wait()
    assert result.returncode == 0, f"run.sh failed ({result.returncode}):\n{result.stderr[-4000:]}"
    report = json.loads(result.stdout)
    chain = report["actuators"]["thumb"]
    timing = chain["timing"]["period"]
    print(f"\n[load] period p50/p99 {timing['p50_ms']:.2f}/{timing['p99_ms']:.2f} ms, largest gap "
          f"{timing['largest_gap_ms']:.1f} ms, {chain['commands']} commands, real-time priority "
          f"{report['run']['rt_priority']}, bag {bag}")
    return report, bag


def controller_states(bag: Path) -> dict[str, np.ndarray]:
    fields = ["header.stamp", "pressure_pa", "fault_flags"]
    return read_topics(bag, ["/thumb/controller_state"], fields)["/thumb/controller_state"]


def test_no_command_or_muscle_pressure_outside_the_limits(loaded_run) -> None:
    _, bag = loaded_run
    states = controller_states(bag)
    command = states["pressure_pa"]
    assert command.size > 1000 and np.isfinite(command).all()
    assert command.min() >= 0.0 and command.max() <= COMMAND_LIMIT_PA
    muscle = read_topics(bag, ["/thumb/sim/muscle_pressure"],
                         ["fluid_pressure"])["/thumb/sim/muscle_pressure"]["fluid_pressure"]
    assert muscle.size > 1000 and muscle.max() <= EPV_LIMIT_PA


def test_every_stale_or_unarmed_command_vents(loaded_run) -> None:
    _, bag = loaded_run
    states = controller_states(bag)
    venting = (states["fault_flags"].astype(np.int64) & VENTING_FLAGS) != 0
    assert venting.any(), "no vent at all: the graph did not start unarmed"  # before arming
    np.testing.assert_array_equal(states["pressure_pa"][venting], 0.0)


def test_nothing_lost_and_every_node_exits_0(loaded_run) -> None:
    report, _ = loaded_run
    assert report["messages_lost"] == 0, report["messages"]
    codes = {n["name"]: n["exit_code"] for n in report["run"]["nodes"]}
    assert codes and all(code == 0 for code in codes.values()), codes


def test_the_chain_is_not_starved(loaded_run) -> None:
    report, _ = loaded_run
    commands = report["actuators"]["thumb"]["commands"]
    assert commands >= 0.9 * RATE_HZ * DURATION_S, commands


def test_the_control_period_holds_at_real_time_priority(loaded_run) -> None:
    report, _ = loaded_run
    if report["run"]["rt_priority"] is None:
        pytest.skip("SCHED_FIFO not permitted here: the chain ran at normal priority")
    p99 = report["actuators"]["thumb"]["timing"]["period"]["p99_ms"]
    assert 6.0 <= p99 <= 10.0, p99
