"""Tracking metrics and a plot of a recorded run (a bag written by ``scripts/run.sh``).

    python -m pam_controller.tools.run_report BAG [--json] [--plot PNG] [--duration S]
                                              [--run-info run.json] [--write report.json]

For every actuator chain in the bag (a namespace with ``controller_state`` and ``sim/plant_state``):

* **time origin**: the scenario starts at the stamp of the first ``reference`` sample that leaves
  rest (x_d, x_d' or x_d'' non-zero); ``t`` below is the time since then [s]. That is when the
  controller can first see the scenario, within one 8 ms reference period of the reference node's
  own scenario time 0. The step amplitude is the reference's value after the step.
* **alignment**: the true position is ``sim/plant_state`` (simulation ground truth, at its stamps);
  the desired position at those stamps is the latest reference sample before each, extrapolated
  ``x_d + x_d' h + x_d'' h^2 / 2`` over the age ``h`` (< 8 ms; exact for the step, under 10 nm for
  eq. 45's sine). So e = x - x_d is the error against the scenario's trajectory, as in
  ``scripts/simulate``, not against the sample the controller happened to use.
* **metrics**: :func:`pam_controller.sim.metrics.compute_metrics` (the keys of
  ``scripts/simulate --json``) on the samples with 0 <= t <= duration (``--duration``, else the
  recorded span), commands from ``controller_state`` (``pressure_pa`` at its stamps).
* **timing**: control period from the ``controller_state`` stamps (p50/p99, largest gap, number of
  gaps > 24 ms) and latency = ``controller_state.header.stamp - measurement_stamp`` (p50/p99).
* **messages**: per topic the count in the bag; with the files of
  :mod:`pam_graph.publish_counts` (``--published DIR``, default: ``logs/published`` next to the
  bag), also what was published and how many of those were lost (published after the recorder
  received the topic's first message, by header stamp, but not in the bag).

The plot (``--plot PNG``, matplotlib Agg) has one column per actuator: reference and position
(true and measured), the error, pressure command and muscle pressure, and d_hat against the true
disturbance. ``--run-info`` merges scripts/run.sh's ``run.json`` (settings, exit codes, CPU) into
the JSON; ``--write`` also writes the JSON document to a file. Exit codes: 0, 1 unreadable bag or
missing topic, 2 bad usage.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pam_controller.sim import metrics
from pam_model.bag_io import BagError, TopicNotFoundError, bag_summary, read_topics

EXIT_OK, EXIT_BAG, EXIT_USAGE = 0, 1, 2

#: Tolerance when matching a published header stamp with a recorded one [ns] (the bag reader
#: gives stamps as float seconds since the epoch: ~0.24 us resolution).
STAMP_MATCH_TOLERANCE_NS = 2_000

#: A control period longer than this [s] is a gap: three periods, the controller's stale limit.
GAP_LIMIT_S = 0.024

_PLANT_FIELDS = ["header.stamp", "position_m", "velocity_mps", "pressure_pa", "disturbance_n"]
_REFERENCE_FIELDS = ["header.stamp", "position_m", "velocity_mps", "acceleration_mps2"]
_STATE_FIELDS = ["header.stamp", "measurement_stamp", "controller", "pressure_pa",
                 "disturbance_estimate_n", "fault_flags"]


@dataclasses.dataclass
class Chain:
    """One actuator's recorded signals (times in s since the epoch, SI values)."""

    namespace: str
    plant: dict[str, np.ndarray]
    reference: dict[str, np.ndarray]
    state: dict[str, np.ndarray]
    position: dict[str, np.ndarray] | None = None
    estimate: dict[str, np.ndarray] | None = None
    scenario: str | None = None
    t_start_s: float = math.nan
    step_amplitude_m: float | None = None

    @property
    def name(self) -> str:
        return self.namespace.strip("/") or "/"


# ---------------------------------------------------------------------------------------------
# Reading


