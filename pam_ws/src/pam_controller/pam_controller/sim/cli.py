"""``scripts/simulate``: run the offline closed-loop simulator and print its metrics.

    scripts/simulate --scenario step|sine|exercise [--amplitude M]
                     --plant nominal|C1|C2|C3|FILE.yaml --controller smc|smcbndo|pid --rate HZ
                     [--lambda L] [--gamma G] [--eta E] [--f-star R] [--b-star R] [--d-max R]
                     [--c1 C] [--c2 C] [--ideal [--paper-values] | --command-delay S]
                     [--duration S] [--seed N] [--monte-carlo N [--spread 0.2]] [--json]

``--ideal``: exact state, no valve, no noise, true velocity; with ``--rate 1000`` and no overrides
it is "paper mode" (section 6.1). Parameters left out come from ``config/sim_defaults_ideal.yaml``
(``--ideal``: the paper's values per scenario; at ``--rate 125`` its ``rates: 125.0`` entry, the
125 Hz tuning of docs/TUNING_125HZ.md; with ``--paper-values`` the paper's values at any rate,
which is how ``scripts/reproduce_paper.py`` runs the paper's tuning at 500/250/125 Hz) or
``config/sim_defaults_hardware.yaml`` (the shipped
125 Hz defaults). ``--gamma`` is in the paper's unit, converted by
``pam_controller.smc.paper_boundary_layer_mps``. ``--monte-carlo N`` simulates N plants drawn
uniformly within ``+-spread`` of the chosen plant (``perturbed_batch``, seeded by ``--seed``), the
controllers keeping their nominal model; progress goes to stderr. ``--command-delay S`` [s]: the
delay from a controller tick to the valve (hardware mode; default ``simulation.command_delay_s`` of
the hardware defaults file, what the node graph has; ``--ideal`` has none). Bad input exits with
code 2 and a message that lists the valid values.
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

from pam_controller.sim import closed_loop, defaults, metrics, scenarios
from pam_controller.sim.controllers import CONTROLLERS, ControllerSpec
from pam_controller.smc import paper_boundary_layer_mps
from pam_model.coefficients import NAMED_SETS, CoefficientError, named_coefficients, perturbed_batch

#: Top-level keys of the ``--json`` object.
JSON_KEYS = (
    "scenario",
    "amplitude_m",
    "plant",
    "controller",
    "rate_hz",
    "plant_rate_hz",
    "ideal",
    "command_delay_s",
    "paper_mode",
    "duration_s",
    "seed",
    "defaults_file",
    "parameters",
    "monte_carlo",
    "metrics",
)

# CLI flag -> (SmcParams field, which controllers accept it, converter to SI).
_SMC_FLAGS: dict[str, tuple[str, tuple[str, ...], Any]] = {
    "lambda_": ("lambda_per_s", ("smc", "smcbndo"), float),
    "gamma": ("boundary_layer_mps", ("smc", "smcbndo"), paper_boundary_layer_mps),
    "eta": ("eta_mps2", ("smc", "smcbndo"), float),
    "f_star": ("f_star_fraction", ("smc", "smcbndo"), float),
    "b_star": ("b_star", ("smc", "smcbndo"), float),
    "d_max": ("d_max_fraction", ("smcbndo",), float),
}
_OBSERVER_FLAGS = {"c1": "observer_c1_n_per_m", "c2": "observer_c2_ns_per_m"}
_FLAG_NAMES = {
    "lambda_": "--lambda",
    "gamma": "--gamma",
    "eta": "--eta",
    "f_star": "--f-star",
    "b_star": "--b-star",
    "d_max": "--d-max",
    "c1": "--c1",
    "c2": "--c2",
}
DEFAULT_SPREAD = 0.2
MIN_DURATION_S = 2.0  # the metrics use t >= 1 s and the last 2 s


class InputError(Exception):
    """Bad command-line input (exit code 2)."""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="simulate",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        required=True,
        choices=scenarios.SCENARIOS,
        help="reference: ideal step, eq. 45 sine or min-jerk exercise cycles",
    )
    p.add_argument(
        "--amplitude",
        type=float,
        metavar="M",
        help="amplitude [m] (default: step 15/5/30 mm on C1/C2/C3 else 15 mm; sine 15 mm "
        "(eq. 45); exercise 20 mm)",
    )
    p.add_argument(
        "--plant",
        required=True,
        metavar="nominal|C1|C2|C3|FILE.yaml",
        help="the simulated plant's coefficients (Table 1 or a file)",
    )
    p.add_argument("--controller", required=True, choices=CONTROLLERS)
    p.add_argument(
        "--rate",
        required=True,
        type=float,
        metavar="HZ",
        help="controller rate [Hz]; must divide the plant rate (1000 Hz)",
    )
    p.add_argument("--lambda", dest="lambda_", type=float, metavar="L", help="lambda [1/s]")
    p.add_argument("--gamma", type=float, metavar="G", help="boundary layer Gamma, paper units")
    p.add_argument("--eta", type=float, metavar="E", help="eta [m/s^2]")
    p.add_argument("--f-star", type=float, metavar="R", help="F* as a fraction of |f_hat| [-]")
    p.add_argument("--b-star", type=float, metavar="R", help="B* [-], in [0, 1)")
    p.add_argument("--d-max", type=float, metavar="R", help="Dmax as a fraction of |d_hat| [-]")
    p.add_argument("--c1", type=float, metavar="C", help="observer c1 [N/m]")
    p.add_argument("--c2", type=float, metavar="C", help="observer c2 [N s/m] (bandwidth c2/M)")
    p.add_argument(
        "--ideal",
        action="store_true",
        help="exact state, no valve, no noise, true velocity (paper mode at 1000 Hz)",
    )
    p.add_argument(
        "--paper-values",
        action="store_true",
        help="with --ideal: the paper's section 6.1 values at any --rate, not that rate's tuned "
        "entry (e.g. the paper's tuning at 125 Hz)",
    )
    p.add_argument(
        "--command-delay",
        type=float,
        metavar="S",
        help="controller tick -> valve delay [s] (hardware mode; default: the defaults file's "
        "simulation.command_delay_s)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="run length [s] (default 5 for steps, 10 otherwise)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--monte-carlo", type=int, metavar="N", help="simulate N perturbed plants")
    p.add_argument(
        "--spread",
        type=float,
        metavar="R",
        help=f"Monte Carlo spread, fraction in [0, 1) (default {DEFAULT_SPREAD})",
    )
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    return p


def _plant_names() -> str:
    return ", ".join(NAMED_SETS) + " or a FILE.yaml"


def _check_inputs(args: argparse.Namespace) -> None:
    """Raise InputError for values argparse cannot check alone."""
    if args.plant not in NAMED_SETS and not args.plant.endswith((".yaml", ".yml")):
        raise InputError(f"--plant: unknown plant {args.plant!r}; valid: {_plant_names()}")
    if args.plant not in NAMED_SETS and not Path(args.plant).is_file():
        raise InputError(f"--plant: no such file {args.plant!r}; valid: {_plant_names()}")
    for flag, value in (("--amplitude", args.amplitude), ("--duration", args.duration)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise InputError(f"{flag}: must be a finite number > 0, got {value}")
    if args.duration is not None and args.duration < MIN_DURATION_S:
        raise InputError(
            f"--duration: must be >= {MIN_DURATION_S} s (the metrics use t >= 1 s and "
            f"the last 2 s), got {args.duration}"
        )
    if args.paper_values and not args.ideal:
        raise InputError("--paper-values: only with --ideal (the paper's values are the ideal "
                         "defaults file's top level)")
    if args.command_delay is not None:
        if args.ideal:
            raise InputError("--command-delay: not with --ideal (ideal mode has no delay)")
        if not (math.isfinite(args.command_delay) and args.command_delay >= 0.0):
            raise InputError(f"--command-delay: must be a finite number >= 0 s, got "
                             f"{args.command_delay}")
    if args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    if args.monte_carlo is not None and args.monte_carlo < 1:
        raise InputError(f"--monte-carlo: need at least 1 plant, got {args.monte_carlo}")
    if args.spread is not None:
        if args.monte_carlo is None:
            raise InputError("--spread: only with --monte-carlo N")
        if not 0.0 <= args.spread < 1.0:
            raise InputError(f"--spread: must lie in [0, 1), got {args.spread}")
    for dest, (_, allowed, _) in _SMC_FLAGS.items():
        if getattr(args, dest) is not None and args.controller not in allowed:
            raise InputError(
                f"{_FLAG_NAMES[dest]}: applies to {' and '.join(allowed)} only, "
                f"not {args.controller}"
            )
    for dest in _OBSERVER_FLAGS:
        if getattr(args, dest) is not None and args.controller != "smcbndo":
            raise InputError(f"{_FLAG_NAMES[dest]}: applies to smcbndo only, not {args.controller}")


def _controller_spec(args: argparse.Namespace, base: ControllerSpec) -> tuple[ControllerSpec, bool]:
    """``base`` with the command-line overrides; also whether anything was overridden."""
    smc, changes, overridden = base.smc, {}, False
    for dest, (field, _, convert) in _SMC_FLAGS.items():
        value = getattr(args, dest)
        if value is None:
            continue
        overridden = True
        try:
            smc = smc.replace(**{field: convert(value)})
        except (TypeError, ValueError) as exc:
            raise InputError(f"{_FLAG_NAMES[dest]}: {exc}") from None
    for dest, field in _OBSERVER_FLAGS.items():
        value = getattr(args, dest)
        if value is not None:
            if not (math.isfinite(value) and (value > 0.0 or (dest == "c1" and value == 0.0))):
                raise InputError(
                    f"{_FLAG_NAMES[dest]}: must be a finite number "
                    f"{'>= 0 N/m' if dest == 'c1' else '> 0 N s/m'}, got {value}"
                )
            changes[field] = value
            overridden = True
    return dataclasses.replace(base, smc=smc, **changes), overridden


def _progress(n: int, duration_s: float) -> Any:
    state = {"next": 0.1}

    def report(fraction: float) -> None:
        if fraction + 1e-9 >= state["next"] or fraction == 1.0:
            print(
                f"[simulate] monte carlo, {n} plants: {100 * fraction:3.0f} % "
                f"({fraction * duration_s:.1f} of {duration_s:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
            state["next"] = math.floor(10 * fraction + 1e-9) / 10 + 0.1

    return report


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Validate, simulate, and return the JSON-ready result (keys ``JSON_KEYS``)."""
    _check_inputs(args)
    try:
        sim_defaults = defaults.load_defaults(defaults.default_file(args.ideal))
        if not args.paper_values:
            sim_defaults = sim_defaults.at_rate(args.rate)  # the file's entry for --rate, if any
    except defaults.DefaultsError as exc:
        raise InputError(f"defaults: {exc}") from None
    try:
        closed_loop.controller_ratio(sim_defaults.plant_rate_hz, args.rate)
    except ValueError as exc:
        raise InputError(f"--{exc}") from None
    try:
        coeffs = named_coefficients(args.plant)
    except CoefficientError as exc:
        raise InputError(f"--plant: {exc}") from None
    reference = scenarios.make_scenario(args.scenario, args.amplitude, args.plant)
    duration = args.duration or scenarios.DEFAULT_DURATION_S[args.scenario]
    spec, overridden = _controller_spec(
        args, sim_defaults.controller_spec(args.controller, args.scenario)
    )
    # The sample time as simulate sets it (sim.controllers.build), so the report shows it.
    spec = dataclasses.replace(spec, pid=spec.pid.replace(dt_s=1.0 / args.rate),
                               smc=spec.smc.replace(dt_s=1.0 / args.rate))
    if args.ideal:
        command_delay_s = 0.0
    elif args.command_delay is not None:
        command_delay_s = float(args.command_delay)
    else:
        command_delay_s = sim_defaults.command_delay_s
    monte_carlo = args.monte_carlo is not None
    spread = DEFAULT_SPREAD if args.spread is None else args.spread
    if monte_carlo:
        rng = np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(2,)))
        plant = perturbed_batch(coeffs, args.monte_carlo, spread, rng)
    else:
        plant = coeffs
    try:
        result = closed_loop.simulate(
            reference,
            plant,
            spec,
            controller_rate_hz=args.rate,
            duration_s=duration,
            hardware=None if args.ideal else sim_defaults.hardware,
            mass_kg=sim_defaults.mass_kg,
            plant_rate_hz=sim_defaults.plant_rate_hz,
            plant_substeps=sim_defaults.plant_substeps,
            command_delay_s=command_delay_s,
            disturbance_delay_ticks=0 if args.ideal else sim_defaults.disturbance_delay_ticks,
            seed=args.seed,
            record="none",
            progress=_progress(args.monte_carlo, duration) if monte_carlo else None,
        )
    except ValueError as exc:  # e.g. an observer bandwidth above the Nyquist limit of the rate
        raise InputError(f"--rate {args.rate:g} Hz: {exc}") from None
    paper_mode = bool(args.ideal and args.rate == sim_defaults.plant_rate_hz and not overridden)
    return {
        "scenario": args.scenario,
        "amplitude_m": _amplitude(reference, args),
        "plant": args.plant,
        "controller": args.controller,
        "rate_hz": float(args.rate),
        "plant_rate_hz": float(sim_defaults.plant_rate_hz),
        "ideal": bool(args.ideal),
        "command_delay_s": command_delay_s,
        "paper_mode": paper_mode,
        "duration_s": float(result.duration_s),
        "seed": args.seed,
        "defaults_file": sim_defaults.source,
        "parameters": spec.parameters(),
        "monte_carlo": {"n_plants": args.monte_carlo, "spread": spread} if monte_carlo else None,
        "metrics": metrics.summarize(result.metrics) if monte_carlo else result.metrics.plant(0),
    }


