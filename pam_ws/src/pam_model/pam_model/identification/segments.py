"""A recorded identification run, read from its bag and cut into segments by its markers.

What is read (:func:`load_bag`, in one pass of rosbags' reader,
:func:`pam_model.identification.bagread.read_stamped_floats`: the 1250 Hz topics decoded with numpy
from their fixed-layout CDR, checked against rosbags' deserializer, else through
:func:`pam_model.bag_io.read_topics`), per namespace
(``/thumb`` by default, or the one namespace whose ``experiment/marker`` topic the bag has):

* ``experiment/marker`` (pam_msgs/ExperimentMarker): START / END pairs, matched by
  ``segment_id`` (:func:`pair_markers`), at their header stamps;
* ``position`` (pam_msgs/Position): the LVDT samples at their header stamps (the sample times);
* ``pressure`` (sensor_msgs/FluidPressure, gauge): the *measured* muscle pressure. On the rig the
  EPV sets the pressure and the command is not what the muscle gets (valve lag), so the fit
  never uses ``pressure_command``.

Times are float seconds from the first marker (float64 keeps 1 ns resolution over hours, which
seconds since the epoch would not).

Errors (:class:`IdentificationError`, or the :class:`pam_model.bag_io.BagError` family for a
missing path, a file that is not a bag, an unreadable or truncated file, a missing topic): each
message names the bag and the topic or segment. A START without its END means the recording
stopped inside a segment (a truncated run): refused unless ``allow_partial`` (the open segment
is then dropped).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

from pam_model.bag_io import NotABagError, TopicNotFoundError, bag_directory, read_topics
from pam_model.identification.bagread import read_stamped_floats
from pam_model.identification.protocol import (
    EVENT_END,
    EVENT_START,
    KIND_DEFLATION,
    KIND_INFLATION,
    KIND_NAMES,
    KIND_SETTLE,
    KIND_STATIC,
)

MARKER_TOPIC = "experiment/marker"
POSITION_TOPIC = "position"
PRESSURE_TOPIC = "pressure"
DEFAULT_NAMESPACE = "/thumb"


class IdentificationError(ValueError):
    """The data cannot be identified as asked; the message names the bag, topic or segment."""


@dataclasses.dataclass(frozen=True)
class MarkedSegment:
    """One segment of the run: its markers' values and its span [s from the first marker]."""

    segment_id: str
    kind: int
    pressure_pa: float  #: nominal pressure of the marker [Pa]
    load_n: float  #: nominal load of the marker [N]
    start_s: float
    end_s: float

    @property
    def kind_name(self) -> str:
        return KIND_NAMES.get(self.kind, str(self.kind))


@dataclasses.dataclass
class RunData:
    """The signals of a run (times in s from ``t0_s``, SI values) and its segments."""

    source: str
    namespace: str
    t0_s: float  #: first marker's stamp [s since the epoch]
    position_t_s: np.ndarray
    position_m: np.ndarray
    pressure_t_s: np.ndarray
    pressure_pa: np.ndarray
    segments: list[MarkedSegment]
    dropped: list[str] = dataclasses.field(default_factory=list)  #: open segments dropped

    def of_kind(self, kind: int) -> list[MarkedSegment]:
        return [s for s in self.segments if s.kind == kind]

    @property
    def message_count(self) -> int:
        return int(self.position_m.size + self.pressure_pa.size + 2 * len(self.segments))


