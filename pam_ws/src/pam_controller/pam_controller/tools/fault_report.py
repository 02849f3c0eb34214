"""Reactions to injected faults, measured from a bag relative to the fault plan's markers.

    python -m pam_controller.tools.fault_report BAG [--namespace /thumb] [--json]

For every ``fault:*`` marker (pam_msgs/ExperimentMarker on ``experiment/marker``, written by
:mod:`pam_controller.tools.fault_plan`) it prints what the graph did in the window from that
marker to the next one (or to the end of the bag): the largest pressure command and muscle
pressure [Pa], the tracking error of the true position [m], the first 0 Pa command after the
marker [s], the fall of the muscle pressure [s], and the fault flags the controller reported.
``tests/test_fault_injection.py`` asserts its bounds on the same functions; docs/SAFETY.md quotes
the figures. Pure numpy on :func:`pam_model.bag_io.read_topics` (no rclpy).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pam_model.bag_io import BagError, read_topics

#: ControllerState.fault_flags bits (pam_msgs/msg/ControllerState.msg), names for the report.
FLAG_NAMES = {1: "position_stale", 2: "pressure_stale", 4: "estop", 8: "bad_input",
              16: "soft_limit", 32: "saturated", 64: "not_armed"}
#: Flags with which the controller commands 0 Pa instead of its law (stale inputs, e-stop, not
#: armed).
VENTING_FLAGS = 1 | 2 | 4 | 64


@dataclass
class ChainData:
    """One chain's recorded signals: times [s since the epoch] (header stamps) and values (SI)."""

    namespace: str
    marker_s: np.ndarray
    marker_id: list[str]
    command_s: np.ndarray
    command_pa: np.ndarray
    state_s: np.ndarray
    flags: np.ndarray
    muscle_s: np.ndarray
    muscle_pa: np.ndarray
    true_s: np.ndarray
    true_x_m: np.ndarray
    true_p_pa: np.ndarray
    xd_m: np.ndarray  # the reference at the true-state stamps (NaN before the first)
    position_s: np.ndarray
    position_m: np.ndarray
    pressure_s: np.ndarray
    pressure_pa: np.ndarray

    @property
    def end_s(self) -> float:
        return float(self.true_s[-1])

    def marker(self, segment_id: str, nth: int = 0) -> float:
        """Stamp [s] of the ``nth`` marker ``segment_id``; KeyError listing the markers."""
        hits = [t for t, m in zip(self.marker_s, self.marker_id, strict=True) if m == segment_id]
        if len(hits) <= nth:
            raise KeyError(f"{self.namespace}: no marker {segment_id!r} (#{nth}); the bag has: "
                           f"{', '.join(self.marker_id) or 'none'}")
        return float(hits[nth])

    def next_marker_after(self, t_s: float) -> float:
        """Stamp [s] of the first marker after ``t_s``, or the end of the bag."""
        later = self.marker_s[self.marker_s > t_s]
        return float(later.min()) if later.size else self.end_s


