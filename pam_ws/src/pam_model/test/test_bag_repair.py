"""Crash-safe bags: what a killed writer leaves, pam_model.bag_salvage and pam_model.bag_repair.

Pure (rosbags + numpy, no ROS). The messages are deterministic functions of their index, so a
recovered message can be compared byte for byte with what was written. No test here depends on
wall-clock speed: a writer is killed right after it reported a flush, and the check is that every
message written before that flush is recovered.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

from pam_model import bag_durable, bag_io
from pam_model.bag_repair import REPAIRED_KEY, repair_bag
from pam_model.bag_salvage import SalvageError, salvage, scan_mcap

TOPICS = {"/thumb/pressure": "sensor_msgs/msg/FluidPressure", "/note": "std_msgs/msg/String"}
QOS = {"/thumb/pressure": [bag_io.make_qos(depth=7, reliability="best_effort")], "/note": []}
T0_NS = 1_800_000_000_000_000_000  # receive time of message 0 [ns]


def make_message(defs: bag_io.MessageDefinitions, k: int) -> tuple[str, int, bytes]:
    """Message number k: (topic, receive time [ns], CDR bytes); sizes vary with k."""
    store = defs.typestore
    if k % 5 == 4:
        msg = defs.message_class("std_msgs/msg/String")(data="n" * (k % 17))
        data = store.serialize_cdr(msg, "std_msgs/msg/String")
        return "/note", T0_NS + k * 1_000_000, bytes(data)
    cls = defs.message_class("sensor_msgs/msg/FluidPressure")
    header = defs.message_class("std_msgs/msg/Header")(
        stamp=defs.message_class("builtin_interfaces/msg/Time")(sec=k, nanosec=7 * k),
        frame_id="f" * (k % 11))
    msg = cls(header=header, fluid_pressure=1000.0 * k, variance=0.5)
    return ("/thumb/pressure", T0_NS + k * 1_000_000,
            bytes(store.serialize_cdr(msg, "sensor_msgs/msg/FluidPressure")))


def open_writer(path: Path, storage: str) -> bag_io.BagWriter:
    writer = bag_io.BagWriter(path, storage, custom_data={"test.recorder": "unit"})
    for topic, msgtype in TOPICS.items():
        writer.add_topic(topic, msgtype, offered_qos=QOS[topic])
    return writer


def raw_messages(bag: Path) -> list[tuple[str, int, bytes]]:
    """Every message of a (closed) bag as (topic, receive time, CDR bytes), in file order."""
    with AnyReader([bag]) as reader:  # AnyReader also checks each stored hash
        return [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]


def storage_file(bag: Path, storage: str) -> Path:
    return bag / f"{bag.name}{'.mcap' if storage == 'mcap' else '.db3'}"


# ---------------------------------------------------------------------------------------------
# Salvage of a cut MCAP file


@pytest.fixture(scope="module")
def flushed_mcap(tmp_path_factory) -> tuple[bytes, list, list[tuple[int, int]]]:
    """An MCAP bag of 60 messages flushed every 7: (file bytes, messages, [(file size after a
    flush [bytes], messages written by then)])."""
    bag = tmp_path_factory.mktemp("cut") / "bag"
    writer = open_writer(bag, "mcap")
    defs = writer.definitions
    messages, flushes = [], []
    for k in range(60):
        topic, t, data = make_message(defs, k)
        writer.write(topic, t, data)
        messages.append((topic, t, data))
        if k % 7 == 6:
            writer.flush()
            flushes.append((storage_file(bag, "mcap").stat().st_size, k + 1))
    writer.close()
    return storage_file(bag, "mcap").read_bytes(), messages, flushes


def test_cut_anywhere_gives_a_bit_identical_prefix_with_every_flushed_message(flushed_mcap):
    content, messages, flushes = flushed_mcap
    previous = 0
    for cut in range(len(content) + 1):
        found = scan_mcap(content[:cut])
        topics = {tid: t.name for tid, t in found.topics.items()}
        got = [(topics[tid], t, bytes(d)) for tid, t, d in found.messages]
        assert got == messages[:len(got)], f"cut at {cut}"
        flushed = max((n for size, n in flushes if size <= cut), default=0)
        assert len(got) >= flushed, f"cut at {cut}: flushed messages lost"
        assert len(got) >= previous  # more of the file never gives fewer messages
        previous = len(got)
        assert found.intact_bytes <= cut
    whole = scan_mcap(content)
    assert whole.complete and len(whole.messages) == len(messages) and not whole.notes


def test_cut_chunk_reports_what_was_cut(flushed_mcap):
    content, messages, flushes = flushed_mcap
    cut = flushes[2][0] + 300  # in the fourth chunk, past its first messages
    found = scan_mcap(content[:cut])
    assert not found.complete and found.intact_bytes == flushes[2][0]
    assert flushes[2][1] < len(found.messages) < flushes[3][1]  # its complete messages kept
    assert "chunk record at byte" in found.notes[0] and "complete messages kept" in found.notes[0]


def test_not_mcap_is_refused(tmp_path: Path):
    junk = tmp_path / "x.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(SalvageError, match="not an MCAP file"):
        salvage(junk)
    with pytest.raises(SalvageError, match="expected"):
        salvage(tmp_path / "x.bag")
    assert scan_mcap(b"\x89MC").messages == []  # died inside the magic: empty, not an error


# ---------------------------------------------------------------------------------------------
# A writer killed with SIGKILL

_CHILD = """
import sys, time
sys.path.insert(0, sys.argv[3])
from test_bag_repair import make_message, open_writer
from pathlib import Path
writer = open_writer(Path(sys.argv[1]), sys.argv[2])
k, flush_at = 0, time.monotonic() + 0.1
while True:
    writer.write(*make_message(writer.definitions, k))
    k += 1
    if time.monotonic() >= flush_at:
        writer.flush()
        writer.write(*make_message(writer.definitions, k))  # and one more, not flushed
        k += 1
        print(k - 1, flush=True)  # every message before k - 1 is in the file now
        flush_at = time.monotonic() + 0.1
    time.sleep(0.0005)
