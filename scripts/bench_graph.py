#!/usr/bin/env python3
"""Benchmark of the 125 Hz node graph: a ``scripts/run.sh`` run measured from its bag and processes.

Usage: scripts/bench_graph.py [--duration 60] [--scenario sine] [--controller smcbndo] [--plant C1]
                              [--actuators thumb] [--executor events|single|both] [--seed 1]
                              [--nice N] [--rt auto|off|both] [--stress N] [--stall-probe]
                              [--sched-trace] [--chain-cpus LIST] [--json] [--out FILE.json]

Per run (``--executor both``: one run with each executor, back to back, and their ratios;
``--rt both``: one run with the chain at real-time priority, ``PAM_RT_PRIORITY=auto`` of run.sh,
and one at normal priority, ``off``; ``--stress N``: N busy-loop processes at normal priority run
from before the graph starts to its end, the load test of issue 6, "the other core fully loaded"):

* control period p50/p99/max [ms] from the ``controller_state`` header stamps over the scenario,
  and the number of gaps > 24 ms (three periods: the controller's stale limit);
* latency = ``controller_state.header.stamp - measurement_stamp`` p50/p99 [ms] (LVDT sample ->
  command published);
* messages lost per topic: published (counted by every node, ``pam_graph.publish_counts``) against
  recorded (in the bag), by header stamp, from the recorder's first message of each publisher on;
* tracking RMS in the graph against ``scripts/simulate --rate 125`` (hardware models) with the same
  tuning, plant, scenario and duration (``run.sh`` passes the simulator's defaults to the nodes);
* the largest pressure command [Pa] and the number of commands with fault flags (vents) from the
  bag: under load the graph must never break a limit;
* CPU of the whole graph: the sum of utime + stime of every node process over the run (from the
  reference's start to the stop) / wall time, as % of one core, per node too.

``--stall-probe``: ``scripts/stall_probe.py`` runs beside each graph run, outside it, at SCHED_FIFO
50 (above the chain's 10; normal policy where refused), and each graph gap > 24 ms is matched with
the probe's stalls that overlap it: a gap during which an outside probe with nothing above it was
held as well, while the kernel accounted only a fraction of the CPUs' time, is the machine's (a
paused virtual machine), not the graph's ("whole-machine stalls" in docs/BENCHMARKS.md).

``--sched-trace``: the kernel's scheduler and interrupt events are recorded during each run
(``scripts/sched_trace.py``, ftrace; needs root) and each graph gap > 24 ms is explained from them:
per CPU what ran and how long it was idle, the wake-ups that waited > 2 ms for a CPU, when each
node's threads last ran, and how much of the gap the hypervisor took (no virtual CPU executing,
or a graph thread woken onto one that did not execute). "Largest gap net of the hypervisor" is
then the largest gap less that share: the part the guest's scheduling and the graph account for.
The trace files stay in ``$PAM_BENCH_DIR`` when that is set.

``--chain-cpus LIST``: the chain nodes run on these CPUs only (``PAM_CHAIN_CPUS`` of run.sh,
``taskset -c``), to compare against the default (any CPU).

Targets (printed with PASS/MISS): period p99 in 8 +- 2 ms and no gap > 24 ms; latency p50 <= 1 ms
and p99 <= 4 ms; zero messages lost; RMS <= 1.5 x the simulator's; graph CPU < 100 % of one core.
Timing figures depend on the machine's load (2 cores): the load average and the CPU share of
processes outside the graph are printed with them; compare figures of one invocation as ratios.
Exit code 0 also when a target is missed (it is a measurement); 1 if a run failed; 2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RUN_SH = ROOT / "scripts" / "run.sh"
STALL_PROBE = ROOT / "scripts" / "stall_probe.py"
STALL_PROBE_PRIORITY = 50  # above the chain's SCHED_FIFO 10: nothing in the graph can hold it
STALL_PROBE_THRESHOLD_MS = 6.0  # a 1 ms sleep woken this late: the machine was held
SIMULATE = ROOT / "scripts" / "simulate"
sys.path.insert(0, str(ROOT / "scripts"))
import sched_trace  # noqa: E402  (a script beside this one, not a package)

TARGETS = {
    "period_p99_ms": (6.0, 10.0),
    "largest_gap_ms": (None, 24.0),
    "largest_gap_net_ms": (None, 24.0),
    "latency_p50_ms": (None, 1.0),
    "latency_p99_ms": (None, 4.0),
    "messages_lost": (None, 0),
    "rms_ratio": (None, 1.5),
    "cpu_percent_of_one_core": (None, 100.0),
}
GAP_LIMIT_MS = 24.0


def cpu_busy_ticks() -> tuple[int, int]:
    """(busy, total) jiffies of the whole machine from /proc/stat."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    return sum(fields) - idle, sum(fields)


