"""Inject a fault plan (:mod:`pam_controller.fault_plan`) into a running graph, marking each action
in the bag.

    python -m pam_controller.tools.fault_plan check PLAN.yaml [--actuators thumb[,fingers]]
                   [--duration S]
    python -m pam_controller.tools.fault_plan run PLAN.yaml --namespaces /thumb[,/fingers]
                   [--origin-s EPOCH_S] [--run-json RUN_JSON] [--pid /thumb/epv=1234 ...]

``check`` validates the plan against the installed params files of pam_hw_sim (which parameters
are runtime fault switches, and their types) and the run's actuators and duration; a bad plan
prints a message naming the file and the entry and exits with 2 (scripts/run.sh calls it before
it starts anything).

``run`` (scripts/run.sh ``--faults`` starts it once the scenario clock runs) joins the graph as
node ``/fault_plan``, waits for the services it needs (``<ns>/<node>/set_parameters``,
``<ns>/safety/set_estop``, ...) and for the recorder to subscribe to each
``<ns>/experiment/marker``, then applies each action at ``EPOCH_S + t_s`` (``EPOCH_S``: the
scenario's t = 0, ROS time in s since the epoch; default: when it is ready), in every namespace it
applies to at once:

* set: rcl_interfaces/SetParameters on the node; a refusal (range, read-only) is an error;
* estop / rearm: the service call; ``success = false`` is an error (a refused re-arm is asked
  again for up to ``REARM_RETRY_S``: inputs may be transiently stale);
* kill: SIGKILL to the node's process, its pid from run.sh's ``run.json`` (``--run-json``) or
  ``--pid``; a line ``killing <name> <pid>`` on stdout first, so that run.sh knows the death is
  planned.

Each applied action is marked with a pam_msgs/ExperimentMarker (``KIND_OTHER``, ``EVENT_START``,
``segment_id`` = :meth:`Action.segment_id`, pressure_pa and load_n NaN: not applicable) on
``<ns>/experiment/marker``, stamped with the ROS time just before the request is sent (or the
signal): the earliest instant the fault can act, so that a reaction time measured from the marker
errs long, never short. The marker is published once the action succeeded. stdout gets one line
per action (``applied <t_s> <segment_id> <stamp [s]> <namespaces>``). Exit codes: 0 every action
applied; 1 one failed (the others still run); 2 bad plan or usage; 130 interrupted before
the last action (a SIGINT after it, while the markers go out, is a normal end).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from pam_controller.fault_plan import (
    GLOBAL_NODES,
    Action,
    PlanError,
    load_plan,
    settable_parameters,
)

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Longest wait for a service call's answer [s].
CALL_TIMEOUT_S = 2.0
#: How long a refused re-arm is asked again before the plan fails [s] (``_call``).
REARM_RETRY_S = 1.0
#: Longest wait for the services and the recorder's marker subscription before the first action [s].
READY_TIMEOUT_S = 30.0
#: Time the node stays up after the last action so that its markers reach the recorder [s].
LINGER_S = 0.5
#: The checkout (scripts/env.sh exports PAM_WS_ROOT; else from this file's place in the tree).
ROOT = Path(os.environ.get("PAM_WS_ROOT") or Path(__file__).resolve().parents[5])


def log(msg: str) -> None:
    print(f"[faults] {msg}", file=sys.stderr, flush=True)


def hw_params_files() -> dict[str, Path]:
    """``{node name: params file}`` of pam_hw_sim's nodes (``<node>_node.yaml``): the installed
    share directory, or the source tree when pam_hw_sim is not installed."""
    try:
        from ament_index_python.packages import get_package_share_directory

        config = Path(get_package_share_directory("pam_hw_sim")) / "config"
    except (ImportError, LookupError):
        config = ROOT / "pam_ws" / "src" / "pam_hw_sim" / "config"
    return {p.stem.removesuffix("_node"): p for p in sorted(config.glob("*_node.yaml"))}


def rearm_service() -> str | None:
    """The (re-)arm service of the graph (``pam_graph.topics.ARM_SERVICE``, std_srvs/Trigger of
    the safety supervisor), if it has one."""
    from pam_graph import topics

    return getattr(topics, "ARM_SERVICE", None)


def load(path: str, actuators: Sequence[str], duration_s: float | None) -> list[Action]:
    return load_plan(path, settable_parameters(hw_params_files()), actuators, duration_s,
                     rearm_available=rearm_service() is not None)


def pids_from_run_json(text: str) -> dict[str, int]:
    """``{node name: pid}`` (``/thumb/controller``: 1234) from run.sh's run.json."""
    return {n["name"]: int(n["pid"]) for n in json.loads(text).get("nodes", [])}


