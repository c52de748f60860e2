"""Filters against measurement noise (§2.4.3, §3.4; eqs. 2-36, 2-37, 3-18; reading 13) and the Kalman block."""

import control
import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from hypothesis import given
from hypothesis import strategies as st

import mrcontrol as mc
from mrcontrol.blocks.filters import (
    PLACEMENTS,
    Filter,
    filtered_derivative,
    kalman_block,
    kalman_design,
    kalman_initial_state,
    kalman_kernel,
    kalman_step,
    lowpass_alpha,
    lowpass_block,
    lowpass_kernel,
    measurement_variance,
)
from mrcontrol.blocks.kernel import stack_members
from mrcontrol.blocks.sensor import Sensor, noise_table
from mrcontrol.errors import ParameterError, UnknownKeyError
from mrcontrol.scenario import Scenario, load_scenario, scenario_from_dict

L = 0.002
THESIS_TC = (0.005, 0.01, 0.05, 0.1)      # the time constants of Figs. 3-14 to 3-18


# --------------------------------------------------------------------------------------------------
# Low-pass filter (eq. 2-36, backward Euler, reading 13)
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tc, alpha", [
    (0.002, 0.5),           # T_c = L: α = 0.002 / 0.004
    (0.008, 0.2),           # 0.002 / 0.010
    (0.018, 0.1),           # 0.002 / 0.020
    (0.01, 1.0 / 6.0),      # 0.002 / 0.012
])
def test_lowpass_alpha_by_hand(tc, alpha):
    assert float(lowpass_alpha(tc, L)) == pytest.approx(alpha, rel=1e-14)


@given(tc=st.floats(1e-6, 10.0), dt=st.floats(1e-5, 0.1))
def test_lowpass_dc_gain_is_exactly_one_and_alpha_is_eq_2_36(tc, dt):
    a = float(lowpass_alpha(tc, dt))
    assert 0.0 < a < 1.0
    assert a + (1.0 - a) == 1.0                          # the two weights sum to 1 exactly: DC gain 1
    tau = dt / tc                                        # reading 13: the printed τ is the ratio L / T_c
    assert tau / (1.0 + tau) == pytest.approx(a, rel=1e-14)
    assert 1.0 / (1.0 + tau) == pytest.approx(1.0 - a, rel=1e-12)


@pytest.mark.parametrize("tc", THESIS_TC)
def test_lowpass_step_response_is_one_minus_geometric(tc):
    # The block from rest under a unit step: y_k = 1 - (1 - α)^(k+1) (direct feedthrough at k = 0).
    blk = lowpass_block(tc, 1, L)
    assert blk.dt == L and blk.input_labels == ["y[0]"] and blk.output_labels == ["y_f[0]"]
    n = int(round(10 * tc / L)) + 5
    t = np.arange(n) * L
    resp = control.input_output_response(blk, t, np.ones_like(t), [0.0])
    a = L / (tc + L)
    k = np.arange(n)
    expected = 1.0 - (1.0 - a) ** (k + 1)
    np.testing.assert_allclose(resp.outputs, expected, rtol=1e-13, atol=1e-15)
    # 63.2 % crossing: the first sample at or above 1 - 1/e lies within one period of T_c.
    crossed = resp.outputs >= 1.0 - np.exp(-1.0)
    assert crossed[-1] and not crossed[0]
    first = int(np.argmax(crossed))
    assert abs(t[first] - tc) <= L
    # The exact equivalent time constant of the discrete step: (1-α)^(t/L) = exp(-t/τ_eq).
    tau_eq = L / np.log(1.0 + L / tc)
    assert tc <= tau_eq <= tc + L / 2 + 1e-15
    np.testing.assert_allclose(expected, 1.0 - np.exp(-(t + L) / tau_eq), rtol=1e-12)


@given(tc=st.floats(1e-4, 1.0))
def test_lowpass_crossing_and_equivalent_time_constant_for_any_tc(tc):
    # ln(1+x) <= x and ln(1+x) >= x / (1 + x/2) give T_c <= L / ln(1 + L/T_c) <= T_c + L/2, and the
    # 63.2 % crossing of the discrete step response 1 - (1-α)^(k+1) is within one period of T_c.
    tau_eq = L / np.log1p(L / tc)
    assert tc * (1 - 1e-12) <= tau_eq <= tc + L / 2 * (1 + 1e-12)
    k = np.arange(int(2 * tc / L) + 5)
    step = 1.0 - (1.0 - lowpass_alpha(tc, L)) ** (k + 1)
    first = int(np.argmax(step >= 1.0 - np.exp(-1.0)))
    assert step[first] >= 1.0 - np.exp(-1.0)
    assert abs(first * L - tc) <= L * (1 + 1e-9)


@pytest.mark.parametrize("level", [1.0, -3.5e-3, 0.07])
def test_lowpass_constant_input_converges_to_it(level):
    kern = lowpass_kernel(0.01, 1, L)
    x = np.zeros((1, 1))
    u = np.full((1, 1), level)
    for _ in range(600):                                  # 600 samples = 100 time constants
        x = kern.update(0.0, x, u)
    assert x[0, 0] == pytest.approx(level, rel=1e-14)
    # At the fixed point the filter is the identity (to rounding).
    assert kern.output(0.0, np.full((1, 1), level), u)[0, 0] == pytest.approx(level, rel=1e-15)


@pytest.mark.parametrize("kwargs, name, signal", [
    ({}, "lpf", "y"),
    ({"signal": "u", "name": "ufilt"}, "ufilt", "u"),
])
def test_lowpass_block_name_and_signal(kwargs, name, signal):
    blk = lowpass_block(0.01, 2, L, **kwargs)
    assert blk.name == name
    assert blk.input_labels == [f"{signal}[0]", f"{signal}[1]"]
    assert blk.output_labels == blk.state_labels == [f"{signal}_f[0]", f"{signal}_f[1]"]


