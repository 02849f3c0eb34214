"""Helpers of ``scripts/run.sh``: the per-node parameter overrides of a run, and the start-up probe.

    python -m pam_controller.tools.run_graph plan --scenario S --controller C --plant P
    python -m pam_controller.tools.run_graph wait --namespaces /thumb[,/fingers]
                   [--phases graph,reference,arm] [--observer] [--timeout S]

``plan`` prints bash assignments (``eval``-ed by run.sh): for each node an array ``OVR_<node>`` of
``-p name:=value`` overrides that make the graph run what ``scripts/simulate --rate 125`` (hardware
mode) simulates for the same scenario, controller and plant: the controller tuning, observer,
velocity estimator, nominal model and mass of ``config/sim_defaults_hardware.yaml`` for that
controller and scenario, its hardware section for the EPV and the sensors, the plant coefficients,
and the scenario with the amplitude ``scripts/simulate`` uses (step: 15/5/30 mm on C1/C2/C3).
Everything else comes from the nodes' own params files. Bad input: a message naming the option
and listing the valid values, exit code 2.

``wait`` joins the graph and waits for each phase in turn, so that run.sh starts the reference and
the clock of the run only once the graph is up (8 Python processes importing numpy on 2 cores take
several seconds):

* ``graph``: in every namespace a ``controller_state`` whose ``measurement_stamp`` is set (a
  Position went through the chain sensor -> controller), with ``--observer`` also a
  ``disturbance_estimate``, a ``safety/state`` (the supervisor is up), and the recorder
  subscribed to every topic of the namespaces that has a publisher and to ``/diagnostics``; then
  it prints ``graph`` (run.sh starts the reference nodes);
* ``reference``: a ``reference`` message in every namespace and the recorder subscribed to it; then
  it prints ``reference <stamp of the first reference message> <now>`` [s since the epoch];
* ``arm``: calls ``safety/arm`` (std_srvs/Trigger) of every namespace's supervisor (already during
  the ``reference`` phase, as soon as every reference node publishes), again every 0.2 s while it
  is refused (inputs stale for a moment); prints ``arm`` once every chain is armed. The run is the
  deliberate arming step (safety_node.py): the scenario needs no manual one. Arming only now,
  after every node (the reference nodes last) has started, keeps the CPU burst of those start-ups
  from latching a chain that is already running: with two chains the second reference node's
  start-up starved the first chain's simulated plant for 0.33 s, a real position dropout for
  its controller (safety.RearmLatch).

One process for all phases saves a second interpreter start-up. On a timeout (``--timeout`` per
phase) it says on stderr what is missing and exits with 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

EXIT_OK, EXIT_TIMEOUT, EXIT_USAGE = 0, 1, 2

#: Nodes of one actuator chain (their names as the node files set them).
CHAIN_NODES = ("plant", "epv", "lvdt", "pressure_sensor", "observer", "safety", "controller",
               "reference")
RECORDER = "recorder"

# Hardware-model fields that the simulated-hardware nodes declare as parameters of the same name.
_HARDWARE_PARAMS = {
    "valve": ("epv", ("time_constant_s", "slew_rate_pa_per_s", "supply_pressure_pa")),
    "lvdt": ("lvdt", ("noise_std_m", "resolution_m", "range_min_m", "range_max_m")),
    "pressure_sensor": ("pressure_sensor",
                        ("noise_std_pa", "resolution_pa", "range_min_pa", "range_max_pa")),
}
#: epv_node's default command clip [Pa] (epv_node.yaml).
EPV_MAX_PRESSURE_PA = 450.0e3

#: Controller fields set by the node itself (from its own parameters), not as smc.* / pid.*.
_NODE_OWN_FIELDS = ("min_pressure_pa", "max_pressure_pa", "dt_s")


class PlanError(Exception):
    """Bad input to ``plan`` (exit code 2)."""


def ros_value(value: object) -> str:
    """``value`` as a ``-p name:=value`` literal of the right ROS type: a float always has a '.'
    (``10`` would be an integer and refused by a double parameter), bools are true/false."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise PlanError(f"cannot pass the non-finite value {value} as a parameter")
        text = repr(value)
        if "e" in text and "." not in text.split("e")[0]:
            mantissa, exponent = text.split("e")
            text = f"{mantissa}.0e{exponent}"
        elif "." not in text and "e" not in text:
            text += ".0"
        return text
    return str(value)


