#!/usr/bin/env python3
"""SMCBNDO parameters tuned for one identified plant (``pam_controller.analysis.plant_tuning``).

    python scripts/tune_for_plant.py FILE.yaml|NAME [--out params.yaml]
        [--bounds F K B] [--samples 32] [--seed 0] [--radius-max 0.99] [--json]

FILE.yaml: a coefficient file (``scripts/fit``'s output) or a named set (nominal, C1, ...).
``--bounds``: relative uncertainty of F0/F1, the K and the B coefficients around the model
(default 0.005 0.01 0.10: the accuracy the identification demonstrated, docs/IDENTIFICATION.md;
the targets would be 0.02 0.05 0.25, the shipped design's population 0.2 0.2 0.2). The designs
of the grid (lambda, Gamma, L; the shipped k structure, observer and velocity estimator) whose
linearised hardware loop (EPV, 4 ms command delay, d_hat one tick old) has worst spectral radius
<= ``--radius-max`` over the model and ``--samples`` plants within the bounds, and < 1 with
k/Gamma x 1.3, are ranked by predicted sine error; the best few are simulated on the model with
each reference lead of the grid; the best replaces the shipped set only if it tracks the sine
better than the shipped set on the model. Prints the choice and the candidates (Markdown) on
stdout; ``--out`` writes the chosen ``smcbndo`` parameters (SmcParams fields, the units of
``config/sim_defaults_hardware.yaml``) with the analysis beside them. About 20 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

try:
    import pam_controller.analysis  # noqa: F401  (installed or on PYTHONPATH)
except ImportError:  # run from a checkout: use the source tree
    _src = Path(__file__).resolve().parents[1] / "pam_ws" / "src"
    sys.path[:0] = [str(_src / "pam_model"), str(_src / "pam_controller")]

import yaml

from pam_controller.analysis import plant_tuning
from pam_controller.sim import defaults
from pam_model.coefficients import named_coefficients


def tuning_report(result: plant_tuning.PlantTuning) -> str:
    """The choice and the simulated candidates as Markdown."""
    p = result.params
    lines = [f"Chosen ({'retuned' if result.retuned else 'shipped set kept'}): lambda "
             f"{p.lambda_per_s:g} 1/s, Gamma {p.boundary_layer_mps:g} m/s, L "
             f"{p.pressure_loop_gain:g}, lead {1e3 * p.reference_lead_s:g} ms: {result.reason}.",
             f"Shipped set on this plant set: rho {result.shipped_radius:.3f}, "
             f"{result.shipped_radius_margin:.3f} with the gain x1.3, sine "
             f"{1e3 * result.shipped_rms_m:.3f} mm on the model; {result.certified_count} "
             "certified designs (without the lead).", "",
             "| lambda [1/s] | Gamma [m/s] | L | lead [ms] | rho | rho at x1.3 | predicted [mm] | "
             "simulated on the model [mm] |", "|---|---|---|---|---|---|---|---|"]
    for d in result.simulated:
        q = d.params
        lines.append(f"| {q.lambda_per_s:g} | {q.boundary_layer_mps:g} | {q.pressure_loop_gain:g} "
                     f"| {1e3 * q.reference_lead_s:g} | {d.radius:.3f} | {d.radius_margin:.3f} | "
                     f"{1e3 * d.predicted_rms_m:.3f} | {1e3 * d.simulated_rms_m:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("model", help="coefficient FILE.yaml or a named set")
    p.add_argument("--out", help="write the chosen smcbndo parameters here (YAML)")
    p.add_argument("--bounds", nargs=3, type=float, metavar=("F", "K", "B"),
                   default=(0.005, 0.01, 0.10), help="relative uncertainty of F, K, B")
    p.add_argument("--samples", type=int, default=32, help="plants drawn within the bounds")
    p.add_argument("--seed", type=int, default=0, help="seed of those plants")
    p.add_argument("--radius-max", type=float, default=0.99, help="certified: worst rho <= this")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead")
    args = p.parse_args(argv)
    try:
        model = named_coefficients(args.model)
    except (OSError, ValueError) as exc:
        print(f"tune_for_plant: {exc}", file=sys.stderr)
        return 1
    sim = defaults.load_defaults(defaults.HARDWARE_DEFAULTS).at_rate(125.0)
    spec = sim.controller_spec("smcbndo", "sine")
    unc = plant_tuning.Uncertainty(*args.bounds, samples=args.samples, seed=args.seed)
    result = plant_tuning.tune_for_plant(model, sim, spec, unc, radius_max=args.radius_max)
    params = dataclasses.asdict(result.params)
    summary = {"smcbndo": params, "analysis": {
        "retuned": result.retuned, "reason": result.reason, "model": args.model,
        "uncertainty": dataclasses.asdict(unc), "radius": result.radius,
        "radius_gain_x1.3": result.radius_margin, "shipped_radius": result.shipped_radius,
        "shipped_radius_gain_x1.3": result.shipped_radius_margin,
        "shipped_sine_rms_on_model_m": result.shipped_rms_m,
        "sine_rms_on_model_m": (result.simulated[0].simulated_rms_m if result.retuned
                                else result.shipped_rms_m)}}
    if args.out:
        Path(args.out).write_text(
            "# SMCBNDO tuned for one plant (scripts/tune_for_plant.py; docs/IDENTIFICATION.md,\n"
            "# \"Round trip\"). smcbndo: SmcParams fields (SI units), for every scenario.\n"
            + yaml.safe_dump(summary, sort_keys=False), encoding="utf-8")
    print(json.dumps(summary, indent=2) if args.json else tuning_report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