def test_lowpass_kernel_broadcasts_per_member_time_constants():
    tcs = np.array([0.005, 0.01, 0.1])
    kern = lowpass_kernel(0.01, 2, L)
    assert kern.inputs == ("y[0]", "y[1]") and kern.outputs == kern.states == ("y_f[0]", "y_f[1]")
    p = stack_members([kern.prepared({"filter.time_constant": tc}) for tc in tcs])
    assert p.shape == (3,)
    x = np.zeros((2, 3))
    u = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]])
    y = kern.output(0.0, x, u, p)
    np.testing.assert_allclose(y, u * (L / (tcs + L)), rtol=1e-14)
    np.testing.assert_array_equal(kern.update(0.0, x, u, p), y)


@pytest.mark.parametrize("tc, pattern", [(0.0, r"filter\.time_constant = 0\.0: must be > 0"),
                                         ("fast", r"filter\.time_constant = 'fast': must be a real number")])
def test_lowpass_kernel_refuses_a_bad_time_constant_parameter(tc, pattern):
    with pytest.raises(ParameterError, match=pattern):
        lowpass_kernel(0.01, 1, L).prepared({"filter.time_constant": tc})


# --------------------------------------------------------------------------------------------------
# Eq. 2-37: a low-pass filter on the command equals lowering Ḡ by α
# --------------------------------------------------------------------------------------------------
#
# With the filter on the command (location 2) the TDC's previous command u1 is the filter output, so
#     u_k = u^f_{k-1} + Ḡ (v - p̈),   u^f_k = α u_k + (1-α) u^f_{k-1} = u^f_{k-1} + α Ḡ (v - p̈),
# which is the unfiltered law with Ḡ' = α Ḡ (eq. 2-37). The integral's anti-windup term
# K_aw (u*_{k-1} - u_{k-1}) sees the same u1 (the command as sent on) and u* in both, so the identity
# survives a saturating actuator with K_aw > 0.
#
# It does NOT survive the TDC anti-windup (reading 12) once the actuator saturates: that law starts from
# the previous *saturated* command, u_k = u*_{k-1} + Ḡ(…), so the filtered loop gives
#     u^f_k = α u*_{k-1} + (1-α) u^f_{k-1} + α Ḡ(…)
# while the scaled one gives u_k = u*_{k-1} + α Ḡ(…): the filter only pulls a fraction α of the way back
# to the limit. The two agree exactly until the first saturated sample and part right after it
# (tested below).

EQ_2_37 = [
    # name, changes (on top of Scenario(), 5 s), T_c
    ("tsm-default", {}, 0.01),
    ("tsm-noise", {"sensor.noise": "uniform", "simulation.seed": 3}, 0.005),
    ("fig-3-15b-noise", {"sensor.noise": "uniform", "controller.Gbar": 0.0005, "controller.Ktsm": 100.0}, 0.01),
    ("tdc-noise", {"sensor.noise": "uniform", "controller.law": "tdc", "controller.Gbar": 0.004}, 0.05),
    ("tdc-slow-filter", {"controller.law": "tdc", "controller.Gbar": 0.002}, 0.1),
    ("saturating-kaw", {"actuator.u_max": 0.07, "disturbance.force": -2.5e-6, "controller.Kaw": 2.0,
                        "sensor.noise": "uniform"}, 0.01),
    ("saturating-no-aw", {"actuator.u_max": 0.07, "disturbance.force": -2.5e-6}, 0.005),
    # The case where the claim does not hold (see above): TDC anti-windup with the actuator saturating.
    ("saturating-tdc-aw", {"actuator.u_max": 0.07, "disturbance.force": -2.5e-6,
                           "controller.tdc_antiwindup": True, "controller.Kaw": 2.0}, 0.01),
]
EQ_2_37_HOLDS = [c for c in EQ_2_37 if c[0] != "saturating-tdc-aw"]


@pytest.fixture(scope="module")
def eq_2_37_runs():
    """All filtered members in one batch, all scaled-Ḡ members in another (same structure each)."""
    filtered, scaled = [], []
    for _, changes, tc in EQ_2_37:
        f = Scenario().updated({**changes, "filter.placement": "command", "filter.time_constant": tc})
        alpha = float(lowpass_alpha(tc, L))
        filtered.append(f)
        scaled.append(Scenario().updated({**changes, "controller.Gbar": f.controller.Gbar * alpha}))
    rec = ("p", "u_sat", "u")
    rf, rs = mc.simulate_batch(filtered, record=rec), mc.simulate_batch(scaled, record=rec)
    return {name: (i, rf, rs) for i, (name, _, _) in enumerate(EQ_2_37)}


@pytest.mark.slow
@pytest.mark.parametrize("name, changes, tc", EQ_2_37_HOLDS, ids=[c[0] for c in EQ_2_37_HOLDS])
def test_eq_2_37_command_filter_equals_lower_gain(eq_2_37_runs, name, changes, tc):
    i, rf, rs = eq_2_37_runs[name]
    pf, ps = rf.signals["p"][:, i], rs.signals["p"][:, i]
    assert pf.shape == (1, 2501)
    assert np.all(np.isfinite(pf))
    # Measured: at most 1.2e-15 m over the 5 s runs (rounding only; u_sat within 1.1e-15 T/m).
    assert np.max(np.abs(pf - ps)) < 1e-10
    np.testing.assert_allclose(rf.signals["u_sat"][:, i], rs.signals["u_sat"][:, i], rtol=0, atol=1e-12)
    if "actuator.u_max" in changes:
        # The identity was exercised with the limit active, not just configured.
        assert 0.01 < rf.metrics["saturated_fraction"][i] == rs.metrics["saturated_fraction"][i]
    # Not a vacuous comparison: the filter really changes the command (ctrl.u is upstream of the filter).
    assert np.max(np.abs(rf.signals["u"][:, i] - rf.signals["u_sat"][:, i])) > 1e-3