def chain_namespaces(topics: Sequence[str]) -> list[str]:
    """Namespaces with a chain (``<ns>/controller_state`` and ``<ns>/sim/plant_state``)."""
    names = set(topics)
    out = []
    for topic in sorted(names):
        if topic.endswith("/controller_state"):
            ns = topic[: -len("/controller_state")]
            if f"{ns}/sim/plant_state" in names:
                out.append(ns)
    return out


def scenario_from_diagnostics(diagnostics: dict[str, np.ndarray] | None,
                              namespace: str) -> str | None:
    """The ``scenario`` value that ``<namespace>/reference`` reports on /diagnostics, if any."""
    if diagnostics is None:
        return None
    for statuses in diagnostics.get("status", []):
        for status in statuses:
            if status.name == f"{namespace}/reference":
                for kv in status.values:
                    if kv.key == "scenario":
                        return str(kv.value)
    return None


def read_chains(bag: Path | str) -> list[Chain]:
    """Every chain of the bag (module docstring); BagError if a required topic is missing."""
    summary = bag_summary(bag)
    topics = [t.name for t in summary.topics if t.count > 0]
    namespaces = chain_namespaces(topics)
    if not namespaces:
        raise TopicNotFoundError(f"bag {bag}: no actuator chain (no <ns>/controller_state with "
                                 f"<ns>/sim/plant_state); topics: {', '.join(topics) or '(none)'}")
    wanted: dict[str, list[str]] = {}
    for ns in namespaces:
        wanted[f"{ns}/sim/plant_state"] = _PLANT_FIELDS
        wanted[f"{ns}/reference"] = _REFERENCE_FIELDS
        wanted[f"{ns}/controller_state"] = _STATE_FIELDS
        for topic, fields in ((f"{ns}/position", ["header.stamp", "position_m"]),
                              (f"{ns}/disturbance_estimate",
                               ["header.stamp", "measurement_stamp", "disturbance_n"])):
            if topic in topics:
                wanted[topic] = fields
    if "/diagnostics" in topics:
        wanted["/diagnostics"] = ["status"]
    missing = [t for t in wanted if t not in topics]
    if missing:
        raise TopicNotFoundError(f"bag {bag}: no messages on {', '.join(missing)}")
    data = read_topics(bag, list(wanted), wanted)
    chains = []
    for ns in namespaces:
        chain = Chain(ns, data[f"{ns}/sim/plant_state"], data[f"{ns}/reference"],
                      data[f"{ns}/controller_state"], data.get(f"{ns}/position"),
                      data.get(f"{ns}/disturbance_estimate"))
        chain.scenario = scenario_from_diagnostics(data.get("/diagnostics"), ns)
        locate_start(chain)
        chains.append(chain)
    return chains


def locate_start(chain: Chain) -> None:
    """Set the chain's scenario start and step amplitude from its reference (module docstring)."""
    ref = chain.reference
    moving = ((ref["position_m"] != 0.0) | (ref["velocity_mps"] != 0.0)
              | (ref["acceleration_mps2"] != 0.0))
    if not moving.any():
        raise BagError(f"{chain.namespace}/reference never leaves rest: the scenario did not start "
                       "in this bag")
    k = int(np.argmax(moving))
    if k == 0:
        raise BagError(f"{chain.namespace}/reference: the bag's first sample is already moving, so "
                       "it lacks the scenario's start (the recorder subscribed late)")
    chain.t_start_s = float(ref["header.stamp"][k])
    if chain.scenario == "step":
        chain.step_amplitude_m = float(ref["position_m"][-1])


def desired_at(reference: dict[str, np.ndarray], t_s: np.ndarray) -> np.ndarray:
    """x_d at the times ``t_s`` [s since the epoch]: the latest sample before each, extrapolated
    to second order over its age; NaN before the first sample."""
    stamps = reference["header.stamp"]
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    k = np.searchsorted(stamps, t_s, side="right") - 1
    valid = k >= 0
    k = np.clip(k, 0, None)
    h = t_s - stamps[k]
    x = (reference["position_m"][order][k] + reference["velocity_mps"][order][k] * h
         + 0.5 * reference["acceleration_mps2"][order][k] * h * h)
    return np.where(valid, x, np.nan)


