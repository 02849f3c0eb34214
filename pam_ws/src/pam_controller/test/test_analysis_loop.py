"""The linearised sampled loop (pam_controller.analysis.loop, .linearise, .gap) against the
nonlinear controllers and plant it models, and its frequency and noise responses against brute
force."""

import dataclasses

import numpy as np
import pytest

from pam_controller.analysis import gap
from pam_controller.analysis.linearise import operating_point
from pam_controller.analysis.loop import (
    INPUTS,
    LoopSpec,
    PidLaw,
    SmcLaw,
    frequency_response,
    loop_system,
    noise_rms,
    reference_weights,
    sine_error_amplitude,
)
from pam_controller.interfaces import ControlInput
from pam_controller.nominal import NominalModel
from pam_controller.observer import NonlinearDisturbanceObserver
from pam_controller.pid import PidController, PidParams
from pam_controller.smc import SlidingModeController, SmcParams
from pam_controller.velocity import VelocityEstimator
from pam_model import model
from pam_model.coefficients import C1, C2, NOMINAL
from pam_model.hardware import ProportionalValve, ValveParams
from pam_model.plant import PlantBatch

DT = 0.008
X0 = 0.015
DX = 2e-5


def symmetric(c):
    """The set with the deflation damping line equal to the inflation one: the plant is then
    smooth at x' = 0 (no direction switch to linearise)."""
    return c.replace(B0d=c.B0i, B1d=c.B1i)


def nonlinear_response(plant, nominal, kind, hardware, smc=None, pid=None, a=60.0, ticks=60,
                       delay_steps=0, d_lag=0, velocity_hz=10.0):
    """x(t_k) - x0 of the real classes after a 20 um offset at equilibrium (friction off); with
    ``delay_steps`` ms of command delay and the d_hat of ``d_lag`` ticks before, as
    pam_controller.sim.closed_loop applies them."""
    p0 = float(model.equilibrium_pressure(X0, plant, 1.0).pressure_pa)
    body = PlantBatch(plant, friction=False, x0=X0)
    if kind == "pid":
        ctl = PidController(pid, nominal)
        ctl._integral[:] = p0  # feed-forward off: the integral holds the static pressure
    else:
        ctl = SlidingModeController(smc, nominal, use_observer=kind == "smcbndo")
    obs = (NonlinearDisturbanceObserver(None, a, DT, nominal, pressure_held=not hardware)
           if kind == "smcbndo" else None)
    if obs is not None:
        obs.reset(operating_point(plant, X0, 1, nominal=nominal).model_error_n)
    valve = ProportionalValve(1, ValveParams(), pressure_pa=p0) if hardware else None
    vel = VelocityEstimator(DT, 1, bandwidth_hz=velocity_hz) if hardware else None
    if vel is not None:
        vel.reset(position_m=X0, velocity_mps=0.0)
    held = np.array([p0])
    previous = held
    lagged = [np.array([obs.d_hat[0]]) if obs is not None else None] * d_lag
    out = []
    for k in range(ticks + 5):  # 5 ticks at rest prime the observer and the estimator
        if k == 5:
            body.reset(body.position + DX, body.velocity)
        x, v = body.position, body.velocity
        if k >= 5:
            out.append(x[0] - X0)
        p_meas = valve.pressure_pa if hardware else held
        v_used = vel.update(x) if hardware else v
        d_hat = obs.update(x, v_used, p_meas) if obs is not None else None
        if d_lag and d_hat is not None:
            lagged.append(d_hat)
            d_hat = lagged.pop(0)
        previous, held = held, ctl.update(
            ControlInput(X0, 0.0, 0.0, x, v_used, p_meas, d_hat)).pressure_pa
        for i in range(8):
            command = previous if i < delay_steps else held
            body.step(valve.step(command, 0.001) if hardware else command, 0.001)
    return np.array(out)


def linear_response(op, spec, law, ticks=60):
    system = loop_system(op, spec, law, feedforward=False)
    z = np.zeros(system.a.shape[-1])
    z[system.state_index("x")] = DX
    out = []
    for _ in range(ticks):
        out.append(z[system.state_index("x")])
        z = system.a @ z
    return np.array(out)