def test_eq_2_37_breaks_with_tdc_antiwindup_at_the_first_saturated_sample(eq_2_37_runs):
    i, rf, rs = eq_2_37_runs["saturating-tdc-aw"]
    alpha = float(lowpass_alpha(0.01, L))
    pf, ps = rf.signals["p"][0, i], rs.signals["p"][0, i]
    # The command each loop sends on: the scaled loop's ctrl.u; the filtered loop's filter output,
    # rebuilt from its ctrl.u with the filter recursion (the filter starts at 0).
    cmd_s = rs.signals["u"][0, i]
    cmd_f = np.empty_like(cmd_s)
    prev = 0.0
    for j, u in enumerate(rf.signals["u"][0, i]):
        prev = alpha * u + (1.0 - alpha) * prev
        cmd_f[j] = prev
    np.testing.assert_allclose(np.clip(cmd_f, -0.07, 0.07), rf.signals["u_sat"][0, i], rtol=0, atol=1e-15)
    hit = np.nonzero(np.abs(cmd_f) > 0.07)[0]
    assert hit.size > 0
    k = int(hit[0])            # first saturated sample; measured k = 17 (t = 34 ms, the bead sinking)
    # Identical up to and including the first saturated command, and the position it produces ...
    np.testing.assert_allclose(cmd_f[:k + 1], cmd_s[:k + 1], rtol=0, atol=1e-15)
    assert np.max(np.abs(pf[:k + 2] - ps[:k + 2])) < 1e-15
    # ... then the TDC term restarts from u* = u_max in the scaled law but only a fraction α of the way
    # in the filtered one: the commands part at k + 1 (measured 1.2e-3 T/m) and so do the trajectories
    # (measured max 0.21 mm, at t = 1.44 s after the disturbance has driven both into the limit again).
    assert abs(cmd_f[k + 1] - cmd_s[k + 1]) > 1e-4
    assert np.max(np.abs(pf - ps)) > 1e-4


# --------------------------------------------------------------------------------------------------
# The filtered differentiator (eq. 3-18): the function, and its placements in the loop
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("placement", ["velocity", "acceleration"])
def test_filtered_differentiator_with_small_tc_tends_to_the_difference_loop(placement):
    # In the loop, T_c -> 0 turns the "velocity"/"acceleration" estimates into the backward differences
    # of the default law, so the trajectory tends to that of placement "none". The gap shrinks with T_c.
    base = {"simulation.duration": 1.0, "controller.law": "tdc", "controller.Gbar": 0.001}
    ref = mc.simulate_batch([Scenario().updated(base)]).signals["p"][0, 0]
    gaps = []
    tcs = (1e-3, 1e-5, 1e-7)
    for tc in tcs:
        sc = Scenario().updated({**base, "filter.placement": placement, "filter.time_constant": tc})
        gaps.append(np.max(np.abs(mc.simulate_batch([sc]).signals["p"][0, 0] - ref)))
    # First-order convergence: the gap is proportional to T_c (measured 0.024 T_c m/s for velocity,
    # 0.045 T_c for acceleration, the same to 1 % from 1e-3 down to 1e-7 s).
    slopes = np.array(gaps) / np.array(tcs)
    assert 1e-3 < slopes[0] < 1.0
    np.testing.assert_allclose(slopes, slopes[-1], rtol=0.05)
    assert gaps[-1] < 1e-8


