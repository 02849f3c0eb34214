#!/usr/bin/env python3
"""Record the kernel's scheduler events (ftrace) during a run and explain a time window from them.

Usage: scripts/sched_trace.py record --out TRACE.txt [--seconds S] [--buffer-mb N]
       scripts/sched_trace.py explain TRACE.txt --window T0 T1 [--run-json RUN.json] [--json]

``record`` turns on tracefs's scheduler events (``sched_switch``, ``sched_wakeup``,
``sched_migrate_task``), the local timer and reschedule interrupts and the timers' starts and
expiries (``hrtimer_start``, ``hrtimer_expire_entry``) (``/sys/kernel/tracing``, mounted if
needed; needs root) with the ``mono`` trace clock and thread-group ids, waits ``--seconds`` or
until SIGINT/SIGTERM, and writes the trace text under a header: ``# wall_minus_mono_s=<offset>``
(wall-clock times, the bag's header stamps, map onto the trace's timestamps), ``# tick_s=``
(1 / CONFIG_HZ) and ``# overrun=`` (events the ring buffer lost). The events cost well under a
microsecond each; a 60 s graph run gives 1-2 million of them, hence the large per-CPU buffer
(default 256 MiB per CPU, given back at the end).

``explain`` answers "what was this machine doing between T0 and T1" (wall-clock seconds, e.g. a
gap in the controller's stamps from ``tools/run_report``'s ``gaps_over_24ms_at_s``):

* per CPU: the time each thread ran in the window, the idle time, the longest stretch one thread
  held the CPU, and the longest interval with no event at all (scheduler or interrupt): a CPU
  running a task takes the 4 ms scheduler tick, so one silent for > 6 ms while not idle was not
  executing at all: its virtual CPU was held by the hypervisor (``vcpu_held``);
* every wake-up in the window whose thread waited > 2 ms for a CPU, with what ran meanwhile;
* per graph node process: how long before T1 each of its threads last ran;
* what the hypervisor took (``hypervisor_share``): the time no virtual CPU executed, plus the time
  a graph thread waited, woken, on a virtual CPU that did not execute; ``net_ms``, the rest of the
  window, is what the guest (its scheduler and the graph) accounts for.

``scripts/bench_graph.py --sched-trace`` records every run this way and explains each gap.
"""

from __future__ import annotations

import argparse
import bisect
import json
import os
import re
import signal
import sys
import threading
import time
from array import array
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

TRACEFS = Path("/sys/kernel/tracing")
EVENTS = ("sched/sched_switch", "sched/sched_wakeup", "sched/sched_migrate_task",
          # Interrupts: a CPU that runs a task takes the scheduler tick at least every 4 ms
          # (CONFIG_HZ=250), so a busy CPU silent for longer was not executing (a held vCPU).
          "irq_vectors/local_timer_entry", "irq_vectors/reschedule_entry",
          # Timers: each one's expiry, and when its CPU ran it. A running CPU takes a due timer's
          # interrupt within microseconds, idle or busy; a late one means it was not executing.
          "timer/hrtimer_start", "timer/hrtimer_expire_entry")
#: A timer run later than this after its (hard) expiry [s]: its CPU was not executing meanwhile.
LATE_TIMER_S = 0.0005
#: The scheduler tick [s] (CONFIG_HZ=250 here; read from /proc/config.gz at record time).
DEFAULT_TICK_S = 0.004
#: Timer jitter allowed on top of the tick [s] before a busy CPU's silence counts as not executing.
TICK_TOLERANCE_S = 0.001
#: A busy CPU without any event for longer than this [s] was held by the hypervisor.
HELD_VCPU_S = 0.006
#: A thread woken onto an idle CPU runs within microseconds (the idle CPUs poll); waiting longer
#: than this [s] means that virtual CPU was not executing.
IDLE_WAKE_S = 0.001
DEFAULT_BUFFER_MB = 256
WAKE_LATENCY_REPORT_MS = 2.0
#: Without node names (``Trace.names``, from run.json's node pids): the processes taken for the
#: graph's nodes, by the executable's name (truncated to 15 characters by the kernel).
GRAPH_PROCESSES = re.compile(r"_node$|^pressure_senso")
LEAD_IN_S = 0.005  # the window is widened by this before T0: what ran into the gap
OFFSET_PREFIX = "# wall_minus_mono_s="
TICK_PREFIX = "# tick_s="
OVERRUN_PREFIX = "# overrun="