def plan(scenario: str, controller: str, plant: str) -> dict[str, object]:
    """Run settings and the per-node overrides (``{"overrides": {node: {name: value}}, ...}``)."""
    from pam_controller.sim import defaults, scenarios
    from pam_controller.sim.controllers import CONTROLLERS
    from pam_model.coefficients import NAMED_SETS, CoefficientError, named_coefficients

    if scenario not in scenarios.SCENARIOS:
        raise PlanError(f"--scenario: unknown {scenario!r}; valid: "
                        f"{', '.join(scenarios.SCENARIOS)}")
    if controller not in CONTROLLERS:
        raise PlanError(f"--controller: unknown {controller!r}; valid: {', '.join(CONTROLLERS)}")
    plant_arg = plant
    if plant not in NAMED_SETS:
        if not plant.endswith((".yaml", ".yml")):
            raise PlanError(f"--plant: unknown {plant!r}; valid: {', '.join(NAMED_SETS)} "
                            "or a FILE.yaml")
        path = Path(plant).expanduser()
        if not path.is_file():
            raise PlanError(f"--plant: no such file {plant!r}; valid: {', '.join(NAMED_SETS)} "
                            "or a FILE.yaml")
        plant_arg = str(path.resolve())
    try:
        named_coefficients(plant_arg)
    except CoefficientError as exc:
        raise PlanError(f"--plant: {exc}") from None
    try:
        sim = defaults.load_defaults(defaults.HARDWARE_DEFAULTS)
    except defaults.DefaultsError as exc:
        raise PlanError(f"defaults: {exc}") from None
    spec = sim.controller_spec(controller, scenario)
    reference = scenarios.make_scenario(scenario, None, plant)
    amplitude = (reference.step_amplitude_m if reference.step_amplitude_m is not None
                 else scenarios.SINE_AMPLITUDE_M if scenario == "sine"
                 else scenarios.EXERCISE_AMPLITUDE_M)
    period_s = 1.0 / 125.0

    model = {"model.mass_kg": float(spec.nominal.mass_kg), "model.k_model": spec.nominal.k_model,
             "model.tie_rule": spec.nominal.tie_rule}
    velocity = {"velocity.bandwidth_hz": float(spec.velocity_bandwidth_hz or 0.0)}
    overrides: dict[str, dict[str, object]] = {name: {} for name in CHAIN_NODES}
    overrides["plant"].update({"coefficients": plant_arg, "load_mass_kg": float(sim.mass_kg),
                               "integration_rate_hz": float(sim.plant_rate_hz)})
    observer = {"period_s": period_s, **model, **velocity,
                "observer.c1_n_per_m": float(spec.observer_c1_n_per_m)}
    if spec.observer_c2_ns_per_m is not None:
        observer["observer.c2_ns_per_m"] = float(spec.observer_c2_ns_per_m)
    overrides["observer"].update(observer)
    ctrl: dict[str, object] = {"controller": controller, "period_s": period_s, **model, **velocity}
    warnings: list[str] = []
    notes: list[str] = []
    group, params = ("pid", spec.pid) if controller == "pid" else ("smc", spec.smc)
    ctrl.update(_controller_overrides(group, params, warnings))
    ctrl["max_pressure_pa"] = float(params.max_pressure_pa)
    if params.max_pressure_pa > EPV_MAX_PRESSURE_PA:
        # The EPV's clamp is the valve driver's limit (the muscle's rating, docs/SAFETY.md): no
        # controller tuning raises it. Commands above it are clipped by the valve.
        warnings.append(f"the controller's max_pressure_pa {params.max_pressure_pa:.0f} Pa exceeds "
                        f"the EPV's {EPV_MAX_PRESSURE_PA:.0f} Pa (epv_node.yaml): the valve clips "
                        "it, so the graph no longer runs what scripts/simulate simulates")
    overrides["controller"].update(ctrl)
    hardware = sim.hardware.as_dict()
    for section, (node, names) in _HARDWARE_PARAMS.items():
        for name in names:
            value = float(hardware[section][name])
            if math.isfinite(value):
                overrides[node][name] = value
            else:
                warnings.append(f"hardware.{section}.{name} = {value}: the node has no 'no limit' "
                                "value; its params file's value is used")
    if hardware["valve"].get("delay_steps"):
        overrides["epv"]["delay_s"] = float(hardware["valve"]["delay_steps"]) / sim.plant_rate_hz
    # The reference rests at 0 for this long before the scenario: the controller settles the plant
    # at x = 0 (it sinks to about -7.5 mm while the valve vents before the first command) and the
    # recorder subscribes to the new reference topic (DDS discovery of the new node: tens of ms
    # on an idle machine, 2 s measured with the machine's two cores overloaded). reference.yaml's
    # 2 s left too little margin for the latter.
    start_delay_s = 3.0
    overrides["reference"].update({"period_s": period_s, "scenario": scenario,
                                   "amplitude_m": float(amplitude), "start_delay_s": start_delay_s,
                                   "step.rise_s": 0.0,
                                   # the clock waits for these, so the bag always has the start
                                   "wait_for_subscriber_nodes": "controller,recorder"})
    return {"scenario": scenario, "controller": controller, "plant": plant,
            "plant_arg": plant_arg, "amplitude_m": float(amplitude),
            "start_delay_s": start_delay_s, "defaults_file": sim.source,
            "uses_observer": spec.uses_observer, "overrides": overrides, "warnings": warnings,
            "notes": notes}


