"""The one ``main()`` of every pam_ws node: init, spin, clean shutdown, exit codes.

Exit codes: 0 after Ctrl-C / SIGINT / SIGTERM-shutdown, 2 for a configuration error at start-up
(bad parameter or YAML, named in the message), 1 for any other failure.

Executor: rclpy's ``SingleThreadedExecutor`` by default; ``PAM_EXECUTOR=events`` in the environment
selects rclpy's ``EventsExecutor`` (``rclpy.experimental``, C++), which ``scripts/run.sh`` uses: the
SingleThreadedExecutor rebuilds its wait set in Python for every callback, which was 60-85 % of each
125 Hz node's CPU (py-spy); with the EventsExecutor the whole graph needs about half the CPU and
its latency halves (``scripts/bench_graph.py``).

Real-time priority (``PAM_RT_PRIORITY=N`` in the environment, 1..98; scripts/run.sh sets it for
the chain nodes where the kernel allows it): :func:`apply_realtime_priority` puts *only the
executor's threads* under SCHED_FIFO at priority N: the thread that spins the node, and the
EventsExecutor's timer thread, created after it - and Fast DDS's *receive* threads
(:func:`apply_realtime_receive`, by thread name: ``dds.shm.<port>``, ``dds.udp.<port>``), which
hand each message to the executor: at the normal policy a receive thread waited behind other work
and a measurement reached the law later (LVDT sample -> command p50 1.13 -> 1.01 ms, p99
2.51 -> 1.63 ms with them, ``scripts/bench_graph.py``, 60 s each). The middleware's other threads
(event, asynchronous writer, shared-memory watchdog) keep the normal policy. Why not the whole
process (``chrt``, tried first): under SCHED_FIFO a Fast DDS writer thread busy-waited on a loaded
2-core machine, two such nodes took both cores at real-time priority and everything else starved
for half an hour. The threads put under SCHED_FIFO only ever block on events, timers, a
semaphore or a socket between messages.

Shutdown: SIGINT and SIGTERM end the spin loop at its next turn (rclpy's own signal handlers are
off, so the context stays valid); every thread goes back to the normal policy
(:func:`drop_realtime_priority`: all nodes stop at once, and the middleware's teardown must not
wait behind other nodes' real-time threads); and before the node is destroyed
:func:`wait_for_delivery` waits up to 1 s until every reliable subscriber has acknowledged what the
node published: a node stopped right after a publish no longer takes its last messages with it
(seen: 1-2 messages per topic missing from the bag of a two-chain run, all from the last instants).

Garbage collector: once the node is built, :func:`freeze_startup_objects` moves every object that
exists (modules, numpy, rclpy, the node) into the collector's permanent generation. A full (gen-2)
collection otherwise scans all of them: 90-130 ms in a controller process on this machine, a stall
far longer than the 24 ms a control loop may skip. After the freeze a full collection scans only
what the run allocated since (well under 1 ms), and cyclic garbage is still collected.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from pam_graph.params import ConfigError
from pam_graph.publish_counts import PublishCounts, count_publishes

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_CONFIG = 2


#: Environment variable choosing the executor: ``events`` or ``single`` (see :func:`make_executor`).
EXECUTOR_ENV = "PAM_EXECUTOR"


def make_executor() -> Executor:
    """The executor a node spins in: rclpy's SingleThreadedExecutor, or with ``PAM_EXECUTOR=events``
    the EventsExecutor (rclpy.experimental); another value is a configuration error."""
    kind = os.environ.get(EXECUTOR_ENV, "single")
    if kind not in ("single", "events"):
        raise ConfigError(f"environment variable {EXECUTOR_ENV}={kind!r}; valid: single, events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


#: Environment variable: SCHED_FIFO priority of the executor threads (unset/empty/"off": none).
RT_PRIORITY_ENV = "PAM_RT_PRIORITY"


def apply_realtime_priority() -> int | None:
    """SCHED_FIFO at ``$PAM_RT_PRIORITY`` for the calling thread (and threads it creates later);
    returns the priority, or None when not asked. A bad value or a refusal by the kernel is a
    configuration error (the run asked for real time and would silently not get it)."""
    value = os.environ.get(RT_PRIORITY_ENV, "").strip()
    if value in ("", "off"):
        return None
    try:
        priority = int(value)
    except ValueError:
        priority = 0
    if not 1 <= priority <= 98:
        raise ConfigError(f"environment variable {RT_PRIORITY_ENV}={value!r}; valid: off, 1..98")
    try:
        # pid 0 = the calling thread only (Linux): the middleware's threads keep their policy.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        raise ConfigError(f"{RT_PRIORITY_ENV}={priority}: SCHED_FIFO refused ({exc}); needs "
                          "CAP_SYS_NICE or an rtprio limit") from None
    return priority


#: Environment variable: ``0`` keeps the middleware's receive threads at the normal policy when the
#: executor threads run under SCHED_FIFO (default: they get the same priority).
RT_RECEIVE_ENV = "PAM_RT_RECEIVE"

#: Thread-name prefixes of Fast DDS's receive threads (shared memory, UDP). They block on a
#: semaphore or a socket between messages; the event, asynchronous-writer and watchdog threads keep
#: the normal policy (the writer thread is the one that busy-waited, see the module docstring).
RECEIVE_THREAD_PREFIXES = ("dds.shm.", "dds.udp.")


def receive_thread_ids() -> list[int]:
    """Thread ids of this process's middleware receive threads (by name; none if not Fast DDS)."""
    found = []
    for task in sorted(os.listdir("/proc/self/task")):
        try:
            with open(f"/proc/self/task/{task}/comm") as f:
                name = f.read().strip()
        except OSError:
            continue  # the thread ended meanwhile
        if name.startswith(RECEIVE_THREAD_PREFIXES) and not name.endswith(".wdog"):
            found.append(int(task))
    return found