_LINE = re.compile(r"^\s*(?P<comm>.+?)-(?P<pid>\d+)\s+\(\s*(?P<tgid>[\d-]+)\)\s+\[(?P<cpu>\d+)\]"
                   r"\s+\S+\s+(?P<ts>\d+\.\d+):\s+(?P<event>\w+):\s+(?P<body>.*)$")
_SWITCH = re.compile(r"prev_comm=(?P<pc>.*?) prev_pid=(?P<pp>\d+) prev_prio=(?P<ppr>\d+) "
                     r"prev_state=(?P<ps>\S+) ==> next_comm=(?P<nc>.*?) next_pid=(?P<np>\d+) "
                     r"next_prio=(?P<npr>\d+)")
_TIMER_START = re.compile(r"hrtimer=(?P<id>\S+) .*?expires=(?P<exp>\d+) ")
_TIMER_EXPIRE = re.compile(r"hrtimer=(?P<id>\S+) .*?now=(?P<now>\d+)")
_WAKEUP = re.compile(r"comm=(?P<c>.*?) pid=(?P<p>\d+) prio=(?P<pr>\d+) target_cpu=(?P<cpu>\d+)")


class TraceError(RuntimeError):
    """tracefs is missing, not writable, or the trace file is not one of ours."""


# ---------------------------------------------------------------------------------------- record

def _write(name: str, value: str) -> None:
    try:
        (TRACEFS / name).write_text(value)
    except OSError as exc:
        raise TraceError(f"{TRACEFS / name}: cannot write {value!r} ({exc}); needs root") from exc


def _ensure_tracefs() -> None:
    if (TRACEFS / "trace").exists():
        return
    result = os.system(f"mount -t tracefs nodev {TRACEFS} 2>/dev/null")
    if result != 0 or not (TRACEFS / "trace").exists():
        raise TraceError(f"{TRACEFS}: tracefs is not mounted and cannot be (needs root)")


def overrun_events() -> int:
    """Events the ring buffer lost (overwritten when full), summed over the CPUs."""
    lost = 0
    for stats in TRACEFS.glob("per_cpu/cpu*/stats"):
        for line in stats.read_text().splitlines():
            if line.startswith("overrun:"):
                lost += int(line.split(":", 1)[1])
    return lost


def kernel_tick_s() -> float:
    """1 / CONFIG_HZ of the running kernel (from /proc/config.gz; 4 ms when it cannot tell)."""
    import gzip

    try:
        with gzip.open("/proc/config.gz", "rt") as f:
            for line in f:
                if line.startswith("CONFIG_HZ="):
                    return 1.0 / int(line.split("=", 1)[1])
    except (OSError, ValueError):
        pass
    return DEFAULT_TICK_S


def check_available() -> None:
    """Raise :class:`TraceError` unless tracefs is mounted (or mountable) and writable here."""
    _ensure_tracefs()
    if not os.access(TRACEFS / "tracing_on", os.W_OK):
        raise TraceError(f"{TRACEFS}: not writable (scheduler traces need root)")


