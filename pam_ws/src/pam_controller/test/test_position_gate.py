"""Position plausibility gate: known answers, clean plant trajectories never refused, isolated
spikes always refused, a refusal leaves the tracker's state as it was, re-acquisition, and the
offline simulator with LVDT spikes (the stroke holds)."""

import math

import numpy as np
import pytest

from pam_controller.position_gate import (
    PositionGate,
    default_bound_m,
    gated_velocity,
    hard_acceleration_limit_mps2,
)
from pam_controller.sim import closed_loop, defaults, scenarios
from pam_controller.velocity import VelocityEstimator
from pam_model.coefficients import NOMINAL, named_coefficients
from pam_model.hardware import LvdtSensor
from pam_model.model import contractile_force, equilibrium_pressure
from pam_model.plant import PlantBatch

DT = 0.008
BOUND = default_bound_m(DT)
STROKE_M = 0.05  # 25 % of the muscle's 0.2 m length


def gate_run(samples, n=1, max_consecutive=3):
    """Gate + tracker over samples (T, N): (velocities, accepted, gate, tracker)."""
    gate = PositionGate(DT, max_consecutive=max_consecutive, n=n)
    est = VelocityEstimator(DT, n)
    est.reset(position_m=samples[0], velocity_mps=0.0)
    vs, acc = [], []
    for y in samples:
        v, a = gated_velocity(gate, est, np.asarray(y, dtype=float))
        vs.append(v)
        acc.append(a)
    return np.array(vs), np.array(acc), gate, est


def test_default_bound_known_answer():
    # 50 m/s^2 * (8 ms)^2 + 6 sqrt(6) 10 um
    assert default_bound_m(DT) == pytest.approx(0.0032 + 6.0 * math.sqrt(6.0) * 10e-6, rel=1e-12)
    assert PositionGate(DT).bound_m == default_bound_m(DT)
    assert default_bound_m(0.004) < default_bound_m(DT)  # faster sampling, tighter gate


def test_hard_limit_is_above_the_spikes_it_cannot_refuse():
    # F(450 kPa) = -103.356 + 0.00071975 * 450e3 = 220.53 N -> 210.72 m/s^2 at 1 kg.
    tension = float(contractile_force(450e3, NOMINAL))
    a = hard_acceleration_limit_mps2(tension, 1.0)
    assert a == pytest.approx(220.529118 - 9.81, rel=1e-6)
    assert a * DT * DT > 0.005  # why the gate uses the plausible, not the hard, limit
    assert hard_acceleration_limit_mps2(1.0, 1.0) == 9.81  # free fall when the muscle is slack


def _sim(scenario, plant, controller="smcbndo", seed=0, **kw):
    sd = defaults.load_defaults(defaults.default_file(False)).at_rate(125.0)
    return closed_loop.simulate(
        scenarios.make_scenario(scenario, None, plant), named_coefficients(plant),
        sd.controller_spec(controller, scenario), controller_rate_hz=125.0,
        duration_s=kw.pop("duration_s", scenarios.DEFAULT_DURATION_S[scenario]),
        hardware=sd.hardware, mass_kg=sd.mass_kg, command_delay_s=sd.command_delay_s,
        disturbance_delay_ticks=sd.disturbance_delay_ticks, seed=seed, **kw)


@pytest.mark.parametrize("scenario,plant", [("step", "C1"), ("step", "C3"), ("sine", "C1"),
                                            ("sine", "C3"), ("exercise", "C1"),
                                            ("exercise", "nominal")])
def test_clean_closed_loop_runs_are_never_refused_and_unchanged(scenario, plant):
    gated = _sim(scenario, plant, record="none")
    assert gated.gate_refused.tolist() == [0] and gated.gate_restarts.tolist() == [0]
    plain = _sim(scenario, plant, record="none", gate_max_acceleration_mps2=math.inf)
    assert gated.metrics.values.keys() == plain.metrics.values.keys()
    for key, value in gated.metrics.values.items():  # the gate changes nothing on clean data
        np.testing.assert_array_equal(value, plain.metrics.values[key], err_msg=key)


@pytest.mark.parametrize("drop_n", [5.0, 20.0, -20.0])
def test_load_drop_is_never_refused(drop_n):
    """A load of |drop_n| N hanging on the muscle (held at equilibrium by its pressure) drops off
    at once (negative: a load is hooked on): an acceleration step of drop_n / M."""
    c = named_coefficients("C1")
    load = abs(drop_n) if drop_n > 0 else 0.0
    x0 = 0.02
    mass = 1.0 + load / 9.81
    p = float(equilibrium_pressure(x0, c, mass).pressure_pa)
    plant = PlantBatch(c, mass_kg=mass, friction=True, x0=x0)
    lvdt = LvdtSensor(1, seed=3)
    samples = []
    for k in range(250):
        if k == 50:
            plant.mass_kg = 1.0 if drop_n > 0 else 1.0 + (-drop_n) / 9.81
        for _ in range(8):
            plant.step(p, 0.001)
        samples.append(lvdt.measure(plant.position))
    _, accepted, gate, _ = gate_run(np.array(samples))
    assert accepted.all() and gate.refused[0] == 0


def _clean_measurements():
    r = _sim("step", "C3", duration_s=3.0, seed=5)
    return r.measured_position_m[0]


