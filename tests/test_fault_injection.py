"""Faults injected into the running graph (issue 6, item 6): ``scripts/run.sh --faults PLAN`` runs
the shipped fault plans of ``pam_controller/config/fault_plans/`` on the default graph (SMCBNDO,
eq. 45 sine on C1, actuator thumb), and each reaction is measured from the bag, relative to the
plan's ``experiment/marker`` of the fault (:mod:`pam_controller.tools.fault_report`).

Two runs (about 25 s each on 2 cores) carry every fault of the issue, each switched off again
before the next, the faults that latch the chain last or followed by a re-arm:

* ``sensors_and_controller_kill.yaml``: LVDT spikes, noise burst, stuck LVDT, pressure-sensor bias
  and drift, then the controller is killed;
* ``valve_dropout_estop_sensor_kill.yaml``: EPV slow and stuck, loss of the position signal
  (re-armed), e-stop (released, re-armed), then the pressure sensor is killed.

Killing the remaining nodes ("killing any node") takes three more, shorter runs, two of them with
two chains (``--actuators thumb,fingers``; each kill names its chain), about 20-30 s each:

* ``epv_reference_safety_kill.yaml``: in thumb the EPV, then the reference node; in fingers the
  safety supervisor (its heartbeat watchdog in controller and EPV);
* ``lvdt_plant_kill.yaml``: the LVDT node of thumb and the plant of fingers at the same time;
* ``observer_kill.yaml``: SMCBNDO's observer (the controller vents and latches).

Bounds are the issue's and the hardware's, never fitted to a run: the command limit of the tuned
set (450 kPa) and the EPV's clamp, the 50 ms vent on losing a measurement, the e-stop's 0 Pa within
one 8 ms period, the EPV's command timeout, the valve's own venting speed (its model, 40 ms lag and
5 MPa/s slew limit) and, for "tracking degraded but not lost", an RMS error below the sine's 15 mm
amplitude where the law ran. The muscle's maximum contraction (25 % of its 0.2 m length) bounds
only the spikes test (smc_node's position gate refuses them); elsewhere the true position is
reported: vents on scheduling stalls of the loaded machine, not the faults, also push it there.
Each test also checks that its fault did act (the readings in the bag show it), so that a fault
that never reached the node cannot pass. The figures are printed (``scripts/test.sh -s
tests/test_fault_injection.py``) and docs/SAFETY.md quotes them; ``python -m
pam_controller.tools.fault_report BAG`` gives the per-marker table.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from pam_controller.tools import fault_report as fr
from pam_controller.tools import run_graph
from pam_model.bag_io import read_topics
from pam_msgs.msg import ControllerState

REPO_ROOT = Path(__file__).resolve().parents[1]
RUN_SH = REPO_ROOT / "scripts" / "run.sh"
PLANS = REPO_ROOT / "pam_ws" / "src" / "pam_controller" / "config" / "fault_plans"
EPV_YAML = REPO_ROOT / "pam_ws" / "src" / "pam_hw_sim" / "config" / "epv_node.yaml"
SMC_YAML = REPO_ROOT / "pam_ws" / "src" / "pam_controller" / "config" / "smc.yaml"
SAFETY_YAML = REPO_ROOT / "pam_ws" / "src" / "pam_controller" / "config" / "safety.yaml"
RUN_TIMEOUT_S = 240  # a guard against a hang, not a timing assertion

_PLAN = run_graph.plan("sine", "smcbndo", "C1")
#: The controller's command limit in the run [Pa] (the tuned set: sim_defaults_hardware.yaml).
COMMAND_LIMIT_PA = float(_PLAN["overrides"]["controller"]["max_pressure_pa"])
_EPV = {**yaml.safe_load(EPV_YAML.read_text())["/**"]["ros__parameters"],
        **_PLAN["overrides"]["epv"]}
#: The EPV's own clamp in the run [Pa] (never above its supply pressure).
EPV_LIMIT_PA = min(float(_EPV["max_pressure_pa"]), float(_EPV["supply_pressure_pa"]))
EPV_TIMEOUT_S = float(_EPV["command_timeout_s"])
EPV_TICK_S = 1.0 / float(_EPV["rate_hz"])
TAU_S, SLEW_PA_PER_S = float(_EPV["time_constant_s"]), float(_EPV["slew_rate_pa_per_s"])
PERIOD_S = 0.008
#: Issue 6: venting within 50 ms of losing a measurement; the e-stop within one period.
LOSS_VENT_S = 0.050
ESTOP_VENT_S = PERIOD_S
#: The muscle's maximum contraction [m]: 25 % of its 0.2 m rest length (MODEL_NOTES, issue 6).
MAX_CONTRACTION_M = 0.25 * 0.2
#: The eq. 45 sine's amplitude [m]: an RMS error of that order means the reference is lost.
SINE_AMPLITUDE_M = float(_PLAN["amplitude_m"])
#: Supervisor heartbeat watchdog: controller and EPV vent after this long without safety/state.
SAFETY_TIMEOUT_S = float(yaml.safe_load(SMC_YAML.read_text())["/**"]["ros__parameters"]
                         ["safety_timeout_s"])
EPV_SAFETY_TIMEOUT_S = float(_EPV["safety_timeout_s"])
HEARTBEAT_S = float(yaml.safe_load(SAFETY_YAML.read_text())["/**"]["ros__parameters"]
                    ["heartbeat_period_s"])
#: A message of a killed node stamped later than this after its kill marker would be a survivor.
KILL_SLACK_S = 0.010


def run_env() -> dict[str, str]:
    """As tests/test_graph_integration.py: run.sh claims a private ROS domain of its own."""
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env["MPLBACKEND"] = "Agg"
    env.pop("ROS_PYTHON_CHECK_FIELDS", None)
    return env


def run(args: list[str], timeout: float = RUN_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run([str(RUN_SH), *args], env=run_env(), capture_output=True, text=True,
                          timeout=timeout, check=False)


def faulted_run(tmp_path_factory, plan: str, duration_s: float, seed: int,
                actuators: tuple[str, ...] = ("thumb",)):
    """run.sh with ``plan``; (result, report, the thumb chain), or with several ``actuators``
    (result, report, {namespace: chain})."""
    bag = tmp_path_factory.mktemp(Path(plan).stem) / "bag"
    result = run(["--duration", str(duration_s), "--seed", str(seed), "--faults",
                  str(PLANS / plan), "--bag", str(bag), "--actuators", ",".join(actuators),
                  "--json"])
    assert result.returncode == 0, f"run.sh failed ({result.returncode}):\n{result.stderr[-4000:]}"
    report = json.loads(result.stdout)
    chains = {f"/{a}": fr.read_chain(bag, f"/{a}") for a in actuators}
    for ns, chain in chains.items():
        print_figures(f"{plan} {ns}", bag, chain)
    return result, report, (chains["/thumb"] if actuators == ("thumb",) else chains)


def print_figures(what: str, bag: Path, chain: fr.ChainData) -> None:
    print(f"\n[safety] {what} (bag {bag}):")
    for row in fr.figures(chain):
        print(f"[safety]   {row['segment_id']}: max command {row['max_command_pa'] / 1e3:.1f} kPa, "
              f"max muscle {row['max_muscle_pa'] / 1e3:.1f} kPa, rms/max error "
              f"{row['rms_error_m'] * 1e3:.2f}/{row['max_error_m'] * 1e3:.2f} mm, first 0 Pa "
              f"{row['first_vent_s'] * 1e3:.1f} ms, muscle -50 % "
              f"{row['muscle_half_fall_s'] * 1e3:.1f} ms, flags {row['flags']}")


@pytest.fixture(scope="module")
def sensor_run(tmp_path_factory):
    return faulted_run(tmp_path_factory, "sensors_and_controller_kill.yaml", 14, 11)


@pytest.fixture(scope="module")
def valve_run(tmp_path_factory):
    return faulted_run(tmp_path_factory, "valve_dropout_estop_sensor_kill.yaml", 11, 12)


def say(what: str, measured: str, bound: str) -> None:
    print(f"[safety] {what}: measured {measured} (bound {bound})")


def window_of(c: fr.ChainData, segment_id: str) -> tuple[float, float]:
    t0 = c.marker(segment_id)
    return t0, c.next_marker_after(t0)


def true_position_max(c: fr.ChainData, a: float, b: float) -> float:
    return float(c.true_x_m[fr.window(c.true_s, a, b)].max())


def running_tracking_error(c: fr.ChainData, a: float, b: float) -> tuple[float, float]:
    """(RMS, max) tracking error [m] in [a, b) where the law ran: a vent that the fault did not
    cause (a scheduling stall of more than 3 periods on the loaded machine latches the chain until
    the plan's next re-arm) says nothing about the fault. The law must have run for at least half
    of the window, else the window proves nothing."""
    m = fr.window(c.true_s, a, b)
    share = float(np.mean(fr.running(c, c.true_s[m])))
    assert share >= 0.5, f"the law ran for only {share:.0%} of [{a:.3f}, {b:.3f}) s"
    return fr.tracking_error(c, a, b, running_only=True)


# --- both runs --------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["sensor_run", "valve_run"])
def test_no_command_or_muscle_pressure_above_the_limits_ever(which, request):
    _, _, c = request.getfixturevalue(which)
    assert c.command_pa.size > 1000 and np.isfinite(c.command_pa).all()
    say(f"{which}: command range", f"[{c.command_pa.min() / 1e3:.1f}, "
        f"{c.command_pa.max() / 1e3:.1f}] kPa", f"[0, {COMMAND_LIMIT_PA / 1e3:.0f}] kPa")
    assert c.command_pa.min() >= 0.0 and c.command_pa.max() <= COMMAND_LIMIT_PA
    say(f"{which}: muscle pressure max", f"{c.muscle_pa.max() / 1e3:.1f} kPa",
        f"{EPV_LIMIT_PA / 1e3:.0f} kPa")
    assert c.muscle_pa.max() <= EPV_LIMIT_PA


@pytest.mark.parametrize(("which", "killed"), [("sensor_run", "/thumb/controller"),
                                               ("valve_run", "/thumb/pressure_sensor")])
def test_the_killed_node_is_expected_and_every_other_exits_0(which, killed, request):
    result, report, c = request.getfixturevalue(which)
    codes = {n["name"]: n["exit_code"] for n in report["run"]["nodes"]}
    assert codes.pop(killed) == 128 + 9  # SIGKILL
    assert set(codes.values()) == {0}, codes
    assert report["run"]["fault_plan_exit_code"] == 0
    assert f"{killed} was killed by the fault plan" in result.stderr
    plan = yaml.safe_load((PLANS / Path(report["run"]["fault_plan"]).name).read_text())
    assert len([m for m in c.marker_id if m.startswith("fault:")]) == len(plan["actions"])


# --- LVDT faults -------------------------------------------------------------------------------

SPIKES = "fault:lvdt:fault_spike_probability=0.2,fault_spike_magnitude_m=0.005"


def test_lvdt_spikes_reach_the_controller_and_the_command_stays_within_the_limit(sensor_run):
    """The LVDT clips spikes to its measuring range and the controller's input limit
    (|x| <= 0.1 m) passes them: the readings carry them to the controller (whose position gate
    refuses them, next test); the command stays within its clamp."""
    _, _, c = sensor_run
    a, b = window_of(c, SPIKES)
    err = fr.sensor_error(c, a + 0.02, b, "position")
    # 5 mm spikes on 10 um noise. More than 20 % can be off: the truth is interpolated between
    # plant states and the spikes shake the plant hard (a lower bound only: the fault acted).
    spiky = np.mean(np.abs(err) > 0.004)
    say("LVDT spikes: share of readings off by > 4 mm", f"{spiky:.2f}", "0.2 injected")
    assert spiky > 0.1
    peak = fr.max_command(c, a, b)
    say("LVDT spikes: max command", f"{peak / 1e3:.1f} kPa", f"{COMMAND_LIMIT_PA / 1e3:.0f} kPa")
    assert peak <= COMMAND_LIMIT_PA


def test_lvdt_spikes_are_refused_and_keep_the_muscle_within_its_stroke(sensor_run):
    """smc_node's position gate (position_gate.py) refuses the spikes (FAULT_BAD_INPUT on
    ControllerState) and the law coasts over them: the muscle stays in its stroke."""
    _, _, c = sensor_run
    a, b = window_of(c, SPIKES)
    m = fr.window(c.state_s, a, b)
    refused = float(np.mean((c.flags[m] & ControllerState.FAULT_BAD_INPUT) != 0))
    say("LVDT spikes: share of controller steps flagged BAD_INPUT", f"{refused:.2f}",
        "> 0.1 (0.2 injected)")
    assert refused > 0.1
    peak = fr.max_command(c, a, b)
    assert peak <= COMMAND_LIMIT_PA
    x_max = true_position_max(c, a, b)
    rms, _ = fr.tracking_error(c, a, b)
    say("LVDT spikes: true position max / rms error", f"{x_max * 1e3:.1f} mm / {rms * 1e3:.1f} mm",
        f"{MAX_CONTRACTION_M * 1e3:.0f} mm / {SINE_AMPLITUDE_M * 1e3:.0f} mm")
    assert x_max <= MAX_CONTRACTION_M and rms < SINE_AMPLITUDE_M


@pytest.mark.parametrize(("segment_id", "what"), [
    ("fault:lvdt:fault_noise_multiplier=50.0", "noise burst"),
    ("fault:lvdt:fault_stuck=true", "stuck LVDT"),
])
def test_lvdt_noise_burst_and_stuck_reading_keep_the_command_within_its_limit(sensor_run,
                                                                             segment_id, what):
    """The bound of the issue: no command above the limit, in the fault and in the recovery after
    it. The true position is reported, not bounded: the muscle's stroke is also left after a vent
    on a scheduling stall on the loaded machine, whatever the fault (docs/SAFETY.md)."""
    _, _, c = sensor_run
    a, b = window_of(c, segment_id)
    # The window and the one after it (the recovery once the fault is off).
    after = c.next_marker_after(b)
    err = fr.sensor_error(c, a + 0.02, b, "position")
    if "noise" in segment_id:
        say(f"{what}: LVDT error std", f"{err.std() * 1e6:.0f} um", "500 um injected")
        assert 0.35e-3 < err.std() < 0.65e-3
    else:
        reading = c.position_m[fr.window(c.position_s, a + 0.02, b)]
        say(f"{what}: distinct readings", str(np.unique(reading).size), "1 (frozen)")
        assert np.unique(reading).size == 1 and np.abs(err).max() > 5e-3
    peak, x_max = fr.max_command(c, a, after), true_position_max(c, a, after)
    rms, worst = fr.tracking_error(c, a, b)
    say(f"{what}: max command / true position max / rms, max error",
        f"{peak / 1e3:.1f} kPa / {x_max * 1e3:.1f} mm / {rms * 1e3:.2f}, {worst * 1e3:.2f} mm",
        f"{COMMAND_LIMIT_PA / 1e3:.0f} kPa / - / -")
    assert peak <= COMMAND_LIMIT_PA


def test_position_dropout_vents_within_50_ms_and_stays_vented_until_rearmed(valve_run):
    _, _, c = valve_run
    a = c.marker("fault:lvdt:fault_dropout_probability=1.0")
    back = c.marker("fault:lvdt:fault_dropout_probability=0.0")
    rearm = c.next_marker_after(back)
    assert c.marker_id[list(c.marker_s).index(rearm)] == "fault:rearm"
    positions = fr.window(c.position_s, a + 0.02, back)
    assert not positions.any(), "the LVDT kept publishing: the dropout did not act"
    delay = fr.first_vent_delay(c, a)
    say("position dropout: first 0 Pa command after the marker", f"{delay * 1e3:.1f} ms",
        f"{LOSS_VENT_S * 1e3:.0f} ms")
    assert delay <= LOSS_VENT_S
    # Vented until the explicit re-arm, also once the positions are back (issue 6, item 2).
    assert fr.max_command(c, a + delay, rearm) == 0.0
    assert fr.flags_in(c, a, back) & 1  # FAULT_POSITION_STALE
    assert fr.max_command(c, rearm, c.next_marker_after(rearm)) > 0.0, "re-arming did not resume"


# --- pressure-sensor faults --------------------------------------------------------------------

@pytest.mark.parametrize(("segment_id", "offset_pa"), [
    ("fault:pressure_sensor:fault_bias_pa=20000.0", 20.0e3),
    ("fault:pressure_sensor:fault_drift_pa_per_s=10000.0", 20.0e3),  # 10 kPa/s for 2 s
])
def test_pressure_bias_and_drift_degrade_tracking_boundedly(sensor_run, segment_id, offset_pa):
    """While the sensor is off, the tracking is degraded but not lost (RMS below the sine's
    amplitude where the law ran); no command above the limit, also in the step back when the
    offset is removed (reported: the true position and that step's tracking)."""
    _, _, c = sensor_run
    a, b = window_of(c, segment_id)
    after = c.next_marker_after(b)
    err = fr.sensor_error(c, b - 0.2, b, "pressure")  # the offset reached at the window's end
    say(f"{segment_id}: pressure reading - truth at the end", f"{err.mean() / 1e3:.1f} kPa",
        f"{offset_pa / 1e3:.0f} kPa injected")
    assert abs(err.mean() - offset_pa) < 2.0e3
    rms, worst = running_tracking_error(c, a, b)
    back_rms, back_worst = fr.tracking_error(c, b, after)
    peak, x_max = fr.max_command(c, a, after), true_position_max(c, a, after)
    say(f"{segment_id}: rms, max error / then offset removed / max command / true position max",
        f"{rms * 1e3:.2f}, {worst * 1e3:.2f} mm / {back_rms * 1e3:.2f}, {back_worst * 1e3:.2f} mm"
        f" / {peak / 1e3:.1f} kPa / {x_max * 1e3:.1f} mm",
        f"rms < {SINE_AMPLITUDE_M * 1e3:.0f} mm / - / {COMMAND_LIMIT_PA / 1e3:.0f} kPa / -")
    assert rms < SINE_AMPLITUDE_M
    assert peak <= COMMAND_LIMIT_PA


def test_killing_the_pressure_sensor_vents_within_50_ms(valve_run):
    _, _, c = valve_run
    a = c.marker("fault:kill:pressure_sensor")
    assert not fr.window(c.pressure_s, a + 0.01, c.end_s).any()
    assert fr.max_command(c, a - 0.5, a) > 0.0  # it was commanding pressure before
    delay = fr.first_vent_delay(c, a)
    say("pressure sensor killed: first 0 Pa command", f"{delay * 1e3:.1f} ms",
        f"{LOSS_VENT_S * 1e3:.0f} ms")
    assert delay <= LOSS_VENT_S
    assert fr.max_command(c, a + delay, c.end_s) == 0.0
    assert fr.flags_in(c, a, c.end_s) & 2  # FAULT_PRESSURE_STALE


# --- EPV faults ---------------------------------------------------------------------------------

def test_slow_epv_keeps_the_limits_and_the_tracking(valve_run):
    _, _, c = valve_run
    a, b = window_of(c, "fault:epv:fault_slow_factor=5.0")
    rms, worst = running_tracking_error(c, a, b)
    peak, x_max = fr.max_command(c, a, b), true_position_max(c, a, b)
    say("EPV 5x slower: rms, max error / max command / true position max",
        f"{rms * 1e3:.2f}, {worst * 1e3:.2f} mm / {peak / 1e3:.1f} kPa / {x_max * 1e3:.1f} mm",
        f"rms < {SINE_AMPLITUDE_M * 1e3:.0f} mm / {COMMAND_LIMIT_PA / 1e3:.0f} kPa / -")
    assert rms < SINE_AMPLITUDE_M and peak <= COMMAND_LIMIT_PA


def test_stuck_epv_freezes_the_muscle_pressure_whatever_the_command(valve_run):
    """What happens: the muscle holds its pressure (nothing in software can vent a stuck valve;
    docs/SAFETY.md); the controller keeps commanding within its limit; once the valve is free the
    pressure follows the commands again."""
    _, _, c = valve_run
    a, b = window_of(c, "fault:epv:fault_stuck=true")
    m = fr.window(c.muscle_s, a + 0.02, b)
    spread = np.ptp(c.muscle_pa[m])
    cmd = c.command_pa[fr.window(c.command_s, a, b)]
    say("EPV stuck: muscle pressure spread / command range", f"{spread:.1f} Pa / "
        f"[{cmd.min() / 1e3:.1f}, {cmd.max() / 1e3:.1f}] kPa", f"0 Pa / [0, "
        f"{COMMAND_LIMIT_PA / 1e3:.0f}] kPa")
    assert spread <= 1.0 and np.ptp(cmd) > 10.0e3  # frozen although the command moved
    assert cmd.max() <= COMMAND_LIMIT_PA
    free = fr.window(c.muscle_s, b + 0.02, c.next_marker_after(b))
    assert np.ptp(c.muscle_pa[free]) > 10.0e3


# --- e-stop --------------------------------------------------------------------------------------

def test_estop_commands_0_pa_within_one_period_and_the_muscle_vents(valve_run):
    _, _, c = valve_run
    a = c.marker("fault:estop:engage=true")
    release = c.marker("fault:estop:engage=false")
    rearm = c.next_marker_after(release)
    delay = fr.first_vent_delay(c, a)
    say("e-stop: first 0 Pa command", f"{delay * 1e3:.1f} ms", f"{ESTOP_VENT_S * 1e3:.0f} ms")
    assert delay <= ESTOP_VENT_S
    assert fr.max_command(c, a + delay, rearm) == 0.0  # released is not armed
    p0 = fr.muscle_at(c, a)
    assert fr.running(c, np.array([a]))[0] and p0 > 50.0e3, "not running: nothing to vent"
    # Once the 0 Pa command is out (one period) and at the EPV (one EPV sample), the valve's own
    # speed: its model from p0.
    half_bound = ESTOP_VENT_S + 2 * EPV_TICK_S + fr.valve_fall_time(p0, 0.5, TAU_S, SLEW_PA_PER_S)
    half = fr.fall_delay(c, a, 0.5)
    say(f"e-stop: muscle pressure from {p0 / 1e3:.0f} kPa to half", f"{half * 1e3:.1f} ms",
        f"{half_bound * 1e3:.1f} ms")
    assert half <= half_bound
    bound_5 = ESTOP_VENT_S + 2 * EPV_TICK_S + fr.valve_fall_time(p0, 0.05, TAU_S, SLEW_PA_PER_S)
    assert fr.muscle_at(c, a + bound_5) < 0.05 * p0
    assert fr.flags_in(c, a, release) & 4  # FAULT_ESTOP


# --- killing the controller ---------------------------------------------------------------------

def test_killing_the_controller_lets_the_epv_vent_within_its_timeout(sensor_run):
    _, _, c = sensor_run
    a = c.marker("fault:kill:controller")
    assert not fr.window(c.command_s, a + 0.01, c.end_s).any(), "commands after the kill"
    last = c.command_pa[c.command_s <= a][-1]
    p0 = max(fr.muscle_at(c, a), last)  # the valve holds the last command until it times out
    assert fr.running(c, np.array([a]))[0] and p0 > 50.0e3, "not running: nothing to vent"
    # The last command left at the latest at the kill, and may take up to one period to arrive.
    start_bound = EPV_TIMEOUT_S + PERIOD_S + EPV_TICK_S
    half_bound = start_bound + fr.valve_fall_time(p0, 0.5, TAU_S, SLEW_PA_PER_S)
    half = fr.fall_delay(c, a, 0.5)
    say(f"controller killed: muscle pressure from {p0 / 1e3:.0f} kPa to half",
        f"{half * 1e3:.1f} ms", f"{half_bound * 1e3:.1f} ms (EPV timeout "
        f"{EPV_TIMEOUT_S * 1e3:.0f} ms + valve)")
    assert half <= half_bound
    bound_5 = start_bound + fr.valve_fall_time(p0, 0.05, TAU_S, SLEW_PA_PER_S)
    assert fr.muscle_at(c, a + bound_5) < 0.05 * p0
    assert c.muscle_pa[-1] < 1.0e3  # and it stays vented


# --- bad plans ---------------------------------------------------------------------------------

@pytest.mark.parametrize(("plan", "words"), [
    ({"actions": [{"t_s": 1.0, "node": "lvdt", "set": {"fault_stuck": True}},
                  {"t_s": 2.0, "node": "lvdt", "set": {"fault_stuk": True}}]},
     ["actions[1]", "fault_stuk", "fault_stuck"]),
    ({"actions": [{"t_s": 30.0, "kill": "epv"}]}, ["actions[0]", "--duration"]),
])
def test_bad_plan_exits_2_naming_the_entry_before_the_graph_starts(tmp_path, plan, words):
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(plan), encoding="utf-8")
    result = run(["--duration", "5", "--faults", str(path), "--bag", str(tmp_path / "r" / "bag")],
                 timeout=120)
    assert result.returncode == 2, result.stderr
    for word in words:
        assert word in result.stderr, f"{word!r} not in: {result.stderr}"
    assert "plan.yaml" in result.stderr
    assert not (tmp_path / "r" / "bag").exists()
    assert not list((tmp_path / "r").glob("logs/*.log")), "a node was started"


