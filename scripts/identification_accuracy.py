#!/usr/bin/env python3
"""Accuracy of the identification over randomly drawn plants (docs/IDENTIFICATION.md, table).

    python scripts/identification_accuracy.py [--plants 5] [--unstable 2] [--seed 2025]
        [--noise-seed 11] [--quick] [--coulomb-layer MPS] [--out-dir DIR] [--json FILE]
        [--no-round-trip] [--round-trip-seeds 5] [--population 100] [--retune]

1. Plants: coefficients drawn uniformly within +-20 % of the nominal set (the paper's section
   6.1 rule, ``pam_model.coefficients.perturbed_batch``), one at a time from
   ``numpy.random.default_rng(--seed)``; the break stays at 248.3 kPa. A draw is **statically
   unstable in the test range** when K(P) <= 0 somewhere in 150-300 kPa (K11 < 0 makes branch 1
   fall towards the break; about half the draws). The table takes the first ``--plants`` stable
   draws; the unstable draws met on the way are listed, and the first ``--unstable`` of them are
   identified too, in a second table, to show what the fit does with them (their muscle runs to
   an end stop at some pressures; those points are excluded and constrain the break).
2. Each plant runs the protocol offline (``pam_model.identification.offline``, default sensor
   noise, noise seed ``--noise-seed``), is written to a bag and fitted from the bag
   (``pam_model.identification.fit.fit_bag``, as ``scripts/fit``).
3. Round trip (stable plants): SMCBNDO tracks the paper's sine (eq. 45) on the plant in the
   hardware-mode simulator (``pam_controller.sim``, ``config/sim_defaults_hardware.yaml``,
   125 Hz, with its command delay and one-tick-old d_hat, as ``scripts/simulate`` runs it), with
   the nominal, the fitted and the true coefficients as its model, and the true ones with the
   nominal F1 (the diagnostic: F1 / M is the plant's gain b at x = 0, and the tuning's tracking
   error depends on the loop gain b / b_hat; docs/IDENTIFICATION.md, "Round trip"); mean and
   spread over ``--round-trip-seeds`` sensor-noise seeds. ``--population N``: nominal vs true
   model on the first N stable draws (no identification), grouped by F1 / F1_nominal.
   ``--retune``: also the lab's identify-then-tune workflow, each plant's fitted coefficients with
   the SMCBNDO set tuned for them (``pam_controller.analysis.plant_tuning.tune_for_plant``, as
   ``scripts/tune_for_plant.py FILE.yaml``: certified by the linearised loop on the fitted model
   +- ``--retune-bounds``), beside the fixed-tuning comparison (same seeds).

Targets: F0, F1 within 2 %; K01, K11, K02, K12 within 5 %; the break within 5 kPa; B0i, B1i, B0d,
B1d within 25 %. Exit code 0 if every stable plant meets them, else 1 (the round trip is reported
beside: fitted vs nominal vs true coefficients as the controller's model).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pam_model.coefficients import (
    FIELDS,
    NOMINAL,
    CoefficientBatch,
    PlantCoefficients,
    perturbed_batch,
)
from pam_model.identification import offline
from pam_model.identification.fit import fit_bag
from pam_model.identification.fit_cli import relative_errors
from pam_model.identification.protocol import protocol_by_name
from pam_model.model import stiffness

TARGETS = {"F0": 0.02, "F1": 0.02, "K01": 0.05, "K11": 0.05, "K02": 0.05, "K12": 0.05,
           "B0i": 0.25, "B1i": 0.25, "B0d": 0.25, "B1d": 0.25, "p_break": 5e3}


def draw_plants(seed: int, n_stable: int, n_unstable: int):
    """(stable, unstable): lists of (draw index, coefficients, min K over 150-300 kPa)."""
    rng = np.random.default_rng(seed)
    grid = np.linspace(150e3, 300e3, 1501)
    stable, unstable = [], []
    i = 0
    while len(stable) < n_stable:
        c = perturbed_batch(NOMINAL, 1, 0.2, rng)[0]
        k_min = float(np.min(stiffness(grid, c)))
        (stable if k_min > 0.0 else unstable).append((i, c, k_min))
        i += 1
    return stable, unstable, unstable[:n_unstable]


def _tracking(plants: CoefficientBatch, models: CoefficientBatch, seeds,
              params=None) -> np.ndarray:
    """RMS sine-tracking error [m], (len(seeds), N): SMCBNDO with ``models`` (one per plant) as its
    model on ``plants``, as ``scripts/simulate --scenario sine --controller smcbndo --rate 125``
    runs it in hardware mode (``config/sim_defaults_hardware.yaml``: EPV, sensors, command delay,
    d_hat one tick old), once per sensor-noise seed. ``params``: one SmcParams per plant (one run
    per plant) instead of the shipped set."""
    from pam_controller.nominal import NominalModel
    from pam_controller.sim import closed_loop, defaults, scenarios

    sim = defaults.load_defaults(defaults.HARDWARE_DEFAULTS).at_rate(125.0)
    spec = sim.controller_spec("smcbndo", "sine")
    if params is not None:
        from pam_controller.analysis.plant_tuning import simulated_sine_rms

        return np.array([simulated_sine_rms([plants[i] for i in range(plants.size)],
                                            [models[i] for i in range(models.size)], sim, spec,
                                            list(params), seed=seed) for seed in seeds])
    reference = scenarios.make_scenario("sine", None, "nominal")
    nominal = NominalModel(coefficients=models, mass_kg=spec.nominal.mass_kg,
                           k_model=spec.nominal.k_model, tie_rule=spec.nominal.tie_rule)
    spec = dataclasses.replace(spec, nominal=nominal)
    out = []
    for seed in seeds:
        result = closed_loop.simulate(reference, plants, spec, controller_rate_hz=125.0,
                                      duration_s=scenarios.DEFAULT_DURATION_S["sine"],
                                      hardware=sim.hardware, mass_kg=sim.mass_kg,
                                      plant_rate_hz=sim.plant_rate_hz,
                                      plant_substeps=sim.plant_substeps,
                                      command_delay_s=sim.command_delay_s,
                                      disturbance_delay_ticks=sim.disturbance_delay_ticks,
                                      seed=seed, record="none")
        out.append(np.asarray(result.metrics.values["rms_error_m"], dtype=float))
    return np.array(out)


def _with_nominal_f1(c: PlantCoefficients) -> PlantCoefficients:
    """The true set with the nominal F1: the diagnostic of the round trip (docs, "Round trip")."""
    return dataclasses.replace(c, F1=NOMINAL.F1)


def round_trip(plants, fitted, seeds, tuned=None) -> dict[str, np.ndarray]:
    """RMS sine-tracking error [m], (len(seeds), N) per model: the nominal, the fitted and the true
    coefficients, and the true ones with the nominal F1 (the gain b = F1/M at x = 0), all with the
    shipped set; with ``tuned`` (one SmcParams per plant) also "fitted_tuned": the fitted
    coefficients with their own tuning."""
    batch = CoefficientBatch.stack(plants)
    models = {"nominal": CoefficientBatch.repeat(NOMINAL, batch.size),
              "fitted": CoefficientBatch.stack(fitted), "true": batch,
              "true_nominal_f1": CoefficientBatch.stack([_with_nominal_f1(c) for c in plants])}
    out = {name: _tracking(batch, m, seeds) for name, m in models.items()}
    if tuned is not None:
        out["fitted_tuned"] = _tracking(batch, models["fitted"], seeds, tuned)
    return out


def tune_fitted(fitted, bounds) -> list:
    """The plant-specific tuning of each fitted set (``plant_tuning.tune_for_plant``, uncertainty
    ``bounds`` = relative F, K, B errors around the fitted set, 32 plants, seed 0)."""
    from pam_controller.analysis import plant_tuning
    from pam_controller.sim import defaults

    sim = defaults.load_defaults(defaults.HARDWARE_DEFAULTS).at_rate(125.0)
    spec = sim.controller_spec("smcbndo", "sine")
    unc = plant_tuning.Uncertainty(*bounds)
    return [plant_tuning.tune_for_plant(c, sim, spec, unc) for c in fitted]


def population(seed: int, n: int) -> str:
    """Nominal vs true model as SMCBNDO's model on the first ``n`` stable draws (seed 0), grouped by
    F1 / F1_nominal (the ratio of the plant's gain b to the nominal model's at x = 0)."""
    stable, _, _ = draw_plants(seed, n, 0)
    plants = [c for _, c, _ in stable]
    batch = CoefficientBatch.stack(plants)
    nom = _tracking(batch, CoefficientBatch.repeat(NOMINAL, n), [0])[0]
    true = _tracking(batch, batch, [0])[0]
    ratio = np.array([c.F1 for c in plants]) / NOMINAL.F1
    wins = true <= nom * 1.001
    lines = [f"{n} stable draws (seed {seed}): the true coefficients track at least as well as the "
             f"nominal ones on {int(wins.sum())}; median true/nominal {np.median(true / nom):.2f}",
             "", "| F1 / F1 nominal | plants | true <= nominal | median true/nominal |",
             "|---|---|---|---|"]
    for lo, hi in ((0.8, 0.9), (0.9, 1.0), (1.0, 1.1), (1.1, 1.2)):  # +-20 %: 0.8-1.2
        m = (ratio >= lo) & ((ratio < hi) | (hi == 1.2))
        if m.any():
            lines.append(f"| {lo:.1f}-{hi:.1f} | {int(m.sum())} | {int(wins[m].sum())} | "
                         f"{np.median(true[m] / nom[m]):.2f} |")
    return "\n".join(lines)


def _fmt_error(name: str, e: float) -> str:
    return f"{e / 1e3:+.1f} kPa" if name == "p_break" else f"{100 * e:+.2f} %"


def _passes(errors: dict[str, float]) -> dict[str, bool]:
    return {k: abs(errors[k]) <= TARGETS[k] for k in TARGETS}


def markdown(rows, with_targets: bool = True) -> str:
    names = list(FIELDS)
    head = "| plant | min K [N/m] | excluded | " + " | ".join(names) + " |"
    sep = "|" + "---|" * (len(names) + 3)
    lines = [head, sep]
    for row in rows:
        cells = []
        for k in names:
            text = _fmt_error(k, row["errors"][k])
            if with_targets and not row["pass"][k]:
                text = f"**{text}**"
            cells.append(text)
        lines.append(f"| draw {row['draw']} | {row['k_min']:.0f} | {row['excluded']} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plants", type=int, default=5)
    p.add_argument("--unstable", type=int, default=2)
    p.add_argument("--seed", type=int, default=2025, help="seed of the plant draws")
    p.add_argument("--noise-seed", type=int, default=11, help="sensor noise seed")
    p.add_argument("--quick", action="store_true", help="the quick protocol")
    p.add_argument("--coulomb-layer", type=float, default=offline.COULOMB_LAYER_MPS)
    p.add_argument("--out-dir", help="keep the bags and YAML files here (default: a temp dir)")
    p.add_argument("--json", help="also write the results as JSON")
    p.add_argument("--no-round-trip", action="store_true")
    p.add_argument("--round-trip-seeds", type=int, default=5,
                   help="sensor-noise seeds 0..N-1 of the round trip's simulations (mean, spread)")
    p.add_argument("--population", type=int, default=100, metavar="N",
                   help="also compare nominal and true models on the first N stable draws (0: no)")
    p.add_argument("--retune", action="store_true",
                   help="also: fitted coefficients with the SMCBNDO set tuned for them")
    p.add_argument("--retune-bounds", nargs=3, type=float, default=(0.005, 0.01, 0.10),
                   metavar=("F", "K", "B"), help="their uncertainty set (relative F, K, B)")
    args = p.parse_args()

    t0 = time.perf_counter()
    stable, unstable_all, unstable = draw_plants(args.seed, args.plants, args.unstable)
    print(f"[accuracy] seed {args.seed}: stable draws {[i for i, _, _ in stable]}, unstable "
          f"draws {[(i, round(k)) for i, _, k in unstable_all]} (index, min K [N/m])",
          file=sys.stderr)
    plants = stable + unstable
    protocol = protocol_by_name(args.quick)
    config = dataclasses.replace(offline.OfflineConfig(),
                                 coulomb_velocity_scale_mps=args.coulomb_layer)
    tmp = None
    if args.out_dir:
        out_dir = Path(args.out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="pam_accuracy_")
        out_dir = Path(tmp.name)
    bags = [out_dir / f"draw{i}" for i, _, _ in plants]
    for b in bags:
        if b.exists():
            print(f"[accuracy] error: {b} exists", file=sys.stderr)
            return 2
    print(f"[accuracy] {protocol.summary()}; simulating {len(plants)} plants", file=sys.stderr)
    offline.run_offline(protocol, [c for _, c, _ in plants], bags, seed=args.noise_seed,
                        config=config, plant_names=[f"draw{i}" for i, _, _ in plants])
    rows, fitted = [], []
    for (i, c, k_min), bag in zip(plants, bags, strict=True):
        t = time.perf_counter()
        result = fit_bag(bag)
        result.save(bag.with_suffix(".coefficients.yaml"))
        errors = relative_errors(result.coefficients, c)
        rows.append({"draw": i, "k_min": k_min, "stable": k_min > 0.0,
                     "excluded": len(result.warnings), "errors": errors,
                     "pass": _passes(errors), "fit_s": time.perf_counter() - t,
                     "true": c.as_dict(), "fitted": result.coefficients.as_dict()})
        fitted.append(result.coefficients)
        print(f"[accuracy] draw {i}: fitted in {time.perf_counter() - t:.1f} s, "
              f"{'all targets met' if all(rows[-1]['pass'].values()) else 'targets missed'}",
              file=sys.stderr)
    stable_rows = [r for r in rows if r["stable"]]
    ok = all(all(r["pass"].values()) for r in stable_rows)
    print(f"\nStable draws ({protocol.name} protocol, Coulomb layer {args.coulomb_layer:g} m/s, "
          f"noise seed {args.noise_seed}); error = fitted - true (relative; break in kPa):\n")
    print(markdown(stable_rows))
    unstable_rows = [r for r in rows if not r["stable"]]
    if unstable_rows:
        print("\nStatically unstable draws (K <= 0 somewhere in 150-300 kPa):\n")
        print(markdown(unstable_rows))
    trip = None
    if not args.no_round_trip:
        n = len(stable_rows)
        seeds = list(range(args.round_trip_seeds))
        tunings = tune_fitted(fitted[:n], args.retune_bounds) if args.retune else None
        arrays = round_trip([c for _, c, _ in stable], fitted[:n], seeds,
                            None if tunings is None else [t.params for t in tunings])
        trip = {k: v.tolist() for k, v in arrays.items()}
        mean = {k: v.mean(axis=0) for k, v in arrays.items()}
        print(f"\nRound trip, SMCBNDO on the sine (hardware mode with the command delay, 125 Hz), "
              f"RMS error [mm] with each set as the controller's model, mean (min-max) over noise "
              f"seeds {seeds[0]}-{seeds[-1]}:\n")
        print("| plant | F1 / F1 nominal | nominal | fitted | true | true with nominal F1 | "
              "fitted <= nominal |")
        print("|---|---|---|---|---|---|---|")
        for j, (r, (_, c, _)) in enumerate(zip(stable_rows, stable, strict=True)):
            cells = [f"{1e3 * mean[k][j]:.3f} ({1e3 * arrays[k][:, j].min():.3f}-"
                     f"{1e3 * arrays[k][:, j].max():.3f})"
                     for k in ("nominal", "fitted", "true", "true_nominal_f1")]
            ok_trip = mean["fitted"][j] <= mean["nominal"][j] * 1.001
            print(f"| draw {r['draw']} | {c.F1 / NOMINAL.F1:.3f} | " + " | ".join(cells)
                  + f" | {'yes' if ok_trip else '**no**'} |")
        if tunings is not None:
            b = args.retune_bounds
            print(f"\nIdentify-then-tune (uncertainty F {100 * b[0]:g} %, K {100 * b[1]:g} %, "
                  f"B {100 * b[2]:g} % around the fitted set): fitted coefficients with their own "
                  "SMCBNDO set against the nominal ones with the shipped set, RMS error [mm], "
                  "same seeds:\n")
            print("| plant | tuning (lambda, Gamma, L, lead) | rho / at x1.3 | shipped rho / at "
                  "x1.3 | nominal + shipped | fitted + its tuning | <= nominal |")
            print("|---|---|---|---|---|---|---|")
            for j, (r, t) in enumerate(zip(stable_rows, tunings, strict=True)):
                q = t.params
                name = (f"{q.lambda_per_s:g}, {q.boundary_layer_mps:g}, {q.pressure_loop_gain:g}, "
                        f"{1e3 * q.reference_lead_s:g} ms" if t.retuned else "shipped (kept)")
                cells = [f"{1e3 * mean[k][j]:.3f} ({1e3 * arrays[k][:, j].min():.3f}-"
                         f"{1e3 * arrays[k][:, j].max():.3f})" for k in ("nominal", "fitted_tuned")]
                ok_t = mean["fitted_tuned"][j] <= mean["nominal"][j] * 1.001
                print(f"| draw {r['draw']} | {name} | {t.radius:.3f} / {t.radius_margin:.3f} | "
                      f"{t.shipped_radius:.3f} / {t.shipped_radius_margin:.3f} | "
                      + " | ".join(cells) + f" | {'yes' if ok_t else '**no**'} |")
        if args.population:
            print("\nNominal vs true model, sine RMS error, seed 0:\n")
            print(population(args.seed, args.population))
    print(f"\n[accuracy] {'PASS' if ok else 'FAIL'} in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "round_trip": trip,
                                               "protocol": protocol.name,
                                               "coulomb_layer_mps": args.coulomb_layer,
                                               "seed": args.seed, "noise_seed": args.noise_seed},
                                              indent=2, default=float))
    if tmp is not None:
        tmp.cleanup()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