class Recorder:
    """Scheduler events into the ring buffer from ``start()`` to ``stop(out)``."""

    def __init__(self, buffer_mb: int = DEFAULT_BUFFER_MB) -> None:
        self.buffer_kb = int(buffer_mb) * 1024
        self._saved: dict[str, str] = {}
        self.offset_s = 0.0
        self.started = False

    def start(self) -> None:
        _ensure_tracefs()
        for name in ("buffer_size_kb", "trace_clock", "saved_cmdlines_size"):
            self._saved[name] = (TRACEFS / name).read_text().strip()
        self.started = True  # from here on stop() puts tracefs back
        _write("tracing_on", "0")
        for event in EVENTS:
            _write(f"events/{event}/enable", "0")
        _write("trace", "")  # clear
        _write("trace_clock", "mono")
        _write("options/record-tgid", "1")
        _write("saved_cmdlines_size", "8192")
        _write("buffer_size_kb", str(self.buffer_kb))
        for event in EVENTS:
            _write(f"events/{event}/enable", "1")
        self.offset_s = time.time() - time.monotonic()
        _write("tracing_on", "1")

    def stop(self, out: Path) -> int:
        """Stop, write the trace to ``out``, give the buffer back; returns the number of lines
        (0, writing nothing, if ``start`` did not get as far as recording)."""
        if not self.started:
            return 0
        self.started = False
        _write("tracing_on", "0")
        offset = 0.5 * (self.offset_s + time.time() - time.monotonic())
        lines = 0
        try:
            with (TRACEFS / "trace").open() as src, out.open("w") as dst:
                dst.write(f"{OFFSET_PREFIX}{offset:.9f}\n{TICK_PREFIX}{kernel_tick_s()}\n"
                          f"{OVERRUN_PREFIX}{overrun_events()}\n")
                for line in src:
                    if not line.startswith("#"):
                        dst.write(line)
                        lines += 1
        finally:
            for event in EVENTS:
                _write(f"events/{event}/enable", "0")
            _write("trace", "")
            clock = re.search(r"\[(\w+)\]", self._saved.get("trace_clock", "[local]"))
            _write("trace_clock", clock.group(1) if clock else "local")
            _write("buffer_size_kb", re.sub(r"\D.*", "", self._saved.get("buffer_size_kb", "7"))
                   or "7")
            _write("saved_cmdlines_size", self._saved.get("saved_cmdlines_size", "128"))
        return lines


# --------------------------------------------------------------------------------------- explain

@dataclass
class Trace:
    """The parsed trace: switches per CPU, wake-ups, and thread -> process names."""

    offset_s: float
    tick_s: float = DEFAULT_TICK_S
    overrun: int = 0  # events lost by the ring buffer: the trace's start is missing
    switches: dict[int, list[tuple[float, int, int, str, int]]] = field(default_factory=dict)
    wakeups: list[tuple[float, int, int, int]] = field(default_factory=list)  # ts, pid, cpu, prio
    comm: dict[int, str] = field(default_factory=dict)
    tgid: dict[int, int] = field(default_factory=dict)
    prio: dict[int, int] = field(default_factory=dict)
    switch_in: dict[int, list[float]] = field(default_factory=dict)
    names: dict[int, str] = field(default_factory=dict)  # process id -> node name (run.json)
    events_at: dict[int, array] = field(default_factory=dict)  # cpu -> every event's time
    # cpu -> (due, ran) of every timer run late
    late_timers: dict[int, list[tuple[float, float]]] = field(default_factory=dict)

    def process(self, pid: int) -> str:
        group = self.tgid.get(pid, pid)
        return f"{self.names.get(group) or self.comm.get(group, '?')}[{group}]"

    def is_graph(self, pid: int) -> bool:
        group = self.tgid.get(pid, pid)
        if self.names:
            return group in self.names
        return bool(GRAPH_PROCESSES.search(self.comm.get(group, "")))

    def label(self, pid: int) -> str:
        if pid == 0:
            return "idle"
        rt = self.prio.get(pid, 120)
        policy = f" FIFO{99 - rt}" if rt < 100 else ""
        return f"{self.comm.get(pid, '?')}-{pid} of {self.process(pid)}{policy}"