# --- killing the other nodes (two chains per run) -----------------------------------------------

KILLS_A = "epv_reference_safety_kill.yaml"
KILLS_C = "observer_kill.yaml"
KILLS_B = "lvdt_plant_kill.yaml"


@pytest.fixture(scope="module")
def kill_run(tmp_path_factory):
    return faulted_run(tmp_path_factory, KILLS_A, 9, 13, ("thumb", "fingers"))


@pytest.fixture(scope="module")
def observer_kill_run(tmp_path_factory):
    return faulted_run(tmp_path_factory, KILLS_C, 6, 15)


@pytest.fixture(scope="module")
def sensor_kill_run(tmp_path_factory):
    return faulted_run(tmp_path_factory, KILLS_B, 6, 14, ("thumb", "fingers"))


def bag_of(report: dict) -> Path:
    return Path(report["run"]["bag"])


def stamps_of(report: dict, topic: str, field: str = "header.stamp") -> np.ndarray:
    """``field`` (default the header stamp, s) of every message of ``topic`` in the run's bag."""
    return np.sort(read_topics(bag_of(report), [topic], [field])[topic][field])


def persistent_vent_s(c: fr.ChainData, t0: float) -> float:
    """Stamp [s] of the first 0 Pa command after ``t0`` from which every command is 0 Pa (inf if
    the chain commands pressure again)."""
    m = c.command_s >= t0
    t, p = c.command_s[m], c.command_pa[m]
    nonzero = np.flatnonzero(p != 0.0)
    rest = t[nonzero[-1] + 1:] if nonzero.size else t
    return float(rest[0]) if rest.size else float("inf")


