"""The node graph end to end: ``scripts/run.sh`` starts the real node processes, records a bag,
stops them with SIGINT and reports; these tests check the result from the bag and the processes.

Each ``scripts/run.sh`` runs without ROS_DOMAIN_ID in its environment, so that it claims a private
domain of its own (215..232, lock-protected) with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: runs of
these tests in parallel, or the developer's own nodes, cannot hear each other. Three short runs are
shared by the tests of this file (about 60-70 s in all on 2 cores). Nothing asserts on timing: rates
are counted from the message stamps over the scenario (the timers keep their average rate under
load), the tracking bounds are physical.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from pam_controller.sim import metrics
from pam_controller.tools import run_graph, run_report
from pam_model.bag_io import BagError, bag_summary, read_topics
from pam_msgs.msg import ControllerState

REPO_ROOT = Path(__file__).resolve().parents[1]
RUN_SH = REPO_ROOT / "scripts" / "run.sh"
INSTALL = REPO_ROOT / "pam_ws" / "install"
#: Generous wall-clock limit of one run.sh (start-up takes seconds on 2 loaded cores); not a
#: timing assertion, only a guard against a hang.
RUN_TIMEOUT_S = 240

def epv_rate_hz() -> float:
    """The EPV's publish rate [Hz] from its installed params file (the node's own choice)."""
    config = INSTALL / "pam_hw_sim" / "share" / "pam_hw_sim" / "config" / "epv_node.yaml"
    return float(yaml.safe_load(config.read_text())["/**"]["ros__parameters"]["rate_hz"])


#: Nominal rate [Hz] of each topic of one chain (pam_graph.topics; the EPV's from its params file).
CHAIN_RATES_HZ = {
    "position": 125.0, "pressure": 125.0, "reference": 125.0, "controller_state": 125.0,
    "pressure_command": 125.0, "disturbance_estimate": 125.0, "sim/plant_state": 125.0,
    "sim/muscle_pressure": epv_rate_hz(),
}
RATE_TOLERANCE = 0.10


def run_env() -> dict[str, str]:
    """The environment of a run.sh under test: no ROS_DOMAIN_ID (run.sh claims a private one),
    discovery on this machine only."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["MPLBACKEND"] = "Agg"
    # The field checks that scripts/test.sh turns on cost CPU in every node (node tests have them).
    env.pop("ROS_PYTHON_CHECK_FIELDS", None)
    return env


