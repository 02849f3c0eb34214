"""The look-ahead gap command at the K break (pam_controller.smc: lookahead_matrices, gap_lookahead,
``SmcParams.gap_lookahead``) and the periodic hold floor (pam_controller.analysis.gap).

Units: e [m], e' [m/s], accelerations [m/s^2], T [s], rho [s^4], pressures [Pa]. Eq. numbers:
Xing et al. 2010 (eq. 9 the K break, eq. 20/31 the law, eq. 30 the observer).
"""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from scipy.optimize import minimize

from pam_controller.analysis import gap
from pam_controller.interfaces import ControlInput
from pam_controller.nominal import NominalModel
from pam_controller.sim import closed_loop, defaults, scenarios
from pam_controller.smc import (
    GAP_WEIGHT_S4,
    SlidingModeController,
    SmcParams,
    gap_lookahead,
    lookahead_matrices,
)
from pam_model.coefficients import NAMED_SETS, CoefficientBatch

T = 0.008  # 125 Hz


def plan_cost(z0, alpha, dt, rho, terminal):
    """Direct evaluation of the plan's cost: quadrature of int (e^2 + rho alpha^2) dt per sample
    (e = e0 + e0' t + alpha t^2 / 2, exact ZOH) plus z_H' P z_H."""
    e, de = z0
    total = 0.0
    t = np.linspace(0.0, dt, 20001)
    for a in alpha:
        err = e + de * t + 0.5 * a * t * t
        total += np.trapezoid(err * err, t) + rho * a * a * dt
        e, de = e + de * dt + 0.5 * a * dt * dt, de + a * dt
    z = np.array([e, de])
    return total + z @ terminal @ z


def riccati_terminal(dt, rho):
    t = dt
    s = np.array([[t, t**2 / 2, t**3 / 6], [t**2 / 2, t**3 / 3, t**4 / 8],
                  [t**3 / 6, t**4 / 8, t**5 / 20 + rho * t]])
    a, b = np.array([[1.0, t], [0.0, 1.0]]), np.array([t * t / 2, t])
    p = s[:2, :2].copy()
    for _ in range(20000):
        cross = s[:2, 2] + a.T @ p @ b
        p = s[:2, :2] + a.T @ p @ a - np.outer(cross, cross) / (s[2, 2] + b @ p @ b)
    return p


@pytest.mark.parametrize("rho", [GAP_WEIGHT_S4, 1e-8])
def test_lookahead_matrices_are_the_exact_plan_cost(rho):
    """alpha' G alpha + 2 alpha' F z0 + z0' W z0 equals the quadrature of the cost (horizon 3),
    with the terminal weight the fixed point of the discrete Riccati equation."""
    _, _, _, g, f, w = lookahead_matrices(T, 3, rho)
    terminal = riccati_terminal(T, rho)
    rng = np.random.default_rng(1)
    for _ in range(5):
        z0 = np.array([rng.normal(0, 1e-3), rng.normal(0, 0.1)])
        alpha = rng.normal(0, 30.0, 3)
        direct = plan_cost(z0, alpha, T, rho, terminal)
        matrix = alpha @ g @ alpha + 2 * alpha @ f @ z0 + z0 @ w @ z0
        assert matrix == pytest.approx(direct, rel=1e-6)


def test_unconstrained_answer_is_the_free_minimiser():
    """Bounds that exclude nothing (branch 1 allows every alpha): the first move is the first
    entry of -G^-1 F z0, on branch 1."""
    _, _, _, g, f, _ = lookahead_matrices(T, 3, GAP_WEIGHT_S4)
    e, de = np.array([0.4e-3, -0.2e-3]), np.array([0.01, -0.05])
    high, alpha = gap_lookahead(e, de, np.full(2, 1e9), np.full(2, 2e9), T, 3)
    expected = -np.linalg.solve(g, f @ np.stack([e, de]))[0]
    assert not high.any()
    np.testing.assert_allclose(alpha, expected, rtol=1e-9)