def start_stress(n: int) -> list[subprocess.Popen]:
    """``n`` processes that each keep one core busy (a pure-Python loop) until killed."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def stop_stress(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        proc.kill()
        proc.wait()


def start_stall_probe(out: Path) -> subprocess.Popen:
    """scripts/stall_probe.py until stopped, writing ``out``."""
    return subprocess.Popen([sys.executable, str(STALL_PROBE), "--out", str(out), "--priority",
                             str(STALL_PROBE_PRIORITY), "--period-ms", "1", "--threshold-ms",
                             str(STALL_PROBE_THRESHOLD_MS)])


def stop_stall_probe(proc: subprocess.Popen, out: Path) -> dict[str, Any] | None:
    """Stop the probe (SIGTERM: it writes its file) and read what it found."""
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None
    try:
        return json.loads(out.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def explain_gaps(report: dict[str, Any], probe: dict[str, Any]) -> list[dict[str, Any]]:
    """Every graph gap > 24 ms with the probe's overlapping stalls: the longest, and the lowest
    fraction of CPU time the kernel accounted during one of them."""
    out = []
    for name, chain in report["actuators"].items():
        for t0, t1 in chain["timing"].get("gaps_over_24ms_at_s", []):
            hits = [s for s in probe["stalls"] if s["from_s"] < t1 and s["to_s"] > t0]
            out.append({"actuator": name, "from_s": t0, "gap_ms": 1e3 * (t1 - t0),
                        "probe_stall_ms": max((s["gap_ms"] for s in hits), default=0.0),
                        "accounted_fraction": min((s["accounted_fraction"] for s in hits),
                                                  default=None)})
    return out


def explain_gaps_from_trace(report: dict[str, Any], trace_path: Path) -> list[dict[str, Any]]:
    """Every graph gap > 24 ms explained from the scheduler trace (scripts/sched_trace.py)."""
    trace = sched_trace.load(trace_path)
    run_json = Path(report["bag"]).parent / "run.json"
    if run_json.exists():
        trace.names = sched_trace.node_names(json.loads(run_json.read_text(encoding="utf-8")))
    out = []
    for name, chain in report["actuators"].items():
        for t0, t1 in chain["timing"].get("gaps_over_24ms_at_s", []):
            found = sched_trace.explain(trace, t0, t1)
            found["actuator"] = name
            found["events_lost"] = trace.overrun
            found["summary"] = sched_trace.summary_line(found)
            out.append(found)
    return out


def run_graph(args: argparse.Namespace, executor: str, workdir: Path, rt: str = "auto",
              name: str | None = None) -> dict[str, Any]:
    """One scripts/run.sh --json run; its JSON plus the machine's CPU use during the scenario."""
    bag = workdir / f"run_{name or executor}" / "bag"
    cmd = [str(RUN_SH), "--duration", str(args.duration), "--scenario", args.scenario,
           "--controller", args.controller, "--plant", args.plant, "--actuators", args.actuators,
           "--bag", str(bag), "--json"]
    if args.seed is not None:
        cmd += ["--seed", str(args.seed)]
    env = dict(os.environ, PAM_EXECUTOR=executor, PAM_RT_PRIORITY=rt, MPLBACKEND="Agg")
    if args.nice is not None:
        env["PAM_NODE_NICE"] = str(args.nice)
    if args.chain_cpus:
        env["PAM_CHAIN_CPUS"] = args.chain_cpus
    env.pop("ROS_DOMAIN_ID", None)  # run.sh claims a private domain
    print(f"[bench] {' '.join(cmd[1:])} (PAM_EXECUTOR={executor}, PAM_RT_PRIORITY={rt}, "
          f"{args.stress} stress processes)", file=sys.stderr, flush=True)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    machine: dict[str, Any] = {"load_average_before": os.getloadavg()[0]}
    start = end = None
    assert proc.stderr is not None
    for line in proc.stderr:
        sys.stderr.write(line)
        if "running until" in line and start is None:
            start = cpu_busy_ticks()
        elif "stopping" in line and end is None and start is not None:
            end = cpu_busy_ticks()
    out = proc.stdout.read() if proc.stdout else ""
    proc.wait()
    machine["load_average_after"] = os.getloadavg()[0]
    if proc.returncode != 0:
        raise RuntimeError(f"scripts/run.sh exited with {proc.returncode}")
    report = json.loads(out)
    if start and end and end[1] > start[1]:
        ncpu = os.cpu_count() or 1
        machine["machine_busy_percent_of_one_core"] = 100.0 * ncpu * (end[0] - start[0]) / (
            end[1] - start[1])
    report["machine"] = machine
    return report


