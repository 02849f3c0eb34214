"""Rosbag2 bags of pam_ws runs: write them (recorder, identification), read topics into numpy.

Pure (layer 1): rosbags, numpy and yaml only, no rclpy. The bags are what a full ROS 2 Jazzy install
writes and reads (``ros2 bag info``, ``ros2 bag play``):

* rosbag2 metadata version 9 (Jazzy), storage ``mcap`` (default) or ``sqlite3``, CDR serialization;
* per topic: the message definition text (``ros2msg``: the type's ``.msg`` text, then each nested
  type as ``MSG: pkg/Type`` after a line of 80 ``=``) and the RIHS01 type-description hash
  (REP 2011), the offered QoS profiles, and the message count;
* per message: the receive time [ns since the epoch, ROS time] and the serialized CDR bytes.

Where definitions come from (:class:`MessageDefinitions`): ``pam_msgs`` types from their ``.msg``
files, the installed ones first (``share/pam_msgs/msg/`` under each prefix of
``AMENT_PREFIX_PATH``), else the source tree (``pam_ws/src/pam_msgs/msg/``); every other type
(std_msgs, sensor_msgs, diagnostic_msgs, builtin_interfaces, rcl_interfaces, ...) from rosbags'
bundled Jazzy typestore, and failing that from ``share/<pkg>/msg/<Type>.msg`` files. The hash is
computed by rosbags from the definition; ``test_bag_io`` checks it against what rclpy reports for
a live publisher.

Crash safety (:mod:`pam_model.bag_durable`): a writer holds a lock on the bag directory, writes a
provisional metadata.yaml at open, and :meth:`BagWriter.flush` puts what it was given into the file
(the recorder calls it periodically), so a writer killed with SIGKILL leaves a bag that
``scripts/bag_repair`` (:mod:`pam_model.bag_repair`) completes up to the last flush. The readers
here raise :class:`BagIncompleteError` for such a bag instead of failing on its missing index.

Reading (:func:`read_topics`) uses the definitions stored in the bag (rosbags ``AnyReader``, which
also checks each stored hash against its stored definition), so an old bag stays readable after a
message grows a field.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Nodetype,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.msg import denormalize_msgtype

from pam_model import bag_durable

#: Storage plugins a bag can be written with; the first is the default.
STORAGES = ("mcap", "sqlite3")
#: rosbag2 metadata version written (ROS 2 Jazzy's).
BAG_VERSION = 9
#: Package whose types are always taken from their .msg files.
OWN_PACKAGE = "pam_msgs"
#: Key of the receive time in :func:`read_topics` results [s since the epoch].
RECEIVE_TIME = "receive_time_s"

_SEPARATOR = "=" * 80
_TIME_TYPES = ("builtin_interfaces/msg/Time", "builtin_interfaces/msg/Duration")
_STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_INT_TYPES = {"int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "byte", "char"}


class BagError(Exception):
    """A bag cannot be written or read as asked; the message names the bag, topic or field."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag path does not exist."""


class NotABagError(BagError):
    """The path exists but is not a readable rosbag2 bag."""


class BagIncompleteError(NotABagError):
    """The bag was not closed: its writer is still running or died (SIGKILL); the message says
    which, and that ``scripts/bag_repair`` completes a bag whose writer died."""


class TopicNotFoundError(BagError, LookupError):
    """A requested topic (or field of it) is not in the bag."""


# ---------------------------------------------------------------------------------------------
# QoS records