def test_gap_lookahead_matches_a_brute_force_optimum():
    """Over every branch sequence, a bounded numerical minimisation of the same cost finds no plan
    cheaper than the enumeration's (horizon 2, states and jumps as on C2 at 22-30 mm)."""
    h = 2
    _, _, _, g, f, _ = lookahead_matrices(T, h, GAP_WEIGHT_S4)
    rng = np.random.default_rng(7)
    n = 12
    e, de = rng.normal(0, 0.3e-3, n), rng.normal(0, 0.1, n)
    u1, u2 = -rng.uniform(0.0, 30.0, n), rng.uniform(20.0, 40.0, n)
    high, alpha = gap_lookahead(e, de, u1, u2, T, h)
    for i in range(n):
        z0 = np.array([e[i], de[i]])

        def cost(a, z0=z0):
            return a @ g @ a + 2 * a @ f @ z0

        best = math.inf
        for seq in itertools.product((False, True), repeat=h):
            bounds = [(u2[i], None) if s else (None, u1[i]) for s in seq]
            x0 = np.array([u2[i] + 1.0 if s else u1[i] - 1.0 for s in seq])
            res = minimize(cost, x0, bounds=bounds, method="L-BFGS-B",
                           options={"ftol": 1e-15, "gtol": 1e-12})
            best = min(best, res.fun)
        # The enumeration's first move is feasible and starts a plan as cheap as the best.
        assert (alpha[i] >= u2[i] - 1e-9) if high[i] else (alpha[i] <= u1[i] + 1e-9)
        _, pm, qm, _, _, _ = lookahead_matrices(T, h, GAP_WEIGHT_S4)
        plans = []
        for seq in itertools.product((False, True), repeat=h):
            bound = np.array([u2[i] if s else u1[i] for s in seq])
            for k in range(len(pm)):
                a = pm[k] @ z0 + qm[k] @ bound
                ok = all((a[j] >= bound[j] - 1e-9) if s else (a[j] <= bound[j] + 1e-9)
                         for j, s in enumerate(seq))
                if ok:
                    plans.append((cost(a), a[0]))
        chosen = min(plans)
        assert chosen[0] <= best * (1 + 1e-6) + 1e-18
        assert chosen[1] == pytest.approx(alpha[i], abs=1e-9)


def test_symmetric_jump_settles_the_period_two_cycle():
    """Error double integrator held in a symmetric jump (branch 1 alpha <= -A, branch 2 alpha >=
    +A): from rest the look-ahead settles the alternating cycle, whose RMS is the periodic floor
    sqrt(8/15)/8 A T^2 (analysis.gap.PERIOD2_RMS_FACTOR)."""
    a_jump = 24.0
    z = np.array([0.05e-3, 0.0])
    sub = 200
    errors, branches = [], []
    for k in range(200):
        high, alpha = gap_lookahead(z[:1], z[1:], np.array([-a_jump]), np.array([a_jump]), T)
        a = float(alpha[0])
        t = (np.arange(sub) + 0.5) * T / sub
        if k >= 100:
            errors.extend(z[0] + z[1] * t + 0.5 * a * t * t)
            branches.append(bool(high[0]))
        z = np.array([z[0] + z[1] * T + 0.5 * a * T * T, z[1] + a * T])
    assert all(b != c for b, c in itertools.pairwise(branches))  # alternates every sample
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms == pytest.approx(gap.PERIOD2_RMS_FACTOR * a_jump * T * T, rel=0.05)


def test_periodic_hold_floor_known_answer():
    """C2 at 30 mm: a_1 = -25.0, a_2 = 23.3 m/s^2, so A = 25.0 and the floor is 0.146 mm at 8 ms;
    0 where a pressure holds the position (10 mm)."""
    c2 = NAMED_SETS["C2"]
    floor = gap.periodic_hold_floor(c2, [0.010, 0.030], T)
    assert floor[0] == 0.0
    a1, _ = gap.break_accelerations(c2, 0.030)
    assert floor[1] == pytest.approx(math.sqrt(8 / 15) / 8 * -float(a1) * T * T)
    assert floor[1] == pytest.approx(0.146e-3, abs=0.001e-3)