def targets(action: Action, namespaces: Sequence[str]) -> list[str]:
    """The namespaces ``action`` acts on (all of the run unless it names actuators)."""
    return [ns for ns in namespaces if action.applies_to(ns.strip("/"))]


class Injector:
    """The ``/fault_plan`` node: clients, marker publishers and the actions (module docstring)."""

    def __init__(self, actions: Sequence[Action], namespaces: Sequence[str],
                 pids: Mapping[str, int]) -> None:
        from pam_graph import qos, topics
        from rclpy.node import Node

        from pam_msgs.msg import ExperimentMarker

        self.actions, self.namespaces, self.pids = list(actions), list(namespaces), dict(pids)
        self.remaining = len(self.actions)  # actions not applied yet
        self.code = EXIT_OK
        self.node = Node("fault_plan", start_parameter_services=False)
        self._marker_type = ExperimentMarker
        self.markers = {ns: self.node.create_publisher(
            ExperimentMarker, f"{ns}/{topics.EXPERIMENT_MARKER}", qos.STREAM)
            for ns in namespaces}
        self.clients: dict[tuple[str, str], object] = {}
        for action in self.actions:
            for ns in targets(action, namespaces):
                self._client(action, ns)

    def _client(self, action: Action, ns: str):
        from pam_graph import topics
        from rcl_interfaces.srv import SetParameters
        from std_srvs.srv import Trigger

        from pam_msgs.srv import SetEStop

        if action.kind == "kill":
            return None
        key = (ns, action.node if action.kind == "set" else action.kind)
        if key not in self.clients:
            if action.kind == "set":
                service = (SetParameters, f"{ns}/{action.node}/set_parameters")
            elif action.kind == "estop":
                service = (SetEStop, f"{ns}/{topics.ESTOP_SERVICE}")
            else:
                service = (Trigger, f"{ns}/{rearm_service()}")
            self.clients[key] = self.node.create_client(*service)
        return self.clients[key]

    # --- start-up ------------------------------------------------------------------------------
    def wait_ready(self, timeout_s: float) -> bool:
        """Wait for every service and for the recorder on every marker topic; False on timeout."""
        import rclpy

        deadline = time.monotonic() + timeout_s
        for client in self.clients.values():
            while not client.service_is_ready():
                if time.monotonic() > deadline:
                    log(f"ERROR: service {client.srv_name} not available after {timeout_s:g} s")
                    return False
                rclpy.spin_once(self.node, timeout_sec=0.05)
        while True:
            missing = [pub.topic_name for pub in self.markers.values()
                       if pub.get_subscription_count() == 0 or not any(
                           s.node_name == "recorder"
                           for s in self.node.get_subscriptions_info_by_topic(pub.topic_name))]
            if not missing:
                return True
            if time.monotonic() > deadline:
                log(f"warning: the recorder does not subscribe to {', '.join(missing)}: the bag "
                    "will lack those markers")
                return True
            rclpy.spin_once(self.node, timeout_sec=0.05)

    # --- actions -------------------------------------------------------------------------------
    def run(self, origin_s: float, out) -> int:
        import rclpy

        for action in self.actions:
            at_s = origin_s + action.t_s
            while (left := at_s - time.time()) > 0:
                rclpy.spin_once(self.node, timeout_sec=min(left, 0.05))
            late_s = time.time() - at_s
            if late_s > 0.05:
                log(f"warning: actions[{action.index}] (t_s {action.t_s:g}) {late_s:.3f} s late")
            namespaces = targets(action, self.namespaces)
            if action.kind == "kill":
                stamp, done = self._kill(action, namespaces, out)
            else:
                stamp, done = self._call(action, namespaces)
            self.remaining -= 1
            if len(done) != len(namespaces):
                self.code = EXIT_FAILED
            for ns in done:
                self._mark(ns, action, stamp)
            if done:
                print(f"applied {action.t_s:g} {action.segment_id()} "
                      f"{stamp.nanoseconds * 1e-9:.9f} {','.join(done)}", file=out, flush=True)
                log(f"t_s {action.t_s:g}: {action.segment_id()} in {', '.join(done)}")
        deadline = time.monotonic() + LINGER_S
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return self.code

    def _request(self, action: Action):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        from std_srvs.srv import Trigger

        from pam_msgs.srv import SetEStop

        if action.kind == "set":
            req = SetParameters.Request()
            req.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in action.values.items()]
            return req
        if action.kind == "estop":
            req = SetEStop.Request()
            req.engage = bool(action.values["engage"])
            req.reason = action.reason or f"fault plan, actions[{action.index}]"
            return req
        return Trigger.Request()

    def _call(self, action: Action, namespaces: Sequence[str]):
        """Send the request to every namespace at once; the namespaces where it succeeded.

        A re-arm the supervisor refuses is asked again every 0.1 s for up to ``REARM_RETRY_S``
        (its inputs may be transiently stale: a stall of the graph as this process joins it, or a
        fault just cleared); the stamp is then that of the attempt that succeeded."""
        import rclpy

        if action.kind != "rearm":
            return self._call_once(action, namespaces, quiet=False)
        deadline = time.monotonic() + REARM_RETRY_S
        pending, done, stamp = list(namespaces), [], None
        while pending:
            last = time.monotonic() >= deadline
            stamp_try, ok = self._call_once(action, pending, quiet=not last)
            if ok:
                stamp = stamp_try
            done += ok
            pending = [ns for ns in pending if ns not in ok]
            if last or not pending:
                break
            pause = time.monotonic() + 0.1
            while time.monotonic() < pause:
                rclpy.spin_once(self.node, timeout_sec=0.02)
        return (stamp if stamp is not None else self.node.get_clock().now()), done

    def _call_once(self, action: Action, namespaces: Sequence[str], quiet: bool):
        """One round of requests (``quiet``: refusals are not logged as errors)."""
        import rclpy

        key = action.node if action.kind == "set" else action.kind
        stamp = self.node.get_clock().now()
        futures = {ns: self.clients[(ns, key)].call_async(self._request(action))
                   for ns in namespaces}
        deadline = time.monotonic() + CALL_TIMEOUT_S
        while not all(f.done() for f in futures.values()) and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.01)
        done = []
        for ns, future in futures.items():
            what = f"actions[{action.index}] ({action.segment_id()}) in {ns}"
            if not future.done():
                log(f"ERROR: {what}: no answer within {CALL_TIMEOUT_S:g} s")
                continue
            result = future.result()
            if action.kind == "set":
                refused = [f"{name}: {r.reason}" for name, r in
                           zip(action.values, result.results, strict=False) if not r.successful]
                if refused:
                    log(f"ERROR: {what}: refused: {'; '.join(refused)}")
                    continue
            elif not result.success:
                if not quiet:
                    log(f"ERROR: {what}: {result.message}")
                continue
            done.append(ns)
        return stamp, done

    def _kill(self, action: Action, namespaces: Sequence[str], out):
        """SIGKILL the node in every namespace (the recorder once); the namespaces where it died."""
        names = ([f"/{action.node}"] if action.node in GLOBAL_NODES
                 else [f"{ns}/{action.node}" for ns in namespaces])
        stamp = self.node.get_clock().now()
        killed = []
        for name in names:
            pid = self.pids.get(name)
            if pid is None:
                log(f"ERROR: actions[{action.index}]: no pid of {name} (run.json / --pid); "
                    f"known: {', '.join(sorted(self.pids)) or 'none'}")
                continue
            print(f"killing {name} {pid}", file=out, flush=True)  # before: run.sh must know
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                log(f"ERROR: actions[{action.index}]: {name} (pid {pid}) is not running")
                continue
            killed.append(name)
        if action.node in GLOBAL_NODES:
            return stamp, list(namespaces) if killed else []
        return stamp, [ns for ns in namespaces if f"{ns}/{action.node}" in killed]

    def _mark(self, ns: str, action: Action, stamp) -> None:
        msg = self._marker_type()
        msg.header.stamp = stamp.to_msg()
        msg.segment_id = action.segment_id()
        msg.kind = self._marker_type.KIND_OTHER
        msg.event = self._marker_type.EVENT_START
        msg.pressure_pa = float("nan")
        msg.load_n = float("nan")
        self.markers[ns].publish(msg)