def load(path: Path) -> Trace:
    """Parse a trace written by ``record``."""
    with path.open() as f:
        first = f.readline()
        if not first.startswith(OFFSET_PREFIX):
            raise TraceError(f"{path}: not a trace of scripts/sched_trace.py (no offset line)")
        trace = Trace(offset_s=float(first[len(OFFSET_PREFIX):]))
        while True:
            position = f.tell()
            line = f.readline()
            if line.startswith(TICK_PREFIX):
                trace.tick_s = float(line[len(TICK_PREFIX):])
            elif line.startswith(OVERRUN_PREFIX):
                trace.overrun = int(line[len(OVERRUN_PREFIX):])
            else:
                f.seek(position)
                break
        switches: dict[int, list[tuple[float, int, int, str, int]]] = defaultdict(list)
        switch_in: dict[int, list[float]] = defaultdict(list)
        events_at: dict[int, array] = defaultdict(lambda: array("d"))
        late: dict[int, list[tuple[float, float]]] = defaultdict(list)
        expiry: dict[str, int] = {}  # timer -> its expiry [ns] since its last start
        for line in f:
            m = _LINE.match(line)
            if not m:
                continue
            pid, ts = int(m["pid"]), float(m["ts"])
            events_at[int(m["cpu"])].append(ts)
            if m["tgid"].isdigit():
                trace.tgid[pid] = int(m["tgid"])
            trace.comm.setdefault(pid, m["comm"])
            if m["event"] == "sched_switch":
                s = _SWITCH.match(m["body"])
                if s:
                    nxt = int(s["np"])
                    switches[int(m["cpu"])].append((ts, int(s["pp"]), nxt, s["ps"],
                                                    int(s["npr"])))
                    switch_in[nxt].append(ts)
                    trace.comm[nxt] = s["nc"]
                    trace.comm[int(s["pp"])] = s["pc"]
                    trace.prio[nxt] = min(int(s["npr"]), trace.prio.get(nxt, 140))
            elif m["event"] == "hrtimer_start":
                t = _TIMER_START.match(m["body"])
                if t:
                    expiry[t["id"]] = int(t["exp"])
            elif m["event"] == "hrtimer_expire_entry":
                t = _TIMER_EXPIRE.match(m["body"])
                # Only a start seen since the last run gives the expiry: a periodic timer (the
                # tick) moves its own expiry forward without a start.
                due = expiry.pop(t["id"], None) if t else None
                if due is not None and (int(t["now"]) - due) * 1e-9 > LATE_TIMER_S:
                    late[int(m["cpu"])].append((ts - (int(t["now"]) - due) * 1e-9, ts))
            elif m["event"] == "sched_wakeup":
                w = _WAKEUP.match(m["body"])
                if w:
                    trace.wakeups.append((ts, int(w["p"]), int(w["cpu"]), int(w["pr"])))
                    trace.comm[int(w["p"])] = w["c"]
        trace.switches = dict(switches)
        trace.switch_in = dict(switch_in)
        trace.events_at = dict(events_at)
        trace.late_timers = dict(late)
    return trace


def node_names(run: dict[str, Any]) -> dict[int, str]:
    """Process id -> node name from a run.json of scripts/run.sh."""
    return {int(n["pid"]): n["name"] for n in run.get("nodes", []) if n.get("pid")}


def _runs(events: list[tuple[float, int, int, str, int]], t0: float,
          t1: float) -> Iterable[tuple[int, float, float]]:
    """(pid, start, end) of what ran on one CPU, clipped to [t0, t1]."""
    first = max(bisect.bisect_right(events, (t0, float("inf"))) - 1, 0)
    last = bisect.bisect_right(events, (t1, float("inf")))
    events = events[first:last]
    for (ts, _prev, nxt, _state, _prio), after in zip(events, events[1:] + [(t1, 0, 0, "", 0)],
                                                       strict=True):
        start, end = max(ts, t0), min(after[0], t1)
        if end > start:
            yield nxt, start, end