def test_period_two_rms_factor_by_quadrature():
    """The cycle e'' = +A, -A (one sample each) with zero mean velocity and position has RMS
    sqrt(8/15)/8 A T^2."""
    a, n = 1.0, 100000
    t = (np.arange(n) + 0.5) / n * T
    first = -a * T * T / 8 + 0.5 * a * (t - T / 2) ** 2
    second = a * T * T / 8 - 0.5 * a * (t - T / 2) ** 2
    e = np.concatenate([first, second])
    assert abs(e.mean()) < 1e-12
    assert np.sqrt(np.mean(e * e)) == pytest.approx(gap.PERIOD2_RMS_FACTOR * a * T * T, rel=1e-6)


def test_dt_s_is_validated():
    with pytest.raises(ValueError, match="dt_s"):
        SmcParams(dt_s=-0.008)


def test_look_ahead_needs_the_sample_time():
    nominal = NominalModel(coefficients=NAMED_SETS["C2"])
    with pytest.raises(ValueError, match="gap_lookahead"):
        SlidingModeController(SmcParams(break_aware=True, gap_lookahead=True), nominal,
                              use_observer=True)
    params = SmcParams(break_aware=True, gap_lookahead=True, dt_s=T)
    assert SlidingModeController(params, nominal, use_observer=True).params.gap_lookahead


def _inputs(rng, n, x_lo, x_hi):
    x = rng.uniform(x_lo, x_hi, n)
    return ControlInput(x + rng.normal(0, 1e-3, n), rng.normal(0, 0.02, n), rng.normal(0, 3, n),
                        x, rng.normal(0, 0.05, n), rng.uniform(1.8e5, 3.2e5, n),
                        rng.normal(0, 5.0, n))


def test_look_ahead_changes_nothing_where_the_acceleration_jumps_down():
    """Nominal, C1 and C3: K jumps up at the break (eq. 9), so the acceleration jumps *down* and
    the look-ahead never engages: the ideal 125 Hz sine (eq. 45, 3 s) gives the same commands
    with the look-ahead as with the sigma-delta modulator (gap_lookahead off)."""
    d = defaults.load_defaults(defaults.default_file(True)).at_rate(125.0)
    spec = d.controller_spec("smcbndo", "sine")
    assert spec.smc.gap_lookahead and spec.smc.break_aware
    batch = CoefficientBatch.stack([NAMED_SETS[p] for p in ("nominal", "C1", "C3")])
    runs = [closed_loop.simulate(scenarios.make_scenario("sine"), batch,
                                 dataclasses.replace(spec, smc=spec.smc.replace(gap_lookahead=on)),
                                 controller_rate_hz=125.0, duration_s=3.0, hardware=None)
            for on in (True, False)]
    np.testing.assert_array_equal(runs[0].command_pa, runs[1].command_pa)


def test_look_ahead_command_lies_on_its_branch_in_the_gap():
    """A model with C2's coefficients holds nothing at 25-40 mm: there the command is on the
    side of the break its K branch says (eq. 9: branch 2 above p_break), within the clamp, and the
    look-ahead uses both sides over a batch of states."""
    c2 = NAMED_SETS["C2"]
    nominal = NominalModel(coefficients=c2)
    params = SmcParams(lambda_per_s=100.0, boundary_layer_mps=4.0, f_star_fraction=0.1,
                       f_star_floor_mps2=150.0, b_star=0.1, max_pressure_pa=450e3,
                       break_aware=True, gap_lookahead=True, dt_s=T)
    n = 200
    ctrl = SlidingModeController(params, nominal, n, use_observer=True)
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(10):
        inp = _inputs(rng, n, 0.025, 0.040)
        out = ctrl.update(inp)
        high = out.k_branch == 2
        assert np.all(out.pressure_pa[high] > c2.p_break)
        assert np.all(out.pressure_pa[~high] <= c2.p_break)
        assert np.all((out.pressure_pa >= 0.0) & (out.pressure_pa <= 450e3))
        seen.update(np.unique(out.k_branch).tolist())
    assert seen == {1, 2}
