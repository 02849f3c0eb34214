"""scripts/sched_trace.py's reading of a scheduler trace: a hand-written trace, known answers.

The trace (mono clock, wall = mono + 1000 s): CPU 0 runs the plant's executor thread (SCHED_FIFO
10, kernel prio 89) for 1 ms, idles, then runs a busy process whose CPU falls silent for 20 ms
(no tick, no switch: its vCPU was held); meanwhile the plant thread is woken onto CPU 0 and waits
for it. CPU 1 runs a process for 10 ms with the 4 ms tick arriving, so it is busy, not held.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_module():
    path = ROOT / "scripts" / "sched_trace.py"
    spec = importlib.util.spec_from_file_location("sched_trace", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sched_trace"] = module
    spec.loader.exec_module(module)
    return module


st = _load_module()

OFFSET = 1000.0


def _switch(cpu: int, ts: float, prev: tuple[str, int, int], nxt: tuple[str, int, int],
            state: str = "S") -> str:
    pc, pp, ppr = prev
    nc, np_, npr = nxt
    return (f"  {pc}-{pp}   ({pp:7d}) [{cpu:03d}] d..2. {ts:.6f}: sched_switch: prev_comm={pc} "
            f"prev_pid={pp} prev_prio={ppr} prev_state={state} ==> next_comm={nc} next_pid={np_} "
            f"next_prio={npr}")


def _tick(cpu: int, ts: float, comm: str, pid: int) -> str:
    return f"  {comm}-{pid}   ({pid:7d}) [{cpu:03d}] d.h.. {ts:.6f}: local_timer_entry: vector=236"


def _wakeup(cpu: int, ts: float, waker: tuple[str, int], woken: tuple[str, int, int],
            target: int) -> str:
    wc, wp = waker
    c, p, pr = woken
    return (f"  {wc}-{wp}   ({wp:7d}) [{cpu:03d}] d..3. {ts:.6f}: sched_wakeup: comm={c} pid={p} "
            f"prio={pr} target_cpu={target:03d}")


IDLE0 = ("swapper/0", 0, 120)
IDLE1 = ("swapper/1", 0, 120)
PLANT = ("python", 100, 89)  # the plant node's executor thread, SCHED_FIFO 10
HOG = ("python3", 200, 120)  # a busy process at normal priority
OTHER = ("awk", 300, 120)


@pytest.fixture()
def trace_file(tmp_path: Path) -> Path:
    lines = [
        f"{st.OFFSET_PREFIX}{OFFSET:.9f}",
        _switch(0, 10.000, IDLE0, PLANT, "R"),
        _switch(0, 10.001, PLANT, IDLE0),
        _switch(0, 10.002, IDLE0, HOG, "R"),
        _tick(0, 10.004, "python3", 200),
        # CPU 0 silent from 10.004 to 10.024: held. The plant is woken onto it at 10.005.
        _wakeup(1, 10.005, ("awk", 300), PLANT, 0),
        _tick(0, 10.024, "python3", 200),
        _switch(0, 10.0241, HOG, PLANT, "R"),
        _switch(0, 10.0250, PLANT, HOG),
        _switch(1, 10.000, IDLE1, OTHER, "R"),
        _tick(1, 10.004, "awk", 300),
        _tick(1, 10.008, "awk", 300),
        _switch(1, 10.010, OTHER, IDLE1),
        _switch(1, 10.030, IDLE1, OTHER, "R"),
    ]
    path = tmp_path / "trace.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_load_reads_switches_wakeups_names_and_priorities(trace_file: Path) -> None:
    trace = st.load(trace_file)
    assert trace.offset_s == OFFSET
    assert len(trace.switches[0]) == 5 and len(trace.switches[1]) == 3
    assert trace.wakeups == [(10.005, 100, 0, 89)]
    assert trace.comm[100] == "python" and trace.prio[100] == 89
    assert trace.label(100).endswith("FIFO10")
    trace.names = {100: "/thumb/plant"}
    assert "/thumb/plant[100]" in trace.label(100)
    assert trace.is_graph(100) and not trace.is_graph(200)


def test_explain_finds_the_held_vcpu_and_the_waiting_thread(trace_file: Path) -> None:
    trace = st.load(trace_file)
    trace.names = {100: "/thumb/plant"}
    found = st.explain(trace, OFFSET + 10.003, OFFSET + 10.026)  # window widened 5 ms before
    cpu0, cpu1 = found["cpus"]["0"], found["cpus"]["1"]
    assert cpu0["longest_without_event_ms"] == pytest.approx(20.0, abs=1e-6)
    assert cpu0["vcpu_held"] is True
    assert cpu0["longest_run"]["ms"] == pytest.approx(22.1, abs=1e-6)  # the hog, 10.002-10.0241
    assert cpu0["idle_ms"] == pytest.approx(1.0, abs=1e-6)  # 10.001-10.002 of [9.998, 10.026]
    # CPU 1 was busy with the tick arriving, then idle: never held.
    assert cpu1["vcpu_held"] is False
    assert cpu1["idle_ms"] == pytest.approx(16.0, abs=1e-6)  # 10.010-10.026
    (wait,) = found["wakeups_waiting_over_2ms"]
    assert wait["thread"].startswith("python-100 of /thumb/plant[100]")
    assert wait["waited_ms"] == pytest.approx(19.1, abs=1e-6)
    assert wait["cpu"] == 0
    assert list(wait["ran_meanwhile_ms"]) == [trace.label(200)]
    # The plant thread last switched in 1.9 ms before the window's end.
    assert found["ms_since_last_run_at_end"]["/thumb/plant[100]"]["python-100"] == pytest.approx(
        1.9, abs=1e-6)
    assert "(vCPU held)" in st.summary_line(found)


def test_a_silence_while_idle_is_not_a_held_vcpu(trace_file: Path) -> None:
    trace = st.load(trace_file)
    found = st.explain(trace, OFFSET + 10.028, OFFSET + 10.031)
    cpu1 = found["cpus"]["1"]
    assert cpu1["longest_without_event_ms"] == pytest.approx(7.0, abs=1e-6)  # idle 10.023-10.030
    assert cpu1["vcpu_held"] is False
    assert found["wakeups_waiting_over_2ms"] == []


def test_a_file_that_is_not_a_trace_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "not_a_trace.txt"
    path.write_text("hello\n")
    with pytest.raises(st.TraceError, match="not a trace"):
        st.load(path)


def test_explain_cli_rejects_an_empty_window(trace_file: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        st.main(["explain", str(trace_file), "--window", "5", "5"])
    assert exc.value.code == 2


def test_hypervisor_share_counts_the_wait_of_a_thread_that_should_have_preempted(
        trace_file: Path) -> None:
    trace = st.load(trace_file)
    trace.names = {100: "/thumb/plant"}
    share = st.hypervisor_share(trace, OFFSET + 10.003, OFFSET + 10.026)
    # CPU 0 was busy and silent 10.004-10.024: surely not executing after the first tick.
    assert share["not_executing_ms"]["0"] == pytest.approx(16.0, abs=1e-6)
    assert share["not_executing_ms"]["1"] == 0.0  # its silence was idle
    assert share["machine_stopped_ms"] == 0.0
    # The plant (FIFO 10) outranked the busy process: its whole wait in the silence counts.
    assert share["graph_waiting_on_stopped_cpu_ms"] == pytest.approx(19.0, abs=1e-6)
    assert share["net_ms"] == pytest.approx(23.0 - 19.0, abs=1e-6)


def test_hypervisor_share_of_a_stopped_machine(tmp_path: Path) -> None:
    """Both CPUs busy, the tick stops on both for 30 ms: the machine was stopped 26 ms of it
    (each silence less one tick), and nothing of the graph was waiting."""
    lines = [f"{st.OFFSET_PREFIX}{OFFSET:.9f}", f"{st.TICK_PREFIX}0.004", f"{st.OVERRUN_PREFIX}0",
             _switch(0, 9.999, IDLE0, HOG, "R"), _switch(1, 9.999, IDLE1, OTHER, "R"),
             _tick(0, 10.000, "python3", 200), _tick(1, 10.000, "awk", 300),
             _tick(0, 10.030, "python3", 200), _tick(1, 10.030, "awk", 300)]
    path = tmp_path / "stopped.txt"
    path.write_text("\n".join(lines) + "\n")
    trace = st.load(path)
    assert trace.tick_s == 0.004 and trace.overrun == 0
    share = st.hypervisor_share(trace, OFFSET + 10.000, OFFSET + 10.030)
    assert share["machine_stopped_ms"] == pytest.approx(26.0, abs=1e-6)
    assert share["graph_waiting_on_stopped_cpu_ms"] == 0.0
    assert share["net_ms"] == pytest.approx(4.0, abs=1e-6)
    assert st.explain(trace, OFFSET + 10.000, OFFSET + 10.030)["cpus"]["0"]["vcpu_held"] is True


def test_a_timer_run_late_on_an_idle_cpu_means_it_was_not_executing(tmp_path: Path) -> None:
    """An idle CPU has no tick to go by, but its timers: one due at 10.002 s and run at 10.030 s
    says the CPU did not execute in between (less the 0.5 ms allowed). A timer run on time, and
    the tick (re-armed without a start event), are no evidence."""
    timer, tick = "00000000deadbeef", "00000000feedface"
    lines = [
        f"{st.OFFSET_PREFIX}{OFFSET:.9f}", f"{st.TICK_PREFIX}0.004",
        _switch(0, 9.999, PLANT, IDLE0),
        f"  python-100   (    100) [000] d..1. 9.999500: hrtimer_start: hrtimer={timer} "
        "function=hrtimer_wakeup expires=10002000000 softexpires=10001950000 mode=ABS was_armed=0",
        f"  <idle>-0     (-------) [000] d.h1. 10.030000: hrtimer_expire_entry: hrtimer={timer} "
        "function=hrtimer_wakeup now=10030000000",
        f"  <idle>-0     (-------) [000] d.h1. 10.030100: hrtimer_expire_entry: hrtimer={tick} "
        "function=tick_nohz_handler now=10030100000",
        _wakeup(0, 10.030010, ("<idle>", 0), PLANT, 0),
        _switch(0, 10.030020, IDLE0, PLANT, "R"),
        f"  python-100   (    100) [000] d..1. 10.031000: hrtimer_start: hrtimer={timer} "
        "function=hrtimer_wakeup expires=10032000000 softexpires=10031950000 mode=ABS was_armed=0",
        f"  <idle>-0     (-------) [000] d.h1. 10.032100: hrtimer_expire_entry: hrtimer={timer} "
        "function=hrtimer_wakeup now=10032100000",
    ]
    path = tmp_path / "late_timer.txt"
    path.write_text("\n".join(lines) + "\n")
    trace = st.load(path)
    assert trace.late_timers == {0: [(pytest.approx(10.002), 10.030)]}
    share = st.hypervisor_share(trace, OFFSET + 10.000, OFFSET + 10.033)
    assert share["not_executing_ms"]["0"] == pytest.approx(27.5, abs=1e-3)
    # Only one CPU in this trace: it stopped is the machine stopped.
    assert share["machine_stopped_ms"] == pytest.approx(27.5, abs=1e-3)
    assert share["net_ms"] == pytest.approx(33.0 - 27.5, abs=1e-3)


def test_stopping_a_recorder_that_never_started_does_nothing(tmp_path: Path) -> None:
    out = tmp_path / "trace.txt"
    assert st.Recorder(buffer_mb=1).stop(out) == 0
    assert not out.exists()
