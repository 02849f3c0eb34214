"""Repair a bag whose writer died before closing it (recorder killed with SIGKILL, crash).

Pure (layer 1): rosbags and the standard library. ``scripts/bag_repair`` is the command.

A bag that :class:`pam_model.bag_io.BagWriter` did not close has a provisional metadata.yaml
(no topics, marked "recording") or none at all, and a storage file without its index (MCAP) or
with an unfinished transaction (sqlite3). :func:`repair_bag` takes what is intact
(:mod:`pam_model.bag_salvage`: every complete record before the cut, the committed rows), writes
it as a new, complete bag of the same storage format (index, footer, metadata.yaml with the
message counts; the CDR bytes and receive times unchanged, the stored definitions, type hashes
and QoS kept) and puts that in place of the damaged one, in the same directory. The damaged
storage file (and a sqlite3 journal) is kept beside it as ``<name>.damaged``: nothing is deleted.

Order of the swap, so that a repair that dies half-way can be run again: the new bag is written
completely in ``BAG/.repair/`` first; then the damaged files are renamed ``*.damaged`` (the
journal first: next to the new database it would be applied to it); then the new storage file is
moved in; metadata.yaml is replaced last (atomically). A bag without storage file but with a
``*.damaged`` one is salvaged from that.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from pam_model import bag_io
from pam_model.bag_durable import BAG_STATE_KEY, WRITER_PID_KEY, bag_state
from pam_model.bag_salvage import SUFFIXES, Salvage, SalvagedTopic, SalvageError, salvage

#: custom_data key of a repaired bag: when, from what, how much.
REPAIRED_KEY = "pam_ws.repaired"
_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_WORK_DIR = ".repair"
_DAMAGED = ".damaged"


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` found and did.

    ``action``: ``"repaired"``, ``"complete"`` (the bag was closed properly: nothing done) or
    ``"dry run"`` (found, nothing written). ``intact_bytes`` of ``size_bytes`` of the storage file
    were usable; the rest was cut. ``start_s``/``end_s``: first and last recovered receive time
    [s since the epoch] (NaN without messages). ``topics``: topic -> recovered messages.
    ``kept``: the damaged files left in the bag directory.
    """

    path: Path
    storage: str
    action: str
    storage_file: str
    size_bytes: int
    intact_bytes: int
    messages: int
    start_s: float
    end_s: float
    topics: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    kept: tuple[str, ...] = ()

    @property
    def cut_bytes(self) -> int:
        """Bytes of the storage file after the last intact record [bytes]."""
        return self.size_bytes - self.intact_bytes

    @property
    def duration_s(self) -> float:
        """Span of the recovered receive times [s] (0 for fewer than two messages)."""
        return self.end_s - self.start_s if self.messages > 1 else 0.0