Intervals = list[tuple[float, float]]


def _union(intervals: Iterable[tuple[float, float]]) -> Intervals:
    out: Intervals = []
    for a, b in sorted(i for i in intervals if i[1] > i[0]):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _intersect(x: Intervals, y: Intervals) -> Intervals:
    out: Intervals = []
    i = j = 0
    while i < len(x) and j < len(y):
        a, b = max(x[i][0], y[j][0]), min(x[i][1], y[j][1])
        if b > a:
            out.append((a, b))
        if x[i][1] < y[j][1]:
            i += 1
        else:
            j += 1
    return out


def _measure(intervals: Intervals) -> float:
    return sum(b - a for a, b in intervals)


def _next_switch_in(trace: Trace, pid: int, ts: float, default: float) -> float:
    """When thread ``pid`` next got a CPU at or after ``ts`` (``default`` if not in the trace)."""
    ins = trace.switch_in.get(pid, [])
    at = bisect.bisect_left(ins, ts)
    return ins[at] if at < len(ins) else default


def _current(events: list[tuple[float, int, int, str, int]], ts: float) -> tuple[int, int]:
    """(pid, kernel prio) of what ran on a CPU at ``ts`` (0, 120 before its first switch)."""
    at = bisect.bisect_right(events, (ts, float("inf"))) - 1
    return (events[at][2], events[at][4]) if at >= 0 else (0, 120)


def not_executing(trace: Trace, cpu: int, t0: float,
                  t1: float) -> tuple[Intervals, Intervals]:
    """Where in [t0, t1] (trace time) virtual CPU ``cpu`` was not executing, as far as the trace
    shows, as (surely, silent):

    * surely: the part beyond one tick (+ jitter) of every silence while a task was current (a
      busy CPU takes the tick), every timer it ran more than ``LATE_TIMER_S`` after its expiry
      (from the expiry on; idle or busy, a running CPU takes a due timer at once), and every wait
      of a thread woken onto it while it was idle beyond ``IDLE_WAKE_S`` (an idle CPU polls and
      picks a woken thread up at once);
    * silent: the same with the whole of each busy silence: the measure for a thread that was woken
      onto the CPU to preempt what ran there, which an executing CPU does at once."""
    events = trace.switches.get(cpu, [])
    at = trace.events_at.get(cpu, array("d"))
    stamps = list(at[bisect.bisect_left(at, t0 - 1.0):bisect.bisect_right(at, t1 + 1.0)])
    surely: Intervals = []
    silent: Intervals = []
    for a, b in zip(stamps[:-1], stamps[1:], strict=True):
        if b - a <= trace.tick_s + TICK_TOLERANCE_S or b < t0 or a > t1:
            continue
        if _current(events, a)[0] != 0:
            surely.append((max(a + trace.tick_s, t0), min(b, t1)))
            silent.append((max(a, t0), min(b, t1)))
    for due, ran in trace.late_timers.get(cpu, []):
        if ran > t0 and due < t1:
            surely.append((max(due + LATE_TIMER_S, t0), min(ran, t1)))
    for ts, pid, target, _prio in trace.wakeups:
        if target != cpu or not t0 - 1.0 < ts < t1:
            continue
        start = _next_switch_in(trace, pid, ts, t1)
        idle_throughout = all(p == 0 for p, s, e in _runs(events, ts, start))
        if start - ts > IDLE_WAKE_S and idle_throughout:
            surely.append((max(ts + IDLE_WAKE_S, t0), min(start, t1)))
    silent += surely
    return _union(surely), _union(silent)


