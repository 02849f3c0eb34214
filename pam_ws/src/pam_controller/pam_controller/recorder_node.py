"""recorder_node: records the graph's topics to a rosbag2 bag (:mod:`pam_model.bag_io`).

What: with ``topics: ["all"]`` (default) every topic in ``namespaces`` (default: the node's own
namespace; ``"/"`` = every topic) plus ``/diagnostics``; otherwise exactly the listed topics
(relative names resolve against the node's namespace). The graph is re-scanned every
``rescan_period_s``, so topics that appear later (a node started after the recorder) are added.
A topic is added once it has a publisher (its type and offered QoS are known then); a topic with
more than one type is skipped with a warning.

How: each topic is subscribed with ``raw=True``, and the **serialized CDR bytes it receives are
written as they are** (no deserialization, no re-serialization), stamped with the node's ROS time at
reception. The subscription QoS is derived from the publishers' offered QoS
(:func:`pam_controller.translate.recording_qos`: reliable unless a publisher is best-effort,
transient-local only if all are, keep-last ``queue_depth``). The bag stores per topic the type, its
message definition and RIHS01 hash (bag_io computes it; the hash each publisher reports through
``get_publishers_info_by_topic`` is compared with it and a mismatch logged and counted), and the
offered QoS profiles of the publishers found when the topic was added.

Where: ``output_dir/bag_name`` (``bag_name`` empty: ``pam_YYYYmmdd_HHMMSS``, suffixed ``_1``, ...
if taken); a relative ``output_dir`` is relative to the working directory. ``storage``: ``mcap``
(default) or ``sqlite3``.

Crash safety: every ``flush_period_s / 2`` the bag is flushed (:meth:`BagWriter.flush`: the
current MCAP chunk is closed and written, or the sqlite3 transaction committed), so every message
is in the file at most ``flush_period_s`` after its reception, barring an executor stall longer
than half the period. A recorder killed with SIGKILL thus leaves a bag that ``scripts/bag_repair``
completes up to at most its last ``flush_period_s``; until repaired, the readers (``bag_info``,
``read_topics``) say it is incomplete. ``close()`` (called by ``run_node`` on every exit path,
Ctrl-C included) closes the bag, so every received message is in it, and logs the number of
messages received and written per topic.
Parameters: ``config/recorder.yaml``.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
import time
from pathlib import Path
from typing import Any

from pam_graph import topics
from pam_graph.diagnostics import NodeDiagnostics
from pam_graph.node_main import main_for
from pam_graph.params import ConfigError, declare_choice, declare_float, declare_int, declare_string
from rclpy.node import Node

from pam_controller import translate
from pam_controller.node_common import declare_string_array
from pam_model.bag_io import STORAGES, BagError, BagWriter

NODE_NAME = "recorder"
ALL = "all"


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (imported from its package)."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def free_bag_path(output_dir: Path, bag_name: str) -> Path:
    """``output_dir/bag_name``, or ``..._1``, ``..._2`` ... for the first name not yet taken."""
    path = output_dir / bag_name
    i = 0
    while path.exists():
        i += 1
        path = output_dir / f"{bag_name}_{i}"
    return path


class RecorderNode(Node):
    """Bag recorder node; ``**kwargs`` go to rclpy's Node (namespace, overrides, ...)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        output_dir = declare_string(self, "output_dir", "runs",
                                    "directory the bag is created in (relative: to the cwd)")
        bag_name = declare_string(self, "bag_name", "",
                                  "bag directory name; empty: pam_YYYYmmdd_HHMMSS")
        self.storage = declare_choice(self, "storage", STORAGES[0], STORAGES, "bag storage plugin")
        include = declare_string_array(self, "topics", [ALL],
                                       "topics to record, or [\"all\"] for every topic in "
                                       "'namespaces' plus /diagnostics")
        namespaces = declare_string_array(self, "namespaces", [""],
                                          "namespaces recorded with topics [\"all\"]; \"\" (or "
                                          "none): this node's namespace, \"/\": every topic")
        rescan_s = declare_float(self, "rescan_period_s", 0.2, "s",
                                 "period of the graph scan for new topics", 0.05, 60.0)
        self.queue_depth = declare_int(self, "queue_depth", 1000, "messages",
                                       "keep-last depth of each recording subscription", 1, 100000)
        flush_s = declare_float(self, "flush_period_s", 1.0, "s",
                                "longest time a received message stays out of the file (what "
                                "a SIGKILL loses)", 0.05, 60.0)
        if ALL in include and len(include) != 1:
            raise ConfigError(f"parameter 'topics' of node '{self.get_name()}': \"all\" must be "
                              f"the only entry, got {include}")
        if not include:
            raise ConfigError(f"parameter 'topics' of node '{self.get_name()}': empty list; "
                              "use [\"all\"] or name the topics")
        self.include = include if ALL in include else [self.resolve_topic_name(t) for t in include]
        own = self.get_namespace()
        self.namespaces = sorted({own if not n else (n if n.startswith("/") else "/" + n)
                                  for n in (namespaces or [""])})

        name = bag_name or time.strftime("pam_%Y%m%d_%H%M%S")
        self.bag_path = free_bag_path(Path(output_dir).expanduser(), name) if not bag_name \
            else Path(output_dir).expanduser() / bag_name
        try:
            self.bag_path.parent.mkdir(parents=True, exist_ok=True)
            self.writer = BagWriter(self.bag_path, self.storage, custom_data={
                "pam_ws.recorder": self.get_fully_qualified_name(),
                "pam_ws.namespaces": ",".join(self.namespaces)})
        except (BagError, OSError) as exc:
            raise ConfigError(f"parameters 'output_dir'/'bag_name' of node '{self.get_name()}': "
                              f"{exc}") from None

        self.received: dict[str, int] = {}
        self.hash_mismatches: dict[str, str] = {}
        self._skipped: set[str] = set()
        self._recording: dict[str, Any] = {}
        self.diagnostics = NodeDiagnostics(self, "pam_controller", extra=self._diag_values)
        what = (f"all topics of {', '.join(self.namespaces)} and {topics.DIAGNOSTICS}"
                if ALL in include else ", ".join(self.include))
        self.get_logger().info(f"recording to {self.bag_path} ({self.storage}): {what}")
        self.scan()
        self._timer = self.create_timer(rescan_s, self.scan)
        # Half the period: a message received just after a flush is still written within it.
        self._flush_timer = self.create_timer(flush_s / 2.0, self.flush)

    def selected(self, topic: str) -> bool:
        """Whether ``topic`` (a full name) is to be recorded."""
        return translate.topic_selected(topic, self.namespaces, self.include)

    def scan(self) -> None:
        """Subscribe to every selected topic that has a publisher and is not recorded yet."""
        if not self.writer.is_open:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recording or topic in self._skipped or not self.selected(topic):
                continue
            if len(types) != 1:
                self.get_logger().warn(f"not recording {topic}: it has several types {types}")
                self._skipped.add(topic)
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # no publisher yet: type and QoS unknown; the next scan retries
            self._add(topic, types[0], infos)

    def _add(self, topic: str, msgtype: str, infos: list) -> None:
        try:
            cls = message_class(msgtype)
            offered = [info.qos_profile for info in infos]
            stored_hash = self.writer.add_topic(
                topic, msgtype, offered_qos=[translate.offered_qos_record(p) for p in offered])
        except (BagError, ImportError, AttributeError, ValueError) as exc:
            self.get_logger().error(f"not recording {topic} ({msgtype}): {exc}")
            self._skipped.add(topic)
            return
        reported = {str(info.topic_type_hash) for info in infos}
        if reported != {stored_hash}:
            self.hash_mismatches[topic] = ", ".join(sorted(reported))
            self.get_logger().warn(f"{topic}: publishers report type hash {sorted(reported)}, "
                                   f"the bag stores {stored_hash} (from the .msg definition "
                                   "found by bag_io: stale install?)")
        self.received[topic] = 0

        def on_message(data: bytes, topic: str = topic) -> None:
            self._on_message(topic, data)

        self._recording[topic] = self.create_subscription(
            cls, topic, on_message, translate.recording_qos(offered, self.queue_depth), raw=True)
        self.get_logger().info(f"recording {topic} ({msgtype})")

    def _on_message(self, topic: str, data: bytes) -> None:
        self.received[topic] += 1
        if self.writer.is_open:
            self.writer.write(topic, self.get_clock().now().nanoseconds, data)

    def flush(self) -> None:
        """Put every message written so far into the bag file (survives a SIGKILL)."""
        if self.writer.is_open:
            self.writer.flush()

    def counts(self) -> dict[str, tuple[int, int]]:
        """Topic -> (messages received, messages written)."""
        written = self.writer.counts
        return {t: (n, written.get(t, 0)) for t, n in sorted(self.received.items())}

    def close(self) -> None:
        """Stop recording, close the bag (index, metadata.yaml), log the counts per topic."""
        if not self.writer.is_open:
            return
        for sub in self._recording.values():
            # The context may be shut down already (Ctrl-C); the bag is closed regardless.
            with contextlib.suppress(Exception):
                self.destroy_subscription(sub)
        self.writer.close()
        lines = [f"  {t}: received {r}, written {w}" for t, (r, w) in self.counts().items()]
        total = sum(r for r, _ in self.counts().values())
        report = (f"bag closed: {self.bag_path} ({self.storage}), {total} messages on "
                  f"{len(lines)} topics\n" + "\n".join(lines))
        if self.context.ok():
            self.get_logger().info(report)
        else:  # after Ctrl-C the context is gone and /rosout with it: the console still has it
            print(f"[{self.get_fully_qualified_name()}] {report}", file=sys.stderr, flush=True)

    def _diag_values(self) -> dict[str, str]:
        values = {"bag": str(self.bag_path), "topics": str(len(self.received)),
                  "messages": str(sum(self.received.values()))}
        if self.hash_mismatches:
            values["type hash mismatches"] = ", ".join(sorted(self.hash_mismatches))
        return values


main = main_for(RecorderNode)

if __name__ == "__main__":
    main()