"""


def kill_writer(bag: Path, storage: str) -> int:
    """Run a writer in a child process, SIGKILL it right after its third flush; returns the
    number of messages it had flushed."""
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(bag), storage,
                              str(Path(__file__).parent)], stdout=subprocess.PIPE, text=True)
    try:
        lines = [child.stdout.readline() for _ in range(3)]
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
    assert all(line.strip() for line in lines), "the writer died by itself"
    return int(lines[-1])


@pytest.mark.parametrize("storage", bag_io.STORAGES)
def test_killed_writer_bag_is_repaired_with_every_flushed_message(tmp_path: Path, storage: str):
    bag = tmp_path / "bag"
    flushed = kill_writer(bag, storage)
    assert bag_durable.bag_state(bag) == "incomplete"
    with pytest.raises(bag_io.BagIncompleteError, match="incomplete.*run scripts/bag_repair"):
        bag_io.read_topics(bag, ["/note"])
    with pytest.raises(bag_io.BagIncompleteError, match="run scripts/bag_repair"):
        bag_io.bag_summary(bag)

    report = repair_bag(bag)
    assert report.action == "repaired" and report.messages >= flushed
    defs = bag_io.MessageDefinitions()
    expected = [make_message(defs, k) for k in range(report.messages)]
    assert raw_messages(bag) == expected  # bit-identical CDR, same receive times, same order
    assert report.start_s == pytest.approx(T0_NS * 1e-9)
    assert report.end_s == pytest.approx(expected[-1][1] * 1e-9)

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {t: sum(1 for m in expected if m[0] == t) for t in TOPICS}
    assert info["message_count"] == report.messages and info["storage_identifier"] == storage
    assert info["custom_data"]["test.recorder"] == "unit"
    assert bag_durable.BAG_STATE_KEY not in info["custom_data"]
    assert REPAIRED_KEY in info["custom_data"]
    summary = bag_io.bag_summary(bag)
    by_name = {t.name: t for t in summary.topics}
    for topic, msgtype in TOPICS.items():
        assert by_name[topic].msgtype == msgtype
        assert by_name[topic].type_hash == defs.rihs01(msgtype)
    qos = by_name["/thumb/pressure"].offered_qos[0]
    assert qos.depth == 7 and qos.reliability.name == "BEST_EFFORT"
    assert any(name.endswith(".damaged") for name in report.kept)

    again = repair_bag(bag)  # a repaired bag is complete: left alone
    assert again.action == "complete" and again.messages == report.messages


def test_sqlite3_journal_is_kept_away_from_the_repaired_database(tmp_path: Path):
    bag = tmp_path / "bag"
    flushed = kill_writer(bag, "sqlite3")
    journal = bag / "bag.db3-journal"
    assert journal.is_file()  # the kill left a transaction open
    report = repair_bag(bag)
    assert report.messages == flushed  # the committed rows, not the one written after the commit
    assert not journal.exists() and "bag.db3-journal.damaged" in report.kept
    assert len(raw_messages(bag)) == report.messages


# ---------------------------------------------------------------------------------------------
# A snapshot of an open bag (what a kill at that moment would leave), cut inside a chunk


def test_snapshot_cut_inside_a_chunk_is_repaired(tmp_path: Path):
    live = tmp_path / "live"
    writer = open_writer(live, "mcap")
    defs = writer.definitions
    sizes = []
    for k in range(40):
        writer.write(*make_message(defs, k))
        if k in (9, 19, 29):
            writer.flush()
            sizes.append(storage_file(live, "mcap").stat().st_size)
    assert bag_durable.bag_state(live) == "recording"
    with pytest.raises(bag_io.BagError, match="still being written"):
        repair_bag(live)
    with pytest.raises(bag_io.BagIncompleteError, match="still being recorded"):
        bag_io.bag_summary(live)
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(live / "metadata.yaml", bag)
    content = storage_file(live, "mcap").read_bytes()
    writer.close()
    assert bag_durable.bag_state(live) == "complete"
    # the file as it was after the third flush, cut 80 bytes into its third chunk
    cut = content[:sizes[1] + 80]
    (bag / "live.mcap").write_bytes(cut)

    dry = repair_bag(bag, dry_run=True)
    assert dry.action == "dry run" and dry.cut_bytes > 0
    assert bag_durable.bag_state(bag) == "incomplete"
    report = repair_bag(bag)
    got = raw_messages(bag)
    assert 20 <= len(got) < 30 and got == [make_message(defs, k) for k in range(len(got))]
    assert report.cut_bytes > 0 and report.messages == len(got)
    assert (bag / "live.mcap.damaged").read_bytes() == cut  # nothing deleted


def test_repair_resumes_from_the_damaged_copy(tmp_path: Path):
    bag = tmp_path / "bag"
    flushed = kill_writer(bag, "mcap")
    (bag / "bag.mcap").rename(bag / "bag.mcap.damaged")  # a repair that stopped after renaming
    report = repair_bag(bag)
    assert report.messages >= flushed and len(raw_messages(bag)) == report.messages


def test_errors_name_the_bag(tmp_path: Path):
    with pytest.raises(bag_io.BagNotFoundError, match="no such file"):
        repair_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(bag_io.NotABagError, match="not a rosbag2 bag"):
        repair_bag(tmp_path / "empty")
    (tmp_path / "file").write_text("x")
    with pytest.raises(bag_io.NotABagError, match="not a bag directory"):
        repair_bag(tmp_path / "file")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk.mcap").write_bytes(b"garbage!garbage!")
    with pytest.raises(bag_io.NotABagError, match="not an MCAP file"):
        repair_bag(junk)
    assert (junk / "junk.mcap").read_bytes() == b"garbage!garbage!"


def test_closed_bag_is_left_alone(tmp_path: Path):
    bag = tmp_path / "bag"
    with open_writer(bag, "sqlite3") as writer:
        for k in range(12):
            writer.write(*make_message(writer.definitions, k))
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    report = repair_bag(bag)
    assert report.action == "complete" and report.messages == 12 and report.cut_bytes == 0
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