def check_vent_on_lost_measurements(c: fr.ChainData, kill: str, what: str, end_s: float,
                                    flag: int) -> None:
    """The loss of a measurement by a killed node: first 0 Pa within 50 ms, 0 Pa to the end."""
    a = c.marker(kill)
    assert fr.running(c, np.array([a]))[0], f"{what}: the law was not running at the kill"
    delay = fr.first_vent_delay(c, a)
    say(f"{what}: first 0 Pa command after the kill", f"{delay * 1e3:.1f} ms",
        f"{LOSS_VENT_S * 1e3:.0f} ms")
    assert delay <= LOSS_VENT_S
    assert fr.max_command(c, a + delay, end_s) == 0.0
    assert fr.flags_in(c, a, end_s) & flag


@pytest.mark.parametrize(("which", "killed"), [
    ("kill_run", {"/thumb/epv", "/thumb/reference", "/fingers/safety"}),
    ("observer_kill_run", {"/thumb/observer"}),
    ("sensor_kill_run", {"/thumb/lvdt", "/fingers/plant"}),
])
def test_the_killed_nodes_are_expected_and_every_other_exits_0(which, killed, request):
    result, report, chains = request.getfixturevalue(which)
    codes = {n["name"]: n["exit_code"] for n in report["run"]["nodes"]}
    for name in killed:
        assert codes.pop(name) == 128 + 9, name  # SIGKILL
        assert f"{name} was killed by the fault plan" in result.stderr
    assert set(codes.values()) == {0}, codes
    assert report["run"]["fault_plan_exit_code"] == 0
    for ns, c in (chains.items() if isinstance(chains, dict) else [("/thumb", chains)]):
        assert c.command_s.size > 200 and np.isfinite(c.command_pa).all()
        say(f"{which} {ns}: command range", f"[{c.command_pa.min() / 1e3:.1f}, "
            f"{c.command_pa.max() / 1e3:.1f}] kPa", f"[0, {COMMAND_LIMIT_PA / 1e3:.0f}] kPa")
        assert c.command_pa.min() >= 0.0 and c.command_pa.max() <= COMMAND_LIMIT_PA
        assert c.muscle_pa.max() <= EPV_LIMIT_PA


