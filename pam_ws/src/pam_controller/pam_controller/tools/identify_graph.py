"""``scripts/identify``: the identification protocol on the simulated ROS node graph, recorded.

    python -m pam_controller.tools.identify_graph [--offline] [--quick] [--plant P] [--seed N]
        [--out BAG] [--coulomb-layer MPS] [--namespace /thumb] [--startup-timeout S]

``--offline`` hands over to :mod:`pam_model.identification.cli` (numpy, no ROS). Otherwise it
runs the schedule of :mod:`pam_model.identification.protocol` on the graph, as ``scripts/run.sh``
runs a tracking scenario:

* **processes** (each its own session, log in ``<run dir>/logs/``; the installed executables of
  ``pam_ws/install``, or ``ros2 run`` when there is a ros2 CLI; each with its params file from
  ``share/<pkg>/config`` plus the overrides below): ``/recorder`` first (records the namespace
  and ``/diagnostics`` into the bag), then ``<ns>/plant`` (the coefficients, the first segment's
  mass and rest position, state at 1250 Hz: the acquisition clock the sensors sample on, end
  stops at -25/+75 mm, the Coulomb layer), ``<ns>/epv`` (its defaults: 250 Hz, 40 ms lag),
  ``<ns>/lvdt`` and ``<ns>/pressure_sensor`` (both 1250 Hz, the paper's acquisition rate). No
  controller: the experiments are open loop.
* **this process** is the experimenter (node ``<ns>/identify``): it publishes the pressure
  command at 125 Hz from the start (the EPV vents after 0.1 s without one), waits until a
  position arrives and the recorder subscribes to every topic, holds the first command for
  ``PREROLL_S``, then walks the schedule on a 125 Hz timer. At each segment boundary it publishes
  the END marker of the old segment and the START marker of the new one (stamped with its clock
  at that tick, which is when the new command goes out), a ``sim/load_command`` when the load
  changes (the moving mass ``load / g + carriage``), and from then on the new command.
* **end**: every node gets SIGINT, the recorder last (it then closes the bag); a node still
  running after 10 s (recorder: 30 s) is killed and reported. Ctrl-C does the same at any time.

ROS_DOMAIN_ID: the caller's if set, else a free one of 215..232 held by a lock for the run (the
same pool and lock files as scripts/run.sh), with discovery on this host only. Exit codes: 0; 1 the
run failed (a node died, the graph did not come up, the bag is missing); 2 bad usage; 130
interrupted (the nodes are still stopped and the bag closed).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pam_model.bag_durable import bag_state
from pam_model.identification import cli as offline_cli
from pam_model.identification.offline import STROKE_LIMITS_M
from pam_model.identification.protocol import (
    COMMAND_RATE_HZ,
    EVENT_END,
    EVENT_START,
    LVDT_RATE_HZ,
    PRESSURE_RATE_HZ,
    Protocol,
    protocol_by_name,
)
from pam_model.model import equilibrium_position

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Plant state rate of identification runs [Hz]: the acquisition clock on which the LVDT and the
#: pressure sensor sample (pam_hw_sim's nodes are event-driven on sim/plant_state).
PLANT_STATE_RATE_HZ = LVDT_RATE_HZ
#: First command held this long after the graph is up, before the first segment [s].
PREROLL_S = 1.0
STOP_TIMEOUT_S = 10.0
RECORDER_STOP_TIMEOUT_S = 30.0
DOMAIN_POOL = range(215, 233)

#: The checkout (scripts/env.sh exports PAM_WS_ROOT; else from this file's place in the tree).
ROOT = Path(os.environ.get("PAM_WS_ROOT") or Path(__file__).resolve().parents[5])
INSTALL = ROOT / "pam_ws" / "install"


def log(msg: str) -> None:
    print(f"[identify] {msg}", file=sys.stderr, flush=True)


def _ros_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        if "e" in text and "." not in text.split("e")[0]:
            mantissa, exponent = text.split("e")
            return f"{mantissa}.0e{exponent}"
        return text if ("." in text or "e" in text) else text + ".0"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(f'"{v}"' for v in value) + "]"
    return str(value)


class Graph:
    """The node processes of one run."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen, object]] = []
        self.ros2 = shutil.which("ros2")

    def start(self, namespace: str, package: str, executable: str, name: str,
              overrides: dict[str, object]) -> None:
        params = INSTALL / package / "share" / package / "config" / (
            "recorder.yaml" if executable == "recorder_node" else f"{executable}.yaml")
        cmd = [self.ros2, "run", package, executable] if self.ros2 else \
            [str(INSTALL / package / "lib" / package / executable)]
        if not self.ros2 and not Path(cmd[0]).is_file():
            raise RuntimeError(f"{cmd[0]} not found: is pam_ws built (scripts/setup.sh)?")
        cmd += ["--ros-args", "-r", f"__ns:={namespace}", "--params-file", str(params)]
        for key, value in overrides.items():
            cmd += ["-p", f"{key}:={_ros_value(value)}"]
        full = f"{namespace.rstrip('/')}/{name}"
        out = open(self.log_dir / f"{full.strip('/').replace('/', '.')}.log", "w")  # noqa: SIM115
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append((full, proc, out))

    def dead(self) -> str | None:
        """``name (exit code)`` of a node that exited on its own, else None."""
        for name, proc, _ in self.procs:
            if proc.poll() is not None:
                return f"{name} (exit code {proc.returncode}, log in {self.log_dir})"
        return None

    def stop(self) -> list[str]:
        """SIGINT to every node, the recorder last; returns the nodes that failed."""
        failed = []
        recorder = [p for p in self.procs if p[0] == "/recorder"]
        others = [p for p in self.procs if p[0] != "/recorder"]
        for group, timeout in ((others, STOP_TIMEOUT_S), (recorder, RECORDER_STOP_TIMEOUT_S)):
            for _, proc, _ in group:
                if proc.poll() is None:
                    with contextlib.suppress(ProcessLookupError):
                        proc.send_signal(signal.SIGINT)
            deadline = time.monotonic() + timeout
            for name, proc, out in group:
                try:
                    proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    log(f"ERROR: {name} did not exit within {timeout:g} s of SIGINT: killing it")
                    proc.kill()
                    proc.wait()
                    failed.append(f"{name}=killed")
                out.close()
                if proc.returncode not in (0, -signal.SIGINT) and f"{name}=killed" not in failed:
                    failed.append(f"{name}={proc.returncode}")
        self.procs = []
        return failed