def make_qos(*, reliability: str = "reliable", durability: str = "volatile",
             history: str = "keep_last", depth: int = 0, deadline_ns: int = 0,
             lifespan_ns: int = 0, liveliness: str = "automatic",
             liveliness_lease_duration_ns: int = 0,
             avoid_ros_namespace_conventions: bool = False) -> Qos:
    """An offered-QoS record for :meth:`BagWriter.add_topic`, from policy names and durations [ns].

    Names are the lower-case rosbag2 ones (``reliable``, ``best_effort``, ``transient_local``,
    ``volatile``, ``keep_last``, ``keep_all``, ``automatic``, ``system_default``, ...).
    """

    def enum(cls, name: str, what: str):
        try:
            return cls[name.upper()]
        except KeyError:
            valid = ", ".join(m.name.lower() for m in cls)
            raise BagError(f"QoS {what}: unknown value {name!r}; valid: {valid}") from None

    def duration(ns: int) -> QosTime:
        ns = int(ns)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return Qos(
        history=enum(QosHistory, history, "history"),
        depth=int(depth),
        reliability=enum(QosReliability, reliability, "reliability"),
        durability=enum(QosDurability, durability, "durability"),
        deadline=duration(deadline_ns),
        lifespan=duration(lifespan_ns),
        liveliness=enum(QosLiveliness, liveliness, "liveliness"),
        liveliness_lease_duration=duration(liveliness_lease_duration_ns),
        avoid_ros_namespace_conventions=bool(avoid_ros_namespace_conventions),
    )


# ---------------------------------------------------------------------------------------------
# Message definitions and type hashes


def _full_name(msgtype: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = msgtype.strip("/").split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return "/".join(parts)
    raise BagError(f"message type {msgtype!r}: expected 'pkg/msg/Type' or 'pkg/Type'")


def _source_tree_roots() -> list[Path]:
    """``pam_ws/src`` found upwards from this file (a source checkout or a symlink install)."""
    roots = []
    for parent in Path(__file__).resolve().parents:
        if (parent / OWN_PACKAGE / "msg").is_dir():
            roots.append(parent)
        if (parent / "src" / OWN_PACKAGE / "msg").is_dir():
            roots.append(parent / "src")
        if (parent / "pam_ws" / "src" / OWN_PACKAGE / "msg").is_dir():
            roots.append(parent / "pam_ws" / "src")
    return roots


def default_search_roots() -> list[Path]:
    """Directories holding ``<pkg>/msg/<Type>.msg``, in search order: each prefix's ``share/`` in
    ``AMENT_PREFIX_PATH`` (the installed definitions, which the running nodes were built from),
    then the source tree."""
    roots = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
             if p]
    unique: list[Path] = []
    for root in roots + _source_tree_roots():
        if root not in unique:
            unique.append(root)
    return unique


class MessageDefinitions:
    """Message definition text and RIHS01 hash of any type a pam_ws graph publishes.

    ``search_roots``: directories with ``<pkg>/msg/<Type>.msg`` (default
    :func:`default_search_roots`). The :attr:`typestore` (rosbags' Jazzy store plus every type
    loaded from a file) can also build and serialize messages.
    """

    def __init__(self, search_roots: Sequence[Path | str] | None = None) -> None:
        self.search_roots = [Path(r) for r in (default_search_roots() if search_roots is None
                                               else search_roots)]
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self._bundled = set(self.typestore.fielddefs)
        self._texts: dict[str, str] = {}  # .msg text of types loaded from files
        self.sources: dict[str, Path] = {}  # type -> .msg file it was loaded from

    def _find_file(self, msgtype: str) -> Path | None:
        pkg, _, name = msgtype.split("/")
        for root in self.search_roots:
            path = root / pkg / "msg" / f"{name}.msg"
            if path.is_file():
                return path
        return None

    def ensure(self, msgtype: str) -> str:
        """Make ``msgtype`` and the types it nests known to the typestore; returns its full name."""
        msgtype = _full_name(msgtype)
        self._ensure(msgtype, chain=())
        return msgtype

    def _ensure(self, msgtype: str, chain: tuple[str, ...]) -> None:
        if msgtype in self.typestore.fielddefs:
            return
        if msgtype in chain:
            raise BagError(f"message type {msgtype}: recursive definition via {' -> '.join(chain)}")
        path = self._find_file(msgtype)
        if path is None:
            where = ", ".join(str(r) for r in self.search_roots) or "(no search roots)"
            pkg, _, name = msgtype.split("/")
            raise BagError(f"message type {msgtype}: no definition in rosbags' Jazzy typestore "
                           f"and no {pkg}/msg/{name}.msg under {where}")
        text = path.read_text(encoding="utf-8")
        try:
            types = get_types_from_msg(text, msgtype)
        except TypesysError as exc:
            raise BagError(f"message type {msgtype}: cannot parse {path}: {exc}") from None
        for nested in _nested_types(types[msgtype][1]):
            self._ensure(nested, chain + (msgtype,))
        self.typestore.register(types)
        self._texts[msgtype] = text
        self.sources[msgtype] = path

    def rihs01(self, msgtype: str) -> str:
        """RIHS01 type-description hash of ``msgtype`` (``RIHS01_<64 hex>``)."""
        msgtype = self.ensure(msgtype)
        return self.typestore.hash_rihs01(msgtype)

    def text(self, msgtype: str) -> str:
        """Definition as a bag stores it (``ros2msg``): the type's text, then each nested type."""
        msgtype = self.ensure(msgtype)
        parts = [self._own_text(msgtype)]
        for nested in self._dependencies(msgtype):
            header = f"{_SEPARATOR}\nMSG: {denormalize_msgtype(nested)}\n"
            parts.append(header + self._own_text(nested))
        return "".join(parts)

    def _own_text(self, msgtype: str) -> str:
        text = self._texts.get(msgtype)
        if text is None:
            text, _ = self.typestore.gendefhash(msgtype, {}, ros_version=2)
        return text if text.endswith("\n") else text + "\n"

    def _dependencies(self, msgtype: str) -> list[str]:
        """Nested types of ``msgtype``, depth first, each once."""
        seen: list[str] = []

        def walk(typ: str) -> None:
            for nested in _nested_types(self.typestore.fielddefs[typ][1]):
                if nested not in seen:
                    seen.append(nested)
                    walk(nested)

        walk(msgtype)
        return seen

    def message_class(self, msgtype: str) -> type:
        """The rosbags dataclass of ``msgtype`` (to build messages to write)."""
        return self.typestore.types[self.ensure(msgtype)]