def read_chain(bag: Path | str, namespace: str = "/thumb") -> ChainData:
    """The signals of ``namespace`` in ``bag`` (BagError if one is missing)."""
    from pam_controller.tools.run_report import desired_at

    ns = namespace.rstrip("/")
    t = {name: f"{ns}/{name}" for name in ("experiment/marker", "pressure_command",
                                           "controller_state", "sim/muscle_pressure",
                                           "sim/plant_state", "reference", "position",
                                           "pressure")}
    d = read_topics(bag, list(t.values()), {
        t["experiment/marker"]: ["header.stamp", "segment_id"],
        t["pressure_command"]: ["header.stamp", "pressure_pa"],
        t["controller_state"]: ["header.stamp", "fault_flags"],
        t["sim/muscle_pressure"]: ["header.stamp", "fluid_pressure"],
        t["sim/plant_state"]: ["header.stamp", "position_m", "pressure_pa"],
        t["reference"]: ["header.stamp", "position_m", "velocity_mps", "acceleration_mps2"],
        t["position"]: ["header.stamp", "position_m"],
        t["pressure"]: ["header.stamp", "fluid_pressure"]})

    def sorted_by_stamp(topic: str, *fields: str) -> list[np.ndarray]:
        stamps = d[topic]["header.stamp"]
        order = np.argsort(stamps, kind="stable")
        return [stamps[order]] + [np.asarray(d[topic][f])[order] for f in fields]

    marker_s, marker_id = sorted_by_stamp(t["experiment/marker"], "segment_id")
    command_s, command_pa = sorted_by_stamp(t["pressure_command"], "pressure_pa")
    state_s, flags = sorted_by_stamp(t["controller_state"], "fault_flags")
    muscle_s, muscle_pa = sorted_by_stamp(t["sim/muscle_pressure"], "fluid_pressure")
    true_s, true_x, true_p = sorted_by_stamp(t["sim/plant_state"], "position_m", "pressure_pa")
    position_s, position_m = sorted_by_stamp(t["position"], "position_m")
    pressure_s, pressure_pa = sorted_by_stamp(t["pressure"], "fluid_pressure")
    return ChainData(ns, marker_s, [str(m) for m in marker_id], command_s, command_pa, state_s,
                     flags.astype(np.int64), muscle_s, muscle_pa, true_s, true_x, true_p,
                     desired_at(d[t["reference"]], true_s), position_s, position_m,
                     pressure_s, pressure_pa)


