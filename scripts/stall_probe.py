#!/usr/bin/env python3
"""Stand-alone stall probe: is a gap in the node graph the graph's own, or the whole machine's?

Usage: scripts/stall_probe.py --out FILE.json [--duration S] [--period-ms 2] [--threshold-ms 15]
                              [--priority N]

Without ``--duration`` it runs until SIGTERM or SIGINT, then writes its file
(``scripts/bench_graph.py --stall-probe`` runs it beside each graph run).

A loop that sleeps ``--period-ms`` and records every wake-up later than ``--threshold-ms``: the
wall-clock interval (CLOCK_REALTIME [s], the clock of the graph's ROS stamps), its length, and
the CPU time the kernel accounted meanwhile (all fields of the ``cpu`` line of /proc/stat, idle
included, in clock ticks of 1/``SC_CLK_TCK`` s). With ``--priority N`` the loop runs under
SCHED_FIFO N (needs CAP_SYS_NICE; otherwise it says so and runs at the normal policy).

Reading the result (docs/BENCHMARKS.md, "whole-machine stalls"):

* a probe with nothing above it (SCHED_FIFO 50 over the graph's 10) that wakes 60 ms late was not
  kept waiting by the graph: something outside the guest's scheduler held the CPUs;
* ``accounted_fraction`` = accounted ticks / (wall time x CPUs x ticks per second). Every tick of a
  running guest is accounted to some state, idle included, so a fraction well below 1 over a
  stall means the guest's CPUs were not running at all (a paused virtual machine: the host
  descheduled it; steal time is not reported on this machine).

Exit code 0; 2 on bad usage. No ROS, no numpy: it must not depend on what it measures.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path


def _cpu_ticks(stat) -> int:
    stat.seek(0)
    return sum(int(v) for v in stat.readline().split()[1:])


_STOP = False


def _stop(signum: int, frame: object) -> None:
    global _STOP
    _STOP = True


def probe(duration_s: float, period_s: float, threshold_s: float) -> dict:
    """Run the loop (``duration_s`` [s], inf: until SIGTERM/SIGINT); the stalls found and the
    loop's largest wake-up delay [ms]."""
    hz = os.sysconf("SC_CLK_TCK")
    ncpu = os.cpu_count() or 1
    stalls = []
    largest = 0.0
    with open("/proc/stat") as stat:
        t_end = time.monotonic() + duration_s
        last_mono, last_wall, last_ticks = time.monotonic(), time.time(), _cpu_ticks(stat)
        while last_mono < t_end and not _STOP:
            time.sleep(period_s)
            mono, wall, ticks = time.monotonic(), time.time(), _cpu_ticks(stat)
            gap = mono - last_mono
            largest = max(largest, gap - period_s)
            if gap > threshold_s:
                stalls.append({"from_s": last_wall, "to_s": wall, "gap_ms": 1e3 * gap,
                               "accounted_fraction": (ticks - last_ticks) / (gap * ncpu * hz)})
            last_mono, last_wall, last_ticks = mono, wall, ticks
    return {"stalls": stalls, "largest_delay_ms": 1e3 * largest}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=float("inf"),
                   help="how long to probe [s] (default: until SIGTERM/SIGINT)")
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--period-ms", type=float, default=2.0, help="sleep per turn [ms] (default 2)")
    p.add_argument("--threshold-ms", type=float, default=15.0,
                   help="record wake-ups later than this [ms] (default 15)")
    p.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority, 1..98 (0: none)")
    args = p.parse_args(argv)
    if args.duration <= 0 or args.period_ms <= 0 or args.threshold_ms <= args.period_ms:
        p.error("--duration and --period-ms must be > 0, --threshold-ms > --period-ms")
    if not 0 <= args.priority <= 98:
        p.error("--priority: 0 (none) or 1..98")
    policy = "normal"
    if args.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
            policy = f"SCHED_FIFO {args.priority}"
        except (PermissionError, OSError) as exc:
            print(f"[stall_probe] SCHED_FIFO refused ({exc}): normal policy", file=sys.stderr)
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    result = probe(args.duration, 1e-3 * args.period_ms, 1e-3 * args.threshold_ms)
    result.update({"policy": policy, "period_ms": args.period_ms,
                   "threshold_ms": args.threshold_ms, "cpus": os.cpu_count()})
    Path(args.out).write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