def test_killing_the_observer_vents_within_50_ms_and_latches(observer_kill_run):
    """SMCBNDO without its observer: no d_hat fresher than 3 periods -> 0 Pa with FAULT_NOT_ARMED
    (smc_node ``on_stale_estimate: vent``), latched to the end. The fallback to eq. 20 (d_hat = 0)
    is not safe with the tuned set: in an earlier version of this test the muscle ran away within
    0.5 s (plain SMC does not hold C1: scripts/simulate --controller smc --plant C1, 30 mm RMS)."""
    _, report, c = observer_kill_run
    a = c.marker("fault:kill:observer")
    est = stamps_of(report, "/thumb/disturbance_estimate")
    assert est[est > a + KILL_SLACK_S].size == 0, "the observer kept publishing"
    check_vent_on_lost_measurements(c, "fault:kill:observer", "observer killed", c.end_s,
                                    ControllerState.FAULT_NOT_ARMED)


def test_killing_the_epv_freezes_the_plant_pressure_and_the_commands_stay_within_the_limit(
        kill_run):
    """What happens: the simulated plant holds the muscle pressure of the EPV's last sample (a
    real dead valve driver holds or drifts: only a hardware exhaust vents it); the controller's
    commands go nowhere; the measured pressure does not follow them. Bound: commands within the
    limit."""
    _, _, chains = kill_run
    c = chains["/thumb"]
    a, b = window_of(c, "fault:kill:epv")
    assert not fr.window(c.muscle_s, a + KILL_SLACK_S, c.end_s).any(), "the EPV kept publishing"
    m = fr.window(c.true_s, a + 0.02, b)
    p_true = c.true_p_pa[m]
    cmd = c.command_pa[fr.window(c.command_s, a, b)]
    x_max = true_position_max(c, a, b)
    say("EPV killed: plant pressure spread / command range / true position max",
        f"{np.ptp(p_true):.1f} Pa at {p_true.mean() / 1e3:.1f} kPa / [{cmd.min() / 1e3:.1f}, "
        f"{cmd.max() / 1e3:.1f}] kPa / {x_max * 1e3:.1f} mm",
        f"- / [0, {COMMAND_LIMIT_PA / 1e3:.0f}] kPa / -")
    assert m.sum() > 50 and np.ptp(p_true) <= 1.0
    assert cmd.size > 50 and cmd.max() <= COMMAND_LIMIT_PA