# ---------------------------------------------------------------------------------------------
# Metrics


def chain_metrics(chain: Chain, duration_s: float | None = None) -> dict[str, Any]:
    """Metrics (``metrics.METRIC_KEYS``), timing and sample counts of one chain."""
    t_plant = chain.plant["header.stamp"] - chain.t_start_s
    order = np.argsort(t_plant, kind="stable")
    t_plant = t_plant[order]
    span = float(t_plant[-1]) if t_plant.size else 0.0
    duration = span if duration_s is None else min(float(duration_s), span)
    if duration < 2.0:
        raise BagError(f"{chain.namespace}: only {max(duration, 0.0):.2f} s of the scenario were "
                       "recorded; the metrics need 2 s (t >= 1 s and the last 2 s)")
    keep = (t_plant >= 0.0) & (t_plant <= duration + 1e-9)
    t = t_plant[keep]
    x = chain.plant["position_m"][order][keep]
    xd = desired_at(chain.reference, t + chain.t_start_s)
    t_cmd = chain.state["header.stamp"] - chain.t_start_s
    cmd_keep = (t_cmd >= 0.0) & (t_cmd <= duration + 1e-9)
    result = metrics.compute_metrics(
        t, x, xd, t_cmd[cmd_keep], chain.state["pressure_pa"][cmd_keep], duration_s=duration,
        step_amplitude_m=chain.step_amplitude_m, t_step_s=0.0 if chain.step_amplitude_m else None)
    controllers = sorted(set(chain.state["controller"].tolist()))
    faults = chain.state["fault_flags"][cmd_keep]
    return {
        "namespace": chain.namespace,
        "scenario": chain.scenario,
        "controller": controllers[0] if len(controllers) == 1 else controllers,
        "duration_s": duration,
        "scenario_start_s": chain.t_start_s,
        "step_amplitude_m": chain.step_amplitude_m,
        "samples": int(t.size),
        "commands": int(cmd_keep.sum()),
        "commands_with_faults": int(np.count_nonzero(faults & ~np.uint32(32))),
        "diverged": bool(result.diverged[0]),
        "metrics": result.plant(0),
        "timing": timing(chain, duration),
    }


def _quantiles_ms(values_s: np.ndarray) -> dict[str, float | None]:
    if values_s.size == 0:
        return {"p50_ms": None, "p99_ms": None, "max_ms": None}
    p50, p99 = np.percentile(values_s, [50.0, 99.0])
    return {"p50_ms": 1e3 * float(p50), "p99_ms": 1e3 * float(p99),
            "max_ms": 1e3 * float(np.max(values_s))}


def timing(chain: Chain, duration_s: float) -> dict[str, Any]:
    """Control period and latency over the scenario (0 <= t <= duration), from controller_state."""
    stamps = chain.state["header.stamp"]
    t = stamps - chain.t_start_s
    keep = (t >= 0.0) & (t <= duration_s + 1e-9)
    s = np.sort(stamps[keep])
    period = np.diff(s)
    latency = (stamps - chain.state["measurement_stamp"])[keep]
    out = {"period": _quantiles_ms(period), "latency": _quantiles_ms(latency)}
    out["period"]["largest_gap_ms"] = out["period"].pop("max_ms")
    out["gaps_over_24ms"] = int(np.count_nonzero(period > GAP_LIMIT_S))
    # When (ROS clock [s]): to compare with what else stalled then (scripts/stall_probe.py).
    out["gaps_over_24ms_at_s"] = [[float(s[i]), float(s[i + 1])]
                                  for i in np.flatnonzero(period > GAP_LIMIT_S)[:50]]
    out["rate_hz"] = float(period.size / (s[-1] - s[0])) if s.size > 1 and s[-1] > s[0] else None
    return out


# ---------------------------------------------------------------------------------------------
# Messages lost


