"""The real-time helpers of ``pam_graph.node_main``: which threads get SCHED_FIFO, and when not.

A node's middleware receive threads are found by name once its participant exists; nothing is
changed without a priority, or with ``PAM_RT_RECEIVE=0``. Setting the policy itself needs
CAP_SYS_NICE, so that part is only checked where the kernel allows it.
"""

from __future__ import annotations

import os
import threading

import pytest
import rclpy
from pam_graph import node_main
from rclpy.node import Node


@pytest.fixture
def node():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = Node("rt_probe", context=ctx)
    yield n
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


def _policy(tid: int) -> int:
    return os.sched_getscheduler(tid)


def _may_use_fifo() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (PermissionError, OSError):
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def test_no_receive_threads_in_a_process_without_a_participant_thread_name():
    # This test thread's own name never matches (the prefixes are Fast DDS's).
    assert threading.get_native_id() not in node_main.receive_thread_ids()


def test_receive_threads_are_found_once_a_node_exists(node):
    names = []
    for tid in node_main.receive_thread_ids():
        with open(f"/proc/self/task/{tid}/comm") as f:
            names.append(f.read().strip())
    assert names, "a Fast DDS participant has shared-memory/UDP receive threads"
    assert all(n.startswith(node_main.RECEIVE_THREAD_PREFIXES) for n in names)
    assert not any(n.endswith(".wdog") for n in names)


def test_nothing_changes_without_a_priority_or_when_opted_out(node, monkeypatch):
    before = {tid: _policy(tid) for tid in node_main.receive_thread_ids()}
    assert node_main.apply_realtime_receive(None) == 0
    monkeypatch.setenv(node_main.RT_RECEIVE_ENV, "0")
    assert node_main.apply_realtime_receive(10) == 0
    assert {tid: _policy(tid) for tid in before} == before


@pytest.mark.skipif(not _may_use_fifo(), reason="SCHED_FIFO not permitted here")
def test_receive_threads_get_the_priority(node, monkeypatch):
    monkeypatch.delenv(node_main.RT_RECEIVE_ENV, raising=False)
    tids = node_main.receive_thread_ids()
    try:
        assert node_main.apply_realtime_receive(3) == len(tids) > 0
        for tid in tids:
            assert _policy(tid) == os.SCHED_FIFO
            assert os.sched_getparam(tid).sched_priority == 3
        assert _policy(threading.get_native_id()) == os.SCHED_OTHER  # only those threads
    finally:
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))


@pytest.mark.skipif(not _may_use_fifo(), reason="SCHED_FIFO not permitted here")
def test_shutdown_drops_every_real_time_thread(node, monkeypatch):
    monkeypatch.delenv(node_main.RT_RECEIVE_ENV, raising=False)
    assert node_main.apply_realtime_receive(3) > 0
    assert node_main.drop_realtime_priority() >= 1
    for task in os.listdir("/proc/self/task"):
        assert _policy(int(task)) == os.SCHED_OTHER
    assert node_main.drop_realtime_priority() == 0