def pair_markers(segment_id: np.ndarray, kind: np.ndarray, event: np.ndarray,
                 stamp_s: np.ndarray, pressure_pa: np.ndarray, load_n: np.ndarray, *,
                 source: str = "<markers>", allow_partial: bool = False,
                 t0_s: float = 0.0) -> tuple[list[MarkedSegment], list[str]]:
    """Match START and END markers by ``segment_id`` into segments sorted by start.

    Refuses (naming ``source``): an event other than START/END, a segment started or ended twice,
    an END without START, an END before its START, a START and END that disagree on kind,
    pressure or load. A START without END is refused unless ``allow_partial``; then it is dropped
    and returned in the second list.
    """
    starts: dict[str, tuple[float, int, float, float]] = {}
    ends: dict[str, tuple[float, int, float, float]] = {}
    for sid, k, ev, t, p, w in zip(segment_id.tolist(), kind.tolist(), event.tolist(),
                                   stamp_s.tolist(), pressure_pa.tolist(), load_n.tolist(),
                                   strict=True):
        if ev not in (EVENT_START, EVENT_END):
            raise IdentificationError(f"{source}: marker of segment {sid!r} has event {ev}; "
                                      f"valid: {EVENT_START} (START), {EVENT_END} (END)")
        table = starts if ev == EVENT_START else ends
        if sid in table:
            what = "started" if ev == EVENT_START else "ended"
            raise IdentificationError(f"{source}: segment {sid!r} {what} twice")
        table[sid] = (t, int(k), float(p), float(w))
    for sid in ends:
        if sid not in starts:
            raise IdentificationError(f"{source}: segment {sid!r} has an END marker but no START "
                                      "(the recording started late?)")
    segments, dropped = [], []
    for sid, (t_start, k, p, w) in starts.items():
        if sid not in ends:
            if not allow_partial:
                raise IdentificationError(
                    f"{source}: segment {sid!r} has a START marker but no END: the recording "
                    "stops inside it (truncated run?); pass allow_partial to fit the segments "
                    "that are complete")
            dropped.append(sid)
            continue
        t_end, k2, p2, w2 = ends[sid]
        if t_end < t_start:
            raise IdentificationError(f"{source}: segment {sid!r} ends before it starts")
        if (k2, p2, w2) != (k, p, w):
            raise IdentificationError(f"{source}: segment {sid!r}: START and END markers disagree "
                                      "on kind, pressure or load")
        segments.append(MarkedSegment(sid, k, p, w, t_start - t0_s, t_end - t0_s))
    segments.sort(key=lambda s: (s.start_s, s.end_s))
    return segments, dropped