def _nested_types(fields: Iterable[tuple[str, Any]]) -> list[str]:
    """Full names of the message types used by a rosbags field list (directly or as arrays)."""
    out = []
    for _, desc in fields:
        kind, rest = desc
        if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            kind, rest = rest[0]
        if kind == Nodetype.NAME and rest not in out:
            out.append(rest)
    return out


# ---------------------------------------------------------------------------------------------
# Writing


@dataclass
class _Topic:
    connection: Any
    msgtype: str
    rihs01: str
    count: int = 0


class BagWriter:
    """Writes one rosbag2 bag (a new directory ``path``) from CDR bytes or rosbags messages.

    ``storage``: ``"mcap"`` (default) or ``"sqlite3"``. Use as a context manager or call
    :meth:`close`; only a closed bag has its metadata.yaml and index: close it on every exit path.
    Until then the bag has a provisional metadata.yaml, and what :meth:`flush` put into the file
    survives the death of the process (:mod:`pam_model.bag_durable`).
    """

    def __init__(self, path: Path | str, storage: str = "mcap", *,
                 definitions: MessageDefinitions | None = None,
                 custom_data: Mapping[str, str] | None = None) -> None:
        if storage not in _STORAGE_PLUGINS:
            raise BagError(f"storage: unknown value {storage!r}; valid: {', '.join(STORAGES)}")
        self.path = Path(path)
        self.storage = storage
        self.definitions = definitions if definitions is not None else MessageDefinitions()
        self._topics: dict[str, _Topic] = {}
        try:
            self._writer: Writer | None = Writer(self.path, version=BAG_VERSION,
                                                 storage_plugin=_STORAGE_PLUGINS[storage])
            for key, value in (custom_data or {}).items():
                self._writer.set_custom_data(str(key), str(value))
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f"bag {self.path}: cannot create: {exc}") from None
        try:
            self._lock = bag_durable.lock_bag(self.path)
            bag_durable.write_provisional_metadata(
                self.path, storage, self._writer.storage.path.name, BAG_VERSION,
                self._writer.custom_data)
            self.flush()  # the MCAP magic and header: a file a killed writer leaves is one
        except OSError as exc:
            self._writer.abort()
            raise BagError(f"bag {self.path}: cannot create: {exc}") from None

    @classmethod
    def open(cls, path: Path | str, storage: str = "mcap", **kwargs: Any) -> BagWriter:
        """Create the bag directory ``path`` and open it for writing (same as the constructor)."""
        return cls(path, storage, **kwargs)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type (``pkg/msg/Type``) of the topics added so far."""
        return {name: t.msgtype for name, t in self._topics.items()}

    @property
    def counts(self) -> dict[str, int]:
        """Topic -> number of messages written so far."""
        return {name: t.count for name, t in self._topics.items()}

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    def add_topic(self, topic: str, msgtype: str, *, offered_qos: Sequence[Qos] = (),
                  serialization_format: str = "cdr") -> str:
        """Register ``topic`` with its type (``pkg/msg/Type``) and offered QoS (:func:`make_qos`).

        Returns the RIHS01 hash stored for the type (a caller with a live publisher's hash can
        compare). A topic can be added once.
        """
        writer = self._require_open()
        if topic in self._topics:
            raise BagError(f"bag {self.path}: topic {topic} added twice")
        full = self.definitions.ensure(msgtype)
        rihs01 = self.definitions.rihs01(full)
        try:
            connection = writer.add_connection(
                topic, full, msgdef=self.definitions.text(full), rihs01=rihs01,
                serialization_format=serialization_format, offered_qos_profiles=list(offered_qos))
        except WriterError as exc:
            raise BagError(f"bag {self.path}: topic {topic}: {exc}") from None
        self._topics[topic] = _Topic(connection, full, rihs01)
        return rihs01

    def write(self, topic: str, timestamp_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one serialized (CDR) message of ``topic`` received at ``timestamp_ns`` [ns]."""
        writer = self._require_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f"bag {self.path}: topic {topic} was not added (add_topic first)")
        writer.write(entry.connection, int(timestamp_ns), data)
        entry.count += 1

    def write_message(self, topic: str, timestamp_ns: int, msg: object) -> None:
        """Serialize a rosbags message of the topic's type to CDR and append it (:meth:`write`)."""
        entry = self._topics.get(topic)
        if entry is None:
            raise BagError(f"bag {self.path}: topic {topic} was not added (add_topic first)")
        data = self.definitions.typestore.serialize_cdr(msg, entry.msgtype)
        self.write(topic, timestamp_ns, data)

    def message_class(self, msgtype: str) -> type:
        """The rosbags dataclass of ``msgtype``, e.g. ``message_class('pam_msgs/msg/Position')``."""
        return self.definitions.message_class(msgtype)

    def flush(self) -> None:
        """Put every message written so far into the file (MCAP: close the current chunk and
        flush; sqlite3: commit), so that it survives the death of this process."""
        bag_durable.flush_storage(self._require_open())

    def close(self) -> None:
        """Write the index and metadata.yaml; later calls do nothing."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            finally:
                bag_durable.unlock_bag(self._lock)

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise BagError(f"bag {self.path}: already closed")
        return self._writer


# ---------------------------------------------------------------------------------------------
# Reading


def bag_directory(bag_path: Path | str) -> Path:
    """The bag directory for a bag directory or a file inside one, checked to be a closed bag;
    raises the module's errors (:class:`BagIncompleteError` for a bag that was not closed)."""
    path = Path(bag_path)
    if not path.exists():
        raise BagNotFoundError(f"bag {path}: no such file or directory")
    if path.is_file() and ((path.parent / "metadata.yaml").is_file()
                           or path.suffix in bag_durable.STORAGE_SUFFIXES):
        path = path.parent
    state = bag_durable.bag_state(path) if path.is_dir() else "none"
    if state == "recording":
        raise BagIncompleteError(f"bag {path}: incomplete: still being recorded (its writer "
                                 "has not closed it yet)")
    if state == "incomplete":
        raise BagIncompleteError(f"bag {path}: incomplete: run scripts/bag_repair {path} (its "
                                 "writer did not close it: killed?)")
    if not (path / "metadata.yaml").is_file():
        raise NotABagError(f"bag {path}: not a rosbag2 bag (no metadata.yaml)")
    return path