def _amplitude(reference: scenarios.Reference, args: argparse.Namespace) -> float:
    if reference.step_amplitude_m is not None:
        return float(reference.step_amplitude_m)
    if args.amplitude is not None:
        return float(args.amplitude)
    return scenarios.SINE_AMPLITUDE_M if args.scenario == "sine" else scenarios.EXERCISE_AMPLITUDE_M


_UNITS = {"_m": "m", "_pa": "Pa", "_s": "s", "_pct": "%"}


def _unit(key: str) -> str:
    return next(u for suffix, u in _UNITS.items() if key.endswith(suffix))


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def format_text(out: dict[str, Any]) -> str:
    """The readable summary printed without ``--json``."""
    mode = (
        "ideal" + (", paper mode" if out["paper_mode"] else "")
        if out["ideal"]
        else f"hardware models, command delay {1e3 * out['command_delay_s']:g} ms"
    )
    lines = [
        f"{out['scenario']} {1e3 * out['amplitude_m']:g} mm on {out['plant']}: "
        f"{out['controller']} at {out['rate_hz']:g} Hz (plant {out['plant_rate_hz']:g} Hz), "
        f"{mode}, {out['duration_s']:g} s, seed {out['seed']}",
        "parameters: "
        + ", ".join(
            f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in out["parameters"].items()
        ),
    ]
    m = out["metrics"]
    if out["monte_carlo"] is None:
        lines += [f"  {k:24s} {_fmt(m[k]):>12s} {_unit(k)}" for k in metrics.METRIC_KEYS]
    else:
        mc = out["monte_carlo"]
        lines.append(f"monte carlo: {mc['n_plants']} plants within +-{100 * mc['spread']:g} %")
        lines.append(f"  {'':24s} {'median':>12s} {'p95':>12s} {'max':>12s}")
        lines += [
            f"  {k:24s} "
            + " ".join(f"{_fmt(m[k][s]):>12s}" for s in metrics.SUMMARY_STATS)
            + f" {_unit(k)}"
            for k in metrics.METRIC_KEYS
        ]
        lines.append(f"  n_diverged {m['n_diverged']}, n_chattering {m['n_chattering']}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0 ok, 2 bad input)."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, message on stderr)
        return int(exc.code or 0)
    try:
        out = run(args)
    except InputError as exc:
        parser.print_usage(sys.stderr)
        print(f"simulate: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out) if args.json else format_text(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