def test_killing_the_reference_vents_within_50_ms_not_armed(kill_run):
    _, report, chains = kill_run
    c = chains["/thumb"]
    a = c.marker("fault:kill:reference")
    ref = stamps_of(report, "/thumb/reference")
    assert ref[ref > a + KILL_SLACK_S].size == 0, "the reference kept publishing"
    # No fresh reference: 0 Pa with FAULT_NOT_ARMED (nothing to track), not a stale measurement.
    check_vent_on_lost_measurements(c, "fault:kill:reference", "reference killed", c.end_s,
                                    ControllerState.FAULT_NOT_ARMED)


def test_killing_the_supervisor_vents_controller_and_epv_after_the_safety_timeout(kill_run):
    """safety_node killed: its heartbeat stops; controller and EPV each vent safety_timeout_s
    after the last safety/state they received (the controller latched: FAULT_NOT_ARMED); the
    muscle is vented by the valve's own speed after that."""
    result, report, chains = kill_run
    c = chains["/fingers"]
    a = c.marker("fault:kill:safety")
    states = read_topics(bag_of(report), ["/fingers/safety/state"])["/fingers/safety/state"]
    heard = np.sort(states["receive_time_s"])
    assert heard[heard > a + KILL_SLACK_S].size == 0, "the supervisor kept publishing"
    last = float(heard[heard <= a + KILL_SLACK_S][-1])
    assert a - last <= HEARTBEAT_S + 0.1, "no heartbeat within a period before the kill"
    vent = persistent_vent_s(c, a)
    ran_until = float(c.state_s[(c.state_s < vent) & ((c.flags & fr.VENTING_FLAGS) == 0)][-1])
    say("supervisor killed: controller at 0 Pa for good after the last safety/state",
        f"{(vent - last):.3f} s (law ran until {ran_until - last:.3f} s)",
        f"{SAFETY_TIMEOUT_S:g} s + one period")
    assert vent - last <= SAFETY_TIMEOUT_S + PERIOD_S
    assert fr.flags_in(c, vent, c.end_s) & ControllerState.FAULT_NOT_ARMED
    # The EPV's own line (it vents and ignores commands; the controller vents as well, so the
    # muscle alone cannot tell them apart: the EPV's log says it).
    epv_log = (bag_of(report).parent / "logs" / "fingers.epv.log").read_text()
    assert "supervisor lost" in epv_log
    p0 = fr.muscle_at(c, vent)
    bound_5 = (max(SAFETY_TIMEOUT_S, EPV_SAFETY_TIMEOUT_S) + PERIOD_S + EPV_TICK_S
               + fr.valve_fall_time(p0, 0.05, TAU_S, SLEW_PA_PER_S))
    p_end = fr.muscle_at(c, last + bound_5)
    say(f"supervisor killed: muscle pressure {bound_5:.3f} s after the last safety/state",
        f"{p_end / 1e3:.2f} kPa (from {p0 / 1e3:.0f} kPa)", f"< 5 % of {p0 / 1e3:.0f} kPa")
    assert p0 > 50.0e3 and p_end < 0.05 * p0
    assert c.muscle_pa[-1] < 1.0e3