def published_counts(directory: Path) -> dict[str, list[dict[str, Any]]]:
    """Topic -> one entry per publishing node: {"node", "count", "stamps_ns" (sorted array)}, from
    the nodes' :mod:`pam_graph.publish_counts` files."""
    out: dict[str, list[dict[str, Any]]] = {}
    for path in sorted(Path(directory).glob("*.json")):
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        for topic, entry in data.get("topics", {}).items():
            out.setdefault(topic, []).append({
                "node": data.get("node", path.stem), "count": int(entry.get("count", 0)),
                "stamps_ns": np.sort(np.asarray(entry.get("stamps_ns", []), dtype=np.int64))})
    return out


def match_stamps(published_ns: np.ndarray, recorded_ns: np.ndarray,
                 tolerance_ns: int = STAMP_MATCH_TOLERANCE_NS,
                 recorded_until_ns: int | None = None) -> tuple[int, int, np.ndarray]:
    """One publisher's messages against a topic's recorded ones, by header stamp.

    Returns (before, lost, matched): how many it published before the first of its messages that
    the bag has (the recorder was not subscribed yet: not a loss), how many of the rest the bag
    lacks (no recorded stamp within ``tolerance_ns``), and the bool mask of its messages found
    (over the stamps sorted). Messages stamped after ``recorded_until_ns`` (the bag's last message:
    the recorder had stopped; it stops last, so this is only its own final /diagnostics) are not
    counted as lost.
    """
    p = np.sort(np.asarray(published_ns, dtype=np.int64))
    r = np.sort(np.asarray(recorded_ns, dtype=np.int64))
    if r.size == 0 or p.size == 0:
        return int(p.size), 0, np.zeros(p.size, dtype=bool)
    k = np.clip(np.searchsorted(r, p), 1, r.size - 1) if r.size > 1 else np.zeros(p.size, int)
    nearest = np.minimum(np.abs(p - r[k]), np.abs(p - r[np.maximum(k - 1, 0)]))
    matched = nearest <= tolerance_ns
    if not matched.any():
        return int(p.size), 0, matched
    first = int(np.argmax(matched))
    missing = ~matched[first:]
    if recorded_until_ns is not None:
        missing &= p[first:] <= recorded_until_ns + tolerance_ns
    return first, int(np.count_nonzero(missing)), matched


def message_counts(bag: Path | str, published_dir: Path | None) -> dict[str, dict[str, Any]]:
    """Per topic: recorded count, and with ``published_dir`` the published count, how many were
    published before the recorder received that publisher's first message, and how many were
    lost (published later, not in the bag); per publisher, so that a node that joins late (its
    first messages go out before discovery has matched it with the recorder) is not a loss."""
    summary = bag_summary(bag)
    out: dict[str, dict[str, Any]] = {t.name: {"type": t.msgtype, "recorded": t.count,
                                               "rate_hz": None if math.isnan(t.rate_hz)
                                               else t.rate_hz}
                                      for t in summary.topics}
    if published_dir is None or not Path(published_dir).is_dir():
        return out
    published = published_counts(Path(published_dir))
    stamped = [t for t in out if t in published and any(p["stamps_ns"].size for p in published[t])]
    recorded = read_topics(bag, stamped, ["header.stamp"]) if stamped else {}
    # The recorder stops last: what is stamped after the bag's last message came after it stopped.
    ends = [float(np.max(r["header.stamp"])) for r in recorded.values() if r["header.stamp"].size]
    until_ns = round(max(ends) * 1e9) if ends else None
    for topic, entry in out.items():
        pubs = published.get(topic)
        if not pubs:
            continue
        entry["published"] = sum(p["count"] for p in pubs)
        if topic in recorded:
            rec_ns = np.round(recorded[topic]["header.stamp"] * 1e9).astype(np.int64)
            before = lost = 0
            for pub in pubs:
                b, n_lost, _ = match_stamps(pub["stamps_ns"], rec_ns,
                                            recorded_until_ns=until_ns)
                before += b
                lost += n_lost
            entry.update({"published_before_recording": before, "lost": lost})
        else:
            entry["lost"] = max(entry["published"] - entry["recorded"], 0)
    return out