def test_isolated_spikes_at_or_above_the_bound_plus_motion_are_always_refused():
    y = _clean_measurements()
    # The clean innovation (second difference) of this run: 30 mm step, the largest scenario.
    margin = np.abs(np.diff(y, 2)).max()
    assert margin < 0.5 * BOUND
    rng = np.random.default_rng(0)
    for _ in range(40):
        k = int(rng.integers(5, len(y) - 5))
        size = BOUND + margin + float(rng.uniform(0.0, 0.02))
        spiky = y.copy()
        spiky[k] += size * rng.choice([-1.0, 1.0])
        _, accepted, gate, _ = gate_run(spiky[:, None])
        assert not accepted[k] and accepted[np.arange(len(y)) != k].all()
        assert gate.refused[0] == 1 and gate.restarts[0] == 0


def test_the_state_after_a_refusal_equals_the_state_before_it():
    rng = np.random.default_rng(1)
    est = VelocityEstimator(DT, n=3)
    gate = PositionGate(DT, max_consecutive=1, n=3)
    for k in range(30):
        gated_velocity(gate, est, 0.01 + 0.05 * DT * k + 1e-5 * rng.standard_normal(3))
    x0, v0 = est.position, est.velocity
    pred0 = est.predicted_position()
    spike = pred0 + np.array([0.004, -0.006, 0.0])  # row 2: a plausible sample
    _, accepted = gated_velocity(gate, est, spike)
    assert accepted.tolist() == [False, False, True]
    np.testing.assert_array_equal(est.position[:2], x0[:2])
    np.testing.assert_array_equal(est.velocity[:2], v0[:2])
    assert gate.refused.tolist() == [1, 1, 0]
    # The next prediction of a refused row spans both periods.
    np.testing.assert_allclose(est.predicted_position()[:2], x0[:2] + 2 * DT * v0[:2], rtol=1e-15)


def test_a_refused_sample_leaves_no_trace_in_the_velocity():
    """Known answer: a refused spike gives the same velocity as the same run with that sample
    lost, updated over two periods (2 dt)."""
    t = DT * np.arange(400)
    y = 0.01 + 0.03 * t
    spiky = y.copy()
    spiky[200] += 0.008
    v, accepted, _, _ = gate_run(spiky[:, None])
    assert not accepted[200] and accepted.sum() == 399
    np.testing.assert_allclose(v[-1], 0.03, rtol=1e-9)  # the ramp's velocity, exact


def test_two_implausible_samples_in_a_row_restart_the_tracker_without_a_velocity_kick():
    y = np.concatenate([np.full(20, 0.01), np.full(20, 0.02)])  # a real 10 mm jump (e.g. offset)
    v, accepted, gate, est = gate_run(y[:, None], max_consecutive=1)
    assert not accepted[20] and accepted[21]  # refused once, then re-acquired
    assert gate.restarts[0] == 1 and gate.refused[0] == 1
    assert np.abs(v).max() == 0.0  # never differentiated
    assert est.position[0] == pytest.approx(0.02)


def test_max_consecutive_zero_restarts_at_once_and_non_finite_is_refused():
    y = np.array([0.01, 0.01, 0.02, 0.02])
    _, accepted, gate, _ = gate_run(y[:, None], max_consecutive=0)
    assert accepted.all() and gate.restarts[0] == 1
    gate = PositionGate(DT, max_consecutive=1)
    est = VelocityEstimator(DT)
    est.reset(0.0)
    for _ in range(3):
        _, acc = gated_velocity(gate, est, np.array([np.nan]))
        assert not acc[0]  # NaN never restarts the tracker
    assert gate.restarts[0] == 0 and gate.longest_run[0] == 3


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_bad_parameters_are_refused_by_name(bad):
    with pytest.raises(ValueError, match="max_acceleration_mps2"):
        PositionGate(DT, bad)
    with pytest.raises(ValueError, match="dt_s"):
        PositionGate(bad)
    with pytest.raises(ValueError, match="max_consecutive"):
        PositionGate(DT, max_consecutive=-1)


class _SpikyLvdt(LvdtSensor):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.faults.set(spike_probability=0.2, spike_magnitude_m=0.005)


def test_lvdt_spikes_in_the_simulator_are_refused_and_the_muscle_stays_in_its_stroke(
        monkeypatch):
    monkeypatch.setattr(closed_loop, "LvdtSensor", _SpikyLvdt)
    gated = _sim("sine", "C1", duration_s=10.0)
    plain = _sim("sine", "C1", duration_s=10.0, gate_max_acceleration_mps2=math.inf)
    n_ticks = gated.measured_position_m.shape[1]
    assert 0.1 < gated.gate_refused[0] / n_ticks < 0.25  # 0.2 spikes a sample injected
    assert gated.gate_restarts[0] <= 0.01 * n_ticks
    assert gated.command_pa.max() <= 450e3
    rms = np.sqrt(np.mean((gated.position_m[0] - gated.reference_m) ** 2))
    rms_plain = np.sqrt(np.mean((plain.position_m[0] - plain.reference_m) ** 2))
    assert rms < 0.015 and rms < 0.8 * rms_plain  # 2.95 mm against 4.54 mm without the gate