def run(args: list[str], timeout: float = RUN_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([str(RUN_SH), *args], env=run_env(), capture_output=True, text=True,
                          timeout=timeout, check=False)


def processes_of_run(run_id: str) -> list[int]:
    """Pids of live processes started by the run ``run_id`` (PAM_RUN_ID in their environment)."""
    pids = []
    marker = f"PAM_RUN_ID={run_id}".encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in environ.split(b"\0") and state != "Z":
            pids.append(int(entry.name))
    return pids


def pgrep_install() -> set[int]:
    """Pids whose command line names the workspace's install path (any run, any test)."""
    out = subprocess.run(["pgrep", "-f", str(INSTALL)], capture_output=True, text=True,
                         check=False).stdout
    return {int(p) for p in out.split()}


def assert_nothing_left(run_info: dict) -> None:
    """Every node process of the run is gone (by pid, by environment marker and by pgrep)."""
    deadline = time.monotonic() + 5.0  # an exited child may take a moment to be reaped by init
    while True:
        alive = [n for n in run_info["nodes"] if Path(f"/proc/{n['pid']}").exists()
                 and Path(f"/proc/{n['pid']}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
        left = processes_of_run(run_info["run_id"])
        if not alive and not left:
            break
        assert time.monotonic() < deadline, f"processes left behind: {alive} {left}"
        time.sleep(0.2)
    ours = {n["pid"] for n in run_info["nodes"]}
    assert not (ours & pgrep_install()), "a node of this run still matches pgrep -f install/"


def scenario_window(report: dict, chain: str) -> tuple[float, float]:
    a = report["actuators"][chain]
    return a["scenario_start_s"], a["scenario_start_s"] + a["duration_s"]


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """The default graph (SMCBNDO, eq. 45 sine on C1, actuator thumb) for 6 s, with --json."""
    bag = tmp_path_factory.mktemp("default") / "bag"
    result = run(["--duration", "6", "--bag", str(bag), "--json"])
    assert result.returncode == 0, f"run.sh failed ({result.returncode}):\n{result.stderr[-4000:]}"
    report = json.loads(result.stdout)
    return result, report, bag


#: The two-chain run's PID without the inner pressure loop: these tests are about the graph closing
#: two loops side by side, and the shipped loop gain (7.5) has no margin for the graph's extra loop
#: delay (test_default_smcbndo_tracks_the_sine is about the shipped tuning).
ROBUST_PID = ["--param", "controller:pid.pressure_loop_gain:=0.0"]


@pytest.fixture(scope="module")
def two_chains(tmp_path_factory):
    """Two independent chains (thumb, fingers) under PID for 5 s, noise seeds fixed."""
    bag = tmp_path_factory.mktemp("two") / "bag"
    result = run(["--actuators", "thumb,fingers", "--controller", "pid", "--duration", "5",
                  "--seed", "7", *ROBUST_PID, "--bag", str(bag), "--json"])
    assert result.returncode == 0, f"run.sh failed ({result.returncode}):\n{result.stderr[-4000:]}"
    return result, json.loads(result.stdout), bag


# --- pure helpers of run.sh and run_report ----------------------------------------------------

def test_ros_value_keeps_floats_floats():
    assert run_graph.ros_value(10.0) == "10.0"  # "10" would be an integer parameter
    assert run_graph.ros_value(1e-5) == "1.0e-05"
    assert run_graph.ros_value(2.5e6) == "2500000.0"
    assert run_graph.ros_value(True) == "true" and run_graph.ros_value(3) == "3"
    assert run_graph.ros_value("C1") == "C1"


def test_plan_passes_the_simulator_tuning_to_the_nodes():
    plan = run_graph.plan("step", "smcbndo", "C2")
    assert plan["amplitude_m"] == pytest.approx(0.005)  # section 6.1's C2 step, as simulate
    ctrl = plan["overrides"]["controller"]
    assert ctrl["controller"] == "smcbndo" and "smc.lambda_per_s" in ctrl
    assert plan["overrides"]["plant"]["coefficients"] == "C2"
    with pytest.raises(run_graph.PlanError, match="valid: nominal"):
        run_graph.plan("step", "smcbndo", "C7")


def test_match_stamps_tells_late_subscription_from_loss():
    published = np.arange(10) * 8_000_000
    recorded = published[3:].copy()  # recorder subscribed after the third message
    assert run_report.match_stamps(published, recorded)[:2] == (3, 0)
    recorded = np.delete(recorded, 4) + 500  # one lost in the middle; sub-us float rounding
    assert run_report.match_stamps(published, recorded)[:2] == (3, 1)
    assert run_report.match_stamps(published, recorded[:-2])[:2] == (3, 3)  # the tail lost too
    # Published after the bag's last message (the recorder's own final /diagnostics): not lost.
    until = int(published[8])  # p7, p8 lost; p9 published after the recorder stopped
    assert run_report.match_stamps(published, recorded[:-2], recorded_until_ns=until)[:2] == (3, 2)


def test_desired_position_is_the_reference_extrapolated_to_the_sample_time():
    ref = {"header.stamp": np.array([10.0, 10.008]), "position_m": np.array([0.0, 0.001]),
           "velocity_mps": np.array([0.1, 0.2]), "acceleration_mps2": np.array([2.0, 0.0])}
    xd = run_report.desired_at(ref, np.array([9.99, 10.004, 10.010]))
    assert np.isnan(xd[0])
    assert xd[1] == pytest.approx(0.1 * 0.004 + 0.5 * 2.0 * 0.004**2)
    assert xd[2] == pytest.approx(0.001 + 0.2 * 0.002)


def test_scenario_start_must_be_in_the_bag():
    def chain(x):
        n = len(x)
        return run_report.Chain("/thumb", {}, {"header.stamp": np.arange(n) * 0.008,
                                              "position_m": np.array(x, dtype=float),
                                              "velocity_mps": np.zeros(n),
                                              "acceleration_mps2": np.zeros(n)}, {},
                                scenario="step")
    c = chain([0.0, 0.0, 0.015, 0.015])
    run_report.locate_start(c)
    assert c.t_start_s == pytest.approx(0.016) and c.step_amplitude_m == pytest.approx(0.015)
    with pytest.raises(BagError, match="lacks the scenario's start"):
        run_report.locate_start(chain([0.015, 0.015]))


# --- usage ------------------------------------------------------------------------------------

@pytest.mark.parametrize(("args", "names"), [
    (["--scenario", "ramp"], ["step", "sine", "exercise"]),
    (["--controller", "lqr"], ["smc", "smcbndo", "pid"]),
    (["--plant", "C9"], ["nominal", "C1", "C2", "C3", "FILE.yaml"]),
    (["--plant", "/nonexistent/plant.yaml"], ["FILE.yaml"]),
    (["--actuators", "thumb,index"], ["thumb", "fingers"]),
    (["--actuators", "thumb,thumb"], ["twice"]),
    (["--duration", "1"], ["[2, 86400]"]),
    (["--duration", "ten"], ["[2, 86400]"]),
    (["--seed", "-3"], ["whole number"]),
    (["--frobnicate"], ["--duration", "--scenario", "--controller"]),
    (["--duration"], ["needs a value"]),
])
def test_bad_option_exits_2_naming_the_valid_values(args, names):
    result = run(args, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "run.sh: error:" in result.stderr
    for name in names:
        assert name in result.stderr, f"{name!r} not in: {result.stderr}"
    assert result.stdout == ""


def test_bad_plant_file_exits_2_naming_the_file(tmp_path):
    plant = tmp_path / "plant.yaml"
    plant.write_text("F0: [not, a, number]\n", encoding="utf-8")
    result = run(["--plant", str(plant), "--bag", str(tmp_path / "bag")], timeout=120)
    assert result.returncode == 2, result.stderr
    assert "--plant" in result.stderr and "plant.yaml" in result.stderr
    assert not (tmp_path / "bag").exists()


def test_existing_bag_exits_2(tmp_path):
    (tmp_path / "bag").mkdir()
    result = run(["--bag", str(tmp_path / "bag")], timeout=60)
    assert result.returncode == 2
    assert "exists already" in result.stderr


# --- the default run ---------------------------------------------------------------------------

def test_json_is_one_document_with_the_metrics_keys(default_run):
    result, report, bag = default_run
    assert list(report["actuators"]) == ["thumb"]
    chain = report["actuators"]["thumb"]
    assert set(chain["metrics"]) == set(metrics.METRIC_KEYS)
    assert chain["scenario"] == "sine" and chain["controller"] == "smcbndo"
    assert chain["duration_s"] == pytest.approx(6.0, abs=0.05)
    assert report["run"]["ros_domain_id"] in range(215, 233)
    assert Path(report["bag"]) == bag
    assert "[run]" in result.stderr  # the logs went to stderr


def test_every_topic_is_recorded_at_its_rate(default_run):
    _, report, bag = default_run
    start, end = scenario_window(report, "thumb")
    topics = [f"/thumb/{t}" for t in CHAIN_RATES_HZ] + ["/diagnostics"]
    data = read_topics(bag, topics, ["header.stamp"])
    n_nodes = len(report["run"]["nodes"])  # each publishes /diagnostics at 1 Hz
    rates = {**{f"/thumb/{t}": r for t, r in CHAIN_RATES_HZ.items()}, "/diagnostics": n_nodes}
    for topic, nominal in rates.items():
        stamps = data[topic]["header.stamp"]
        count = np.count_nonzero((stamps >= start) & (stamps < end))
        rate = count / (end - start)
        assert abs(rate - nominal) <= RATE_TOLERANCE * nominal, f"{topic}: {rate:.1f} Hz"


def test_no_message_lost(default_run):
    _, report, _ = default_run
    assert report["messages_lost"] == 0, {t: m for t, m in report["messages"].items()
                                          if m.get("lost")}
    for topic in (f"/thumb/{t}" for t in CHAIN_RATES_HZ):
        assert report["messages"][topic]["published"] > 0


def test_nodes_exit_0_after_sigint_and_nothing_is_left(default_run):
    _, report, _ = default_run
    nodes = report["run"]["nodes"]
    names = {n["name"] for n in nodes}
    assert names == {"/recorder", "/thumb/plant", "/thumb/epv", "/thumb/lvdt",
                     "/thumb/pressure_sensor", "/thumb/observer", "/thumb/safety",
                     "/thumb/controller", "/thumb/reference"}
    assert {n["name"]: n["exit_code"] for n in nodes} == dict.fromkeys(names, 0)
    assert_nothing_left(report["run"])


def test_plot_is_written_next_to_the_bag(default_run):
    _, report, bag = default_run
    png = Path(report["plot"])
    assert png.parent == bag.parent
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_default_smcbndo_tracks_the_sine(default_run):
    """RMS < 2 mm on the 15 mm sine: a physical bound for a controller that tracks. The shipped
    125 Hz tuning (config/sim_defaults_hardware.yaml) gives about 0.45 mm in scripts/simulate,
    which models the graph's command delay and one-sample-old d_hat (measured: about 0.4 mm in the
    graph); 2 mm leaves room for what noisy scheduling on 2 loaded cores adds, while a limit cycle
    (tens of mm, as the earlier pressure_loop_gain 7.5 gave here) or a lost lock fails it. The
    plan must pass the whole tuning (no "does not declare it" warning)."""
    result, report, _ = default_run
    assert "does not declare it" not in result.stderr
    rms = report["actuators"]["thumb"]["metrics"]["rms_error_m"]
    assert rms < 2.0e-3


def test_the_supervisor_arms_the_run_before_the_scenario_and_it_never_vents(default_run):
    """run.sh's start-up probe arms the chain (safety/arm; the supervisor starts disarmed) before
    the scenario, and nothing disarms or latches it during the scenario: the law commands every
    step (from the bag: safety/state and controller_state)."""
    _, report, bag = default_run
    start, end = scenario_window(report, "thumb")
    state = read_topics(bag, ["/thumb/safety/state"],
                        ["header.stamp", "armed", "estop_engaged"])["/thumb/safety/state"]
    armed = np.asarray(state["armed"], dtype=bool)
    assert not armed[0]  # the supervisor's first state: not armed
    assert armed.any() and state["header.stamp"][armed].min() < start
    assert not np.asarray(state["estop_engaged"], dtype=bool).any()
    ctrl = read_topics(bag, ["/thumb/controller_state"],
                       ["header.stamp", "fault_flags"])["/thumb/controller_state"]
    during = (ctrl["header.stamp"] >= start) & (ctrl["header.stamp"] < end)
    vent = ControllerState.FAULT_NOT_ARMED | ControllerState.FAULT_ESTOP
    assert during.sum() > 0 and not np.any(ctrl["fault_flags"][during] & vent)


# --- two chains -------------------------------------------------------------------------------

def test_two_chains_run_independently(two_chains):
    _, report, bag = two_chains
    assert set(report["actuators"]) == {"thumb", "fingers"}
    names = {n["name"] for n in report["run"]["nodes"]}
    for chain in ("thumb", "fingers"):
        assert {f"/{chain}/{n}" for n in ("plant", "epv", "lvdt", "pressure_sensor",
                                          "safety", "controller", "reference")} <= names
        assert f"/{chain}/observer" not in names  # pid needs no observer
    assert {n["exit_code"] for n in report["run"]["nodes"]} == {0}
    assert report["messages_lost"] == 0
    topics = {t.name for t in bag_summary(bag).topics}
    for chain in ("thumb", "fingers"):
        assert {f"/{chain}/{t}" for t in CHAIN_RATES_HZ if t != "disturbance_estimate"} <= topics
    # Independent: each chain's LVDT noise (measured - true, at the measurement stamps) is its own.
    residual = {}
    for chain in ("thumb", "fingers"):
        d = read_topics(bag, [f"/{chain}/position", f"/{chain}/sim/plant_state"],
                        ["header.stamp", "position_m"])
        pos, truth = d[f"/{chain}/position"], d[f"/{chain}/sim/plant_state"]
        true_at = np.interp(pos["header.stamp"], truth["header.stamp"], truth["position_m"])
        residual[chain] = (pos["header.stamp"], pos["position_m"] - true_at)
    n = min(residual["thumb"][1].size, residual["fingers"][1].size)
    r = np.corrcoef(residual["thumb"][1][:n], residual["fingers"][1][:n])[0, 1]
    assert abs(r) < 0.3, f"the chains' sensor noise is correlated (r = {r:.2f})"
    assert_nothing_left(report["run"])


def test_pid_tracks_the_sine_in_both_chains(two_chains):
    """RMS < 4 mm on the 15 mm sine in each chain: a physical bound for the PID baseline without
    the inner pressure loop, which tracks within 0.5-2 mm in scripts/simulate at 125 Hz with the
    hardware models (tuned or default gains); 2-8x that for what the graph adds (reference sampling,
    latency, vents after a stall with 15 processes on 2 loaded cores). A limit cycle (tens of mm)
    or a diverging chain fails it."""
    _, report, _ = two_chains
    for chain in ("thumb", "fingers"):
        m = report["actuators"][chain]
        assert not m["diverged"]
        assert m["metrics"]["rms_error_m"] < 4.0e-3, (chain, m["metrics"])


# --- Ctrl-C -----------------------------------------------------------------------------------

def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_every_node_cleanly_and_closes_the_bag(tmp_path):
    bag = tmp_path / "bag"
    stderr_path = tmp_path / "stderr.txt"
    with stderr_path.open("w") as stderr:
        # A terminal's Ctrl-C reaches a shell whose SIGINT is at its default: reset it, for the
        # case where this test runs in the background of a non-interactive shell, which starts
        # its children with SIGINT ignored (and bash cannot trap a signal ignored at entry).
        proc = subprocess.Popen([str(RUN_SH), "--duration", "60", "--controller", "smc",
                                 "--scenario", "step", "--bag", str(bag)], env=run_env(),
                                stdout=subprocess.PIPE, stderr=stderr, text=True,
                                preexec_fn=_default_sigint)
        try:
            deadline = time.monotonic() + RUN_TIMEOUT_S
            while "running until" not in stderr_path.read_text():
                assert proc.poll() is None, stderr_path.read_text()
                assert time.monotonic() < deadline, "run.sh did not start the run"
                time.sleep(0.2)
            time.sleep(4.0)  # into the scenario (it starts 3 s after the reference)
            proc.send_signal(signal.SIGINT)  # what Ctrl-C in the terminal sends it
            proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
    log = stderr_path.read_text()
    assert proc.returncode == 130, log
    assert "interrupted" in log
    run_info = json.loads((tmp_path / "run.json").read_text())
    assert run_info["interrupted"] is True
    assert {n["exit_code"] for n in run_info["nodes"]} == {0}, run_info["nodes"]
    assert_nothing_left(run_info)
    summary = bag_summary(bag)  # closed: metadata.yaml written, readable
    assert summary.message_count > 0
    assert any(t.name == "/thumb/controller_state" and t.count > 0 for t in summary.topics)