def window(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Mask of the samples with ``a <= t < b``."""
    return (t >= a) & (t < b)


def first_vent_delay(c: ChainData, t0: float) -> float:
    """Time [s] from ``t0`` to the first 0 Pa command stamped at or after it (inf if none)."""
    after = (c.command_s >= t0) & (c.command_pa == 0.0)
    return float(c.command_s[after][0] - t0) if after.any() else float("inf")


def max_command(c: ChainData, a: float, b: float) -> float:
    """Largest pressure command [Pa] stamped in [a, b) (-inf if none)."""
    m = window(c.command_s, a, b)
    return float(c.command_pa[m].max()) if m.any() else float("-inf")


def flags_in(c: ChainData, a: float, b: float) -> int:
    """OR of the controller's fault flags in [a, b)."""
    m = window(c.state_s, a, b)
    return int(np.bitwise_or.reduce(c.flags[m])) if m.any() else 0


def flag_names(flags: int) -> str:
    return ",".join(n for bit, n in FLAG_NAMES.items() if flags & bit) or "none"


def muscle_at(c: ChainData, t_s: float) -> float:
    """Muscle pressure [Pa] of the latest EPV sample at or before ``t_s``."""
    i = np.searchsorted(c.muscle_s, t_s, side="right") - 1
    return float(c.muscle_pa[max(i, 0)])


def fall_delay(c: ChainData, t0: float, fraction: float = 0.5) -> float:
    """Time [s] from ``t0`` until the muscle pressure is below ``fraction`` of its value at
    ``t0`` (inf if never)."""
    p0 = muscle_at(c, t0)
    after = (c.muscle_s > t0) & (c.muscle_pa < fraction * p0)
    return float(c.muscle_s[after][0] - t0) if after.any() else float("inf")


def valve_fall_time(p0_pa: float, fraction: float, time_constant_s: float,
                    slew_rate_pa_per_s: float, dt_s: float = 1e-4) -> float:
    """Time [s] the EPV model (:class:`pam_model.hardware.ProportionalValve`, lag and slew limit)
    takes to vent from ``p0_pa`` to ``fraction`` of it under a 0 Pa command: the valve's own
    speed, the part of a vent bound that no software can shorten."""
    from pam_model.hardware import ProportionalValve, ValveParams

    valve = ProportionalValve(1, ValveParams(time_constant_s=time_constant_s,
                                             slew_rate_pa_per_s=slew_rate_pa_per_s,
                                             # the supply caps filling only, not venting
                                             supply_pressure_pa=max(2.0 * p0_pa, 1.0e3),
                                             delay_steps=0), pressure_pa=p0_pa)
    t = 0.0
    while float(valve.pressure_pa[0]) >= fraction * p0_pa:
        valve.step(0.0, dt_s)
        t += dt_s
        if t > 100.0 * time_constant_s + p0_pa / slew_rate_pa_per_s:
            return float("inf")
    return t


def running(c: ChainData, t_s: np.ndarray) -> np.ndarray:
    """True where the latest ControllerState at each time in ``t_s`` has no venting flag (the law
    ran), False before the first one."""
    i = np.searchsorted(c.state_s, t_s, side="right") - 1
    ok = (c.flags[np.maximum(i, 0)] & VENTING_FLAGS) == 0
    return ok & (i >= 0)


def tracking_error(c: ChainData, a: float, b: float, running_only: bool = False
                   ) -> tuple[float, float]:
    """(RMS, max |x - xd|) [m] of the true position in [a, b); ``running_only``: only where the
    law ran (:func:`running`), leaving out a vent that is not the fault's doing."""
    m = window(c.true_s, a, b) & np.isfinite(c.xd_m)
    if running_only:
        m &= running(c, c.true_s)
    e = c.true_x_m[m] - c.xd_m[m]
    return (float(np.sqrt(np.mean(e**2))), float(np.abs(e).max())) if e.size else (np.nan, np.nan)


def sensor_error(c: ChainData, a: float, b: float, what: str) -> np.ndarray:
    """Reading - truth in [a, b) for ``what`` = "position" [m] or "pressure" [Pa] (the truth
    interpolated to the reading's stamp)."""
    if what == "position":
        t, y, truth = c.position_s, c.position_m, c.true_x_m
    else:
        t, y, truth = c.pressure_s, c.pressure_pa, c.true_p_pa
    m = window(t, a, b)
    return y[m] - np.interp(t[m], c.true_s, truth)


def figures(c: ChainData) -> list[dict[str, object]]:
    """One row per fault marker: the figures of its window (module docstring)."""
    rows = []
    for t0, sid in zip(c.marker_s, c.marker_id, strict=True):
        if not sid.startswith("fault:"):
            continue
        t1 = c.next_marker_after(t0)
        rms, peak = tracking_error(c, t0, t1)
        m = window(c.muscle_s, t0, t1)
        rows.append({
            "segment_id": sid, "t_s": round(float(t0 - c.marker_s[0]), 3),
            "window_s": round(t1 - t0, 3),
            "max_command_pa": max_command(c, t0, t1),
            "max_muscle_pa": float(c.muscle_pa[m].max()) if m.any() else float("nan"),
            "rms_error_m": rms, "max_error_m": peak,
            "first_vent_s": first_vent_delay(c, t0),
            "muscle_at_marker_pa": muscle_at(c, t0),
            "muscle_half_fall_s": fall_delay(c, t0),
            "flags": flag_names(flags_in(c, t0, t1)),
        })
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="fault_report", description=__doc__.split("\n\n")[0])
    p.add_argument("bag")
    p.add_argument("--namespace", default="/thumb")
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = p.parse_args(argv)
    try:
        rows = figures(read_chain(args.bag, args.namespace))
    except BagError as exc:
        print(f"fault_report: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'t [s]':>7} {'fault':50} {'max cmd':>8} {'max P':>8} {'rms e':>7} {'max e':>7} "
          f"{'vent':>8} {'P fall':>8}  flags")
    print(f"{'':>7} {'(from the first marker)':50} {'[kPa]':>8} {'[kPa]':>8} {'[mm]':>7} "
          f"{'[mm]':>7} {'[ms]':>8} {'50% [ms]':>8}")
    for r in rows:
        print(f"{r['t_s']:7.2f} {r['segment_id']:50} {r['max_command_pa'] / 1e3:8.1f} "
              f"{r['max_muscle_pa'] / 1e3:8.1f} {r['rms_error_m'] * 1e3:7.2f} "
              f"{r['max_error_m'] * 1e3:7.2f} {r['first_vent_s'] * 1e3:8.1f} "
              f"{r['muscle_half_fall_s'] * 1e3:8.1f}  {r['flags']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