def simulate_rms(args: argparse.Namespace) -> float | None:
    """RMS error [m] of scripts/simulate at 125 Hz with the hardware models, same settings."""
    cmd = [str(SIMULATE), "--scenario", args.scenario, "--plant", args.plant, "--controller",
           args.controller, "--rate", "125", "--duration", str(args.duration), "--json"]
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        print(f"[bench] scripts/simulate failed: {result.stderr}", file=sys.stderr)
        return None
    return json.loads(result.stdout)["metrics"]["rms_error_m"]


def figures(report: dict[str, Any], sim_rms: float | None) -> dict[str, Any]:
    """The benchmark figures of one run (worst chain where there are several)."""
    chains = report["actuators"]
    period_p50 = max(c["timing"]["period"]["p50_ms"] for c in chains.values())
    period_p99 = max(c["timing"]["period"]["p99_ms"] for c in chains.values())
    gap = max(c["timing"]["period"]["largest_gap_ms"] for c in chains.values())
    lat50 = max(c["timing"]["latency"]["p50_ms"] for c in chains.values())
    lat99 = max(c["timing"]["latency"]["p99_ms"] for c in chains.values())
    rms = {name: c["metrics"]["rms_error_m"] for name, c in chains.items()}
    worst_rms = max((v for v in rms.values() if v is not None), default=None)
    lost = {t: m["lost"] for t, m in report["messages"].items() if m.get("lost") is not None}
    published = {t: m.get("published") for t, m in report["messages"].items()}
    recorded = {t: m["recorded"] for t, m in report["messages"].items()}
    run = report["run"]
    gaps_over = 0
    for chain in chains.values():
        gaps_over += chain["timing"].get("gaps_over_24ms", 0) or 0
    return {
        "period_p50_ms": period_p50, "period_p99_ms": period_p99, "largest_gap_ms": gap,
        "latency_p50_ms": lat50, "latency_p99_ms": lat99,
        "messages_lost": report["messages_lost"], "lost_by_topic": lost,
        "published_by_topic": published, "recorded_by_topic": recorded,
        "rms_error_m": rms, "simulate_rms_error_m": sim_rms,
        "rms_ratio": (worst_rms / sim_rms) if worst_rms is not None and sim_rms else None,
        "cpu_percent_of_one_core": run.get("cpu_percent_of_one_core"),
        "cpu_percent_by_node": run.get("cpu_percent_by_node"),
        "cpu_wall_s": run.get("cpu_wall_s"),
        "rate_hz": {name: c["timing"]["rate_hz"] for name, c in chains.items()},
        "commands_with_faults": {name: c["commands_with_faults"] for name, c in chains.items()},
        "peak_command_pa": max(c["metrics"]["peak_pressure_pa"] for c in chains.values()),
        "rt_priority": run.get("rt_priority"),
        "machine": report.get("machine"),
        "executor": run.get("executor"),
        "bag": report.get("bag"),
    }