_bag_dir = bag_directory


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag: type, message count, receive-time rate [Hz] ((n - 1) / span)."""

    name: str
    msgtype: str
    count: int
    rate_hz: float
    type_hash: str
    offered_qos: tuple = ()


@dataclass(frozen=True)
class BagSummary:
    """What ``scripts/bag_info`` prints: storage, first receive time and span of the receive
    times [s], total count, and each topic."""

    path: Path
    storage: str
    version: int
    start_s: float
    duration_s: float
    message_count: int
    topics: list[TopicSummary] = field(default_factory=list)


def _metadata(path: Path) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a bag's metadata.yaml."""
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        return dict(info["rosbag2_bagfile_information"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise NotABagError(f"bag {path}: unreadable metadata.yaml: {exc}") from None


def bag_summary(bag_path: Path | str) -> BagSummary:
    """Metadata of a bag plus per-topic rates from the receive times (reads every record's time)."""
    path = _bag_dir(bag_path)
    info = _metadata(path)
    try:
        with Reader(path) as reader:
            stamps: dict[int, list[int]] = {c.id: [] for c in reader.connections}
            for conn, timestamp, _ in reader.messages():
                stamps[conn.id].append(timestamp)
            topics = []
            for conn in reader.connections:
                times = stamps[conn.id]
                span = (max(times) - min(times)) * 1e-9 if len(times) > 1 else 0.0
                rate = (len(times) - 1) / span if span > 0 else math.nan
                qos = tuple(getattr(conn.ext, "offered_qos_profiles", ()))
                topics.append(TopicSummary(conn.topic, conn.msgtype, len(times), rate,
                                           conn.digest or "", qos))
            count = sum(t.count for t in topics)
            every = [t for times in stamps.values() for t in times]
            start_ns, end_ns = (min(every), max(every)) if every else (0, 0)
            return BagSummary(path, str(info.get("storage_identifier", "")),
                              int(info.get("version", 0)),
                              start_ns * 1e-9 if count else math.nan,
                              (end_ns - start_ns) * 1e-9, count,
                              sorted(topics, key=lambda t: t.name))
    except (ReaderError, KeyError, ValueError) as exc:
        raise NotABagError(f"bag {path}: cannot read: {exc}") from None


@dataclass(frozen=True)
class _Leaf:
    """One flattened field: dotted name, attribute path, and how to convert it."""

    name: str
    path: tuple[str, ...]
    kind: str  # "time" (-> float s), "scalar" (with base type), "array"
    base: str = ""


def _leaves(typestore, msgtype: str, prefix: tuple[str, ...] = ()) -> list[_Leaf]:
    out: list[_Leaf] = []
    for name, desc in typestore.fielddefs[msgtype][1]:
        path = prefix + (name,)
        kind, rest = desc
        if kind == Nodetype.BASE:
            out.append(_Leaf(".".join(path), path, "scalar", rest[0]))
        elif kind == Nodetype.NAME:
            if rest in _TIME_TYPES:
                out.append(_Leaf(".".join(path), path, "time"))
            else:
                out += _leaves(typestore, rest, path)
        else:
            out.append(_Leaf(".".join(path), path, "array"))
    return out


def _value(msg: object, leaf: _Leaf) -> Any:
    value = msg
    for attr in leaf.path:
        value = getattr(value, attr)
    if leaf.kind == "time":
        return value.sec + value.nanosec * 1e-9
    return value


def _to_array(values: list, leaf: _Leaf) -> np.ndarray:
    if leaf.kind == "time":
        return np.asarray(values, dtype=float)
    if leaf.kind == "scalar":
        base = leaf.base
        if base in ("float32", "float64"):
            return np.asarray(values, dtype=float)
        if base == "bool":
            return np.asarray(values, dtype=bool)
        if base == "uint64":
            return np.asarray(values, dtype=np.uint64)
        if base in _INT_TYPES:
            return np.asarray(values, dtype=np.int64)
        if base == "string":
            return np.asarray(values, dtype=str) if values else np.array([], dtype=str)
    # Arrays and sequences: a 2-D array when they are numeric and of one length, else objects.
    if values and all(isinstance(v, np.ndarray) for v in values) and \
            len({v.shape for v in values}) == 1:
        return np.stack(values)
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out


def topic_fields(bag_path: Path | str, topic: str) -> list[str]:
    """Flattened field names that :func:`read_topics` gives for ``topic``, receive time aside."""
    path = _bag_dir(bag_path)
    with _open_any(path) as reader:
        conn = _connection(reader, path, topic)
        return [leaf.name for leaf in _leaves(reader.typestore, conn.msgtype)]


@contextmanager
def _open_any(path: Path) -> Iterator[AnyReader]:
    """An open AnyReader on the bag; rosbags' errors become :class:`NotABagError`."""
    try:
        reader = AnyReader([path])
        reader.open()
    except (AnyReaderError, ReaderError, TypesysError, KeyError, ValueError) as exc:
        raise NotABagError(f"bag {path}: cannot read: {exc}") from None
    try:
        yield reader
    finally:
        reader.close()


def _connection(reader: AnyReader, path: Path, topic: str):
    for conn in reader.connections:
        if conn.topic == topic:
            return conn
    have = ", ".join(sorted({c.topic for c in reader.connections})) or "(none)"
    raise TopicNotFoundError(f"bag {path}: topic {topic} not in the bag; it has: {have}")


def read_topics(bag_path: Path | str, topics: Sequence[str],
                fields: Sequence[str] | Mapping[str, Sequence[str]] | None = None,
                ) -> dict[str, dict[str, np.ndarray]]:
    """Chosen topics of a bag as numpy arrays: ``{topic: {field: array of shape (n,)}}``.

    Field names are dotted paths into the message (``header.stamp``, ``position_m``,
    ``measurement_stamp``); every ``builtin_interfaces/Time`` or ``Duration`` becomes float
    seconds, nested messages are flattened, numeric arrays become (n, k) arrays, other sequences
    object arrays.
    Each topic also has ``receive_time_s``, the bag's record time [s since the epoch].

    ``fields``: ``None`` for all fields, a list applied to every topic, or ``{topic: [fields]}``
    (a topic missing from the mapping gets all its fields). Messages are in receive order.
    Raises :class:`BagNotFoundError`, :class:`NotABagError`, :class:`TopicNotFoundError`.
    """
    path = _bag_dir(bag_path)
    if isinstance(topics, str):
        topics = [topics]
    with _open_any(path) as reader:
        plan: dict[str, list[_Leaf]] = {}
        conns = {}
        for topic in topics:
            conn = _connection(reader, path, topic)
            conns[topic] = conn
            leaves = _leaves(reader.typestore, conn.msgtype)
            wanted = fields.get(topic) if isinstance(fields, Mapping) else fields
            if wanted is not None:
                by_name = {leaf.name: leaf for leaf in leaves}
                missing = [f for f in wanted if f not in by_name and f != RECEIVE_TIME]
                if missing:
                    raise TopicNotFoundError(
                        f"bag {path}: topic {topic} ({conn.msgtype}) has no field "
                        f"{', '.join(missing)}; it has: {', '.join(by_name)}")
                leaves = [by_name[f] for f in wanted if f != RECEIVE_TIME]
            plan[topic] = leaves
        values = {t: {leaf.name: [] for leaf in plan[t]} for t in topics}
        times: dict[str, list[int]] = {t: [] for t in topics}
        by_id = {conns[t].id: t for t in topics}
        try:
            for conn, timestamp, raw in reader.messages(connections=list(conns.values())):
                topic = by_id[conn.id]
                msg = reader.deserialize(raw, conn.msgtype)
                times[topic].append(timestamp)
                columns = values[topic]
                for leaf in plan[topic]:
                    columns[leaf.name].append(_value(msg, leaf))
        except (AnyReaderError, ReaderError) as exc:
            raise NotABagError(f"bag {path}: cannot decode: {exc}") from None
    result: dict[str, dict[str, np.ndarray]] = {}
    for topic in topics:
        columns = {leaf.name: _to_array(values[topic][leaf.name], leaf) for leaf in plan[topic]}
        columns[RECEIVE_TIME] = np.asarray(times[topic], dtype=np.int64) * 1e-9
        result[topic] = columns
    return result


__all__ = [
    "BAG_VERSION", "RECEIVE_TIME", "STORAGES", "BagError", "BagIncompleteError",
    "BagNotFoundError", "BagSummary",
    "BagWriter", "MessageDefinitions", "NotABagError", "TopicNotFoundError", "TopicSummary",
    "bag_directory", "bag_summary", "default_search_roots", "make_qos", "read_topics",
    "topic_fields",
]
