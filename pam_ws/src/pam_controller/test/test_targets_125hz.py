"""The 125 Hz targets (issue "125 Hz, for real") on the shipped defaults, as ``scripts/simulate``
runs them: ``config/sim_defaults_ideal.yaml`` (its ``rates: 125.0`` entry) with ``--ideal`` and
``config/sim_defaults_hardware.yaml`` without, controller at 125 Hz, plant 1 kHz, seed 0.
docs/TUNING_125HZ.md derives the defaults and reports the numbers (scripts/tune_125hz.py).

Several plants share one ``simulate`` call (the batch axis). In ideal mode every row equals the
single-plant CLI run exactly; in hardware mode each row gets its own sensor-noise stream, so a
batched row differs from the CLI's single-plant run by a few per cent (same seed, other row).

Targets that are not met at 125 Hz are written as ``xfail(strict=True)`` with the target itself
(they turn into failures once met, so the doc gets updated), next to a regression bound on what
is achieved; TUNING_125HZ.md shows why (the K break: the acceleration jumps across p_break and an
8 ms zero-order hold cannot average it finer; in ideal mode the look-ahead gap command meets the
C2 and Monte Carlo targets, the hardware C2 stretch goal is still open).
"""

import dataclasses

import numpy as np
import pytest

from pam_controller.sim import closed_loop, defaults, scenarios
from pam_model.coefficients import NAMED_SETS, CoefficientBatch, perturbed_batch

RATE_HZ = 125.0
PLANTS = ("nominal", "C1", "C2", "C3")


def shipped(ideal: bool) -> defaults.SimDefaults:
    return defaults.load_defaults(defaults.default_file(ideal)).at_rate(RATE_HZ)


def run(kind, scenario, plants, ideal, seed=0):
    """BatchMetrics of one batched run with the shipped defaults (as the CLI)."""
    d = shipped(ideal)
    if isinstance(plants, CoefficientBatch):
        batch, name = plants, "nominal"
    else:
        batch, name = CoefficientBatch.stack([NAMED_SETS[p] for p in plants]), plants[0]
    spec = d.controller_spec(kind, scenario)
    spec = dataclasses.replace(spec, pid=spec.pid.replace(dt_s=1.0 / RATE_HZ))
    return closed_loop.simulate(
        scenarios.make_scenario(scenario, None, name), batch, spec, controller_rate_hz=RATE_HZ,
        duration_s=scenarios.DEFAULT_DURATION_S[scenario], hardware=None if ideal else d.hardware,
        mass_kg=d.mass_kg, plant_rate_hz=d.plant_rate_hz, plant_substeps=d.plant_substeps,
        command_delay_s=0.0 if ideal else d.command_delay_s,
        disturbance_delay_ticks=0 if ideal else d.disturbance_delay_ticks,
        seed=seed, record="none").metrics


@pytest.fixture(scope="module")
def ideal_steps():
    """The paper's steps (15/5/30 mm on C1/C2/C3, 15 mm on nominal): one run per amplitude."""
    return {p: run("smcbndo", "step", [p], True) for p in PLANTS}


@pytest.fixture(scope="module")
def ideal_sine():
    m = run("smcbndo", "sine", list(PLANTS), True)
    return dict(zip(PLANTS, m.values["rms_error_m"], strict=True))


@pytest.fixture(scope="module")
def ideal_monte_carlo():
    """``--monte-carlo 100 --seed 0 --plant nominal``: the CLI's plant draw, one batched call."""
    rng = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(2,)))
    return run("smcbndo", "sine", perturbed_batch(NAMED_SETS["nominal"], 100, 0.2, rng), True)


@pytest.fixture(scope="module")
def hardware_sine():
    out = {}
    for kind in ("smcbndo", "smc", "pid"):
        m = run(kind, "sine", list(PLANTS), False)
        assert not m.diverged.any()
        out[kind] = dict(zip(PLANTS, m.values["rms_error_m"], strict=True))
    return out