def verdict(key: str, value: float | None) -> str:
    low, high = TARGETS[key]
    if value is None:
        return "n/a"
    ok = (low is None or value >= low) and (high is None or value <= high)
    if key == "cpu_percent_of_one_core":
        ok = value < high
    return "PASS" if ok else "MISS"


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def table(results: dict[str, dict[str, Any]]) -> str:
    names = list(results)
    rows = [
        ("control period p50 [ms]", "period_p50_ms", None),
        ("control period p99 [ms]", "period_p99_ms", "8 +- 2"),
        ("largest gap [ms]", "largest_gap_ms", "<= 24"),
        ("  net of the hypervisor", "largest_gap_net_ms", "<= 24"),
        ("latency p50 [ms]", "latency_p50_ms", "<= 1"),
        ("latency p99 [ms]", "latency_p99_ms", "<= 4"),
        ("messages lost", "messages_lost", "0"),
        ("RMS graph / simulate", "rms_ratio", "<= 1.5"),
        ("graph CPU [% of 1 core]", "cpu_percent_of_one_core", "< 100"),
        ("peak command [kPa]", "peak_command_kpa", None),
        ("commands with fault flags", "faulted_commands", None),
        ("SCHED_FIFO priority", "rt_priority", None),
    ]
    width = max(24, *(len(n) + 10 for n in names))
    head = f"{'':26s}{'target':>9s}" + "".join(f"{n:>{width}s}" for n in names)
    lines = [head]
    for label, key, target in rows:
        if key == "largest_gap_net_ms" and not any(key in results[n] for n in names):
            continue  # only with --sched-trace
        cells = ""
        for n in names:
            v = results[n].get(key)
            if key == "peak_command_kpa":
                v = results[n]["peak_command_pa"] / 1e3
            elif key == "faulted_commands":
                v = sum(results[n]["commands_with_faults"].values())
            mark = f" {verdict(key, v)}" if key in TARGETS else ""
            cells += f"{_fmt(v) + mark:>{width}s}"
        lines.append(f"{label:26s}{(target or ''):>9s}{cells}")
    lines.append(f"{'RMS graph [mm]':26s}{'':9s}" + "".join(
        f"{_fmt(max(v for v in results[n]['rms_error_m'].values()) * 1e3):>{width}s}"
        for n in names))
    lines.append(f"{'RMS simulate [mm]':26s}{'':9s}" + "".join(
        f"{_fmt((results[n]['simulate_rms_error_m'] or math.nan) * 1e3):>{width}s}"
        for n in names))
    lines.append(f"{'machine busy [% of 1 core]':26s}{'':9s}" + "".join(
        f"{_fmt(results[n]['machine'].get('machine_busy_percent_of_one_core')):>{width}s}"
        for n in names))
    lines.append(f"{'load average before/after':26s}{'':9s}" + "".join(
        f"{results[n]['machine']['load_average_before']:.1f}/"
        f"{results[n]['machine']['load_average_after']:.1f}".rjust(width) for n in names))
    for n in names:
        sp = results[n].get("stall_probe")
        if sp is None:
            continue
        alone = sum(1 for g in sp["graph_gaps"] if not g["probe_stall_ms"])
        lines.append(f"stall probe ({n}, {sp['policy']}): {sp['stalls']} stalls > "
                     f"{STALL_PROBE_THRESHOLD_MS:g} ms, "
                     f"largest delay {_fmt(sp['largest_delay_ms'])} ms; graph gaps > 24 ms "
                     f"without a machine stall: {alone}")
        for g in sp["graph_gaps"]:
            frac = g["accounted_fraction"]
            lines.append(f"  graph gap {_fmt(g['gap_ms'])} ms ({g['actuator']}): probe held "
                         f"{_fmt(g['probe_stall_ms'])} ms, CPU time accounted "
                         f"{'-' if frac is None else f'{100 * frac:.0f} %'}")
    for n in names:
        for g in (results[n].get("sched_trace") or {}).get("gaps", []):
            lines.append(f"  sched trace, gap {_fmt(g['window_ms'])} ms ({g['actuator']}): "
                         f"{g['summary']}")
    lines.append("CPU by node [% of one core]:")
    nodes = list(next(iter(results.values()))["cpu_percent_by_node"] or {})
    for node in nodes:
        lines.append(f"  {node:24s}{'':9s}" + "".join(
            f"{_fmt((results[n]['cpu_percent_by_node'] or {}).get(node)):>{width}s}"
            for n in names))
    lines.append("messages (published / recorded / lost) by topic:")
    for topic in sorted(next(iter(results.values()))["recorded_by_topic"]):
        lines.append(f"  {topic:33s}" + "".join(
            (f"{_fmt(results[n]['published_by_topic'].get(topic))}/"
             f"{_fmt(results[n]['recorded_by_topic'].get(topic))}/"
             f"{_fmt(results[n]['lost_by_topic'].get(topic))}").rjust(width) for n in names))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_graph", description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="scenario time [s] (default 60)")
    p.add_argument("--scenario", default="sine")
    p.add_argument("--controller", default="smcbndo")
    p.add_argument("--plant", default="C1")
    p.add_argument("--actuators", default="thumb")
    p.add_argument("--executor", choices=("events", "single", "both"), default="events",
                   help="PAM_EXECUTOR of the nodes; both: one run each, back to back")
    p.add_argument("--seed", type=int, default=1, help="sensor noise seeds (default 1)")
    p.add_argument("--nice", type=int, metavar="N",
                   help="run the nodes at nice N (PAM_NODE_NICE; < 0 needs CAP_SYS_NICE)")
    p.add_argument("--rt", choices=("auto", "off", "both"), default="auto",
                   help="PAM_RT_PRIORITY of run.sh (real-time chain); both: one run each")
    p.add_argument("--stress", type=int, default=0, metavar="N",
                   help="N busy-loop processes during the runs (load test; default 0)")
    p.add_argument("--stall-probe", action="store_true",
                   help="run scripts/stall_probe.py beside each run and match the graph's gaps "
                        "with the machine's stalls")
    p.add_argument("--sched-trace", action="store_true",
                   help="record the kernel's scheduler events (ftrace, root) and explain each gap")
    p.add_argument("--chain-cpus", metavar="LIST",
                   help="run the chain nodes on these CPUs only (PAM_CHAIN_CPUS of run.sh)")
    p.add_argument("--json", action="store_true", help="print the JSON document instead")
    p.add_argument("--out", metavar="FILE", help="also write the JSON document here")
    args = p.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration >= 2.0):
        p.error("--duration: must be >= 2 s")
    if args.stress < 0:
        p.error("--stress: must be >= 0")
    executors = ["single", "events"] if args.executor == "both" else [args.executor]
    rts = ["off", "auto"] if args.rt == "both" else [args.rt]
    configs = [(e, r, e if len(rts) == 1 else f"{e}_rt_{r}") for e in executors for r in rts]
    if args.sched_trace:
        try:
            sched_trace.check_available()
        except sched_trace.TraceError as exc:
            p.error(f"--sched-trace: {exc}")
    sim = simulate_rms(args)
    results: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
        workdir = Path(os.environ.get("PAM_BENCH_DIR") or tmp)
        for executor, rt, name in configs:
            stress = start_stress(args.stress)
            probe_out = workdir / f"stall_probe_{name}.json"
            probe = start_stall_probe(probe_out) if args.stall_probe else None
            recorder = sched_trace.Recorder() if args.sched_trace else None
            trace_out = workdir / f"sched_trace_{name}.txt"
            try:
                if recorder is not None:
                    recorder.start()
                report = run_graph(args, executor, workdir, rt, name)
            except (RuntimeError, ValueError) as exc:
                print(f"[bench] run failed: {exc}", file=sys.stderr)
                return 1
            finally:
                if recorder is not None:
                    recorder.stop(trace_out)
                stop_stress(stress)
                found = stop_stall_probe(probe, probe_out) if probe is not None else None
            results[name] = figures(report, sim)
            if recorder is not None and trace_out.exists():
                gaps = explain_gaps_from_trace(report, trace_out)
                results[name]["sched_trace"] = {"file": str(trace_out), "gaps": gaps}
                # Net of the hypervisor: each gap > 24 ms counts with what the guest accounts
                # for; without such gaps the largest gap counts as it is.
                results[name]["largest_gap_net_ms"] = (
                    max(g["hypervisor"]["net_ms"] for g in gaps) if gaps
                    else results[name]["largest_gap_ms"])
            if found is not None:
                results[name]["stall_probe"] = {
                    "policy": found["policy"], "stalls": len(found["stalls"]),
                    "largest_delay_ms": found["largest_delay_ms"],
                    "graph_gaps": explain_gaps(report, found)}
            time.sleep(2.0)  # let the machine settle between runs
    doc = {"command": " ".join(["scripts/bench_graph.py", *(argv or sys.argv[1:])]),
           "settings": {k: getattr(args, k) for k in ("duration", "scenario", "controller",
                                                      "plant", "actuators", "seed", "nice",
                                                      "rt", "stress", "chain_cpus")},
           "targets": {k: list(v) for k, v in TARGETS.items()}, "results": results}
    if set(results) == {"single", "events"}:
        a, b = results["single"], results["events"]
        doc["ratios_events_over_single"] = {
            k: (b[k] / a[k]) if a[k] and b[k] is not None else None
            for k in ("period_p99_ms", "largest_gap_ms", "latency_p50_ms", "latency_p99_ms",
                      "cpu_percent_of_one_core")}
    text = json.dumps(doc, indent=1)
    if args.out:
        Path(args.out).write_text(text + "\n", encoding="utf-8")
    if args.json:
        print(text)
    else:
        print(table(results))
        if "ratios_events_over_single" in doc:
            print("events / single: " + ", ".join(
                f"{k} {_fmt(v)}" for k, v in doc["ratios_events_over_single"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