@given(s=st.floats(-1e-2, 1e-2), z=st.floats(-1e-2, 1e-2), tc=st.floats(1e-6, 1.0))
def test_filtered_derivative_is_a_lagged_difference(s, z, tc):
    # Algebra of backward Euler: (s - z_k)/T_c = (1 - α)(s - z)/T_c = (s - z) / (T_c + L).
    d, _ = filtered_derivative(s, z, tc, L)
    assert d == pytest.approx((s - z) / (tc + L), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("tc", [1e-4, 1e-6, 1e-9])
def test_filtered_derivative_tends_to_the_backward_difference(tc):
    # On an arbitrary sequence, with T_c -> 0 the estimate becomes (s_k - s_{k-1}) / L; the relative gap
    # is of order T_c / L (measured 0.060, 6.3e-4, 6.3e-7). The bound shrinks with T_c, so the limit
    # itself is tested. (Below ~1e-10 s the division by T_c loses digits to cancellation.)
    rng = np.random.default_rng(3)
    s = np.cumsum(rng.normal(0.0, 1e-4, 200))
    z = s[0]
    d = []
    for sk in s[1:]:
        dk, z = filtered_derivative(sk, z, tc, L)
        d.append(dk)
    bd = np.diff(s) / L
    gap = np.max(np.abs(np.array(d) - bd)) / np.max(np.abs(bd))
    assert gap < 2 * tc / L
    assert gap > 0.1 * tc / L       # and it is not exact: T_c > 0 still lags a little


@pytest.mark.parametrize("tc", [0.005, 0.01, 0.05, 0.1])
def test_filtered_derivative_of_a_ramp_converges_to_the_slope(tc):
    # s_k = c k L. The filter state settles at s_k - c T_c, so the estimate settles at c exactly;
    # the error decays geometrically by (1 - α) = T_c / (T_c + L) per sample.
    c = 0.0125                                      # m/s, the trajectory's peak speed
    n = int(40 * (tc + L) / L)                      # 40 filter time constants
    z = 0.0
    d = []
    for k in range(n):
        dk, z = filtered_derivative(c * k * L, z, tc, L)
        d.append(dk)
    d = np.array(d)
    assert d[0] == 0.0
    assert np.all(np.diff(d) >= -1e-15)             # approaches the slope from below, monotonically
    assert abs(d[-1] - c) < 1e-12 * c
    assert z == pytest.approx(c * (n - 1) * L - c * tc, rel=1e-9)
    ratio = (c - d[11]) / (c - d[10])
    assert ratio == pytest.approx(tc / (tc + L), rel=1e-6)


# --------------------------------------------------------------------------------------------------
# Kalman estimator
# --------------------------------------------------------------------------------------------------

def test_kalman_design_matrices_as_documented():
    R, q = 1e-8 / 3, 1e3
    kf = kalman_design(L, R, q)
    np.testing.assert_array_equal(kf.F, [[1.0, L, L * L / 2], [0.0, 1.0, L], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(kf.H, [[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(kf.R, [[R]])
    # Continuous white jerk of density q, integrated over one period (written out by hand).
    Q = q * np.array([[L**5 / 20, L**4 / 8, L**3 / 6],
                      [L**4 / 8, L**3 / 3, L**2 / 2],
                      [L**3 / 6, L**2 / 2, L]])
    np.testing.assert_allclose(kf.Q, Q, rtol=1e-13)
    np.testing.assert_array_equal(kf.Q, Q_continuous_white_noise(dim=3, dt=L, spectral_density=q))
    np.testing.assert_array_equal(kf.P, np.diag([R, 1e-4, 1e2]))          # default P0
    P0 = np.diag([1e-6, 1e-2, 1.0])
    np.testing.assert_array_equal(kalman_design(L, R, q, P0).P, P0)
    assert kf.x.shape == (3, 1) and not kf.x.any()


def _measurements(n, rng):
    t = np.arange(n) * L
    return 0.005 * np.sin(2 * np.pi * t) + 0.002 * t + rng.uniform(-1e-4, 1e-4, n)


def _assert_close_to_scale(a, b, rtol):
    """|a - b| <= rtol * (largest |b| of that component over the run): relative to the signal's scale,
    so that components crossing zero do not make a relative test meaningless."""
    scale = np.max(np.abs(b), axis=0, keepdims=True)
    assert np.all(np.abs(a - b) <= rtol * scale), np.max(np.abs(a - b) / scale)


def test_kalman_step_equals_filterpy_unbatched():
    rng = np.random.default_rng(20)
    kf = kalman_design(L, 1e-8 / 3, 1e3)
    x, P = np.zeros(3), kf.P.copy()
    xs, Ps, xf, Pf = [], [], [], []
    for y in _measurements(500, rng):
        kf.predict()
        kf.update(y)
        x, P = kalman_step(x, P, y, kf.F, kf.Q, kf.R[0, 0])
        assert x.shape == (3,) and P.shape == (3, 3)
        xs.append(x), Ps.append(P), xf.append(kf.x[:, 0].copy()), Pf.append(kf.P.copy())
    _assert_close_to_scale(np.array(xs), np.array(xf), 1e-12)
    _assert_close_to_scale(np.array(Ps), np.array(Pf), 1e-12)
    # The filter did move away from its start (not a comparison of two untouched states).
    assert abs(xs[-1][1]) > 1e-3 and np.array(Ps)[-1, 2, 2] < 1e2


@pytest.mark.parametrize("shape", [(4,), (2, 4)])   # (B,) members, or (n_axes, B) as the kernel uses
def test_kalman_step_equals_filterpy_with_a_batch_axis(shape):
    B = shape[-1]
    Rs = np.array([1e-8 / 3, 1e-10, 4e-9, 1e-12])
    qs = np.array([1e3, 10.0, 1e5, 1e2])
    members = [[kalman_design(L, R, q) for R, q in zip(Rs, qs)] for _ in range(int(np.prod(shape[:-1])))]
    F = members[0][0].F
    Q = np.stack([f.Q for f in members[0]], axis=-1)                 # (3, 3, B), differs per member
    P0 = np.stack([f.P for f in members[0]], axis=-1)
    if len(shape) == 2:
        Q, P0 = Q[:, :, None, :], np.repeat(P0[:, :, None, :], shape[0], axis=2)
    x, P = np.zeros((3,) + shape), P0.copy()
    rng = np.random.default_rng(21)
    ys = np.stack([_measurements(500, rng) for _ in range(int(np.prod(shape)))], axis=-1).reshape((500,) + shape)
    xs, Ps, xf, Pf = [], [], [], []
    for y in ys:
        x, P = kalman_step(x, P, y, F, Q, Rs)
        assert x.shape == (3,) + shape and P.shape == (3, 3) + shape
        xk, Pk = np.empty_like(x), np.empty_like(P)
        for a, row in enumerate(members):
            for b, f in enumerate(row):
                f.predict()
                f.update(y[(a, b)] if len(shape) == 2 else y[b])
                idx = (slice(None), a, b) if len(shape) == 2 else (slice(None), b)
                xk[idx] = f.x[:, 0]
                Pk[(slice(None),) + idx] = f.P
        xs.append(x), Ps.append(P), xf.append(xk), Pf.append(Pk)
    _assert_close_to_scale(np.array(xs), np.array(xf), 1e-12)
    _assert_close_to_scale(np.array(Ps), np.array(Pf), 1e-12)
    # The members really differ (per-member R and Q were used, not the first member's).
    last = np.array(Ps)[-1].reshape(3, 3, -1)
    assert np.unique(last[0, 0, :B]).size == B


def test_kalman_step_with_one_q_shared_by_the_batch_equals_filterpy():
    # Q of shape (3, 3) for all members, P (3, 3, B): Q broadcasts over the batch (per-member R only).
    Rs = np.array([1e-8 / 3, 1e-10, 4e-9, 1e-12])
    members = [kalman_design(L, R, 1e3) for R in Rs]
    F, Q = members[0].F, members[0].Q
    x, P = np.zeros((3, 4)), np.stack([f.P for f in members], axis=-1)
    rng = np.random.default_rng(22)
    ys = np.stack([_measurements(50, rng) for _ in range(4)], axis=-1)
    for y in ys:
        x, P = kalman_step(x, P, y, F, Q, Rs)
        for b, f in enumerate(members):
            f.predict()
            f.update(y[b])
    assert P.shape == (3, 3, 4)
    _assert_close_to_scale(x.T, np.array([f.x[:, 0] for f in members]), 1e-12)
    _assert_close_to_scale(np.moveaxis(P, -1, 0), np.array([f.P for f in members]), 1e-12)


def test_kalman_design_stores_an_integer_p0_as_floats():
    kf = kalman_design(L, 1e-8, 1e3, [[1, 0, 0], [0, 2, 0], [0, 0, 3]])
    assert kf.P.dtype == np.float64
    np.testing.assert_array_equal(kf.P, np.diag([1.0, 2.0, 3.0]))


def test_kalman_state_lives_in_the_block_state():
    R, q = 1e-8 / 3, 1e3
    blk = kalman_block(1, L, R, q)
    kf = kalman_design(L, R, q)
    assert blk.dt == L and blk.input_labels == ["y[0]"]
    assert blk.output_labels == ["p_hat[0]", "v_hat[0]", "a_hat[0]"]
    assert blk.state_labels[:3] == blk.output_labels
    assert blk.state_labels[3:] == [f"P{i}{j}[0]" for i in range(3) for j in range(3)]
    x0 = kalman_initial_state([0.001], kf.P)
    np.testing.assert_array_equal(x0, np.concatenate([[0.001, 0.0, 0.0], kf.P.reshape(-1)]))
    x_saved = x0.copy()
    y = [0.00105]
    out1, out2 = blk.output(0.0, x0, y), blk.output(0.0, x0, y)
    nxt1, nxt2 = blk.dynamics(0.0, x0, y), blk.dynamics(0.0, x0, y)
    np.testing.assert_array_equal(out1, out2)            # no hidden state advanced by a call
    np.testing.assert_array_equal(nxt1, nxt2)
    np.testing.assert_array_equal(x0, x_saved)           # the state argument is not modified
    xk, Pk = kalman_step(np.array([0.001, 0.0, 0.0]), kf.P, y[0], kf.F, kf.Q, R)
    np.testing.assert_allclose(out1, xk, rtol=1e-14)
    np.testing.assert_allclose(nxt1, np.concatenate([xk, Pk.reshape(-1)]), rtol=1e-14)
    # control.linearize evaluates the block many times around one point; twice gives the same system.
    lin1, lin2 = control.linearize(blk, x0, y), control.linearize(blk, x0, y)
    for m in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(lin1, m), getattr(lin2, m))
    # dp̂/dy is the Kalman gain's first entry, between 0 and 1.
    assert 0.0 < lin1.D[0, 0] < 1.0


def test_kalman_initial_state_layout_and_dtype():
    # Two axes, integer inputs: [p0[0], p0[1], 0, 0, 0, 0], then each P0 entry once per axis, as floats.
    P0 = [[1, 2, 3], [2, 5, 6], [3, 6, 9]]
    x0 = kalman_initial_state([0, 1], P0)
    assert x0.dtype == np.float64
    np.testing.assert_array_equal(x0, [0, 1, 0, 0, 0, 0, 1, 1, 2, 2, 3, 3, 2, 2, 5, 5, 6, 6, 3, 3, 6, 6, 9, 9])


def test_kalman_initial_state_needs_the_full_3x3_covariance():
    # Three variances (the short form Filter accepts) are not a P0 here: an error, not a 3-entry P block.
    with pytest.raises(ValueError, match=r"cannot reshape array of size 3"):
        kalman_initial_state([0.0], [1e-8, 1e-4, 1e2])


def test_kalman_kernel_per_axis_states_are_independent():
    kf = kalman_design(L, 1e-8, 1e3)
    kern = kalman_kernel(2, L, 1e-8, 1e3)
    x0 = kalman_initial_state([0.0, 0.001], kf.P).reshape(-1, 1)
    y = np.array([[1e-4], [0.0011]])
    out = kern.output(0.0, x0, y)
    for a, (p0, ya) in enumerate([(0.0, 1e-4), (0.001, 0.0011)]):
        xa, _ = kalman_step(np.array([p0, 0.0, 0.0]), kf.P, ya, kf.F, kf.Q, 1e-8)
        np.testing.assert_allclose(out[[a, 2 + a, 4 + a], 0], xa, rtol=1e-14)


@pytest.fixture(scope="module")
def kalman_run():
    sc = Scenario().updated({"filter.placement": "kalman"})
    return mc.simulate_batch([sc], record=("p", "v", "p_hat", "v_hat", "a_hat", "y"))


def test_kalman_estimate_converges_on_a_noise_free_loop(kalman_run):
    s = {k: v[:, 0] for k, v in kalman_run.signals.items()}
    t = kalman_run.time
    late = t >= 1.0
    # Measured after 1 s: max |p̂ - p| = 2.1e-10 m, max |v̂ - v| = 1.3e-6 m/s.
    assert np.max(np.abs(s["p_hat"] - s["p"])[:, late]) < 1e-9
    assert np.max(np.abs(s["v_hat"] - s["v"])[:, late]) < 1e-5
    # It converged from somewhere: in the first 20 ms the velocity estimate is off by millimetres/s.
    assert np.max(np.abs(s["v_hat"] - s["v"])[:, t < 0.02]) > 1e-3
    # â follows the bead's acceleration (peaks near 10 m/s²) to a few mm/s² (measured 1.6e-3 against a
    # central difference of v, which itself errs by O(L²)).
    a_num = np.gradient(s["v"][0], t)
    assert np.max(np.abs(s["a_hat"][0] - a_num)[late]) < 1e-2
    assert np.max(np.abs(a_num)) > 5.0
    assert kalman_run.metrics["diverged"][0] == False        # noqa: E712  (numpy bool)


def test_kalman_loop_has_its_estimates_as_outputs():
    sc = Scenario().updated({"filter.placement": "kalman", "simulation.duration": 0.02})
    loop = mc.build_loop(sc)
    for name in ("p_hat", "v_hat", "a_hat"):
        assert f"{name}[0]" in loop.output_labels
    assert "kf" in [s.name for s in loop.syslist]
    assert loop.nstates == 9 + 2 + 12            # controller, plant, Kalman x̂ and P


def test_kalman_simulation_does_not_leak_between_runs():
    a = Scenario().updated({"filter.placement": "kalman", "sensor.noise": "uniform", "simulation.seed": 1,
                            "simulation.duration": 0.2})
    b = a.updated({"simulation.seed": 2, "filter.process_noise": 1e5})
    first = mc.simulate(a)
    mc.simulate(b)                                           # something else in between
    again = mc.simulate(a)
    for name in ("p", "p_hat", "v_hat", "a_hat", "u"):
        np.testing.assert_array_equal(mc.signal(first.response, name), mc.signal(again.response, name))
    bf = mc.simulate_batch([a], record=("p", "p_hat", "v_hat"))
    mc.simulate_batch([b])
    bs = mc.simulate_batch([a], record=("p", "p_hat", "v_hat"))
    for name in ("p", "p_hat", "v_hat"):
        np.testing.assert_array_equal(bf.signals[name], bs.signals[name])
        np.testing.assert_array_equal(bf.signals[name][:, 0], mc.signal(first.response, name))


def test_kalman_r_defaults_to_the_sensor_variance_in_the_loop():
    # R = None takes a²/3 from the uniform sensor: the same run as giving that value explicitly; another
    # R gives another run.
    base = {"filter.placement": "kalman", "sensor.noise": "uniform", "simulation.duration": 0.2}
    runs = mc.simulate_batch([Scenario().updated(base),
                              Scenario().updated({**base, "filter.measurement_variance": 1e-8 / 3}),
                              Scenario().updated({**base, "filter.measurement_variance": 1e-9})],
                             record=("p_hat",))
    p_hat = runs.signals["p_hat"]
    np.testing.assert_array_equal(p_hat[:, 0], p_hat[:, 1])
    assert np.max(np.abs(p_hat[:, 0] - p_hat[:, 2])) > 1e-7


# --------------------------------------------------------------------------------------------------
# measurement_variance
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("sensor, filt, floor, expected", [
    (Sensor("uniform", 1e-4), None, 1e-12, 1e-8 / 3),                  # ±a uniform: a²/3
    (Sensor("uniform", 3e-4), Filter(), 1e-12, 3e-8),                   # 9e-8 / 3
    (Sensor("gaussian", 2e-5), None, 1e-12, 4e-10),                     # σ²
    (Sensor("gaussian", 1e-4), Filter(), 1e-12, 1e-8),
    (Sensor("uniform", 1e-4), Filter(measurement_variance=5e-9), 1e-12, 5e-9),   # explicit wins
    (Sensor("none"), Filter(measurement_variance=2e-10), 1e-12, 2e-10),
    (Sensor("none"), None, 1e-12, 1e-12),                               # no noise: the floor
    (Sensor("none"), Filter(), 1e-15, 1e-15),
    (Sensor("uniform", 0.0), None, 1e-12, 1e-12),                        # zero amplitude: the floor
    (Sensor("gaussian", 1e-7), None, 1e-12, 1e-12),                      # σ² = 1e-14 < floor
])
def test_measurement_variance(sensor, filt, floor, expected):
    assert measurement_variance(sensor, filt, floor=floor) == pytest.approx(expected, rel=1e-14)


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------

SPD = r"must be symmetric positive definite"
SHAPE = r"must be 3 variances or a 3x3 matrix"


BAD_FILTER_IDS = [
    'tc-zero', 'tc-int-zero', 'tc-negative', 'tc-string', 'tc-inf', 'placement-typo', 'placement-case',
    'placement-none', 'P0-indefinite', 'P0-negative-variance', 'P0-semidefinite', 'P0-not-symmetric',
    'P0-not-symmetric-small-scale', 'P0-two-variances', 'P0-2x2', 'P0-4x4', 'P0-nan', 'P0-ragged',
    'P0-string', 'P0-booleans', 'P0-zero', 'R-zero', 'R-negative', 'R-bool', 'q-zero', 'q-negative',
]


@pytest.mark.parametrize("kwargs, pattern", [
    ({"time_constant": 0.0}, r"filter\.time_constant = 0\.0: must be > 0"),
    ({"time_constant": 0}, r"filter\.time_constant = 0\.0: must be > 0"),
    ({"time_constant": -0.01}, r"filter\.time_constant = -0\.01: must be > 0"),
    ({"time_constant": "0.01"}, r"filter\.time_constant = '0\.01': must be a real number"),
    ({"time_constant": float("inf")}, r"filter\.time_constant = inf: must be finite"),
    ({"placement": "kalmann"}, r"filter\.placement = 'kalmann': must be one of 'none' \| 'feedback' \| "
                               r"'command' \| 'velocity' \| 'acceleration' \| 'kalman'"),
    ({"placement": "Kalman"}, r"filter\.placement = 'Kalman': must be one of"),
    ({"placement": None}, r"filter\.placement = None: must be one of"),
    ({"initial_covariance": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]},
     r"filter\.initial_covariance = \[\[1, 2, 0\], \[2, 1, 0\], \[0, 0, 1\]\]: " + SPD),   # eigenvalue -1
    ({"initial_covariance": [1, -1, 1]}, r"filter\.initial_covariance = \[1, -1, 1\]: " + SPD),
    ({"initial_covariance": [1e-8, 0.0, 1.0]}, r"filter\.initial_covariance = .*: " + SPD),  # semi-definite
    ({"initial_covariance": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]},
     r"filter\.initial_covariance = .*: " + SPD),                                           # not symmetric
    # Not symmetric at the scale of a position variance (m², R = a²/3 = 3.3e-9): must be rejected too.
    ({"initial_covariance": [[3e-9, 2e-9, 0], [0, 1e-4, 0], [0, 0, 1e2]]},
     r"filter\.initial_covariance = .*: " + SPD),
    ({"initial_covariance": [1, 1]}, r"filter\.initial_covariance = \[1, 1\]: " + SHAPE),
    ({"initial_covariance": [[1, 0], [0, 1]]}, r"filter\.initial_covariance = .*: " + SHAPE),
    ({"initial_covariance": np.eye(4)}, r"(?s)filter\.initial_covariance = array.*: " + SHAPE),
    ({"initial_covariance": [1, float("nan"), 1]}, r"filter\.initial_covariance = .*: " + SHAPE),
    ({"initial_covariance": [[1, 0, 0], [0, 1], [0, 0, 1]]}, r"filter\.initial_covariance = .*: " + SHAPE),
    ({"initial_covariance": "big"}, r"filter\.initial_covariance = 'big': " + SHAPE),
    ({"initial_covariance": [True, True, True]},
     r"filter\.initial_covariance = \[True, True, True\]: " + SHAPE),
    ({"initial_covariance": np.zeros((3, 3))}, r"(?s)filter\.initial_covariance = array.*: " + SPD),
    ({"measurement_variance": 0.0}, r"filter\.measurement_variance = 0\.0: must be > 0"),
    ({"measurement_variance": -1e-8}, r"filter\.measurement_variance = -1e-08: must be > 0"),
    ({"measurement_variance": True}, r"filter\.measurement_variance = True: must be a real number"),
    ({"process_noise": 0.0}, r"filter\.process_noise = 0\.0: must be > 0"),
    ({"process_noise": -5.0}, r"filter\.process_noise = -5\.0: must be > 0"),
], ids=BAD_FILTER_IDS)
def test_bad_filter_settings_rejected(kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Filter(**kwargs)


@pytest.mark.parametrize("tc, pattern", [
    (0.0, r"filter\.time_constant = 0\.0: must be > 0"),
    (-1.0, r"filter\.time_constant = -1\.0: must be > 0"),
])
def test_lowpass_block_rejects_bad_time_constant(tc, pattern):
    with pytest.raises(ParameterError, match=pattern):
        lowpass_block(tc, 1, L)


@pytest.mark.parametrize("data, exc, pattern", [
    ({"filter": {"placement": "kalmann"}}, ParameterError, r"filter\.placement = 'kalmann': must be one of"),
    ({"filter": {"time_constant": 0.0}}, ParameterError, r"filter\.time_constant = 0\.0: must be > 0"),
    ({"filter": {"initial_covariance": [1, -1, 1]}}, ParameterError, r"filter\.initial_covariance .*" + SPD),
    ({"filter": {"tau": 0.01}}, UnknownKeyError, r"unknown key filter\.tau: allowed keys are placement, "
                                                 r"time_constant, measurement_variance, process_noise, "
                                                 r"initial_covariance"),
])
def test_bad_filter_section_rejected(data, exc, pattern, tmp_path):
    with pytest.raises(exc, match=pattern):
        scenario_from_dict(data)
    path = tmp_path / "bad.toml"
    key, value = next(iter(data["filter"].items()))
    path.write_text(f"[filter]\n{key} = {value!r}\n".replace("'", '"'))
    with pytest.raises(exc, match=pattern.replace("'", "[\"']")):
        load_scenario(path)


# Entries 0-1 and 1-0 differ by exactly 1e-12 times the larger (found by search: the difference of the two
# floats equals the rounded product 1e-12 * a), the largest asymmetry that counts as rounding.
ASYM_A, ASYM_B = 1.000088900582341, 1.000088900581341


def test_covariance_asymmetry_at_exactly_the_tolerance_is_accepted_and_one_ulp_more_is_not():
    assert ASYM_A - ASYM_B == 1e-12 * ASYM_A
    m = [[4.0, ASYM_A, 0.0], [ASYM_B, 4.0, 0.0], [0.0, 0.0, 1.0]]
    assert Filter(initial_covariance=m).initial_covariance == tuple(map(tuple, m))
    m[1][0] = float(np.nextafter(ASYM_B, 0.0))
    with pytest.raises(ParameterError, match=r"filter\.initial_covariance = .*: " + SPD):
        Filter(initial_covariance=m)


@pytest.mark.parametrize("value, expected", [
    ([1, 2, 3], ((1.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 3.0))),
    ([[2, 1, 0], [1, 2, 0], [0, 0, 1]], ((2.0, 1.0, 0.0), (1.0, 2.0, 0.0), (0.0, 0.0, 1.0))),
])
def test_integer_covariance_is_stored_as_floats(value, expected):
    stored = Filter(initial_covariance=value).initial_covariance
    assert stored == expected and all(type(v) is float for row in stored for v in row)


@pytest.mark.parametrize("field, value", [
    ("time_constant", 1), ("measurement_variance", 2), ("process_noise", 3),
])
def test_integer_filter_settings_are_stored_as_floats(field, value):
    stored = getattr(Filter(**{field: value}), field)
    assert type(stored) is float and stored == value


def test_filter_defaults():
    f = Filter()
    assert (f.placement, f.time_constant, f.measurement_variance, f.process_noise, f.initial_covariance,
            f.input_gain, f.prior) == ("none", 0.01, None, 3e5, None, None, "none")
    assert PLACEMENTS == ("none", "feedback", "command", "velocity", "acceleration", "kalman", "observer")
    assert Filter(initial_covariance=[1e-8, 1e-4, 1e2]).initial_covariance == \
        ((1e-8, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e2))


# --------------------------------------------------------------------------------------------------
# Seeds
# --------------------------------------------------------------------------------------------------

FILTERED = ["feedback", "command", "velocity", "acceleration", "kalman"]


@pytest.mark.parametrize("placement", FILTERED)
def test_same_seed_same_result_different_seed_different_noise_batch(placement):
    base = {"filter.placement": placement, "sensor.noise": "uniform", "simulation.duration": 0.1}
    scs = [Scenario().updated({**base, "simulation.seed": s}) for s in (3, 3, 4)]
    r = mc.simulate_batch(scs, record=("p", "y", "u"))
    for name in ("p", "y", "u"):
        np.testing.assert_array_equal(r.signals[name][:, 0], r.signals[name][:, 1])
        assert not np.array_equal(r.signals[name][:, 0], r.signals[name][:, 2])
    # y - p is each member's own seeded table.
    n = r.signals["y"] - r.signals["p"]
    for m, seed in enumerate((3, 3, 4)):
        np.testing.assert_allclose(n[:, m], noise_table(scs[m].sensor, 51, 1, np.random.default_rng(seed)),
                                   rtol=0, atol=1e-17)


@pytest.mark.parametrize("placement", ["feedback", "kalman"])
def test_same_seed_same_result_different_seed_different_noise_simulate(placement):
    base = {"filter.placement": placement, "sensor.noise": "gaussian", "sensor.amplitude": 5e-5,
            "simulation.duration": 0.1}
    a, b = (mc.simulate(Scenario().updated({**base, "simulation.seed": 8})) for _ in range(2))
    c = mc.simulate(Scenario().updated({**base, "simulation.seed": 9}))
    for name in ("p", "y", "u"):
        np.testing.assert_array_equal(mc.signal(a.response, name), mc.signal(b.response, name))
        assert not np.array_equal(mc.signal(a.response, name), mc.signal(c.response, name))
    np.testing.assert_equal(a.metrics, b.metrics)


def test_one_table_maps_each_placement_to_the_controllers_estimation_mode():
    from mrcontrol.blocks import controller, filters
    assert tuple(filters.PLACEMENT_ESTIMATES) == PLACEMENTS
    assert filters.PLACEMENT_ESTIMATES == {"none": "difference", "feedback": "difference",
                                           "command": "difference", "velocity": "velocity",
                                           "acceleration": "acceleration", "kalman": "external",
                                           "observer": "external"}
    assert controller.ESTIMATION_MODES == tuple(dict.fromkeys(filters.PLACEMENT_ESTIMATES.values()))


def test_filtered_derivative_lives_with_the_lowpass_filter():
    from mrcontrol.blocks import controller, filters
    assert mc.filtered_derivative is filters.filtered_derivative is controller.filtered_derivative
    assert filters.filtered_derivative.__module__ == "mrcontrol.blocks.lowpass"


def test_state_label_constants_name_the_loops_states():
    # The constants (and subsystem_labels) give the labels control.interconnect puts on the loop's states.
    from mrcontrol.blocks import controller, filters, plant
    from mrcontrol.blocks.kernel import subsystem_labels
    loop = mc.build_loop(scenario_from_dict({"filter": {"placement": "kalman"}}))
    labels = loop.state_labels
    for system, base in [(controller.CONTROLLER_NAME, controller.CONTROLLER_STATE_NAMES.us1),
                         (filters.KALMAN_NAME, filters.KALMAN_COVARIANCE[0]),
                         (filters.KALMAN_NAME, filters.KALMAN_STATES[0]),
                         (plant.PLANT_NAME, plant.PLANT_STATES[0])]:
        assert subsystem_labels(system, base, 1)[0] in labels
    assert labels.count(subsystem_labels(filters.KALMAN_NAME, "P00", 1)[0]) == 1


def test_kalman_kernel_without_r_needs_the_sensor():
    with pytest.raises(ParameterError, match=r"^kalman_kernel: R = None needs the sensor whose noise sets it$"):
        kalman_kernel(1, L, None, 3e5)
    k = kalman_kernel(1, L, None, 3e5, sensor=Sensor("uniform", 3e-4))
    assert k.prepared()[1] == pytest.approx(3e-8, rel=1e-12)          # R = a²/3 from the sensor



@pytest.mark.parametrize("value, stored", [(250, 250.0), (0.5, 0.5), (None, None)])
def test_filter_input_gain_is_stored_as_a_float(value, stored):
    f = Filter(input_gain=value)
    assert f.input_gain == stored and type(f.input_gain) is type(stored)


@pytest.mark.parametrize("changes, pattern", [
    ({"input_gain": -1.0}, r"^filter\.input_gain = -1\.0: must be > 0$"),
    ({"input_gain": 0.0}, r"^filter\.input_gain = 0\.0: must be > 0$"),
    ({"input_gain": "fast"}, r"^filter\.input_gain = 'fast': must be a real number$"),
    ({"prior": "guess"}, r"^filter\.prior = 'guess': must be one of 'none' \| 'model'$"),
])
def test_filter_refuses_a_bad_observer_setting(changes, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Filter(**changes)


def test_kalman_step_adds_the_drive_to_the_prediction():
    kf = kalman_design(L, 1e-8, 10.0)
    x0, drive = np.array([1e-3, 2e-3, -8.0]), np.array([2e-6, 1e-3, 0.0])
    x, P = kalman_step(x0, kf.P, 1.2e-3, kf.F, kf.Q, 1e-8, drive)
    xm = kf.F @ x0 + drive
    Pm = kf.F @ kf.P @ kf.F.T + kf.Q
    K = Pm[:, 0] / (Pm[0, 0] + 1e-8)
    np.testing.assert_allclose(x, xm + K * (1.2e-3 - xm[0]), rtol=1e-13)
    x_none, P_none = kalman_step(x0, kf.P, 1.2e-3, kf.F, kf.Q, 1e-8)
    np.testing.assert_array_equal(P, P_none)                          # the drive moves x̂, not P
    assert not np.allclose(x, x_none)