def apply_realtime_receive(priority: int | None) -> int:
    """With a real-time ``priority`` (and unless ``$PAM_RT_RECEIVE=0``), SCHED_FIFO at that
    priority for the middleware's receive threads, which exist once the node does; returns how
    many were set. A thread the kernel refuses keeps its policy (the executor's got it already)."""
    if priority is None or os.environ.get(RT_RECEIVE_ENV, "1") == "0":
        return 0
    tids = receive_thread_ids()
    for tid in tids:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    return len(tids)


def drop_realtime_priority() -> int:
    """Every thread of this process under a real-time policy back to SCHED_OTHER; returns how many.

    Called first at shutdown: every node of a graph stops at once, and the middleware's teardown
    (joining its threads, its normal-policy event thread) must not wait behind real-time threads
    of other nodes doing the same. A receive thread left at SCHED_FIFO once held an LVDT node's
    exit past run.sh's 10 s."""
    dropped = 0
    for task in os.listdir("/proc/self/task"):
        tid = int(task)
        with contextlib.suppress(OSError):
            if os.sched_getscheduler(tid) in (os.SCHED_FIFO, os.SCHED_RR):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                dropped += 1
    return dropped


#: Longest wait at shutdown for the subscribers' acknowledgements [s] (:func:`wait_for_delivery`).
DELIVERY_TIMEOUT_S = 1.0


#: Set by SIGINT/SIGTERM: the spin loop ends at its next turn (at most 0.1 s). A flag, not an
#: exception: a KeyboardInterrupt raised inside a callback reaches the C++ executor and comes back
#: as an unrelated RuntimeError.
STOP_REQUESTED = threading.Event()


def _interrupt(signum: int, frame: object) -> None:
    STOP_REQUESTED.set()


def wait_for_delivery(node: Node, timeout_s: float = DELIVERY_TIMEOUT_S) -> None:
    """Wait (at most ``timeout_s`` in all) until every publisher's reliable subscribers have
    acknowledged all its messages; a publisher that cannot tell is skipped."""
    deadline = time.monotonic() + timeout_s
    for publisher in list(node.publishers):
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        with contextlib.suppress(Exception):
            publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))


def freeze_startup_objects() -> None:
    """Collect once, then exempt every surviving object from later collections (``gc.freeze``)."""
    gc.collect()
    gc.freeze()


def run_node(make_node: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node, spin it until shutdown, then call its ``close()`` (if any) and clean up.

    ``close()`` is where a node flushes what it holds (the recorder closes its bag there), so it
    runs on every exit path, including Ctrl-C. The messages each publisher published are counted
    and reported at the end (:mod:`pam_graph.publish_counts`).
    """
    rclpy.init(args=list(args) if args is not None else None,
               signal_handler_options=SignalHandlerOptions.NO)
    # The handlers are put back at the end: run_node also runs inside other processes (tests),
    # and an ignored SIGINT would be inherited by every child they start.
    STOP_REQUESTED.clear()
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    node: Node | None = None
    executor: Executor | None = None
    counts: PublishCounts | None = None
    code = EXIT_OK
    try:
        node = make_node()
        priority = apply_realtime_priority()  # before the executor: its timer thread inherits it
        apply_realtime_receive(priority)
        executor = make_executor()
        counts = count_publishes(node)
        executor.add_node(node)
        freeze_startup_objects()
        # spin_once in a loop, not spin(): the EventsExecutor's spin() does not return on SIGINT.
        while rclpy.ok() and not STOP_REQUESTED.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK
    except ConfigError as exc:
        print(f"[pam_ws] configuration error: {exc}", file=sys.stderr)
        code = EXIT_CONFIG
    except RuntimeError:
        # SIGINT/SIGTERM shut the context down asynchronously; when that races with the executor
        # building its wait set, rclpy raises RCLError ("the given context is not valid"), a
        # RuntimeError, instead of ExternalShutdownException. After a shutdown that is a clean exit.
        if rclpy.ok():
            raise
        code = EXIT_OK
    finally:
        # A second Ctrl-C must not cut the clean-up short (the recorder closes its bag in it);
        # whoever must stop a hung node sends SIGKILL (scripts/run.sh does after its timeout).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        drop_realtime_priority()
        if node is not None:
            if rclpy.ok():
                wait_for_delivery(node)
            close = getattr(node, "close", None)
            if callable(close):
                close()
            if counts is not None:
                counts.report()
            if executor is not None:
                with contextlib.suppress(Exception):  # the context may be gone already
                    executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            with contextlib.suppress(Exception):
                executor.shutdown()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def main_for(make_node: Callable[[], Node]) -> Callable[[], None]:
    """A console-script entry point for a node factory: ``main = main_for(MyNode)``."""

    def main() -> None:
        sys.exit(run_node(make_node, sys.argv))

    return main