def hypervisor_share(trace: Trace, wall0: float, wall1: float) -> dict[str, Any]:
    """How much of the window [wall0, wall1] the hypervisor took from the graph.

    Counted: the time every virtual CPU was surely not executing (the whole machine stopped), and
    the time a graph thread was woken and waiting on a virtual CPU that was not executing (the
    chain held up by one stopped CPU; the whole silence where the thread outranked what ran there,
    see :func:`not_executing`). ``net_ms`` is the rest: the part of the window that the guest's
    own scheduling and the graph's own work account for."""
    t0, t1 = wall0 - trace.offset_s, wall1 - trace.offset_s
    held = {cpu: not_executing(trace, cpu, t0, t1) for cpu in trace.switches}
    everywhere: Intervals = [(t0, t1)]
    for surely, _silent in held.values():
        everywhere = _intersect(everywhere, surely)
    waits: Intervals = []
    for ts, pid, target, prio in trace.wakeups:
        if not trace.is_graph(pid) or not t0 - 1.0 < ts < t1 or target not in held:
            continue
        start = _next_switch_in(trace, pid, ts, t1)
        if start <= t0:
            continue
        surely, silent = held[target]
        outranks = prio < _current(trace.switches[target], ts)[1]
        waits += _intersect([(max(ts, t0), min(start, t1))], silent if outranks else surely)
    taken = _union(everywhere + waits)
    return {"not_executing_ms": {str(c): round(1e3 * _measure(v[0]), 3) for c, v in held.items()},
            "machine_stopped_ms": 1e3 * _measure(everywhere),
            "graph_waiting_on_stopped_cpu_ms": 1e3 * _measure(_union(waits)),
            "taken_ms": 1e3 * _measure(taken),
            "net_ms": 1e3 * ((t1 - t0) - _measure(taken))}


def explain(trace: Trace, wall0: float, wall1: float, top: int = 6) -> dict[str, Any]:
    """What ran where between wall-clock ``wall0`` and ``wall1`` (see the module docstring)."""
    t0, t1 = wall0 - trace.offset_s - LEAD_IN_S, wall1 - trace.offset_s
    cpus: dict[str, Any] = {}
    for cpu, events in sorted(trace.switches.items()):
        ran: dict[int, float] = defaultdict(float)
        longest = (0.0, 0, 0.0)  # duration, pid, start: the longest stretch one thread held it
        for pid, start, end in _runs(events, t0, t1):
            ran[pid] += end - start
            if pid and end - start > longest[0]:
                longest = (end - start, pid, start)
        at = trace.events_at.get(cpu, array("d"))
        stamps = [t0, *at[bisect.bisect_right(at, t0):bisect.bisect_left(at, t1)], t1]
        silent, silent_from = max((b - a, a) for a, b in zip(stamps[:-1], stamps[1:], strict=True))
        current = next((pid for pid, start, end in _runs(events, t0, t1)
                        if start <= silent_from < end), 0)
        busiest = sorted(((v, p) for p, v in ran.items() if p != 0), reverse=True)[:top]
        cpus[str(cpu)] = {
            "idle_ms": 1e3 * ran.get(0, 0.0),
            "ran_ms": {trace.label(p): round(1e3 * v, 3) for v, p in busiest},
            "longest_without_event_ms": 1e3 * silent,
            "vcpu_held": bool(current) and silent > HELD_VCPU_S,
            "longest_run": {"thread": trace.label(longest[1]) if longest[1] else None,
                            "ms": 1e3 * longest[0], "from_s": longest[2] + trace.offset_s},
        }
    waits = []
    for ts, pid, cpu, _prio in trace.wakeups:
        if not t0 <= ts <= t1:
            continue
        waited = _next_switch_in(trace, pid, ts, t1) - ts
        if waited * 1e3 > WAKE_LATENCY_REPORT_MS:
            meanwhile: dict[int, float] = defaultdict(float)
            for p, start, end in _runs(trace.switches.get(cpu, []), ts, ts + waited):
                meanwhile[p] += end - start
            waits.append({"thread": trace.label(pid), "woken_at_s": ts + trace.offset_s,
                          "waited_ms": 1e3 * waited, "cpu": cpu,
                          "ran_meanwhile_ms": {trace.label(p): round(1e3 * v, 3) for p, v in
                                               sorted(meanwhile.items(), key=lambda kv: -kv[1])}})
    last_run: dict[str, dict[str, float]] = defaultdict(dict)
    for pid, ins in trace.switch_in.items():
        before = [s for s in ins if s < t1]
        if pid and before and trace.is_graph(pid):
            name = f"{trace.comm.get(pid, '?')}-{pid}"
            last_run[trace.process(pid)][name] = round(1e3 * (t1 - before[-1]), 3)
    return {"window_s": [wall0, wall1], "window_ms": 1e3 * (wall1 - wall0),
            "lead_in_ms": 1e3 * LEAD_IN_S, "cpus": cpus,
            "hypervisor": hypervisor_share(trace, wall0, wall1),
            "wakeups_waiting_over_2ms": sorted(waits, key=lambda w: -w["waited_ms"])[:top],
            "ms_since_last_run_at_end": dict(last_run)}


