#!/usr/bin/env python3
"""Reproduce the simulations of Xing et al. 2010, section 6.1 (Figs. 10-14), in paper mode.

Usage: scripts/reproduce_paper.py [--figures-dir docs/figures] [--metrics docs/paper_metrics.md]
                                  [--dpi 110]

Paper mode is what ``scripts/simulate --ideal --rate 1000`` runs: plant (RK4) and controller at
1 kHz, exact state (no valve, no sensor noise, true velocity), the controllers' parameters of
section 6.1 from ``pam_controller/config/sim_defaults_ideal.yaml``, M = 1 kg, friction of eq. 44 as
the plant's disturbance, controllers' model = eqs. 8-11. Every run goes through the library
(:func:`pam_controller.sim.closed_loop.simulate` with the controller spec the CLI builds from that
file), and each line of the metrics table names the ``scripts/simulate`` command that gives the
same metrics.

Runs (docs/PAPER_REPRODUCTION.md discusses them):

* Fig. 10 - steps of 15 / 5 / 30 mm on C1 / C2 / C3: SMC and SMCBNDO at Gamma = 0.5, 1, 2, 5,
  10 m/s (the paper: Gamma = 2), lambda 150, eta 0.2, F* = 0.3 |f_hat|, B* = 0.3,
  Dmax = 0.1 |d_hat|;
* Figs. 11-14 - the eq. 45 sine on C1, Gamma = 10 m/s: SMC and SMCBNDO at F* = B* = 0.5 and 0.9;
* chattering vs sample time (not a figure of the paper, which states an 8 ms "simulation
  interval"): the sine runs and the C1 step at 500, 250 and 125 Hz, still ideal;
* the other reading of Gamma's unit (mm/s: Gamma = 0.002 / 0.01 m/s), table only.

Writes ``paper_fig10_steps.png``, ``paper_fig10_gamma.png``, ``paper_fig11_sine_low_gain.png``,
``paper_fig12_sine_high_gain.png``, ``paper_fig13_sine_error.png``, ``paper_fig14_sine_gain.png``,
``paper_chattering_rate.png`` into the figures directory and the markdown tables into the metrics
file; progress on stderr. Deterministic (no noise): a re-run gives the same numbers. Takes about
a minute. Sets up nothing: run it with the pam_ws environment (``source scripts/env.sh``) or from a
checkout (it falls back to the source tree).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Iterable
from pathlib import Path

try:
    import pam_controller.sim  # noqa: F401  (installed or on PYTHONPATH)
except ImportError:  # run from a checkout: use the source tree
    src = Path(__file__).resolve().parents[1] / "pam_ws" / "src"
    sys.path[:0] = [str(src / "pam_model"), str(src / "pam_controller")]

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pam_controller.interfaces import ControlInput  # noqa: E402
from pam_controller.sim import closed_loop, defaults, scenarios  # noqa: E402
from pam_controller.sim.closed_loop import SimulationResult  # noqa: E402
from pam_controller.sim.controllers import ControllerSpec, build  # noqa: E402
from pam_controller.smc import PAPER_GAMMA, paper_boundary_layer_mps  # noqa: E402
from pam_model.coefficients import named_coefficients  # noqa: E402
from pam_model.model import equilibrium_pressure  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER_RATE_HZ = 1000.0
STEP_PLANTS = ("C1", "C2", "C3")
GAMMAS = (0.5, 1.0, 2.0, 5.0, 10.0)  # paper units, read as m/s (pam_controller.smc)
SINE_GAINS = (0.5, 0.9)  # F* / |f_hat| = B*
SLOW_RATES_HZ = (500.0, 250.0, 125.0)  # 125 Hz = the paper's 8 ms
SINE_PLANT = "C1"
STEADY_WINDOW_S = 1.0  # static error: mean of e over the last second (as the metrics do)

COLORS = {"ref": "black", "smc": "tab:red", "smcbndo": "tab:blue"}
LABELS = {"smc": "SMC", "smcbndo": "SMCBNDO"}


#: The section 6.1 defaults of ``sim_defaults_ideal.yaml`` per scenario (checked by Runner):
#: Gamma [m/s] and F*/|f_hat| = B* [-].
DEFAULT_GAMMA = {"step": PAPER_GAMMA["step"], "sine": PAPER_GAMMA["sine"]}
DEFAULT_GAIN = {"step": 0.3, "sine": 0.5}


@dataclasses.dataclass(frozen=True)
class Case:
    """One run. gamma: Gamma in paper units (m/s); gain: F*/|f_hat| = B* [-]; rate_hz: controller
    rate [Hz]. Build with :func:`make_case`, which fills in the scenario's defaults."""

    scenario: str
    plant: str
    kind: str
    gamma: float
    gain: float
    rate_hz: float

    @property
    def label(self) -> str:
        return (f"{self.scenario} {self.plant} {LABELS[self.kind]} Gamma={self.gamma:g} m/s "
                f"F*=B*={self.gain:g} {self.rate_hz:g} Hz")

    def command(self) -> str:
        """The ``scripts/simulate`` call that gives this run's metrics (defaults left out, so a
        paper-mode run is reported with ``"paper_mode": true``)."""
        words = [
            "scripts/simulate",
            f"--scenario {self.scenario}",
            f"--plant {self.plant}",
            f"--controller {self.kind}",
            f"--rate {self.rate_hz:g}",
            "--ideal",
        ]
        if self.rate_hz != PAPER_RATE_HZ:  # the paper's values, not the rate's tuned entry
            words.append("--paper-values")
        if self.gamma != DEFAULT_GAMMA[self.scenario]:
            words.append(f"--gamma {self.gamma:g}")
        if self.gain != DEFAULT_GAIN[self.scenario]:
            words.append(f"--f-star {self.gain:g} --b-star {self.gain:g}")
        return " ".join(words + ["--json"])