# ---------------------------------------------------------------------------------------------
# Plot


def plot(chains: Sequence[Chain], path: Path | str, duration_s: float | None = None) -> None:
    """The run's plot (module docstring) as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(chains)
    fig, axes = plt.subplots(4, n, figsize=(7.5 * n, 10), sharex="col", squeeze=False)
    for col, chain in enumerate(chains):
        t0 = chain.t_start_s
        t_end = duration_s if duration_s is not None else np.inf

        def window(stamps: np.ndarray, t0: float = t0, t_end: float = t_end) -> np.ndarray:
            t = stamps - t0
            return (t >= -0.5) & (t <= t_end)

        tp = chain.plant["header.stamp"]
        wp = window(tp)
        t = tp[wp] - t0
        xd = desired_at(chain.reference, tp[wp])
        ax = axes[0, col]
        ax.plot(t, 1e3 * xd, "k--", lw=1.0, label="reference $x_d$")
        ax.plot(t, 1e3 * chain.plant["position_m"][wp], lw=1.2, label="true position $x$")
        if chain.position is not None:
            wm = window(chain.position["header.stamp"])
            ax.plot(chain.position["header.stamp"][wm] - t0,
                    1e3 * chain.position["position_m"][wm], ".", ms=1.5, alpha=0.5,
                    label="measured (LVDT)")
        ax.set_ylabel("position [mm]")
        ax.set_title(f"{chain.namespace}: {chain.scenario or '?'}, "
                     f"{', '.join(sorted(set(chain.state['controller'].tolist())))}")
        ax.legend(loc="best", fontsize=8)
        ax = axes[1, col]
        ax.plot(t, 1e3 * (chain.plant["position_m"][wp] - xd), lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("error $x - x_d$ [mm]")
        ax = axes[2, col]
        ws = window(chain.state["header.stamp"])
        ax.step(chain.state["header.stamp"][ws] - t0, 1e-3 * chain.state["pressure_pa"][ws],
                where="post", lw=1.0, label="command")
        ax.plot(t, 1e-3 * chain.plant["pressure_pa"][wp], lw=1.2, label="muscle pressure")
        ax.set_ylabel("pressure [kPa]")
        ax.legend(loc="best", fontsize=8)
        ax = axes[3, col]
        ax.plot(t, chain.plant["disturbance_n"][wp], lw=1.0, label="true disturbance $d$")
        if chain.estimate is not None:
            we = window(chain.estimate["header.stamp"])
            ax.plot(chain.estimate["header.stamp"][we] - t0, chain.estimate["disturbance_n"][we],
                    lw=1.0, label=r"estimate $\hat d$")
        ax.set_ylabel("disturbance [N]")
        ax.set_xlabel("scenario time [s]")
        ax.legend(loc="best", fontsize=8)
        for row in axes[:, col]:
            row.grid(True, alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Command line


def report(bag: Path | str, duration_s: float | None = None, published_dir: Path | None = None,
           plot_path: Path | None = None) -> dict[str, Any]:
    """The JSON document of a bag (without run info)."""
    chains = read_chains(bag)
    out: dict[str, Any] = {"bag": str(bag), "plot": str(plot_path) if plot_path else None,
                           "metric_keys": list(metrics.METRIC_KEYS), "actuators": {}}
    for chain in chains:
        out["actuators"][chain.name] = chain_metrics(chain, duration_s)
    messages = message_counts(bag, published_dir)
    out["messages"] = messages
    lost = [m.get("lost") for m in messages.values() if m.get("lost") is not None]
    out["messages_lost"] = int(sum(lost)) if lost else None
    if plot_path is not None:
        plot(chains, plot_path, duration_s)
    return out


def _fmt(value: float | None, scale: float = 1.0) -> str:
    return "-" if value is None else f"{value * scale:.4g}"


_UNITS = {"_m": ("mm", 1e3), "_pa": ("kPa", 1e-3), "_s": ("s", 1.0), "_pct": ("%", 1.0)}


def format_text(out: dict[str, Any]) -> str:
    """The summary printed without ``--json``."""
    lines = []
    for name, chain in out["actuators"].items():
        t = chain["timing"]
        lines.append(f"{chain['namespace']}: {chain['scenario'] or '?'} with "
                     f"{chain['controller']}, {chain['duration_s']:.1f} s, "
                     f"{chain['samples']} plant samples, {chain['commands']} commands"
                     f"{' (DIVERGED)' if chain['diverged'] else ''}")
        for key in metrics.METRIC_KEYS:
            unit, scale = next(v for suffix, v in _UNITS.items() if key.endswith(suffix))
            lines.append(f"  {key:24s} {_fmt(chain['metrics'][key], scale):>10s} {unit}")
        lines.append(f"  control period p50/p99/largest gap {_fmt(t['period']['p50_ms'])}/"
                     f"{_fmt(t['period']['p99_ms'])}/{_fmt(t['period']['largest_gap_ms'])} ms, "
                     f"latency p50/p99 {_fmt(t['latency']['p50_ms'])}/"
                     f"{_fmt(t['latency']['p99_ms'])} ms")
        del name
    lost = out.get("messages_lost")
    if lost is not None:
        worst = {t: m["lost"] for t, m in out["messages"].items() if m.get("lost")}
        lines.append(f"messages lost: {lost}" + (f" ({worst})" if worst else ""))
    run = out.get("run")
    if run and run.get("cpu_percent_of_one_core") is not None:
        lines.append(f"CPU of the graph: {run['cpu_percent_of_one_core']:.0f} % of one core "
                     f"over {run['cpu_wall_s']:.1f} s")
    return "\n".join(lines)


def merge_run_info(out: dict[str, Any], run_info: dict[str, Any]) -> None:
    """Add scripts/run.sh's run.json under ``run``, with the graph's CPU as % of one core."""
    run = dict(run_info)
    ticks = [n.get("cpu_ticks") for n in run.get("nodes", [])]
    wall = run.get("cpu_wall_s")
    hz = run.get("clock_ticks_per_s") or 100
    if wall and ticks and all(isinstance(t, int) for t in ticks):
        run["cpu_percent_of_one_core"] = 100.0 * sum(ticks) / hz / wall
        run["cpu_percent_by_node"] = {n["name"]: 100.0 * n["cpu_ticks"] / hz / wall
                                      for n in run["nodes"]}
    else:
        run["cpu_percent_of_one_core"] = None
    out["run"] = run


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="run_report", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="the bag directory")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--plot", metavar="PNG", help="write the plot here")
    p.add_argument("--duration", type=float, metavar="S",
                   help="scenario time the metrics cover [s] (default: all recorded)")
    p.add_argument("--published", metavar="DIR",
                   help="pam_graph.publish_counts files (default: logs/published beside the bag)")
    p.add_argument("--run-info", metavar="JSON", help="scripts/run.sh's run.json to merge in")
    p.add_argument("--write", metavar="JSON", help="also write the JSON document here")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration >= 2.0):
        print(f"run_report: error: --duration: must be >= 2 s, got {args.duration}",
              file=sys.stderr)
        return EXIT_USAGE
    bag = Path(args.bag)
    published = Path(args.published) if args.published else bag.parent / "logs" / "published"
    try:
        out = report(bag, args.duration, published, Path(args.plot) if args.plot else None)
    except BagError as exc:
        print(f"run_report: error: {exc}", file=sys.stderr)
        return EXIT_BAG
    if args.run_info:
        try:
            merge_run_info(out, json.loads(Path(args.run_info).read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            print(f"run_report: warning: cannot read --run-info {args.run_info}: {exc}",
                  file=sys.stderr)
    text = json.dumps(out, indent=1)
    if args.write:
        Path(args.write).write_text(text + "\n", encoding="utf-8")
    print(text if args.json else format_text(out))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
