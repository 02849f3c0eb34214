"""What is intact in the storage file of a bag whose writer died (SIGKILL, crash, power cut).

Pure (layer 1): the standard library, the MCAP byte layout and sqlite3; no rosbags reader (it
refuses a file without its summary). Used by :mod:`pam_model.bag_repair`, which rewrites what is
found here into a complete bag.

* **MCAP** (the layout in https://mcap.dev/spec, written by rosbags): the file is read from its
  start, record by record (opcode u8, length u64, content). Schemas (0x03), channels (0x04),
  messages (0x05) and chunks (0x06, their records inside: uncompressed, zstd or lz4, CRC checked
  when the writer set one) are kept; every other record is skipped. The scan ends at the
  data-end record (0x0F: the file was closed), at the first record that does not fit in the file
  (the writer died while writing it) or at the first record that does not parse. Of a truncated
  uncompressed chunk, the complete messages before the cut are kept too (a compressed one cannot
  be decoded in part and is dropped).
* **sqlite3**: the committed rows. The file is copied with its rollback journal (if any) to a
  temporary directory and opened there, so that SQLite rolls the unfinished transaction back on
  the copy and the original stays as it was.

The CDR bytes of each message are returned as stored (memoryviews into the file's bytes), never
decoded. Times are the record's log time [ns since the epoch].
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
import tempfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from lz4.frame import decompress as lz4_decompress

try:
    from compression import zstd  # Python >= 3.14
except ImportError:  # Python 3.11 (pam_ws): the backport rosbags depends on
    from backports import zstd

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Suffix of each storage plugin's file.
SUFFIXES = {"mcap": ".mcap", "sqlite3": ".db3"}

_OP_NAMES = {0x01: "header", 0x02: "footer", 0x03: "schema", 0x04: "channel", 0x05: "message",
             0x06: "chunk", 0x07: "message index", 0x08: "chunk index", 0x09: "attachment",
             0x0A: "attachment index", 0x0B: "statistics", 0x0C: "metadata",
             0x0D: "metadata index", 0x0E: "summary offset", 0x0F: "data end"}
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F
_RECORD_HEAD = 9  # opcode u8 + content length u64 [bytes]
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time [ns], publish time [ns]
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end time [ns], uncompressed size [bytes], CRC32


class SalvageError(Exception):
    """The file is not a storage file of a rosbag2 bag (wrong magic, no rosbag2 tables)."""


class _RecordError(Exception):
    """A record that does not parse (inside the content length its header announced)."""


@dataclass(frozen=True)
class SalvagedTopic:
    """One topic as the storage file describes it (rosbag2 topic metadata)."""

    name: str
    msgtype: str
    serialization_format: str
    msgdef: str  # ``ros2msg`` definition text as stored ("" if the file has none)
    msgdef_encoding: str  # "ros2msg" | "ros2idl" | ""
    offered_qos: str  # rosbag2 offered_qos_profiles as stored (YAML text)
    type_hash: str  # RIHS01 as stored ("" if the format does not store it: MCAP by rosbags)


@dataclass
class Salvage:
    """What a storage file holds intact.

    ``intact_bytes``: end of the last record that was kept or skipped whole (MCAP) [bytes]; the
    rest of the file (``size_bytes - intact_bytes``) was cut. ``complete``: the writer closed the
    file (MCAP: data-end record reached; sqlite3: rosbag2's metadata row present).
    ``messages``: (topic id, log time [ns], CDR bytes) in file order.
    """

    storage: str
    file: Path
    size_bytes: int
    intact_bytes: int = 0
    complete: bool = False
    topics: dict[int, SalvagedTopic] = field(default_factory=dict)
    messages: list[tuple[int, int, memoryview | bytes]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def salvage(file: Path | str) -> Salvage:
    """The intact content of a ``.mcap`` or ``.db3`` file; raises :class:`SalvageError`."""
    file = Path(file)
    name = file.name.removesuffix(".damaged")
    if name.endswith(SUFFIXES["mcap"]):
        return salvage_mcap(file)
    if name.endswith(SUFFIXES["sqlite3"]):
        return salvage_sqlite3(file)
    raise SalvageError(f"{file}: not a bag storage file (expected *.mcap or *.db3)")


# ---------------------------------------------------------------------------------------------
# MCAP


def _u16(buf: memoryview, pos: int) -> int:
    return int.from_bytes(buf[pos:pos + 2], "little")


def _u32(buf: memoryview, pos: int) -> int:
    return int.from_bytes(buf[pos:pos + 4], "little")


def _u64(buf: memoryview, pos: int) -> int:
    return int.from_bytes(buf[pos:pos + 8], "little")


def _sized(buf: memoryview, pos: int, width: int = 4) -> tuple[memoryview, int]:
    """A length-prefixed byte string at ``pos`` (u32 or u64 length) and the position after it."""
    if pos + width > len(buf):
        raise _RecordError("length prefix past the record end")
    n = int.from_bytes(buf[pos:pos + width], "little")
    end = pos + width + n
    if end > len(buf):
        raise _RecordError(f"field of {n} bytes past the record end")
    return buf[pos + width:end], end


def _text(buf: memoryview, pos: int) -> tuple[str, int]:
    raw, pos = _sized(buf, pos)
    try:
        return bytes(raw).decode("utf-8"), pos
    except UnicodeDecodeError as exc:
        raise _RecordError(f"string not UTF-8: {exc}") from None


class _McapScan:
    """Accumulates schemas, channels and messages of the records it is given."""

    def __init__(self, result: Salvage) -> None:
        self.result = result
        self.schemas: dict[int, tuple[str, str, str]] = {}  # id -> name, encoding, text
        self.unknown_channel = 0

    def records(self, buf: memoryview, pos: int, top: bool) -> tuple[int, str]:
        """Scan ``buf`` from ``pos``; returns where it stopped and why ("" at the end of buf).

        ``top``: the file itself (a chunk may hold no chunk, and a truncated chunk is salvaged in
        part); otherwise the records inside a chunk.
        """
        end = len(buf)
        while pos < end:
            if end - pos < _RECORD_HEAD:
                return pos, f"record header at byte {pos} cut after {end - pos} bytes"
            op, length = buf[pos], _u64(buf, pos + 1)
            body = pos + _RECORD_HEAD
            what = _OP_NAMES.get(op, f"opcode 0x{op:02x}")
            if length > end - body:
                if top and op == _OP_CHUNK:
                    return pos, self._partial_chunk(buf[body:], pos, length)
                return pos, (f"{what} record at byte {pos} ({length} bytes) cut after "
                             f"{end - body} bytes")
            content = buf[body:body + length]
            if top and op == _OP_DATA_END:
                self.result.complete = True
                return body + length, "data end"
            try:
                self._record(op, content, top)
            except _RecordError as exc:
                return pos, f"{what} record at byte {pos} does not parse: {exc}"
            pos = body + length
        return pos, ""

    def _record(self, op: int, content: memoryview, top: bool) -> None:
        if op == _OP_SCHEMA:
            self._schema(content)
        elif op == _OP_CHANNEL:
            self._channel(content)
        elif op == _OP_MESSAGE:
            self._message(content)
        elif op == _OP_CHUNK:
            if not top:
                raise _RecordError("chunk inside a chunk")
            self._chunk(content)

    def _schema(self, rec: memoryview) -> None:
        if len(rec) < 2:
            raise _RecordError("shorter than its id")
        name, pos = _text(rec, 2)
        encoding, pos = _text(rec, pos)
        data, _ = _sized(rec, pos)
        try:
            text = bytes(data).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _RecordError(f"definition not UTF-8: {exc}") from None
        self.schemas[_u16(rec, 0)] = (name, encoding, text)

    def _channel(self, rec: memoryview) -> None:
        if len(rec) < 4:
            raise _RecordError("shorter than its ids")
        channel_id, schema_id = _u16(rec, 0), _u16(rec, 2)
        topic, pos = _text(rec, 4)
        encoding, pos = _text(rec, pos)
        meta, _ = _sized(rec, pos)
        entries, mpos = {}, 0
        while mpos < len(meta):
            key, mpos = _text(meta, mpos)
            entries[key], mpos = _text(meta, mpos)
        msgtype, msgdef_encoding, msgdef = self.schemas.get(schema_id, ("", "", ""))
        if not msgtype:
            raise _RecordError(f"channel {topic} refers to unknown schema {schema_id}")
        self.result.topics[channel_id] = SalvagedTopic(
            topic, msgtype, encoding, msgdef, msgdef_encoding,
            entries.get("offered_qos_profiles", ""), "")

    def _message(self, rec: memoryview) -> None:
        if len(rec) < _MESSAGE_HEAD.size:
            raise _RecordError("shorter than its header")
        channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(rec)
        if channel_id not in self.result.topics:
            self.unknown_channel += 1  # its channel record was lost: topic and type unknown
            return
        self.result.messages.append((channel_id, log_time, rec[_MESSAGE_HEAD.size:]))

    def _chunk_records(self, rec: memoryview) -> tuple[str, int, int, memoryview, int]:
        """Compression, uncompressed size, CRC, the records' bytes (maybe cut), declared size."""
        if len(rec) < _CHUNK_HEAD.size:
            raise _RecordError("shorter than its header")
        _, _, size, crc = _CHUNK_HEAD.unpack_from(rec)
        compression, pos = _text(rec, _CHUNK_HEAD.size)
        if pos + 8 > len(rec):
            raise _RecordError("records length missing")
        declared = _u64(rec, pos)
        return compression, size, crc, rec[pos + 8:pos + 8 + declared], declared

    def _chunk(self, rec: memoryview) -> None:
        compression, size, crc, data, declared = self._chunk_records(rec)
        if len(data) != declared:
            raise _RecordError(f"records ({declared} bytes) past the chunk end")
        if compression == "":
            records = data
        elif compression == "zstd":
            records = memoryview(zstd.decompress(data))
        elif compression == "lz4":
            records = memoryview(lz4_decompress(bytes(data)))
        else:
            raise _RecordError(f"unknown compression {compression!r}")
        if len(records) != size:
            raise _RecordError(f"{len(records)} bytes after decompression, header says {size}")
        if crc and zlib.crc32(records) != crc:
            raise _RecordError("CRC mismatch")
        _, why = self.records(records, 0, top=False)
        if why:
            raise _RecordError(f"inside the chunk: {why}")

    def _partial_chunk(self, rec: memoryview, at: int, length: int) -> str:
        """Keep the complete messages of a chunk cut by the end of the file; returns the note."""
        have = len(rec)
        try:
            compression, _, _, data, _ = self._chunk_records(rec)
        except _RecordError:
            return (f"chunk record at byte {at} ({length} bytes) cut after {have} bytes, "
                    "inside its header")
        if compression:
            return (f"chunk record at byte {at} ({length} bytes) cut after {have} bytes; "
                    f"{compression} compressed: its messages are lost")
        before = len(self.result.messages)
        _, why = self.records(data, 0, top=False)
        kept = len(self.result.messages) - before
        return (f"chunk record at byte {at} ({length} bytes) cut after {have} bytes; "
                f"{kept} complete messages kept from it ({why or 'records end'})")


def salvage_mcap(file: Path | str) -> Salvage:
    """The schemas, channels and messages of an MCAP file up to its first incomplete record."""
    file = Path(file)
    return scan_mcap(file.read_bytes(), file)


def scan_mcap(content: bytes, file: Path | str = "<bytes>") -> Salvage:
    """:func:`salvage_mcap` of the bytes ``content`` of an MCAP file (named ``file``)."""
    data = memoryview(content)
    result = Salvage("mcap", Path(file), len(data))
    if bytes(data[:len(MCAP_MAGIC)]) != MCAP_MAGIC[:len(data)]:
        raise SalvageError(f"{file}: not an MCAP file (wrong magic bytes)")
    if len(data) < len(MCAP_MAGIC):
        result.notes.append(f"file cut after {len(data)} bytes, inside the magic: nothing written")
        return result
    scan = _McapScan(result)
    pos, why = scan.records(data, len(MCAP_MAGIC), top=True)
    result.intact_bytes = pos  # a cut chunk counts as cut even if some of its messages are kept
    if why and why != "data end":
        result.notes.append(why)
    elif not result.complete:
        result.notes.append(f"file ends after {pos} bytes at a record boundary, without "
                            "data-end record")
    if scan.unknown_channel:
        result.notes.append(f"{scan.unknown_channel} messages of unknown channels dropped")
    return result


# ---------------------------------------------------------------------------------------------
# sqlite3


def salvage_sqlite3(file: Path | str) -> Salvage:
    """The committed topics and messages of a rosbag2 sqlite3 file (on a copy: see module doc)."""
    file = Path(file)
    result = Salvage("sqlite3", file, file.stat().st_size)
    with tempfile.TemporaryDirectory(prefix="pam_bag_salvage_") as tmp:
        copy = Path(tmp) / "bag.db3"
        shutil.copyfile(file, copy)
        base = file.name.removesuffix(".damaged")
        for suffix in ("-journal", "-wal"):
            for side in (file.with_name(base + suffix), file.with_name(base + suffix + ".damaged")):
                if side.is_file():
                    shutil.copyfile(side, copy.with_name(copy.name + suffix))
                    result.notes.append(f"{side.name} ({side.stat().st_size} bytes): the "
                                        "uncommitted transaction is rolled back")
                    break
        try:
            _read_sqlite3(copy, result)
        except sqlite3.DatabaseError as exc:
            raise SalvageError(f"{file}: not a rosbag2 sqlite3 file: {exc}") from None
    result.intact_bytes = result.size_bytes
    return result


def _read_sqlite3(copy: Path, result: Salvage) -> None:
    conn = sqlite3.connect(copy)
    try:
        check = conn.execute("PRAGMA integrity_check").fetchone()[0]
        if check != "ok":
            result.notes.append(f"sqlite integrity check: {check}")
        definitions = {row[0]: (row[1], row[2]) for row in conn.execute(
            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")}
        for tid, name, msgtype, fmt, qos, digest in conn.execute(
                "SELECT id, name, type, serialization_format, offered_qos_profiles, "
                "type_description_hash FROM topics"):
            encoding, text = definitions.get(msgtype, ("", ""))
            result.topics[tid] = SalvagedTopic(name, msgtype, fmt, text, encoding, qos, digest)
        result.messages = [(tid, ts, data) for tid, ts, data in conn.execute(
            "SELECT topic_id, timestamp, data FROM messages ORDER BY id")
            if tid in result.topics]
        result.complete = conn.execute("SELECT COUNT(*) FROM metadata").fetchone()[0] > 0
    finally:
        conn.close()


__all__ = ["MCAP_MAGIC", "SUFFIXES", "Salvage", "SalvageError", "SalvagedTopic", "salvage",
           "salvage_mcap", "salvage_sqlite3", "scan_mcap"]