def make_case(scenario: str, plant: str, kind: str, gamma: float | None = None,
         gain: float | None = None, rate_hz: float = PAPER_RATE_HZ) -> Case:
    """A :class:`Case` with the scenario's section 6.1 values where not given."""
    return Case(scenario, plant, kind,
                DEFAULT_GAMMA[scenario] if gamma is None else float(gamma),
                DEFAULT_GAIN[scenario] if gain is None else float(gain), float(rate_hz))


class Runner:
    """Runs :class:`Case` s with the ideal-mode defaults file, as ``scripts/simulate`` does."""

    def __init__(self) -> None:
        self.defaults = defaults.load_defaults(defaults.IDEAL_DEFAULTS)
        for scenario in DEFAULT_GAMMA:  # Case.command leaves these values out
            smc = self.defaults.smc["smc"][scenario]
            if (smc.boundary_layer_mps, smc.f_star_fraction, smc.b_star) != (
                    paper_boundary_layer_mps(DEFAULT_GAMMA[scenario]), DEFAULT_GAIN[scenario],
                    DEFAULT_GAIN[scenario]):
                raise RuntimeError(f"{defaults.IDEAL_DEFAULTS}: smc.{scenario} no longer holds "
                                   "the section 6.1 values this script assumes")
        self.results: dict[Case, SimulationResult] = {}
        self.references: dict[Case, scenarios.Reference] = {}

    def spec(self, case: Case) -> ControllerSpec:
        spec = self.defaults.controller_spec(case.kind, case.scenario)
        smc = spec.smc.replace(boundary_layer_mps=paper_boundary_layer_mps(case.gamma),
                               f_star_fraction=case.gain, b_star=case.gain)
        return dataclasses.replace(spec, smc=smc)

    def run_all(self, cases: Iterable[Case]) -> None:
        todo = [c for c in dict.fromkeys(cases) if c not in self.results]
        for i, case in enumerate(todo, 1):
            start = time.perf_counter()
            reference = scenarios.make_scenario(case.scenario, None, case.plant)
            self.results[case] = closed_loop.simulate(
                reference,
                named_coefficients(case.plant),
                self.spec(case),
                controller_rate_hz=case.rate_hz,
                duration_s=scenarios.DEFAULT_DURATION_S[case.scenario],
                hardware=None,
                mass_kg=self.defaults.mass_kg,
                plant_rate_hz=self.defaults.plant_rate_hz,
                plant_substeps=self.defaults.plant_substeps,
                record="full",
            )
            self.references[case] = reference
            log(f"run {i:2d}/{len(todo)}: {case.label} ({time.perf_counter() - start:.1f} s)")

    def __getitem__(self, case: Case) -> SimulationResult:
        return self.results[case]

    def static_error_prediction(self, case: Case) -> float:
        """First-order static error [m] ``Gamma delta / (lambda k)`` at the target (module
        docstring of pam_controller.smc): delta = plant minus model acceleration at rest at
        x = A with the plant's equilibrium pressure, k the controller's gain there."""
        spec = self.spec(case)
        amplitude = scenarios.PAPER_STEP_AMPLITUDE_M[case.plant]
        coeffs = named_coefficients(case.plant)
        p_eq = float(equilibrium_pressure(amplitude, coeffs, self.defaults.mass_kg).pressure_pa)
        delta = -float(spec.nominal.acceleration(amplitude, 0.0, p_eq, 1)[()])  # plant: 0 at rest
        controller, _ = build(spec, 1, 1.0 / case.rate_hz)
        out = controller.update(
            ControlInput(amplitude, 0.0, 0.0, amplitude, 0.0, p_eq, 0.0 if spec.uses_observer
                         else None)
        )
        k = float(out.gain_mps2[0])
        return spec.smc.boundary_layer_mps * delta / (spec.smc.lambda_per_s * k)


