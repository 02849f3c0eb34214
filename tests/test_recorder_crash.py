"""Crash-safe recording (issue 6, item 7) with the real recorder_node process.

The installed ``recorder_node`` runs as its own process (with its installed params file, as
``scripts/run.sh`` starts it) and records a topic this test publishes at 125 Hz. Then it is killed
with SIGKILL: ``scripts/bag_repair`` must recover every message received up to at most
``flush_period_s`` (1 s, the default) before the kill, byte for byte what was published. Or it is
stopped with SIGINT: the bag must be closed, with every published message in it. (Messages are
compared decoded, field by field and exactly: two serializations of one message differ in their
CDR padding bytes, which rclpy leaves uninitialized. That the bag holds the bytes as received,
unchanged, is checked in pam_model/test/test_bag_repair.py.)

Start this under ``flock /tmp/pam_graph.lock`` like every test that starts node processes. The
one time bound (last recovered message within 1 s of the kill) is the requirement itself; the
recorder flushes every 0.5 s, leaving half the period to a loaded machine.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest
import rclpy
from pam_graph import qos, stamps
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader

from pam_model import bag_durable, bag_io
from pam_msgs.msg import Position

REPO_ROOT = Path(__file__).resolve().parents[1]
INSTALL = REPO_ROOT / "pam_ws" / "install" / "pam_controller"
RECORDER = INSTALL / "lib" / "pam_controller" / "recorder_node"
PARAMS = INSTALL / "share" / "pam_controller" / "config" / "recorder.yaml"
#: Guards against a hang only (start-up on 2 loaded cores takes seconds); not timing assertions.
STARTUP_TIMEOUT_S = 60.0
RECORD_S = 3.5  # published after the recorder subscribed [s]
PERIOD_S = 0.008  # 125 Hz
FLUSH_PERIOD_S = 1.0  # the recorder's default (config/recorder.yaml)


def recorded(bag: Path, topic: str) -> list[tuple[int, Position]]:
    """(receive time [ns], message decoded by rclpy) of each message of ``topic`` in a bag."""
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [(t, deserialize_message(bytes(d), Position))
                for _, t, d in reader.messages(connections=conns)]


def record(tmp_path: Path, storage: str, stop: signal.Signals,
           settle_s: float = 0.0) -> tuple[Path, list, float, int]:
    """Start a recorder process, publish Position at 125 Hz for RECORD_S, wait ``settle_s`` (the
    last messages reach the recorder), stop it with ``stop``.

    Returns the bag, every published message, the time of the signal [s since the
    epoch, system clock: the recorder stamps with it] and the recorder's exit code.
    """
    namespace = "/crash" + uuid.uuid4().hex[:8]
    bag = tmp_path / "bag"
    log = (tmp_path / "recorder.log").open("w")
    recorder = subprocess.Popen(
        [str(RECORDER), "--ros-args", "-r", f"__ns:={namespace}", "--params-file", str(PARAMS),
         "-p", f"output_dir:={tmp_path}", "-p", "bag_name:=bag", "-p", f"storage:={storage}",
         "-p", "rescan_period_s:=0.1"],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("source", namespace=namespace, context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    published: list[Position] = []
    try:
        pub = node.create_publisher(Position, "position", qos.STREAM)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while pub.get_subscription_count() < 1:
            assert recorder.poll() is None, (tmp_path / "recorder.log").read_text()
            assert time.monotonic() < deadline, "the recorder did not subscribe"
            executor.spin_once(timeout_sec=0.05)

        def publish() -> None:
            msg = Position()
            msg.header.stamp = stamps.from_ns(len(published))
            msg.position_m = 1e-5 * len(published)
            pub.publish(msg)
            published.append(msg)

        timer = node.create_timer(PERIOD_S, publish)
        end = time.monotonic() + RECORD_S
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        timer.cancel()
        end = time.monotonic() + settle_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        sent_s = time.time()
        os.kill(recorder.pid, stop)
        code = recorder.wait(timeout=STARTUP_TIMEOUT_S)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
        log.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return bag, published, sent_s, code


@pytest.mark.parametrize("storage", bag_io.STORAGES)
def test_sigkill_loses_at_most_the_last_second(tmp_path: Path, storage: str):
    bag, published, killed_s, code = record(tmp_path, storage, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert bag_durable.bag_state(bag) == "incomplete"
    info = subprocess.run([str(REPO_ROOT / "scripts" / "bag_info"), str(bag)],
                          capture_output=True, text=True, check=False)
    assert info.returncode == 1 and "incomplete" in info.stderr
    assert f"run scripts/bag_repair {bag}" in info.stderr and "Traceback" not in info.stderr

    repair = subprocess.run([str(REPO_ROOT / "scripts" / "bag_repair"), str(bag), "--json"],
                            capture_output=True, text=True, check=False)
    assert repair.returncode == 0, repair.stderr
    report = json.loads(repair.stdout)
    assert report["action"] == "repaired" and report["storage"] == storage

    topic = next(t for t in report["topics"] if t.endswith("/position"))
    got = recorded(bag, topic)
    assert report["topics"][topic] == len(got) > 0
    # Exactly the first published messages, none lost in between.
    assert [msg for _, msg in got] == published[:len(got)]
    last_s = got[-1][0] * 1e-9
    assert killed_s - last_s <= FLUSH_PERIOD_S, f"lost the last {killed_s - last_s:.3f} s"
    assert report["end_s"] == pytest.approx(max(t for t, _ in got) * 1e-9)


@pytest.mark.parametrize("storage", bag_io.STORAGES)
def test_sigint_closes_the_bag_with_every_message(tmp_path: Path, storage: str):
    # 1 s after the last message, for it to reach the recorder (local delivery takes ms).
    bag, published, _, code = record(tmp_path, storage, signal.SIGINT, settle_s=1.0)
    log = (tmp_path / "recorder.log").read_text()
    assert code == 0, log
    assert bag_durable.bag_state(bag) == "complete"
    summary = bag_io.bag_summary(bag)
    (topic,) = [t.name for t in summary.topics if t.name.endswith("/position")]
    got = recorded(bag, topic)
    assert f"{topic}: received {len(got)}, written {len(got)}" in log  # every received written
    assert [msg for _, msg in got] == published