@pytest.mark.parametrize("kind,hardware,plant", [
    ("smc", False, "nominal"), ("smcbndo", False, "C1"), ("smcbndo", True, "nominal"),
    ("smcbndo", True, "C1"), ("pid", True, "C1")])
def test_linear_loop_predicts_the_nonlinear_small_signal_response(kind, hardware, plant):
    c = symmetric({"nominal": NOMINAL, "C1": C1}[plant])
    nominal = NominalModel(c) if kind == "smc" else NominalModel()  # SMC: exact model
    smc = SmcParams(lambda_per_s=40.0 if hardware else 60.0,
                    boundary_layer_mps=20.0 if hardware else 6.0)
    pid = PidParams(feedforward=False)
    op = operating_point(c, X0, 1, nominal=nominal)
    spec = (LoopSpec.hardware(observer_bandwidth_rad_s=30.0 if kind == "smcbndo" else None)
            if hardware else
            LoopSpec.ideal(observer_bandwidth_rad_s=60.0 if kind == "smcbndo" else None))
    law = (PidLaw(pid.kp_pa_per_m, pid.ki_pa_per_m_s, pid.kd_pa_s_per_m) if kind == "pid"
           else SmcLaw(smc.lambda_per_s, op.smc_gain_mps2(smc, kind == "smcbndo")
                       / smc.boundary_layer_mps))
    a = 30.0 if hardware else 60.0
    got = nonlinear_response(c, nominal, kind, hardware, smc=smc, pid=pid, a=a)
    want = linear_response(op, spec, law)
    assert np.max(np.abs(got - want)) < 0.05 * DX


def test_linear_loop_with_the_graphs_command_and_observer_delays():
    c = symmetric(C1)
    nominal = NominalModel(symmetric(NOMINAL))  # no damping-line switch in the model either
    smc = SmcParams(lambda_per_s=35.0, boundary_layer_mps=9.0, f_star_fraction=0.1,
                    f_star_floor_mps2=150.0, b_star=0.1, pressure_loop_gain=3.0)
    op = operating_point(c, X0, 1, nominal=nominal)
    spec = LoopSpec.hardware(observer_bandwidth_rad_s=100.0, velocity_bandwidth_hz=None,
                             pressure_loop_gain=3.0, command_delay_s=0.004,
                             disturbance_delay_ticks=1)
    law = SmcLaw(35.0, op.smc_gain_mps2(smc, True) / 9.0)
    got = nonlinear_response(c, nominal, "smcbndo", True, smc=smc, a=100.0, delay_steps=4,
                             d_lag=1, velocity_hz=None)
    assert np.max(np.abs(got - linear_response(op, spec, law))) < 0.05 * DX
    no_delay = linear_response(op, dataclasses.replace(spec, command_delay_s=0.0,
                                                       disturbance_delay_ticks=0), law)
    assert np.max(np.abs(got - no_delay)) > 0.1 * DX  # the delays matter at this size


def test_linear_loop_with_the_state_prediction():
    """SMCBNDO's state prediction (SmcParams.state_prediction_s) with the graph's delays."""
    c = symmetric(C1)
    nominal = NominalModel(symmetric(NOMINAL))
    smc = SmcParams(lambda_per_s=35.0, boundary_layer_mps=7.0, f_star_fraction=0.1,
                    f_star_floor_mps2=150.0, b_star=0.1, pressure_loop_gain=3.0,
                    state_prediction_s=0.008)
    op = operating_point(c, X0, 1, nominal=nominal)
    spec = dataclasses.replace(LoopSpec.hardware(
        observer_bandwidth_rad_s=100.0, velocity_bandwidth_hz=None, pressure_loop_gain=3.0,
        command_delay_s=0.004, disturbance_delay_ticks=1), state_prediction_s=0.008)
    law = SmcLaw(35.0, op.smc_gain_mps2(smc, True) / 7.0)
    got = nonlinear_response(c, nominal, "smcbndo", True, smc=smc, a=100.0, delay_steps=4,
                             d_lag=1, velocity_hz=None)
    assert np.max(np.abs(got - linear_response(op, spec, law))) < 0.05 * DX
    plain = linear_response(op, dataclasses.replace(spec, state_prediction_s=0.0), law)
    assert np.max(np.abs(got - plain)) > 0.1 * DX  # the prediction matters at this size