def log(message: str) -> None:
    print(f"[reproduce_paper] {message}", file=sys.stderr, flush=True)


# --- derived numbers -------------------------------------------------------------------------


def signed_static_error_m(result: SimulationResult) -> float:
    """Mean of e = x - x_d [m] over the last second (the CLI reports its absolute value)."""
    t = result.t_s
    late = t >= t[-1] - STEADY_WINDOW_S - 1e-9
    return float(np.mean(result.position_m[0, late] - result.reference_m[late]))


def metric(result: SimulationResult, key: str) -> float:
    return float(result.metrics.values[key][0])


# --- figures ---------------------------------------------------------------------------------


def _finish(fig: plt.Figure, path: Path, dpi: int) -> None:
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    log(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")


def figure_steps(runner: Runner, path: Path, dpi: int) -> None:
    """Fig. 10: steps on C1/C2/C3, SMC vs SMCBNDO at the paper's Gamma = 2 m/s."""
    window_s = 1.0
    fig, axes = plt.subplots(3, 3, figsize=(13, 9), sharex=True, constrained_layout=True)
    for col, plant in enumerate(STEP_PLANTS):
        amplitude_mm = 1e3 * scenarios.PAPER_STEP_AMPLITUDE_M[plant]
        zoom = 0.0
        for kind in ("smc", "smcbndo"):
            r = runner[make_case("step", plant, kind)]
            t = r.t_s
            keep = t <= window_s + 1e-9
            e_mm = 1e3 * (r.position_m[0] - r.reference_m)
            static_mm = 1e3 * signed_static_error_m(r)
            shown = f"{static_mm:+.3f} mm" if abs(static_mm) >= 5e-4 else "< 0.001 mm"
            label = f"{LABELS[kind]} (static error {shown})"
            axes[0, col].plot(t[keep], 1e3 * r.position_m[0, keep], color=COLORS[kind],
                              label=label)
            axes[1, col].plot(t[keep], e_mm[keep], color=COLORS[kind], label=LABELS[kind])
            tick = r.tick_t_s <= window_s + 1e-9
            axes[2, col].step(r.tick_t_s[tick], 1e-3 * r.command_pa[0, tick], where="post",
                              color=COLORS[kind], label=LABELS[kind])
            zoom = max(zoom, abs(static_mm))
        axes[0, col].plot(t[keep], 1e3 * r.reference_m[keep], "--", color=COLORS["ref"],
                          label=f"reference ({amplitude_mm:g} mm step)")
        axes[0, col].set_title(f"{plant}: {amplitude_mm:g} mm step, Gamma = 2 m/s")
        axes[0, col].set_ylabel("position x [mm]")
        axes[0, col].legend(loc="lower right", fontsize=8)
        lim = max(3.0 * zoom, 0.2)
        axes[1, col].set_ylim(-lim, lim)
        axes[1, col].axhline(0.0, color="0.6", linewidth=0.8)
        axes[1, col].set_ylabel("tracking error e = x - x_d [mm]")
        axes[1, col].set_title("tracking error (zoomed: the step transient is clipped)",
                               fontsize=9)
        axes[1, col].legend(loc="upper right", fontsize=8)
        axes[2, col].set_ylabel("pressure command [kPa]")
        axes[2, col].set_xlabel("time t [s]")
        axes[2, col].legend(loc="lower right", fontsize=8)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fig. 10 reproduced: step responses in paper mode (plant and controller 1 kHz, "
                 "ideal measurement), first 1 s of 5 s runs")
    _finish(fig, path, dpi)


def figure_gamma(runner: Runner, path: Path, dpi: int) -> None:
    """Static step error against Gamma, SMC and SMCBNDO, the three plants (linear and log)."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), constrained_layout=True)
    markers = {"C1": "o", "C2": "s", "C3": "^"}
    worst_ndo_mm = 0.0
    for plant in STEP_PLANTS:
        for kind in ("smc", "smcbndo"):
            runs = [runner[make_case("step", plant, kind, g)] for g in GAMMAS]
            errors = np.array([1e3 * abs(signed_static_error_m(r)) for r in runs])
            if kind == "smcbndo":
                worst_ndo_mm = max(worst_ndo_mm, float(errors.max()))
            label = (f"{LABELS[kind]}, {plant} "
                     f"({1e3 * scenarios.PAPER_STEP_AMPLITUDE_M[plant]:g} mm step)")
            for ax in axes:
                ax.plot(GAMMAS, errors, marker=markers[plant], color=COLORS[kind],
                        linestyle="-" if kind == "smc" else ":", label=label)
    for ax in axes:
        ax.axvline(PAPER_GAMMA["step"], color="0.5", linestyle="--", linewidth=0.8)
        ax.set_xlabel("boundary layer Gamma [m/s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("static error |x - x_d|, mean over the last 1 s [mm]")
    axes[0].set_title("linear scale (dashed: the paper's Gamma = 2 m/s)")
    axes[0].legend(fontsize=8)
    axes[1].set_xscale("log")
    axes[1].set_yscale("log")
    axes[1].set_ylabel("static error |x - x_d| [mm] (log scale)")
    axes[1].set_ylim(1e-5, 20.0)
    axes[1].set_title("log-log: SMC's slope ~ 1, e proportional to Gamma")
    note = ("SMCBNDO: a few um where the mass sticks in Coulomb friction (spurious\n"
            "RK4 velocity at rest, PAPER_REPRODUCTION.md), else ~1e-14 mm, below the axis")
    axes[1].text(0.02, 0.02, note, transform=axes[1].transAxes, fontsize=8,
                 color=COLORS["smcbndo"], bbox={"facecolor": "white", "edgecolor": "none"})
    fig.suptitle("Fig. 10's claim in paper mode: SMC's static step error grows with Gamma, "
                 f"SMCBNDO removes it (SMCBNDO <= {1e3 * worst_ndo_mm:.1f} um at every Gamma)")
    _finish(fig, path, dpi)


def _sine_case(kind: str, gain: float, rate_hz: float = PAPER_RATE_HZ) -> Case:
    return make_case("sine", SINE_PLANT, kind, gain=gain, rate_hz=rate_hz)


def _sine_label(kind: str, gain: float) -> str:
    return f"{LABELS[kind]}, F* = {gain:g}|f|, B* = {gain:g}"


def figure_sine(runner: Runner, path: Path, dpi: int, smc_gain: float, title: str) -> None:
    """Figs. 11/12: reference vs position, tracking error, pressure command."""
    runs = [("smc", smc_gain), ("smcbndo", 0.5)]
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, constrained_layout=True)
    for kind, gain in runs:
        r = runner[_sine_case(kind, gain)]
        rms_mm = 1e3 * metric(r, "rms_error_m")
        label = f"{_sine_label(kind, gain)} (rms error {rms_mm:.3f} mm)"
        axes[0].plot(r.t_s, 1e3 * r.position_m[0], color=COLORS[kind], label=label)
        axes[1].plot(r.t_s, 1e3 * (r.position_m[0] - r.reference_m), color=COLORS[kind],
                     label=label)
        axes[2].plot(r.tick_t_s, 1e-3 * r.command_pa[0], color=COLORS[kind],
                     label=f"{_sine_label(kind, gain)} "
                     f"(total variation {1e-3 * metric(r, 'pressure_tv_pa'):.0f} kPa)")
    axes[0].plot(r.t_s, 1e3 * r.reference_m, "--", color=COLORS["ref"],
                 label="reference x_d, eq. 45")
    axes[0].set_ylabel("position x [mm]")
    axes[1].axhline(0.0, color="0.6", linewidth=0.8)
    axes[1].set_ylabel("tracking error e = x - x_d [mm]")
    axes[2].set_ylabel("pressure command [kPa]")
    axes[2].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(title)
    _finish(fig, path, dpi)


def figure_sine_error(runner: Runner, path: Path, dpi: int) -> None:
    """Fig. 13: tracking error, SMC at F* = B* = 0.9 and SMCBNDO at 0.5 (and SMC at 0.5)."""
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True, constrained_layout=True)
    for ax, runs in zip(axes, ([("smc", 0.5), ("smc", 0.9), ("smcbndo", 0.5)],
                               [("smc", 0.9), ("smcbndo", 0.5)]), strict=True):
        for kind, gain in runs:
            r = runner[_sine_case(kind, gain)]
            style = ":" if (kind, gain) == ("smc", 0.5) else "-"
            ax.plot(r.t_s, 1e3 * (r.position_m[0] - r.reference_m), style,
                    color="tab:orange" if style == ":" else COLORS[kind],
                    label=f"{_sine_label(kind, gain)} "
                    f"(rms {1e3 * metric(r, 'rms_error_m'):.3f} mm)")
        ax.axhline(0.0, color="0.6", linewidth=0.8)
        ax.set_ylabel("tracking error e = x - x_d [mm]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[0].set_title("all three runs (SMC at 0.5 for scale)")
    axes[1].set_title("as Fig. 13: SMC with F* = B* = 0.9 against SMCBNDO with 0.5")
    axes[1].set_xlabel("time t [s]")
    fig.suptitle("Fig. 13 reproduced: eq. 45 sine tracking error on C1, paper mode, "
                 "Gamma = 10 m/s")
    _finish(fig, path, dpi)


def figure_sine_gain(runner: Runner, path: Path, dpi: int) -> None:
    """Fig. 14: switching gain k over time."""
    fig, ax = plt.subplots(figsize=(10, 5), constrained_layout=True)
    for kind, gain in (("smc", 0.9), ("smcbndo", 0.5), ("smc", 0.5)):
        r = runner[_sine_case(kind, gain)]
        dotted = (kind, gain) == ("smc", 0.5)
        ax.plot(r.tick_t_s, r.gain_mps2[0], ":" if dotted else "-",
                color="tab:orange" if dotted else COLORS[kind],
                label=f"{_sine_label(kind, gain)} (mean k {np.mean(r.gain_mps2[0]):.0f} m/s^2)")
    ax.set_yscale("log")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("switching gain k [m/s^2] (log scale)")
    ax.set_title("Fig. 14 reproduced: control gain k on the eq. 45 sine, C1, paper mode")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    _finish(fig, path, dpi)


def figure_chattering(runner: Runner, path: Path, dpi: int) -> None:
    """SMC at F* = B* = 0.9 on the sine: pressure command at decreasing controller rates."""
    rates = (PAPER_RATE_HZ, *SLOW_RATES_HZ)
    fig, axes = plt.subplots(len(rates), 2, figsize=(13, 10), sharex="col",
                             constrained_layout=True)
    for row, rate in enumerate(rates):
        for col, (kind, gain) in enumerate((("smc", 0.9), ("smcbndo", 0.5))):
            r = runner[_sine_case(kind, gain, rate)]
            ax = axes[row, col]
            ax.plot(r.tick_t_s, 1e-3 * r.command_pa[0], color=COLORS[kind], linewidth=0.7)
            ax.set_title(
                f"{_sine_label(kind, gain)} at {rate:g} Hz ({1e3 / rate:g} ms): "
                f"TV {1e-3 * metric(r, 'pressure_tv_pa'):.0f} kPa, "
                f"rms error {1e3 * metric(r, 'rms_error_m'):.2f} mm", fontsize=9)
            ax.set_ylabel("pressure command [kPa]")
            ax.set_ylim(-10, 310)
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    fig.suptitle("Chattering of the high-gain SMC vs the controller sample time (ideal "
                 "measurement, C1, eq. 45 sine, Gamma = 10 m/s)\n"
                 "TV = total variation of the command, sum |P[k] - P[k-1]|; the smooth sine "
                 "command alone has TV ~ 250 kPa")
    _finish(fig, path, dpi)


# --- metrics tables --------------------------------------------------------------------------


def _mm(value_m: float, digits: int = 3) -> str:
    return f"{1e3 * value_m:.{digits}f}"


def _cell(text: str) -> str:
    """Text for a markdown table cell (a bare | would end the cell)."""
    return text.replace("|", "\\|")


def _opt(value: float, fmt: str) -> str:
    return "never" if not np.isfinite(value) else format(value, fmt)


def metrics_markdown(runner: Runner) -> str:
    lines = [
        "# Paper reproduction: metrics",
        "",
        "Generated by `scripts/reproduce_paper.py`; do not edit by hand (re-run the script). "
        "Discussion: `docs/PAPER_REPRODUCTION.md`.",
        "",
        "Paper mode: plant (RK4) and controller at 1 kHz, ideal measurement (exact x, x', P; no "
        "valve), M = 1 kg, friction of eq. 44 (opposing the motion) as the plant's disturbance, "
        "controllers' model = eqs. 8-11, parameters of section 6.1 "
        "(`pam_controller/config/sim_defaults_ideal.yaml`). Gamma is in m/s (the paper's numbers "
        "read as m/s). Static error = mean of e = x - x_d over the last 1 s of a 5 s run (the "
        "CLI's `steady_state_error_m` is its absolute value). TV = total variation of the "
        "pressure command, sum |P[k] - P[k-1]|. Reversals = command reversals per second over "
        "the last 2 s (increments >= 500 Pa; > 10 /s = chattering).",
        "",
        "## Fig. 10: static step error [mm] against Gamma",
        "",
        "Steps of 15 / 5 / 30 mm on C1 / C2 / C3; lambda = 150 1/s, eta = 0.2 m/s^2, "
        "F* = 0.3 |f_hat|, B* = 0.3, Dmax = 0.1 |d_hat| (SMCBNDO), observer c2 = 30 N s/m.",
        "",
        "| Gamma [m/s] | " + " | ".join(f"{p} SMC | {p} SMCBNDO" for p in STEP_PLANTS) + " |",
        "| ---: | " + " | ".join("---: | ---:" for _ in STEP_PLANTS) + " |",
    ]
    for g in GAMMAS:
        cells = []
        for plant in STEP_PLANTS:
            for kind in ("smc", "smcbndo"):
                e = signed_static_error_m(runner[make_case("step", plant, kind, g)])
                cells.append(f"{1e3 * e:+.4f}" if kind == "smc" else f"{1e3 * e:+.1e}")
        bold = "**" if g == PAPER_GAMMA["step"] else ""
        lines.append(f"| {bold}{g:g}{bold} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Fig. 10: SMC details",
        "",
        "|e| / Gamma shows the proportionality; the estimate is the first-order static error "
        "Gamma delta / (lambda k), delta = plant minus model acceleration at rest at the target "
        "with the plant's equilibrium pressure, k the gain there.",
        "",
        "| plant | Gamma [m/s] | static error [mm] | abs(e) / Gamma [mm/(m/s)] | estimate [mm] | "
        "settling 2 % [s] | overshoot [%] | TV [kPa] | peak P [kPa] | command p2p last 2 s "
        "[kPa] |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for plant in STEP_PLANTS:
        for g in GAMMAS:
            case = make_case("step", plant, "smc", g)
            r = runner[case]
            e = signed_static_error_m(r)
            lines.append(
                f"| {plant} | {g:g} | {1e3 * e:+.4f} | {1e3 * abs(e) / g:.4f} | "
                f"{1e3 * runner.static_error_prediction(case):+.4f} | "
                f"{_opt(metric(r, 'settling_time_s'), '.3f')} | "
                f"{metric(r, 'overshoot_pct'):.2f} | {1e-3 * metric(r, 'pressure_tv_pa'):.1f} | "
                f"{1e-3 * metric(r, 'peak_pressure_pa'):.1f} | "
                f"{1e-3 * metric(r, 'command_p2p_last2s_pa'):.3f} |"
            )
    lines += [
        "",
        "## Figs. 11-14: eq. 45 sine on C1 (Gamma = 10 m/s)",
        "",
        "Errors over t >= 1 s of a 10 s run. k = the switching gain of eqs. 19 / 39.",
        "",
        "| controller | F*/abs(f_hat) = B* | rms error [mm] | max abs(e) [mm] | mean k [m/s^2] | "
        "max k [m/s^2] | TV [kPa] | reversals [1/s] |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for kind in ("smc", "smcbndo"):
        for gain in SINE_GAINS:
            r = runner[_sine_case(kind, gain)]
            lines.append(
                f"| {LABELS[kind]} | {gain:g} | {_mm(metric(r, 'rms_error_m'))} | "
                f"{_mm(metric(r, 'max_abs_error_m'))} | {np.mean(r.gain_mps2[0]):.0f} | "
                f"{np.max(r.gain_mps2[0]):.0f} | {1e-3 * metric(r, 'pressure_tv_pa'):.0f} | "
                f"{r.metrics.reversals_per_s[0]:g} |"
            )
    lines += [
        "",
        "## Chattering against the controller sample time (ideal measurement, plant 1 kHz)",
        "",
        "Not a paper-mode result: the same runs with the controller at 500 / 250 / 125 Hz "
        "(125 Hz = the 8 ms \"simulation interval\" section 6.1 states). On the sine, the "
        "command's own swing is ~50 kPa peak-to-peak and its TV ~250 kPa; more is chattering.",
        "",
        "| run | rate [Hz] | rms or static error [mm] | TV [kPa] | command p2p last 2 s [kPa] | "
        "reversals [1/s] |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for case in chattering_cases():
        r = runner[case]
        if case.scenario == "sine":
            name = _cell(f"sine, {_sine_label(case.kind, case.gain)}")
            err = _mm(metric(r, "rms_error_m"))
        else:
            name = f"step C1, {LABELS[case.kind]}, Gamma = {case.gamma:g} m/s"
            err = f"{1e3 * signed_static_error_m(r):+.3f}"
        lines.append(
            f"| {name} | {case.rate_hz:g} | {err} | {1e-3 * metric(r, 'pressure_tv_pa'):.0f} | "
            f"{1e-3 * metric(r, 'command_p2p_last2s_pa'):.1f} | "
            f"{r.metrics.reversals_per_s[0]:g} |"
        )
    lines += [
        "",
        "## Gamma unit: the paper's numbers read as mm/s instead of m/s",
        "",
        "Paper mode with Gamma = 0.002 m/s (steps) and 0.01 m/s (sine): the alternative reading "
        "of section 6.1's Gamma = 2 and 10 (`pam_controller.smc.paper_boundary_layer_mps(g, "
        "reading=\"mm\")`).",
        "",
        "| run | Gamma [m/s] | rms or static error [mm] | TV [kPa] | command p2p last 2 s [kPa] | "
        "reversals [1/s] |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for case in unit_cases():
        r = runner[case]
        if case.scenario == "sine":
            name = _cell(f"sine C1, {_sine_label(case.kind, case.gain)}")
            err = _mm(metric(r, "rms_error_m"))
        else:
            name = f"step C1, {LABELS[case.kind]}"
            err = f"{1e3 * signed_static_error_m(r):+.4f}"
        lines.append(
            f"| {name} | {case.gamma:g} | {err} | {1e-3 * metric(r, 'pressure_tv_pa'):.0f} | "
            f"{1e-3 * metric(r, 'command_p2p_last2s_pa'):.1f} | "
            f"{r.metrics.reversals_per_s[0]:g} |"
        )
    lines += [
        "",
        "## Commands",
        "",
        "Each run above, as `scripts/simulate` (same metrics, JSON on stdout):",
        "",
        "```",
        *(case.command() for case in runner.results),
        "```",
        "",
    ]
    return "\n".join(lines)


# --- cases -----------------------------------------------------------------------------------


def step_cases() -> list[Case]:
    """Paper-mode steps: the Gamma sweep (2 = the paper's value), both controllers."""
    return [make_case("step", p, k, g) for p in STEP_PLANTS for k in ("smc", "smcbndo")
            for g in GAMMAS]


def sine_cases() -> list[Case]:
    return [_sine_case(k, g) for k in ("smc", "smcbndo") for g in SINE_GAINS]


def chattering_cases() -> list[Case]:
    cases = [_sine_case(k, g, rate) for rate in (PAPER_RATE_HZ, *SLOW_RATES_HZ)
             for k, g in (("smc", 0.5), ("smc", 0.9), ("smcbndo", 0.5))]
    return cases + [make_case("step", "C1", k, g, rate_hz=125.0)
                    for k, g in (("smc", 2.0), ("smc", 5.0), ("smcbndo", 2.0))]


def unit_cases() -> list[Case]:
    """The paper's Gamma read in mm/s instead (Gamma = 2 -> 0.002 m/s, 10 -> 0.01 m/s)."""
    mm = {s: paper_boundary_layer_mps(g, reading="mm") for s, g in DEFAULT_GAMMA.items()}
    return [
        make_case("step", "C1", "smc", mm["step"]),
        make_case("step", "C1", "smcbndo", mm["step"]),
        make_case("sine", SINE_PLANT, "smc", mm["sine"]),
        make_case("sine", SINE_PLANT, "smc", mm["sine"], 0.9),
        make_case("sine", SINE_PLANT, "smcbndo", mm["sine"]),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--figures-dir", type=Path, default=ROOT / "docs" / "figures",
                        help="where the PNGs go (default docs/figures)")
    parser.add_argument("--metrics", type=Path, default=ROOT / "docs" / "paper_metrics.md",
                        help="markdown file of the tables (default docs/paper_metrics.md)")
    parser.add_argument("--dpi", type=int, default=110, help="PNG resolution [dots per inch]")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    runner = Runner()
    runner.run_all([*step_cases(), *sine_cases(), *chattering_cases(), *unit_cases()])
    args.figures_dir.mkdir(parents=True, exist_ok=True)
    out = args.figures_dir
    figure_steps(runner, out / "paper_fig10_steps.png", args.dpi)
    figure_gamma(runner, out / "paper_fig10_gamma.png", args.dpi)
    figure_sine(runner, out / "paper_fig11_sine_low_gain.png", args.dpi, 0.5,
                "Fig. 11 reproduced: eq. 45 sine on C1, paper mode, Gamma = 10 m/s, "
                "F* = 0.5|f|, B* = 0.5 for both")
    figure_sine(runner, out / "paper_fig12_sine_high_gain.png", args.dpi, 0.9,
                "Fig. 12 reproduced: eq. 45 sine on C1, paper mode, Gamma = 10 m/s, "
                "SMC with F* = 0.9|f|, B* = 0.9")
    figure_sine_error(runner, out / "paper_fig13_sine_error.png", args.dpi)
    figure_sine_gain(runner, out / "paper_fig14_sine_gain.png", args.dpi)
    figure_chattering(runner, out / "paper_chattering_rate.png", args.dpi)
    args.metrics.parent.mkdir(parents=True, exist_ok=True)
    args.metrics.write_text(metrics_markdown(runner), encoding="utf-8")
    log(f"wrote {args.metrics}")
    log(f"done in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
