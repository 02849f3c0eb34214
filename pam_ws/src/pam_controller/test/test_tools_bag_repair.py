"""scripts/bag_repair and scripts/bag_info on a bag whose writer did not close it (the pure CLI
parts; the real recorder killed with SIGKILL is tests/test_recorder_crash.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pam_controller.tools import bag_info, bag_repair
from pam_model import bag_io


def killed_bag(tmp_path: Path) -> Path:
    """A copy of an open bag after its first flush: what a SIGKILL at that moment leaves."""
    live = tmp_path / "live"
    writer = bag_io.BagWriter(live, "mcap")
    writer.add_topic("/thumb/pressure_command", "pam_msgs/msg/PressureCommand")
    cls = writer.message_class("pam_msgs/msg/PressureCommand")
    header = writer.message_class("std_msgs/msg/Header")
    time = writer.message_class("builtin_interfaces/msg/Time")
    for k in range(30):
        msg = cls(header=header(stamp=time(sec=k, nanosec=0), frame_id=""), pressure_pa=1e3 * k)
        writer.write_message("/thumb/pressure_command", 10**18 + k * 8_000_000, msg)
        if k == 19:
            writer.flush()
            bag = tmp_path / "bag"
            shutil.copytree(live, bag)
    writer.close()
    return bag


def test_bag_info_says_incomplete_and_names_the_repair(tmp_path: Path, capsys):
    bag = killed_bag(tmp_path)
    assert bag_info.main([str(bag)]) == 1
    err = capsys.readouterr().err
    assert f"incomplete: run scripts/bag_repair {bag}" in err and "Traceback" not in err


def test_bag_repair_reports_and_completes_the_bag(tmp_path: Path, capsys):
    bag = killed_bag(tmp_path)
    assert bag_repair.main([str(bag), "--dry-run", "--json"]) == 0
    dry = json.loads(capsys.readouterr().out)
    assert dry["action"] == "dry run" and dry["messages"] == 20 and dry["kept"] == []
    assert bag_repair.main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert "repaired (mcap, live.mcap)" in out and "recovered: 20 messages over 0.152 s" in out
    assert "cut:       0 of" in out and "live.mcap.damaged" in out
    assert bag_info.main([str(bag)]) == 0
    assert "Messages:      20" in capsys.readouterr().out
    assert bag_repair.main([str(bag), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["action"] == "complete"


def test_bag_repair_errors_exit_1(tmp_path: Path, capsys):
    assert bag_repair.main([str(tmp_path / "missing")]) == 1
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("x")
    assert bag_repair.main([str(tmp_path / "notes")]) == 1
    assert "not a rosbag2 bag" in capsys.readouterr().err