def _provisional(path: Path) -> dict:
    """The bag's metadata.yaml mapping, or {} if it is missing or unreadable."""
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        return dict(info["rosbag2_bagfile_information"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return {}


def _storage_file(path: Path, meta: dict) -> Path:
    """The bag's storage file: the one metadata.yaml names, else the only *.mcap / *.db3; its
    ``.damaged`` copy if only that is left (a repair that stopped half-way)."""
    names = [Path(p).name for p in meta.get("relative_file_paths") or []]
    if not names:
        names = sorted(p.name.removesuffix(_DAMAGED) for p in path.iterdir()
                       if Path(p.name.removesuffix(_DAMAGED)).suffix in SUFFIXES.values())
        names = sorted(set(names))
    if len(names) > 1:
        raise bag_io.NotABagError(f"bag {path}: several storage files ({', '.join(names)}): "
                                  "not a bag this tool can repair")
    for name in names:
        for candidate in (path / name, path / (name + _DAMAGED)):
            if candidate.is_file():
                return candidate
    raise bag_io.NotABagError(f"bag {path}: not a rosbag2 bag (no *.mcap or *.db3 file)")


def _type_hash(topic: SalvagedTopic, notes: list[str]) -> tuple[str, str]:
    """Definition text and RIHS01 hash to store: as stored, else computed from the stored
    definition (MCAP files by rosbags do not store the hash), else from the installed .msg."""
    if topic.type_hash and topic.msgdef:
        return topic.msgdef, topic.type_hash
    if topic.msgdef and topic.msgdef_encoding == "ros2msg":
        try:
            store = get_typestore(Stores.EMPTY)
            store.register(get_types_from_msg(topic.msgdef, topic.msgtype))
            return topic.msgdef, topic.type_hash or store.hash_rihs01(topic.msgtype)
        except (TypesysError, KeyError) as exc:
            notes.append(f"{topic.name}: stored definition does not parse ({exc}); "
                         "definition and hash of the installed type used")
    else:
        notes.append(f"{topic.name}: no stored definition; that of the installed type used")
    definitions = bag_io.MessageDefinitions()
    return definitions.text(topic.msgtype), definitions.rihs01(topic.msgtype)


def _write(found: Salvage, work: Path, stem: str, custom: dict[str, str],
           notes: list[str]) -> tuple[Path, dict[str, int]]:
    """Write the salvaged topics and messages as a complete bag ``work/stem``; returns the
    storage file written and the count per topic."""
    bag = work / stem
    writer = Writer(bag, version=bag_io.BAG_VERSION, storage_plugin=_PLUGINS[found.storage])
    for key, value in custom.items():
        writer.set_custom_data(key, value)
    writer.open()
    try:
        connections = {}
        counts: dict[str, int] = {}
        for tid, topic in found.topics.items():
            msgdef, rihs01 = _type_hash(topic, notes)
            connections[tid] = writer.add_connection(
                topic.name, topic.msgtype, msgdef=msgdef, rihs01=rihs01,
                serialization_format=topic.serialization_format or "cdr",
                offered_qos_profiles=parse_qos(topic.offered_qos))
            counts[topic.name] = 0
        for tid, timestamp, data in found.messages:
            writer.write(connections[tid], timestamp, data)
            counts[found.topics[tid].name] += 1
        writer.close()
    except BaseException:
        writer.abort()
        raise
    return bag / (stem + SUFFIXES[found.storage]), counts


def _free_name(path: Path) -> Path:
    """``path``, or ``path.1``, ``path.2`` ... for the first name not yet taken."""
    candidate, i = path, 0
    while candidate.exists():
        i += 1
        candidate = path.with_name(f"{path.name}.{i}")
    return candidate


def _swap(path: Path, file: Path, written: Path) -> list[str]:
    """Put the new storage file and metadata.yaml in place of the damaged ones; returns the
    names the damaged files were kept under."""
    target = path / file.name.removesuffix(_DAMAGED)
    kept = []
    if file.name.endswith(_DAMAGED):
        kept.append(file.name)
    for side in (target.with_name(target.name + "-journal"), target.with_name(target.name + "-wal"),
                 target):
        if side.is_file():
            dest = _free_name(side.with_name(side.name + _DAMAGED))
            side.rename(dest)
            kept.append(dest.name)
    written.rename(target)
    os.replace(written.parent / "metadata.yaml", path / "metadata.yaml")
    return kept


def _summary_report(path: Path, action: str, notes: list[str]) -> RepairReport:
    """The report of a bag that is already complete."""
    summary = bag_io.bag_summary(path)
    meta = _provisional(path)
    names = meta.get("relative_file_paths") or [""]
    file = path / Path(names[0]).name
    size = file.stat().st_size if file.is_file() else 0
    return RepairReport(path, summary.storage, action, file.name, size, size,
                        summary.message_count, summary.start_s,
                        summary.start_s + summary.duration_s,
                        {t.name: t.count for t in summary.topics}, tuple(notes))


def repair_bag(bag_path: Path | str, *, dry_run: bool = False) -> RepairReport:
    """Repair the bag directory ``bag_path`` in place (module doc); ``dry_run``: only report.

    A complete bag is left as it is (action ``"complete"``). Raises
    :class:`pam_model.bag_io.BagNotFoundError`, :class:`~pam_model.bag_io.NotABagError` (not a
    bag, or the storage file is not MCAP/sqlite3) and :class:`~pam_model.bag_io.BagError` (the
    bag is still being written by a running process).
    """
    path = Path(bag_path)
    if not path.exists():
        raise bag_io.BagNotFoundError(f"bag {path}: no such file or directory")
    if not path.is_dir():
        raise bag_io.NotABagError(f"bag {path}: not a bag directory")
    state = bag_state(path)
    if state == "complete":
        return _summary_report(path, "complete", ["closed properly: nothing to repair"])
    meta = _provisional(path)
    if state == "recording":
        pid = (meta.get("custom_data") or {}).get(WRITER_PID_KEY, "?")
        raise bag_io.BagError(f"bag {path}: still being written (process {pid}); stop its "
                              "recorder first (SIGINT closes it completely)")
    file = _storage_file(path, meta)
    try:
        found = salvage(file)
    except (SalvageError, OSError) as exc:
        raise bag_io.NotABagError(f"bag {path}: {exc}") from None
    notes = list(found.notes)
    stamps = [t for _, t, _ in found.messages]
    start_s, end_s = (min(stamps) * 1e-9, max(stamps) * 1e-9) if stamps else (math.nan, math.nan)
    counts = {t.name: 0 for t in found.topics.values()}
    for tid, _, _ in found.messages:
        counts[found.topics[tid].name] += 1
    kept: list[str] = []
    if not dry_run:
        custom = {str(k): str(v) for k, v in (meta.get("custom_data") or {}).items()
                  if k not in (BAG_STATE_KEY, WRITER_PID_KEY)}
        custom[REPAIRED_KEY] = (
            f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}: {len(found.messages)} messages from "
            f"{file.name} ({found.intact_bytes} of {found.size_bytes} bytes intact)")
        work = path / _WORK_DIR
        shutil.rmtree(work, ignore_errors=True)  # the leftover of a repair that stopped
        work.mkdir()
        try:
            stem = Path(file.name.removesuffix(_DAMAGED)).stem
            written, counts = _write(found, work, stem, custom, notes)
            kept = _swap(path, file, written)
        except (WriterError, bag_io.BagError) as exc:
            raise bag_io.BagError(f"bag {path}: cannot write the repaired bag: {exc}") from None
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return RepairReport(path, found.storage, "dry run" if dry_run else "repaired", file.name,
                        found.size_bytes, found.intact_bytes, len(found.messages), start_s, end_s,
                        counts, tuple(notes), tuple(kept))


__all__ = ["REPAIRED_KEY", "RepairReport", "repair_bag"]