def _controller_overrides(group: str, params: object, warnings: list[str]) -> dict[str, object]:
    """``<group>.<field>`` overrides of smc_node for the fields of ``params`` (SmcParams or
    PidParams) that the node declares; a tuned field it does not declare is a warning (the graph
    would then run the field's default, unlike ``scripts/simulate``)."""
    from pam_controller import smc_node

    declared = {name for name, *_ in getattr(smc_node, f"_{group.upper()}_PARAMS")}
    declared |= {name for name, *_ in getattr(smc_node, f"_{group.upper()}_BOOL_PARAMS", ())}
    if group == "pid":
        declared |= {"anti_windup", "feedforward"}
    default = type(params)()
    out: dict[str, object] = {}
    for field in dataclasses.fields(params):
        name, value = field.name, getattr(params, field.name)
        if name in _NODE_OWN_FIELDS:
            if name == "min_pressure_pa" and value != getattr(default, name):
                warnings.append(f"{group}.{name} = {value}: smc_node has no such parameter "
                                "(it clamps at 0 Pa), so the graph differs from scripts/simulate")
            continue
        if name in declared:
            out[f"{group}.{name}"] = float(value) if isinstance(value, int) and \
                not isinstance(value, bool) else value
        elif value != getattr(default, name):
            warnings.append(f"{group}.{name} = {value}: smc_node does not declare it, so the graph "
                            f"runs {getattr(default, name)} and differs from scripts/simulate")
    return out


def plan_as_bash(result: dict[str, object]) -> str:
    """``plan``'s result as bash assignments (values quoted for ``eval``)."""
    lines = [f"PLAN_AMPLITUDE_M={shlex.quote(repr(result['amplitude_m']))}",
             f"PLAN_START_DELAY_S={shlex.quote(repr(result['start_delay_s']))}",
             f"PLAN_PLANT_ARG={shlex.quote(str(result['plant_arg']))}",
             f"PLAN_DEFAULTS_FILE={shlex.quote(str(result['defaults_file']))}",
             f"PLAN_USES_OBSERVER={1 if result['uses_observer'] else 0}"]
    for node, values in result["overrides"].items():  # type: ignore[union-attr]
        args = []
        for name, value in values.items():
            args += ["-p", shlex.quote(f"{name}:={ros_value(value)}")]
        lines.append(f"OVR_{node}=({' '.join(args)})")
    for warning in result["warnings"]:  # type: ignore[union-attr]
        print(f"[run] warning: {warning}", file=sys.stderr)
    for note in result["notes"]:  # type: ignore[union-attr]
        print(f"[run] note: {note}", file=sys.stderr)
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# wait


@dataclasses.dataclass
class _Chain:
    namespace: str
    state_with_measurement: bool = False
    estimate: bool = False
    safety: bool = False
    reference_stamp_s: float | None = None