def run(actions: Sequence[Action], namespaces: Sequence[str], origin_s: float | None,
        pids: Mapping[str, int], out=None) -> int:
    """Execute ``actions`` (module docstring); returns the exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    out = out or sys.stdout
    rclpy.init(args=[])
    injector = None
    try:
        injector = Injector(actions, namespaces, pids)
        if not injector.wait_ready(READY_TIMEOUT_S):
            return EXIT_FAILED
        print("ready", file=out, flush=True)
        if origin_s is None:
            origin_s = time.time()
        return injector.run(origin_s, out)
    except (KeyboardInterrupt, ExternalShutdownException):
        if injector is not None and injector.remaining == 0:  # stopped while lingering: done
            return injector.code
        log(f"interrupted: {injector.remaining if injector else 'all'} actions not applied")
        return EXIT_INTERRUPTED
    finally:
        if injector is not None:
            injector.node.destroy_node()
        rclpy.try_shutdown()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fault_plan", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="validate a plan (exit 2 if bad)")
    c.add_argument("plan")
    c.add_argument("--actuators", default="thumb", help="comma-separated chains of the run")
    c.add_argument("--duration", type=float, default=None, help="scenario length [s] of the run")
    r = sub.add_parser("run", help="execute a plan on the running graph")
    r.add_argument("plan")
    r.add_argument("--namespaces", required=True, help="comma-separated, e.g. /thumb,/fingers")
    r.add_argument("--origin-s", type=float, default=None,
                   help="ROS time [s since the epoch] of scenario t = 0 (default: when ready)")
    r.add_argument("--run-json", default=None, help="run.sh's run.json: the nodes' pids (kill)")
    r.add_argument("--pid", action="append", default=[], metavar="NAME=PID",
                   help="a node's pid for kill, e.g. /thumb/epv=1234 (repeatable)")
    r.add_argument("--duration", type=float, default=None, help="scenario length [s] of the run")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.command == "check":
        actuators = [a for a in args.actuators.split(",") if a]
    else:
        namespaces = ["/" + ns.strip("/") for ns in args.namespaces.split(",") if ns.strip("/")]
        actuators = [ns.strip("/") for ns in namespaces]
    try:
        actions = load(args.plan, actuators, args.duration)
    except PlanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.command == "check":
        print(f"fault plan {args.plan}: {len(actions)} actions, "
              f"t_s {actions[0].t_s:g} .. {actions[-1].t_s:g}", file=sys.stderr)
        return EXIT_OK
    pids: dict[str, int] = {}
    if args.run_json:
        pids.update(pids_from_run_json(Path(args.run_json).read_text(encoding="utf-8")))
    for item in args.pid:
        name, _, pid = item.partition("=")
        if not pid.isdigit():
            print(f"error: --pid: {item!r} is not NAME=PID", file=sys.stderr)
            return EXIT_USAGE
        pids[name] = int(pid)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    return run(actions, namespaces, args.origin_s, pids)


if __name__ == "__main__":
    sys.exit(main())