def summary_line(found: dict[str, Any]) -> str:
    """One line: idle and longest silence per CPU, the busiest thread, the longest wait."""
    parts = []
    for cpu, c in found["cpus"].items():
        run = c["longest_run"]
        held = " (vCPU held)" if c["vcpu_held"] else ""
        parts.append(f"cpu{cpu} idle {c['idle_ms']:.1f} ms, silent "
                     f"{c['longest_without_event_ms']:.1f} ms{held}, longest run "
                     f"{run['thread']} {run['ms']:.1f} ms")
    hv = found["hypervisor"]
    parts.append(f"hypervisor took {hv['taken_ms']:.1f} ms (machine stopped "
                 f"{hv['machine_stopped_ms']:.1f}, graph waiting on a stopped CPU "
                 f"{hv['graph_waiting_on_stopped_cpu_ms']:.1f}), net {hv['net_ms']:.1f} ms")
    waits = found["wakeups_waiting_over_2ms"]
    if waits:
        parts.append(f"longest wait {waits[0]['thread']} {waits[0]['waited_ms']:.1f} ms")
    return "; ".join(parts)


# ------------------------------------------------------------------------------------------ CLI

def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="sched_trace", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("record", help="record scheduler events until SIGINT/SIGTERM or --seconds")
    rec.add_argument("--out", required=True, type=Path)
    rec.add_argument("--seconds", type=float, default=None)
    rec.add_argument("--buffer-mb", type=int, default=DEFAULT_BUFFER_MB, help="per CPU")
    exp = sub.add_parser("explain", help="what ran where in a wall-clock window")
    exp.add_argument("trace", type=Path)
    exp.add_argument("--window", nargs=2, type=float, required=True, metavar=("T0", "T1"))
    exp.add_argument("--run-json", type=Path, help="run.json of the run: node names by pid")
    exp.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    try:
        if args.cmd == "record":
            if args.buffer_mb < 1:
                p.error("--buffer-mb: must be >= 1")
            done = threading.Event()
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: done.set())
            recorder = Recorder(args.buffer_mb)
            recorder.start()
            print(f"[sched_trace] recording to {args.out}", file=sys.stderr, flush=True)
            done.wait(args.seconds)
            lines = recorder.stop(args.out)
            print(f"[sched_trace] {lines} events written", file=sys.stderr)
            return 0
        if args.window[1] <= args.window[0]:
            p.error("--window: T1 must be after T0")
        trace = load(args.trace)
        if args.run_json:
            trace.names = node_names(json.loads(args.run_json.read_text(encoding="utf-8")))
        found = explain(trace, *args.window)
        print(json.dumps(found, indent=1) if args.json else summary_line(found))
        return 0
    except (TraceError, OSError) as exc:
        print(f"sched_trace: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
