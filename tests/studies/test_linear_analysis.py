"""Linear analysis: desired dynamics, operating point, linearisation, the Ḡ limit, margins, noise paths."""

import math
from dataclasses import replace

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.studies.linear_analysis import (
    AnalysisError,
    desired_dynamics,
    gbar_critical,
    gbar_critical_nonlinear,
    hover_scenario,
    linearize_loop,
    loop_margins,
    noise_input_loop,
    noise_path,
    operating_point,
    sliding_manifold,
    spectral_radius,
    trim_command,
)

L = 0.002


def tdc(gbar, **changes):
    sc = mr.Scenario().updated({"controller.law": "tdc", "controller.Gbar": gbar, **changes})
    return hover_scenario(sc)


@pytest.mark.parametrize("Kd, Kp, poles, zeta, wn", [
    (20.0, 100.0, [-10.0, -10.0], 1.0, 10.0),     # the thesis's gains: critically damped
    (10.0, 100.0, [-5 - 8.660254037844386j, -5 + 8.660254037844386j], 0.5, 10.0),
    (26.0, 25.0, [-25.0, -1.0], 2.6, 5.0),
])
def test_desired_dynamics(Kd, Kp, poles, zeta, wn):
    d = desired_dynamics(Kd, Kp)
    np.testing.assert_allclose(np.sort_complex(d["poles"]), np.sort_complex(poles), atol=1e-6)
    assert d["damping_ratio"] == zeta and d["natural_frequency"] == wn
    assert isinstance(d["tf"], control.TransferFunction)
    np.testing.assert_allclose(d["tf"].den[0][0], [1.0, Kd, Kp])


def test_thesis_settling_time():
    # Critically damped at 10 rad/s: (1 + 10 t) exp(-10 t) = 0.02 at t = 0.5834 s.
    from scipy.optimize import brentq
    t2 = brentq(lambda t: (1 + 10 * t) * np.exp(-10 * t) - 0.02, 0.1, 2.0)
    assert desired_dynamics(20, 100)["settling_time"] == pytest.approx(t2, rel=0.01)


def test_sliding_manifold():
    sm = sliding_manifold(20, 100)
    np.testing.assert_allclose(control.zeros(sm), [-10, -10], atol=1e-6)
    np.testing.assert_allclose(control.poles(sm), [0.0], atol=1e-12)


def _hand_trim(v_flow=0.045, r=300e-6, rho_bead=8000.0, rho_blood=1060.0, eta=5e-3, M=1.95e6, g=9.81):
    """V M u = W_a + F_d at hover in a flow of v_flow down the vessel, from Table 3-1 and eqs. 3-1 to 3-5
    written out with the math module (no mrcontrol function): W_a = (ρ_b − ρ_f) V g, and F_d =
    ½ ρ_f C_d π r² v² with C_d = 24/Re + 6/(1 + √Re) + 0.4 and Re = 2 ρ_f r v / η."""
    V = 4.0 / 3.0 * math.pi * r**3
    weight = (rho_bead - rho_blood) * V * g                      # 7.6998e-6 N
    Re = 2.0 * rho_blood * r * v_flow / eta
    Cd = 24.0 / Re + 6.0 / (1.0 + math.sqrt(Re)) + 0.4
    drag = 0.5 * rho_blood * Cd * math.pi * r**2 * v_flow**2
    return (weight + drag) / (V * M)


def test_trim_is_the_hand_force_balance():
    h = tdc(0.003)
    k = mr.plant_constants(h.bead, h.blood, h.up)
    assert _hand_trim() == pytest.approx(0.043667, rel=1e-4)     # the README's 43.667 mT/m
    assert trim_command(h)[0] == pytest.approx(_hand_trim(), rel=1e-11)
    loop, xeq = operating_point(h)
    found = dict(zip(loop.state_labels, xeq))
    assert found["ctrl_us1[0]"] == pytest.approx(trim_command(h)[0], rel=1e-9)
    assert found["plant_v[0]"] == pytest.approx(0.0, abs=1e-12)
    # with the disturbance pushing down, more is needed
    hd = hover_scenario(mr.Scenario().updated({"controller.law": "tdc"}), force=-2.5e-6)
    assert trim_command(hd)[0] - trim_command(h)[0] == pytest.approx(2.5e-6 / k.force_gain, rel=1e-9)


def test_linearised_plant_matches_finite_difference_step():
    h = tdc(0.003)
    k = mr.plant_constants(h.bead, h.blood, h.up)
    plant = mr.sampled_plant(h.bead, h.blood, h.up, 1, L)
    x0, u0 = np.array([0.0, 0.0]), np.array([trim_command(h)[0], -0.045, 0.0])
    lin = control.linearize(plant, x0, u0)
    for dx in [np.array([1e-7, 0.0]), np.array([0.0, 1e-6])]:
        step = plant.dynamics(0.0, x0 + dx, u0) - plant.dynamics(0.0, x0, u0)
        np.testing.assert_allclose(step, lin.A @ dx, rtol=1e-6, atol=1e-14)
    du = np.array([1e-4, 0.0, 0.0])
    step = plant.dynamics(0.0, x0, u0 + du) - plant.dynamics(0.0, x0, u0)
    np.testing.assert_allclose(step, lin.B @ du, rtol=1e-5)
    # and the continuous plant's Jacobian matches the analytic one: dF/dv of the drag
    cont = mr.continuous_plant(h.bead, h.blood, h.up, 1)
    lc = control.linearize(cont, x0, u0)
    assert lc.A[0, 1] == 1.0 and lc.B[1, 0] == pytest.approx(k.force_gain / k.mass, rel=1e-6)