def test_the_125hz_entry_is_used_and_paper_mode_keeps_the_paper_values():
    ideal = defaults.load_defaults(defaults.IDEAL_DEFAULTS)
    assert ideal.smc["smcbndo"]["step"].lambda_per_s == 150.0  # paper mode, 1 kHz
    assert ideal.at_rate(1000.0) is ideal
    tuned = ideal.at_rate(RATE_HZ).smc["smcbndo"]["step"]
    assert tuned.lambda_per_s != 150.0 and tuned.break_aware


@pytest.mark.parametrize("plant", PLANTS)
def test_ideal_static_step_error_and_no_limit_cycle(ideal_steps, plant):
    m = ideal_steps[plant]
    assert not m.diverged[0]
    assert m.values["steady_state_error_m"][0] <= 0.05e-3
    assert m.values["command_p2p_last2s_pa"][0] < 2.0e3


@pytest.mark.parametrize("plant", ["nominal", "C1", "C3"])
def test_ideal_sine_rms(ideal_sine, plant):
    assert ideal_sine[plant] <= 0.15e-3


def test_ideal_sine_rms_c2_target(ideal_sine):
    """C2's sine crosses the K break into positions no pressure holds (22-46 mm); the look-ahead
    gap command (smc.gap_lookahead, TUNING_125HZ.md section 6) meets the target."""
    assert ideal_sine["C2"] <= 0.15e-3


def test_ideal_sine_rms_c2_achieved(ideal_sine):
    assert ideal_sine["C2"] <= 0.145e-3  # measured 0.138 mm (sigma-delta modulator: 0.29 mm)


def test_ideal_monte_carlo_none_diverges(ideal_monte_carlo):
    assert ideal_monte_carlo.diverged.sum() == 0
    assert np.median(ideal_monte_carlo.values["rms_error_m"]) <= 0.06e-3


def test_ideal_monte_carlo_p95_target(ideal_monte_carlo):
    """32 of the 100 plants have a gap at the K break within the sine; met with the look-ahead."""
    assert np.quantile(ideal_monte_carlo.values["rms_error_m"], 0.95) <= 0.5e-3


def test_ideal_monte_carlo_p95_achieved(ideal_monte_carlo):
    assert np.quantile(ideal_monte_carlo.values["rms_error_m"], 0.95) <= 0.35e-3  # 0.325 mm


@pytest.mark.parametrize("plant", ["C1", "C3"])
def test_hardware_sine_rms(hardware_sine, plant):
    assert hardware_sine["smcbndo"][plant] <= 0.5e-3


@pytest.mark.parametrize("plant", ["C1", "C3"])
def test_hardware_smcbndo_better_than_smc(hardware_sine, plant):
    assert hardware_sine["smcbndo"][plant] < hardware_sine["smc"][plant]


def test_hardware_smcbndo_better_than_pid_on_c1(hardware_sine):
    assert hardware_sine["smcbndo"]["C1"] < 0.75 * hardware_sine["pid"]["C1"]  # ratio 0.57


def test_hardware_smcbndo_better_than_pid_on_c3(hardware_sine):
    """With the graph's delay modelled (simulation.command_delay_s), against PID's shipped tuning.

    At zero delay PID's feed-forward beat SMCBNDO on C3 (ratio 1.95, TUNING_125HZ.md). With the
    ~4 ms delay the shipped PID (L = 7.5, the only pressure-loop gain found that keeps PID bounded
    on C2) chatters and tracks C3 at ~1.6 mm; a PID with L = 2 would track C3 at 0.33 mm but
    diverges on C2. So this holds for PID's own default tuning, not for every PID: a delay-aware
    sweep found kp 5e5, kd 2e4 (C1 0.41, C3 0.19 mm in simulation, better than SMCBNDO), not
    shipped because it chattered in the two-chain graph (sim_defaults_hardware.yaml).
    """
    assert hardware_sine["smcbndo"]["C3"] < hardware_sine["pid"]["C3"]


@pytest.mark.xfail(strict=True, reason="stretch goal: with the valve lag C2 crosses the break "
                   "in a limit cycle")
def test_hardware_c2_sine_stretch(hardware_sine):
    assert hardware_sine["smcbndo"]["C2"] <= 0.5e-3
