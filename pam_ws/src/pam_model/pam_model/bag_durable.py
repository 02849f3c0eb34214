"""Crash safety of the bags :class:`pam_model.bag_io.BagWriter` writes (issue 6, item 7).

Pure (layer 1): rosbags' writer and the standard library. What a writer that dies without closing
(SIGKILL) leaves, and how a reader tells:

* **Flushing** (:func:`flush_storage`): rosbags keeps an MCAP chunk (up to 1 MiB) in memory and
  commits a sqlite3 bag only on close, so a killed writer loses everything since the last chunk
  (typically all of a short run). Flushing closes the pending MCAP chunk (the bytes already
  serialized are copied into the file as they are: no re-serialization) and flushes the file
  buffer, or commits the sqlite3 transaction. What was flushed survives the death of the process
  (it is in the kernel's page cache; ``fsync`` is not called, so it does not survive a power cut).
* **Provisional metadata.yaml** (:func:`write_provisional_metadata`): rosbag2 writes
  metadata.yaml on close. A provisional one (storage, file name, custom data, no topics) marked
  ``pam_ws.bag_state: recording`` is written at open and replaced by the real one on close; it
  keeps the recorder's custom data for ``scripts/bag_repair`` and tells readers the bag is not
  complete.
* **Writer lock** (:func:`lock_bag`): the writer holds an exclusive ``flock`` on the bag
  directory while it is open; the kernel drops it when the process dies, so :func:`bag_state`
  tells a bag being recorded from one whose recorder was killed.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Mapping
from pathlib import Path

import yaml

#: custom_data key of a provisional metadata.yaml, and its value.
BAG_STATE_KEY = "pam_ws.bag_state"
RECORDING = "recording"
#: custom_data key: pid of the process writing the bag (provisional metadata only).
WRITER_PID_KEY = "pam_ws.writer_pid"
#: Suffixes of the storage files rosbag2 writes.
STORAGE_SUFFIXES = (".mcap", ".db3")


def write_provisional_metadata(path: Path, storage: str, file_name: str, version: int,
                               custom_data: Mapping[str, str]) -> None:
    """Write ``path/metadata.yaml`` for a bag just opened: no topics, 0 messages, marked
    :data:`RECORDING` (atomically: a reader never sees half a file)."""
    custom = {str(k): str(v) for k, v in custom_data.items()}
    custom[BAG_STATE_KEY] = RECORDING
    custom[WRITER_PID_KEY] = str(os.getpid())
    info = {"rosbag2_bagfile_information": {
        "version": version, "storage_identifier": storage,
        "relative_file_paths": [file_name],
        "duration": {"nanoseconds": 0}, "starting_time": {"nanoseconds_since_epoch": 0},
        "message_count": 0, "topics_with_message_count": [],
        "compression_format": "", "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": 0},
                   "duration": {"nanoseconds": 0}, "message_count": 0}],
        "custom_data": custom, "ros_distro": "rosbags"}}
    tmp = path / "metadata.yaml.tmp"
    tmp.write_text(yaml.safe_dump(info, sort_keys=False), encoding="utf-8")
    os.replace(tmp, path / "metadata.yaml")


def lock_bag(path: Path) -> int:
    """Take the writer lock of the bag directory ``path``; returns the fd to pass to
    :func:`unlock_bag`. Raises BlockingIOError if another writer holds it."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise
    return fd


def unlock_bag(fd: int) -> None:
    """Release the lock of :func:`lock_bag` (closing the fd releases it)."""
    os.close(fd)


def _locked(path: Path) -> bool:
    """Whether a live writer holds the lock of the bag directory ``path``."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # also releases the shared lock just taken
    return False


def flush_storage(writer) -> None:
    """Put what a rosbags ``Writer`` has been given so far into its file (module doc).

    Uses the storage writers of rosbags 0.11 (pinned in requirements.txt): ``McapWriter.chunk``,
    ``.close_chunk()`` and ``.bio``; ``Sqlite3Writer.conn``. ``test_bag_repair`` fails if they
    change.
    """
    storage = writer.storage
    if storage is None:
        return
    chunk = getattr(storage, "chunk", None)
    if chunk is not None:  # MCAP
        if chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
    else:  # sqlite3
        storage.conn.commit()


def bag_state(path: Path) -> str:
    """State of the bag directory ``path``: ``"complete"`` (closed: its metadata.yaml is the
    final one), ``"recording"`` (a live process writes it), ``"incomplete"`` (its writer died) or
    ``"none"`` (no metadata.yaml and no storage file: not a bag)."""
    if not path.is_dir():
        return "none"
    meta = path / "metadata.yaml"
    marked = False
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))
            custom = info["rosbag2_bagfile_information"].get("custom_data") or {}
            marked = custom.get(BAG_STATE_KEY) == RECORDING
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
            return "complete"  # unreadable metadata: the reader reports it
        if not marked:
            return "complete"
    elif not any(p.suffix in STORAGE_SUFFIXES for p in path.iterdir()):
        return "none"
    return "recording" if _locked(path) else "incomplete"


__all__ = ["BAG_STATE_KEY", "RECORDING", "STORAGE_SUFFIXES", "WRITER_PID_KEY", "bag_state",
           "flush_storage", "lock_bag", "unlock_bag", "write_provisional_metadata"]