def wait(namespaces: Sequence[str], phases: Sequence[str], observer: bool, timeout_s: float,
         out=None, linger: bool = False) -> int:
    """The probe of ``wait`` (module docstring): each phase in turn, with ``timeout_s`` each; after
    each a line on ``out`` (``graph`` / ``reference <first stamp [s]>``); with ``linger`` it then
    stays in the graph until interrupted. Returns the exit code."""
    import rclpy
    from pam_graph import qos, topics
    from rclpy.node import Node

    from pam_msgs.msg import ControllerState, DisturbanceEstimate, SafetyState, TrackingReference

    out = out or sys.stdout
    rclpy.init(args=[])
    node = Node("run_probe", start_parameter_services=False)
    chains = {ns: _Chain(ns) for ns in namespaces}

    def on_state(msg: ControllerState, chain: _Chain) -> None:
        if msg.measurement_stamp.sec or msg.measurement_stamp.nanosec:
            chain.state_with_measurement = True

    def on_estimate(_msg: DisturbanceEstimate, chain: _Chain) -> None:
        chain.estimate = True

    def on_safety(_msg: SafetyState, chain: _Chain) -> None:
        chain.safety = True

    def on_reference(msg: TrackingReference, chain: _Chain) -> None:
        if chain.reference_stamp_s is None:
            chain.reference_stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    subscriptions = []
    for ns, chain in chains.items():
        subscriptions.append(node.create_subscription(
            ControllerState, f"{ns}/{topics.CONTROLLER_STATE}", lambda m, c=chain: on_state(m, c),
            qos.STREAM))
        subscriptions.append(node.create_subscription(
            SafetyState, f"{ns}/{topics.SAFETY_STATE}", lambda m, c=chain: on_safety(m, c),
            qos.LATCHED))
        if observer:
            subscriptions.append(node.create_subscription(
                DisturbanceEstimate, f"{ns}/{topics.DISTURBANCE_ESTIMATE}",
                lambda m, c=chain: on_estimate(m, c), qos.STREAM))
        if "reference" in phases:
            subscriptions.append(node.create_subscription(
                TrackingReference, f"{ns}/{topics.REFERENCE}",
                lambda m, c=chain: on_reference(m, c), qos.STREAM))

    def recorder_misses(phase: str) -> list[str]:
        """Topics of the phase with a publisher that the recorder does not subscribe to yet."""
        expected = [topics.DIAGNOSTICS] if phase == "graph" else [
            f"{ns}/{topics.REFERENCE}" for ns in namespaces]
        if phase == "graph":
            for topic, _ in node.get_topic_names_and_types():
                # Only topics with a publisher: the recorder cannot (and need not) record the
                # others (a subscriber's topic, e.g. safety/state in the simulation).
                if (any(topic.startswith(ns + "/") for ns in namespaces)
                        and node.get_publishers_info_by_topic(topic)):
                    expected.append(topic)
        return [t for t in sorted(set(expected))
                if not any(s.node_name == RECORDER
                           for s in node.get_subscriptions_info_by_topic(t))]

    def missing(phase: str) -> list[str]:
        what = []
        for ns, chain in chains.items():
            if phase == "graph":
                if not chain.state_with_measurement:
                    what.append(f"{ns}/{topics.CONTROLLER_STATE} with a measurement")
                if observer and not chain.estimate:
                    what.append(f"{ns}/{topics.DISTURBANCE_ESTIMATE}")
                if not chain.safety:
                    what.append(f"{ns}/{topics.SAFETY_STATE}")
            elif phase == "reference" and chain.reference_stamp_s is None:
                what.append(f"{ns}/{topics.REFERENCE}")
        if phase == "arm":
            arm.step()
            return [] if arm.done else [f"{ns}/{topics.ARM_SERVICE} granted" for ns in namespaces
                                        if ns not in arm.armed]
        if (phase == "reference" and not what and "arm" in phases):
            # Every reference node is up (the last start-ups are over): arm already, while the
            # recorder subscribes, so that the controllers settle longer before the scenario.
            arm.step()
        return what or [f"recorder subscription to {t}" for t in recorder_misses(phase)]

    arm = _ArmRequests(node, list(namespaces)) if "arm" in phases else None
    code = EXIT_OK
    try:
        for phase in phases:
            deadline = time.monotonic() + timeout_s
            while missing(phase):
                if time.monotonic() > deadline:
                    print(f"[run] after {timeout_s:g} s still waiting for: "
                          f"{', '.join(missing(phase))}", file=sys.stderr)
                    code = EXIT_TIMEOUT
                    break
                rclpy.spin_once(node, timeout_sec=0.05)
            if code != EXIT_OK:
                break
            if phase == "reference":
                # Also when the recorder was seen subscribed [s since the epoch]: run.sh checks that
                # this is before the scenario starts (start_delay_s after the first reference).
                first = min(c.reference_stamp_s for c in chains.values())
                print(f"reference {first:.9f} {time.time():.9f}", file=out, flush=True)
            else:
                print(phase, file=out, flush=True)
        if linger and code == EXIT_OK:
            # Stay in the graph until SIGINT (run.sh stops the probe first at the end): a
            # participant leaving makes Fast DDS stall every node of the graph for 0.1-0.2 s while
            # they drop its endpoints (seen: all topics 166 ms without a message, 9 s into a run),
            # enough to vent, or latch, a running chain. Not spinning: nothing is taken any more.
            while True:
                time.sleep(0.5)
    except KeyboardInterrupt:
        code = 130
    finally:
        for sub in subscriptions:
            node.destroy_subscription(sub)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


