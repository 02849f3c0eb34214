"""``pam_graph.cpu_latency``: the PM QoS request is a binary s32 in microseconds, held while the
file is open; a device that cannot be opened is exit code 2 with its name; the holder ends on
SIGTERM and the request with it."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time

import pytest
from pam_graph import cpu_latency


def test_the_request_is_a_binary_s32_held_by_the_descriptor(tmp_path):
    device = tmp_path / "cpu_dma_latency"  # a plain file stands in for the device
    device.write_bytes(b"")
    fd = cpu_latency.open_request(25, str(device))
    try:
        assert struct.unpack("i", device.read_bytes()) == (25,)
    finally:
        os.close(fd)


def test_an_unusable_device_is_exit_code_2_naming_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(cpu_latency, "DEVICE", str(tmp_path / "missing"))
    assert cpu_latency.main(["--max-latency-us", "0"]) == 2
    assert "missing" in capsys.readouterr().err


def test_a_negative_latency_is_bad_usage():
    with pytest.raises(SystemExit) as exc:
        cpu_latency.main(["--max-latency-us", "-1"])
    assert exc.value.code == 2


@pytest.mark.skipif(not os.access(cpu_latency.DEVICE, os.W_OK), reason="needs root")
def test_the_holder_ends_on_sigterm():
    proc = subprocess.Popen([sys.executable, "-m", "pam_graph.cpu_latency"],
                            stderr=subprocess.PIPE, text=True)
    try:
        assert "holding" in proc.stderr.readline()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            time.sleep(0.1)