def claim_domain() -> tuple[int, object | None]:
    """The caller's ROS_DOMAIN_ID, or a free one of the pool held by a lock file."""
    if os.environ.get("ROS_DOMAIN_ID"):
        return int(os.environ["ROS_DOMAIN_ID"]), None
    lock_dir = Path(os.environ.get("XDG_RUNTIME_DIR", "/tmp")) / "pam_ws_domains"
    lock_dir.mkdir(parents=True, exist_ok=True)
    pool = list(DOMAIN_POOL)
    start = random.randrange(len(pool))
    for i in range(len(pool)):
        domain = pool[(start + i) % len(pool)]
        handle = open(lock_dir / f"{domain}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError("no free private ROS_DOMAIN_ID in 215..232; set ROS_DOMAIN_ID")


class Experimenter:
    """The node publishing commands, loads and markers on schedule (module docstring)."""

    def __init__(self, protocol: Protocol, namespace: str) -> None:
        import rclpy
        from pam_graph import qos, stamps, topics
        from rclpy.node import Node

        from pam_msgs.msg import ExperimentMarker, LoadCommand, PressureCommand

        self._rclpy, self._stamps = rclpy, stamps
        self._msgs = (ExperimentMarker, LoadCommand, PressureCommand)
        self.protocol = protocol
        self.node = Node("identify", namespace=namespace, start_parameter_services=False)
        self.topics = {name: f"{namespace.rstrip('/')}/{getattr(topics, const)}" for name, const in
                       (("command", "PRESSURE_COMMAND"), ("load", "SIM_LOAD_COMMAND"),
                        ("marker", "EXPERIMENT_MARKER"), ("position", "POSITION"),
                        ("pressure", "PRESSURE"), ("muscle", "SIM_MUSCLE_PRESSURE"),
                        ("state", "SIM_PLANT_STATE"))}
        self.pub_command = self.node.create_publisher(PressureCommand, self.topics["command"],
                                                      qos.STREAM)
        self.pub_load = self.node.create_publisher(LoadCommand, self.topics["load"], qos.STREAM)
        self.pub_marker = self.node.create_publisher(ExperimentMarker, self.topics["marker"],
                                                     qos.STREAM)
        self.positions = 0
        self.node.create_subscription(self._position_type(), self.topics["position"],
                                      self._on_position, qos.STREAM)
        self.starts = protocol.start_times_s()
        self.command_pa = protocol.segments[0].command_pa
        self.load_n = protocol.segments[0].load_n
        self.t0_ns: int | None = None
        self.index = -1
        self.done = False
        self.timer = self.node.create_timer(1.0 / COMMAND_RATE_HZ, self._tick)

    @staticmethod
    def _position_type():
        from pam_msgs.msg import Position

        return Position

    def _on_position(self, _msg: object) -> None:
        self.positions += 1

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def recorder_misses(self) -> list[str]:
        """Topics of the run the recorder does not subscribe to yet."""
        return [t for t in self.topics.values()
                if not any(s.node_name == "recorder"
                           for s in self.node.get_subscriptions_info_by_topic(t))]

    def begin(self, delay_s: float) -> None:
        """Start the schedule ``delay_s`` from now."""
        self.t0_ns = self.now_ns() + int(delay_s * 1e9)

    def _marker(self, index: int, event: int, stamp_ns: int) -> None:
        marker_type = self._msgs[0]
        s = self.protocol.segments[index]
        msg = marker_type()
        msg.header.stamp = self._stamps.from_ns(stamp_ns)
        msg.segment_id = s.segment_id
        msg.kind = int(s.kind)
        msg.event = int(event)
        msg.pressure_pa = float(s.marker_pressure_pa)
        msg.load_n = float(s.marker_load_n)
        self.pub_marker.publish(msg)

    def _tick(self) -> None:
        now = self.now_ns()
        if self.t0_ns is not None and not self.done and now >= self.t0_ns:
            t = (now - self.t0_ns) * 1e-9
            if t >= self.protocol.duration_s:
                self._marker(self.index, EVENT_END, now)
                self.done = True
            else:
                index = int(np.searchsorted(self.starts, t, side="right") - 1)
                if index != self.index:
                    if self.index >= 0:
                        self._marker(self.index, EVENT_END, now)
                    self._marker(index, EVENT_START, now)
                    seg = self.protocol.segments[index]
                    if seg.load_n != self.load_n or self.index < 0:
                        self.load_n = seg.load_n
                        load = self._msgs[1]()
                        load.header.stamp = self._stamps.from_ns(now)
                        load.load_mass_kg = float(self.protocol.moving_mass_kg(seg.load_n))
                        self.pub_load.publish(load)
                    self.command_pa = seg.command_pa
                    self.index = index
        command = self._msgs[2]()
        command.header.stamp = self._stamps.from_ns(now)
        command.pressure_pa = float(self.command_pa)
        self.pub_command.publish(command)

    def progress(self) -> float:
        if self.t0_ns is None:
            return 0.0
        return min(1.0, max(0.0, (self.now_ns() - self.t0_ns) * 1e-9 / self.protocol.duration_s))


def run_graph(args) -> int:
    coeffs, out = offline_cli.check(args)
    protocol = protocol_by_name(args.quick)
    namespace = args.namespace if args.namespace.startswith("/") else "/" + args.namespace
    out = out.resolve()
    run_dir = out.parent
    log_dir = run_dir / f"{out.name}_logs"
    log_dir.mkdir(parents=True, exist_ok=False)
    (log_dir / "ros").mkdir()
    domain, lock = claim_domain()
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_LOG_DIR"] = str(log_dir / "ros")
    os.environ.setdefault("PAM_EXECUTOR", "events")
    os.environ["PYTHONUNBUFFERED"] = "1"
    first = protocol.segments[0]
    mass0 = float(protocol.moving_mass_kg(first.load_n))
    x0 = float(np.clip(equilibrium_position(first.command_pa, coeffs, mass0), *STROKE_LIMITS_M))
    plant_arg = args.plant if not args.plant.endswith((".yaml", ".yml")) else \
        str(Path(args.plant).resolve())
    seed = args.seed
    log(f"graph: {protocol.summary()} on plant '{args.plant}' in {namespace}, "
        f"ROS_DOMAIN_ID={domain}; logs in {log_dir}")
    graph = Graph(log_dir)
    interrupted = {"flag": False}

    def on_signal(_signum, _frame) -> None:
        interrupted["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    experimenter = None
    executor = None
    status = EXIT_OK
    import rclpy

    rclpy.init(args=[], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        graph.start("/", "pam_controller", "recorder_node", "recorder",
                    {"output_dir": str(run_dir), "bag_name": out.name,
                     "namespaces": [namespace]})
        graph.start(namespace, "pam_hw_sim", "plant_node", "plant", {
            "coefficients": plant_arg, "load_mass_kg": mass0, "initial_position_m": x0,
            "publish_rate_hz": PLANT_STATE_RATE_HZ, "stroke_limits": True,
            "stroke_min_m": STROKE_LIMITS_M[0], "stroke_max_m": STROKE_LIMITS_M[1],
            "coulomb_velocity_scale_mps": float(args.coulomb_layer)})
        graph.start(namespace, "pam_hw_sim", "epv_node", "epv", {})
        graph.start(namespace, "pam_hw_sim", "lvdt_node", "lvdt",
                    {"rate_hz": LVDT_RATE_HZ, "seed": seed * 100 + 1})
        graph.start(namespace, "pam_hw_sim", "pressure_sensor_node", "pressure_sensor",
                    {"rate_hz": PRESSURE_RATE_HZ, "seed": seed * 100 + 2})
        experimenter = Experimenter(protocol, namespace)
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor()
        executor.add_node(experimenter.node)
        deadline = time.monotonic() + args.startup_timeout
        last_check = 0.0
        while not interrupted["flag"]:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - last_check < 0.5:
                continue
            last_check = time.monotonic()
            dead = graph.dead()
            if dead:
                raise RuntimeError(f"{dead} stopped while starting")
            if experimenter.positions > 0 and not experimenter.recorder_misses():
                break
            if time.monotonic() > deadline:
                missing = ["position messages"] if experimenter.positions == 0 else []
                missing += [f"recorder subscription to {t}" for t in
                            experimenter.recorder_misses()]
                raise RuntimeError(f"the graph did not come up within {args.startup_timeout:g} "
                                   f"s: still waiting for {', '.join(missing)}")
        if not interrupted["flag"]:
            log(f"graph up after {args.startup_timeout - (deadline - time.monotonic()):.1f} s; "
                f"running the protocol for {protocol.duration_s:.0f} s")
            experimenter.begin(PREROLL_S)
            reported = -1
            while not interrupted["flag"] and not experimenter.done:
                executor.spin_once(timeout_sec=0.05)
                if time.monotonic() - last_check >= 0.5:
                    last_check = time.monotonic()
                    dead = graph.dead()
                    if dead:
                        raise RuntimeError(f"{dead} stopped during the run")
                    step = int(20 * experimenter.progress())
                    if step > reported:
                        reported = step
                        seg = protocol.segments[max(experimenter.index, 0)]
                        log(f"{5 * step:3d} % ({seg.segment_id})")
            # The last END marker and a few commands more, so that the recorder has them.
            stop_at = time.monotonic() + 0.5
            while time.monotonic() < stop_at:
                executor.spin_once(timeout_sec=0.05)
    except RuntimeError as exc:
        log(f"ERROR: {exc}")
        status = EXIT_FAILED
    finally:
        if executor is not None:
            executor.shutdown()
        if experimenter is not None:
            experimenter.node.destroy_node()
        rclpy.try_shutdown()
        log("stopping the nodes (SIGINT), the recorder last")
        failed = graph.stop()
        for s, handler in old.items():
            signal.signal(s, handler)
        if lock is not None:
            lock.close()
    if failed:
        log(f"ERROR: nodes that did not exit cleanly: {', '.join(failed)} (logs in {log_dir})")
        status = EXIT_FAILED
    if bag_state(out) != "complete":  # a provisional metadata.yaml exists while recording
        log(f"ERROR: no closed bag at {out}")
        return EXIT_FAILED if status == EXIT_OK else status
    if interrupted["flag"]:
        log(f"interrupted; the bag {out} holds the segments up to then "
            "(scripts/fit --allow-partial)")
        return EXIT_INTERRUPTED
    if status == EXIT_OK:
        log(f"bag: {out}  (next: scripts/fit {out})")
        print(out)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    parser = offline_cli.parser("identify")
    parser.add_argument("--namespace", default="/thumb",
                        help="namespace of the actuator chain (default /thumb)")
    parser.add_argument("--startup-timeout", type=float, default=90.0,
                        help="give up when the graph is not up after this long [s]")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        if args.offline:
            return offline_cli.run_offline(args)
        return run_graph(args)
    except offline_cli.UsageError as exc:
        print(f"identify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