def bag_topics(path: str | Path) -> dict[str, int]:
    """Topic -> message count from a bag's ``metadata.yaml`` (cheap: no message is read)."""
    p = bag_directory(path)  # exists, has metadata.yaml, was closed (else run bag_repair)
    meta = p / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
        return {t["topic_metadata"]["name"]: int(t["message_count"])
                for t in info["topics_with_message_count"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise NotABagError(f"bag {p}: unreadable metadata.yaml: {exc}") from None


def find_namespace(topics: dict[str, int], source: str) -> str:
    """The namespace of the bag's one ``experiment/marker`` topic (``/thumb`` when it has it)."""
    found = sorted(t[: -len(MARKER_TOPIC) - 1] for t in topics
                   if t.endswith("/" + MARKER_TOPIC))
    if DEFAULT_NAMESPACE in found:
        return DEFAULT_NAMESPACE
    if len(found) == 1:
        return found[0] or "/"
    if not found:
        raise IdentificationError(f"{source}: no experiment markers: the bag has no "
                                  f"*/{MARKER_TOPIC} topic (was it recorded by scripts/identify?); "
                                  f"it has: {', '.join(sorted(topics)) or '(none)'}")
    raise IdentificationError(f"{source}: markers in several namespaces {found}: choose one")


def _topic(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def load_bag(path: str | Path, namespace: str | None = None, *, allow_partial: bool = False,
             progress: Callable[[str], None] | None = None) -> RunData:
    """Read a run's markers, position and measured pressure (module docstring)."""
    source = f"bag {path}"
    topics = bag_topics(path)
    ns = namespace if namespace is not None else find_namespace(topics, source)
    names = {key: _topic(ns, key) for key in (MARKER_TOPIC, POSITION_TOPIC, PRESSURE_TOPIC)}
    for key, topic in names.items():
        if topic not in topics:
            what = "no experiment markers: " if key == MARKER_TOPIC else ""
            raise TopicNotFoundError(f"{source}: {what}topic {topic} not in the bag; it has: "
                                     f"{', '.join(sorted(topics)) or '(none)'}")
    if topics[names[MARKER_TOPIC]] == 0:
        raise IdentificationError(f"{source}: no experiment markers: topic "
                                  f"{names[MARKER_TOPIC]} has no messages")
    if progress is not None:
        count = sum(topics[t] for t in names.values())
        progress(f"reading {count} messages of {', '.join(names.values())}")
    columns = {POSITION_TOPIC: "position_m", PRESSURE_TOPIC: "fluid_pressure"}
    bag_dir = Path(path).parent if Path(path).is_file() else Path(path)
    fast = read_stamped_floats(bag_dir, {names[k]: [f] for k, f in columns.items()},
                               objects=[names[MARKER_TOPIC]])
    marker_msgs = fast[names[MARKER_TOPIC]]
    data: dict[str, dict[str, np.ndarray]] = {names[MARKER_TOPIC]: {
        "header.stamp": np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                                  for m in marker_msgs], dtype=float),
        "segment_id": np.array([m.segment_id for m in marker_msgs], dtype=str),
        "kind": np.array([m.kind for m in marker_msgs], dtype=np.int64),
        "event": np.array([m.event for m in marker_msgs], dtype=np.int64),
        "pressure_pa": np.array([m.pressure_pa for m in marker_msgs], dtype=float),
        "load_n": np.array([m.load_n for m in marker_msgs], dtype=float)}}
    for key, field in columns.items():
        got = fast.get(names[key])
        if got is not None:
            stamps, values, frame = got
            data[names[key]] = {"header.stamp": stamps, field: values[field],
                                "header.frame_id": np.full(stamps.size, frame)}
        else:  # another layout: the general reader
            fields = ["header.stamp", field] + (["header.frame_id"] if key == PRESSURE_TOPIC
                                                else [])
            data.update(read_topics(path, [names[key]], fields={names[key]: fields}))
    for topic in names.values():
        count = len(data[topic]["header.stamp"])
        if count != topics[topic]:
            raise IdentificationError(f"{source}: topic {topic}: metadata.yaml lists "
                                      f"{topics[topic]} messages but {count} were read "
                                      "(truncated bag?)")
    markers = data[names[MARKER_TOPIC]]
    if len(markers["header.stamp"]) == 0:
        raise IdentificationError(f"{source}: no experiment markers on {names[MARKER_TOPIC]}")
    t0 = float(np.min(markers["header.stamp"]))
    segments, dropped = pair_markers(markers["segment_id"], markers["kind"], markers["event"],
                                     markers["header.stamp"], markers["pressure_pa"],
                                     markers["load_n"], source=source,
                                     allow_partial=allow_partial, t0_s=t0)
    if not any(s.kind in (KIND_STATIC, KIND_INFLATION, KIND_DEFLATION) for s in segments):
        raise IdentificationError(f"{source}: no complete static, inflation or deflation "
                                  "segment in the markers")
    frames = set(data[names[PRESSURE_TOPIC]]["header.frame_id"].tolist())
    if frames - {"gauge"}:
        raise IdentificationError(f"{source}: topic {names[PRESSURE_TOPIC]}: frame_id "
                                  f"{sorted(frames - {'gauge'})} is not 'gauge' (pam_ws pressures "
                                  "are gauge pressures)")
    pos = data[names[POSITION_TOPIC]]
    prs = data[names[PRESSURE_TOPIC]]
    pos_t, pos_x = _sorted(pos["header.stamp"] - t0, pos["position_m"])
    prs_t, prs_p = _sorted(prs["header.stamp"] - t0, prs["fluid_pressure"])
    for key, t in ((POSITION_TOPIC, pos_t), (PRESSURE_TOPIC, prs_t)):
        if t.size < 2:
            raise IdentificationError(f"{source}: topic {names[key]} has fewer than 2 messages")
    last = max(s.end_s for s in segments)
    if pos_t[-1] < last - 0.05 or prs_t[-1] < last - 0.05:
        raise IdentificationError(f"{source}: the position or pressure data end before the last "
                                  "segment does (truncated bag?)")
    return RunData(str(path), ns, t0, pos_t, pos_x, prs_t, prs_p, segments, dropped)


def _sorted(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples in stamp order (receive order can differ slightly on a loaded graph)."""
    order = np.argsort(t, kind="stable")
    return np.asarray(t, dtype=float)[order], np.asarray(v, dtype=float)[order]


def window(t: np.ndarray, values: np.ndarray, start_s: float, end_s: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """The samples with ``start_s <= t < end_s`` (``t`` sorted)."""
    i, j = np.searchsorted(t, [start_s, end_s])
    return t[i:j], values[i:j]


__all__ = ["DEFAULT_NAMESPACE", "KIND_SETTLE", "IdentificationError", "MarkedSegment",
           "RunData", "bag_topics", "find_namespace", "load_bag", "pair_markers", "window"]