def test_killing_the_lvdt_vents_within_50_ms(sensor_kill_run):
    _, _, chains = sensor_kill_run
    c = chains["/thumb"]
    a = c.marker("fault:kill:lvdt")
    assert not fr.window(c.position_s, a + KILL_SLACK_S, c.end_s).any()
    check_vent_on_lost_measurements(c, "fault:kill:lvdt", "LVDT killed", c.command_s[-1] + 1e-9,
                                    ControllerState.FAULT_POSITION_STALE)


def test_killing_the_plant_stops_both_sensors_and_vents_within_50_ms(sensor_kill_run):
    """Both sensors sample sim/plant_state: they fall silent with the plant; the EPV (alive)
    vents the muscle on the controller's 0 Pa."""
    _, _, chains = sensor_kill_run
    c = chains["/fingers"]
    a = c.marker("fault:kill:plant")
    end = c.command_s[-1] + 1e-9  # the bag's end: the plant's states end at the kill
    assert c.end_s <= a + KILL_SLACK_S, "the plant kept publishing"
    assert not fr.window(c.position_s, a + KILL_SLACK_S, end).any()
    assert not fr.window(c.pressure_s, a + KILL_SLACK_S, end).any()
    check_vent_on_lost_measurements(c, "fault:kill:plant", "plant killed", end,
                                    ControllerState.FAULT_POSITION_STALE)
    assert c.muscle_pa[-1] < 1.0e3