def test_linear_step_response_matches_nonlinear_within_one_percent():
    sys, xeq = noise_input_loop(tdc(0.003))
    lin = control.linearize(sys, xeq, [0.0])
    T = np.arange(1001) * L
    step = np.full_like(T, 1e-5)                 # a 10 µm sensor bias: the bead moves 10 µm down
    p_lin = control.forced_response(lin, T, step).outputs[2]
    p_nl = control.input_output_response(sys, T, step, xeq).outputs[2] - xeq[sys.state_labels.index("plant_p[0]")]
    assert p_nl[-1] == pytest.approx(-1e-5, rel=1e-3)
    assert np.max(np.abs(p_nl - p_lin)) < 0.01 * 1e-5


def test_closed_loop_linearisation():
    lin = linearize_loop(tdc(0.003))
    assert lin.sys.dt == L
    assert 0.9 < lin.spectral_radius < 1.0
    np.testing.assert_allclose(np.exp(lin.continuous_poles * L), lin.eigenvalues, rtol=1e-12)
    # the states left out are the ones nothing depends on (the TSM integral, unused filter states)
    assert "ctrl_integral[0]" not in lin.kept and "plant_p[0]" in lin.kept


def test_tsm_drops_out_of_the_linear_model():
    # Its derivative at x = 0 is 0: the linearisation equals that of the plain TDC loop.
    with_tsm = linearize_loop(hover_scenario(mr.Scenario().updated({"controller.Gbar": 0.003})))
    without = linearize_loop(tdc(0.003))
    np.testing.assert_allclose(np.sort_complex(with_tsm.eigenvalues), np.sort_complex(without.eigenvalues))
    # A finite-difference slope of K λ |x|^(1+γ) over a step h is K λ h^γ: it vanishes only slowly.
    K, lam, gamma = 120.0, 50.0, 0.6
    slopes = [K * abs(h) ** gamma * np.clip(lam * h, -1, 1) / h for h in (1e-6, 1e-9, 1e-12)]
    assert slopes[0] > slopes[1] > slopes[2] > 0 and slopes[2] == pytest.approx(K * lam * 1e-12**gamma)


@pytest.mark.parametrize("gbar, stable", [(0.001, True), (0.003, True), (0.004, False), (0.005, False)])
def test_thesis_gbar_stability(gbar, stable):
    assert (spectral_radius(tdc(gbar)) < 1.0) is stable


def test_gbar_limit_linear_against_nonlinear():
    h = tdc(0.001)
    g_lin = gbar_critical(h)
    assert 0.003 < g_lin < 0.004                                   # Fig. 3-4: 0.003 stable, 0.004 not
    grid = np.linspace(0.85, 1.15, 61) * g_lin
    g_nl, growth = gbar_critical_nonlinear(h, grid)
    assert abs(g_nl - g_lin) / g_lin < 0.05
    assert growth[0] < 1.0 and growth[-1] > 1.0
    # the central estimate's limit is near the classical 2 m/(V M)
    g_c = gbar_critical(replace(h, controller=replace(h.controller, acceleration_estimate="central")))
    assert g_c > 1.5 * h.bead.tdc_gain


def test_gain_margin_agrees_with_the_eigenvalue_limit():
    h = tdc(0.001)
    m = loop_margins(h)
    assert m["gain_margin"] * 0.001 == pytest.approx(gbar_critical(h), rel=0.01)
    assert 0 < m["phase_margin"] < 180
    assert m["L"].dt == L and m["L"].ninputs == 1 and m["L"].noutputs == 1


def test_noise_path_variance_matches_simulated_linear_response():
    h = tdc(0.0005).updated({"sensor.noise": "uniform"})
    npth = noise_path(h)
    rng = np.random.default_rng(0)
    T = np.arange(60000) * L
    n = rng.uniform(-1e-4, 1e-4, T.size)
    y = control.forced_response(npth["to_u"], T, n).outputs
    assert np.var(y[5000:]) == pytest.approx(npth["var_u"], rel=0.05)
    assert npth["noise_variance"] == pytest.approx(1e-8 / 3)


@pytest.mark.parametrize("changes, message", [
    ({"bead.density": 20000.0, "actuator.u_max": 0.07}, "no operating point: holding the bead needs"),
    ({"blood.flow.mean": 5.0, "actuator.u_max": 0.07}, "no operating point: holding the bead needs"),
])
def test_no_operating_point(changes, message):
    sc = mr.Scenario().updated(changes)
    with pytest.raises(AnalysisError, match=message):
        linearize_loop(hover_scenario(sc))


def test_unbounded_flow():
    with pytest.raises(AnalysisError, match="unbounded flow"):
        hover_scenario(mr.Scenario(), flow_speed=float("inf"))


def test_margins_read_off_the_frequency_response():
    m = loop_margins(tdc(0.001))
    at_wp = control.frequency_response(m["L"], [m["wp"]])
    assert float(at_wp.magnitude[0]) == pytest.approx(1.0, abs=1e-9)
    assert m["phase_margin"] == pytest.approx(180.0 + np.degrees(float(at_wp.phase[0])), abs=1e-9)
    at_wg = np.squeeze(control.frequency_response(m["L"], [m["wg"]]).complex)
    assert abs(at_wg.imag) < 1e-9 * abs(at_wg) and at_wg.real < 0
    assert m["gain_margin"] == pytest.approx(1.0 / abs(at_wg), rel=1e-9)