def test_operating_point_and_gain_match_the_controller_at_rest():
    nominal = NominalModel()
    op = operating_point(C1, X0, 1, nominal=nominal)
    p0 = op.pressure_pa
    assert model.equilibrium_position(p0, C1, 1.0) == pytest.approx(X0)
    assert op.stiffness_n_per_m == pytest.approx(float(model.stiffness(p0, C1)))
    params = SmcParams(f_star_fraction=0.1, f_star_floor_mps2=150.0, b_star=0.1)
    ctl = SlidingModeController(params, nominal, use_observer=True)
    out = ctl.update(ControlInput(X0, 0.0, 0.0, X0, 0.0, p0, op.model_error_n))
    assert out.pressure_pa[0] == pytest.approx(p0, rel=1e-9)  # the model error is compensated
    assert out.gain_mps2[0] == pytest.approx(op.smc_gain_mps2(params, observer=True), rel=1e-9)


def test_unreachable_positions_have_no_operating_point():
    assert operating_point(C2, 0.030) is None
    assert operating_point(C2, 0.015) is not None


def test_frequency_response_matches_iterating_the_linear_loop():
    op = operating_point(C1, X0, 1)
    spec = dataclasses.replace(LoopSpec.hardware(observer_bandwidth_rad_s=100.0,
                                                 velocity_bandwidth_hz=None,
                                                 pressure_loop_gain=7.5), reference_lead_s=0.01)
    params = SmcParams(f_star_fraction=0.1, f_star_floor_mps2=150.0, b_star=0.1)
    law = SmcLaw(35.0, op.smc_gain_mps2(params, True) / 8.0)
    w = 0.5 * np.pi
    predicted = float(sine_error_amplitude(op, spec, law, 0.015, w))
    system = loop_system(op, spec, law)
    u = reference_weights(w)
    z = np.zeros(system.a.shape[-1])
    errors = []
    for k in range(3000):  # 24 s: the transients have died out after ~10 s
        t = k * DT
        inp = np.real(u * 0.015 * np.exp(1j * w * t))
        if k >= 1750:
            errors.append(z[system.state_index("x")] - inp[0])
        z = system.a @ z + system.b @ inp
    assert np.max(np.abs(errors)) == pytest.approx(predicted, rel=0.02)
    h = frequency_response(system, w, DT, u)
    assert abs(h - 1.0) * 0.015 == pytest.approx(predicted)


def test_noise_rms_matches_a_monte_carlo_of_the_linear_loop():
    op = operating_point(NOMINAL, X0, 1)
    spec = LoopSpec.hardware(observer_bandwidth_rad_s=100.0, velocity_bandwidth_hz=None,
                             pressure_loop_gain=4.5)
    law = SmcLaw(30.0, 30.0)
    predicted = float(noise_rms(op, spec, law, "noise_p", 500.0))
    system = loop_system(op, spec, law)
    j = INPUTS.index("noise_p")
    rng = np.random.default_rng(7)
    z = np.zeros(system.a.shape[-1])
    xs = []
    for k in range(40000):
        z = system.a @ z + system.b[:, j] * rng.normal(0.0, 500.0)
        if k > 2000:
            xs.append(z[system.state_index("x")])
    assert np.sqrt(np.mean(np.square(xs))) == pytest.approx(predicted, rel=0.05)


def test_c2_gap_and_break_accelerations():
    lo, hi = gap.gap_interval(C2)
    assert 0.0215 < lo < 0.0225 and 0.045 < hi < 0.047  # "about 22 and 46 mm"
    assert gap.gap_interval(NOMINAL) is None
    a1, a2 = gap.break_accelerations(C2, 0.026)
    assert a1 < 0.0 < a2  # falls below the break, rises above it: no static pressure holds it
    assert float(gap.velocity_ripple_bound(C2, 0.026, DT)) == pytest.approx(
        min(-a1, a2) * DT / (2 * np.sqrt(3)))
    assert float(gap.velocity_ripple_bound(C2, 0.010, DT)) == 0.0