#: Pause between arm requests that the supervisor refused (transiently stale inputs) [s].
ARM_RETRY_S = 0.2


class _ArmRequests:
    """``safety/arm`` (std_srvs/Trigger) in every namespace, without blocking: :meth:`step` sends
    or resends (``ARM_RETRY_S`` after a refusal, whose message goes to stderr) and collects."""

    def __init__(self, node, namespaces: Sequence[str]) -> None:
        from pam_graph import topics
        from std_srvs.srv import Trigger

        self._request = Trigger.Request
        self._service = topics.ARM_SERVICE
        self.clients = {ns: node.create_client(Trigger, f"{ns}/{topics.ARM_SERVICE}")
                        for ns in namespaces}
        self._pending: dict[str, object] = {}
        self._retry_at = dict.fromkeys(namespaces, 0.0)
        self.armed: set[str] = set()

    @property
    def done(self) -> bool:
        return len(self.armed) == len(self.clients)

    def step(self) -> None:
        now = time.monotonic()
        for ns, client in self.clients.items():
            if ns in self.armed:
                continue
            future = self._pending.get(ns)
            if future is None:
                if now >= self._retry_at[ns] and client.service_is_ready():
                    self._pending[ns] = client.call_async(self._request())
            elif future.done():
                del self._pending[ns]
                result = future.result()
                if result is not None and result.success:
                    self.armed.add(ns)
                else:
                    why = result.message if result is not None else "no answer"
                    print(f"[run] {ns}/{self._service}: {why}; retrying", file=sys.stderr)
                    self._retry_at[ns] = now + ARM_RETRY_S


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="run_graph", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    pl = sub.add_parser("plan", help="print the per-node overrides as bash assignments")
    pl.add_argument("--scenario", required=True)
    pl.add_argument("--controller", required=True)
    pl.add_argument("--plant", required=True)
    w = sub.add_parser("wait", help="wait until the graph (or the reference) is up")
    w.add_argument("--namespaces", required=True, help="comma-separated, e.g. /thumb,/fingers")
    w.add_argument("--phases", default="graph,reference,arm",
                   help="comma-separated, in order: graph, reference, arm (default all)")
    w.add_argument("--observer", action="store_true", help="also wait for disturbance_estimate")
    w.add_argument("--timeout", type=float, default=60.0, help="give up after this long [s]")
    w.add_argument("--linger", action="store_true",
                   help="after the last phase stay in the graph until SIGINT (no participant "
                   "leaves during the run)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.command == "plan":
        try:
            print(plan_as_bash(plan(args.scenario, args.controller, args.plant)))
        except PlanError as exc:
            print(f"run.sh: error: {exc}", file=sys.stderr)
            return EXIT_USAGE
        return EXIT_OK
    namespaces = [ns if ns.startswith("/") else "/" + ns for ns in args.namespaces.split(",") if ns]
    phases = [p for p in args.phases.split(",") if p]
    if not phases or any(p not in ("graph", "reference", "arm") for p in phases):
        print(f"run_graph wait: error: --phases: {args.phases!r}; valid: graph, reference, arm",
              file=sys.stderr)
        return EXIT_USAGE
    return wait(namespaces, phases, args.observer, args.timeout, linger=args.linger)


if __name__ == "__main__":
    sys.exit(main())
