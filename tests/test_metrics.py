"""Run metrics on hand-made arrays with known answers (reading 14 for the 2-D error)."""

import json
import math
import warnings

import numpy as np
import pytest

from mrcontrol._io import to_json
from mrcontrol.metrics import DIVERGENCE_LIMIT, METRIC_KEYS, WALL_LIMIT, compute_metrics, finite_prefix, tracking_error

# Seven samples; segments [0, 1], [1, 2], [2, 3] s.
T = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
BOUNDS = [0.0, 1.0, 2.0, 3.0]
E_MM = np.array([0.0, 0.3, -0.2, 0.1, -0.05, 0.4, -0.6])      # e = p_d - p, mm
P_D = np.full((1, 7), 0.002)
P = P_D - E_MM[None, :] * 1e-3
U = np.array([[0.0, 0.01, 0.03, -0.02, -0.02, 0.07, 0.05]])   # T/m

HAND = {
    "error_min_mm": -0.6,
    "error_max_mm": 0.4,
    "transient_peak_mm": 0.3,            # max |e| over t in [0, 1]: samples 0, 0.3, -0.2
    "hold_min_mm": -0.2,                 # e over t in [1, 2]: -0.2, 0.1, -0.05
    "hold_max_mm": 0.1,
    "peak_abs_error_mm": 0.6,
    "max_abs_u": 0.07,
    "rms_u": math.sqrt((0 + 1e-4 + 9e-4 + 4e-4 + 4e-4 + 49e-4 + 25e-4) / 7),
    "u_total_variation": 0.01 + 0.02 + 0.05 + 0.0 + 0.09 + 0.02,   # Σ|Δu| = 0.19
    "saturated_fraction": 1 / 7,         # only |0.07| reaches u_max = 0.07
    "wall_contact": False,               # 0.6 mm < 0.7 mm
    "diverged": False,
}


def test_every_key_on_a_hand_made_run():
    m = compute_metrics(T, P_D, P, U, BOUNDS, u_max=0.07)
    assert tuple(m) == METRIC_KEYS
    for key, value in HAND.items():
        if isinstance(value, bool):
            assert m[key] is value, key
        else:
            assert isinstance(m[key], float), key
            assert m[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert m["u_total_variation"] == pytest.approx(0.19, rel=1e-12)


@pytest.mark.parametrize("u_max, fraction", [(None, 0.0), (0.07, 1 / 7), (0.05, 2 / 7), (0.03, 3 / 7),
                                             (1.0, 0.0)])
def test_saturated_fraction(u_max, fraction):
    assert compute_metrics(T, P_D, P, U, BOUNDS, u_max)["saturated_fraction"] == pytest.approx(fraction)


def test_saturated_fraction_counts_samples_with_any_axis_at_the_limit():
    u = np.array([[0.07, 0.0, 0.01, -0.07], [0.0, -0.07, 0.02, -0.07]])
    t = np.arange(4) * 0.5
    z = np.zeros((2, 4))
    assert compute_metrics(t, z, z, u, [0, 1.0, 2.0], 0.07)["saturated_fraction"] == pytest.approx(0.75)


@pytest.mark.parametrize("peak_mm, wall", [(0.69, False), (0.6999, False), (0.7, True), (0.71, True),
                                          (-0.7, True), (-0.69, False)])
def test_wall_contact_at_0_7_mm(peak_mm, wall):
    assert WALL_LIMIT == 0.7e-3
    e = E_MM * 0.0
    e[3] = peak_mm
    m = compute_metrics(T, P_D, P_D - e[None] * 1e-3, U, BOUNDS)
    assert m["wall_contact"] is wall
    assert m["peak_abs_error_mm"] == pytest.approx(abs(peak_mm), rel=1e-9)
    assert m["diverged"] is False


def test_wall_contact_exactly_at_the_limit():
    # |e| = WALL_LIMIT exactly (p_d = 0, p = -WALL_LIMIT) counts as contact ("|e| >= 0.7 mm").
    z = np.zeros((1, 7))
    p = z.copy()
    p[0, 2] = -WALL_LIMIT
    assert compute_metrics(T, z, p, U, BOUNDS)["wall_contact"] is True
    p[0, 2] = -np.nextafter(WALL_LIMIT, 0.0)
    assert compute_metrics(T, z, p, U, BOUNDS)["wall_contact"] is False


@pytest.mark.parametrize("peak_mm, diverged", [(9.99, False), (10.0, False), (10.01, True), (-12.0, True),
                                              (1e6, True)])
def test_diverged_above_10_mm(peak_mm, diverged):
    assert DIVERGENCE_LIMIT == 10e-3
    e = E_MM * 0.0
    e[5] = peak_mm
    m = compute_metrics(T, np.zeros((1, 7)), -e[None] * 1e-3, U, BOUNDS)
    assert m["diverged"] is diverged
    assert m["wall_contact"] is True


@pytest.mark.parametrize("where", ["p", "u"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_diverged_for_non_finite_values(where, bad):
    p, u = P.copy(), U.copy()
    (p if where == "p" else u)[0, 4] = bad
    m = compute_metrics(T, P_D, p, u, BOUNDS)
    assert m["diverged"] is True
    if where == "p":
        # A non-finite position cannot claim to have stayed clear of the wall.
        assert m["wall_contact"] is True


def test_2d_error_is_the_euclidean_norm():
    # e = (3, 4) mm -> 5 mm (eq. 3-19 with the sign fixed: √((x_d - x)² + (z_d - z)²)).
    p_d = np.array([[0.010, 0.010], [0.010, 0.010]])
    p = np.array([[0.007, 0.013], [0.006, 0.014]])
    np.testing.assert_allclose(tracking_error(p_d, p), [5e-3, 5e-3], rtol=1e-12)
    m = compute_metrics([0.0, 1.0], p_d, p, np.zeros((2, 2)), [0.0, 1.0, 2.0])
    assert m["peak_abs_error_mm"] == pytest.approx(5.0, rel=1e-12)
    assert m["error_min_mm"] == pytest.approx(5.0, rel=1e-12)     # a norm is never negative
    # u: rms over samples of the vector norm; total variation summed over axes.
    u = np.array([[0.03, 0.0], [0.04, 0.02]])
    m = compute_metrics([0.0, 1.0], p_d, p, u, [0.0, 1.0, 2.0])
    assert m["rms_u"] == pytest.approx(math.sqrt((0.05**2 + 0.02**2) / 2), rel=1e-12)
    assert m["u_total_variation"] == pytest.approx(0.03 + 0.02, rel=1e-12)
    assert m["max_abs_u"] == pytest.approx(0.04)


def test_1d_error_is_signed():
    np.testing.assert_allclose(tracking_error([[0.001, 0.0]], [[0.0, 0.002]]), [0.001, -0.002])


def test_empty_hold_window_is_nan():
    m = compute_metrics(T, P_D, P, U, [0.0, 3.0])
    assert math.isnan(m["hold_min_mm"]) and math.isnan(m["hold_max_mm"])
    assert m["transient_peak_mm"] == pytest.approx(0.6)   # the first segment is the whole run


def test_batch_equals_per_member_calls():
    rng = np.random.default_rng(0)
    B = 4
    p_d = np.broadcast_to(P_D[:, None, :], (1, B, 7)).copy()
    p = p_d + rng.uniform(-1e-3, 1e-3, size=(1, B, 7))
    p[0, 3, 2] = 0.05                                   # member 3 diverges
    u = rng.uniform(-0.08, 0.08, size=(1, B, 7))
    u_max = np.array([0.07, 0.05, 0.03, 0.07])
    batch = compute_metrics(T, p_d, p, u, BOUNDS, u_max)
    for key in METRIC_KEYS:
        assert np.shape(batch[key]) == (B,), key
    for i in range(B):
        single = compute_metrics(T, p_d[:, i], p[:, i], u[:, i], BOUNDS, u_max[i])
        for key in METRIC_KEYS:
            assert batch[key][i] == pytest.approx(single[key], rel=1e-14), (key, i)
    assert batch["diverged"].tolist() == [False, False, False, True]


def test_batch_2d():
    p_d = np.zeros((2, 3, 2))
    p = np.zeros((2, 3, 2))
    p[0, :, 1] = [0.003, 0.0, 0.006]
    p[1, :, 1] = [0.004, 0.001, 0.008]
    m = compute_metrics([0.0, 1.0], p_d, p, np.zeros((2, 3, 2)), [0.0, 1.0])
    np.testing.assert_allclose(m["peak_abs_error_mm"], [5.0, 1.0, 10.0], rtol=1e-12)
    assert m["wall_contact"].tolist() == [True, True, True]
    assert m["diverged"].tolist() == [False, False, False]
    # No hold segment: one NaN per member, not a single NaN.
    assert m["hold_min_mm"].shape == m["hold_max_mm"].shape == (3,)
    assert np.all(np.isnan(m["hold_min_mm"])) and np.all(np.isnan(m["hold_max_mm"]))


def test_saturated_fraction_in_norm_mode():
    # A 2-D command cut back to norm 0.07 has no single axis at the limit: only norm mode counts it.
    import mrcontrol.metrics as mm
    t = np.arange(4) * 0.002
    u = np.array([[0.07 / np.sqrt(2)] * 2 + [0.01] * 2, [0.07 / np.sqrt(2)] * 2 + [0.01] * 2])
    p = np.zeros((2, 4))
    per_axis = mm.compute_metrics(t, p, p, u, [0.0, 0.004, 0.006], u_max=0.07)
    norm = mm.compute_metrics(t, p, p, u, [0.0, 0.004, 0.006], u_max=0.07, norm_limit=True)
    assert per_axis["saturated_fraction"] == 0.0
    assert norm["saturated_fraction"] == 0.5


# --------------------------------------------------------------------------------------------------
# Windows: how many segments, and the 1 ns tolerance at each edge
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("bounds, transient, hold_min, hold_max", [
    ([0.0], 0.6, math.nan, math.nan),             # no segment: the transient is the whole run, no hold
    ([0.0, 1.0], 0.3, math.nan, math.nan),        # one segment: the transient is t <= 1, no hold
    ([0.0, 1.0, 2.0], 0.3, -0.2, 0.1),            # two: the hold is t in [1, 2]
    ([0.0, 0.5, 2.5], 0.3, -0.2, 0.4),            # transient |0, 0.3|; hold 0.3 -0.2 0.1 -0.05 0.4
    ([0.0, 1.0, 2.0, 3.0], 0.3, -0.2, 0.1),
])
def test_windows_for_each_number_of_segments(bounds, transient, hold_min, hold_max):
    m = compute_metrics(T, P_D, P, U, bounds)
    assert m["transient_peak_mm"] == pytest.approx(transient, rel=1e-9)
    assert m["hold_min_mm"] == pytest.approx(hold_min, rel=1e-9, nan_ok=True)
    assert m["hold_max_mm"] == pytest.approx(hold_max, rel=1e-9, nan_ok=True)


UP, DOWN = math.inf, -math.inf


@pytest.mark.parametrize("t_edge, in_transient, in_hold", [
    (1.0 + 1e-9, True, True),                                 # within the tolerance of the 1 s bound
    (np.nextafter(1.0 + 1e-9, UP), False, True),
    (1.0 - 1e-9, True, True),
    (np.nextafter(1.0 - 1e-9, DOWN), True, False),
    (2.0 + 1e-9, False, True),                                # the end of the hold, 2 s
    (np.nextafter(2.0 + 1e-9, UP), False, False),
])
@pytest.mark.parametrize("dtype", [float, np.float32], ids=["float64-bounds", "float32-bounds"])
def test_window_edges_have_a_1_ns_tolerance(t_edge, in_transient, in_hold, dtype):
    # Two samples: e = 0.1 mm at t = 0 (always in the transient), e = 0.5 mm at the edge. The
    # tolerance is applied in double precision even to single-precision bounds (exactly 0, 1, 2, 3).
    t = np.array([0.0, t_edge])
    e = np.array([0.1, 0.5])
    z = np.zeros((1, 2))
    m = compute_metrics(t, z, -e[None] * 1e-3, z, np.array(BOUNDS, dtype=dtype))
    assert m["transient_peak_mm"] == pytest.approx(0.5 if in_transient else 0.1, rel=1e-12)
    assert m["hold_max_mm"] == pytest.approx(0.5 if in_hold else math.nan, rel=1e-12, nan_ok=True)


# --------------------------------------------------------------------------------------------------
# The saturation limit: its 1e-12 tolerance, per member, and None
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("norm_limit", [False, True])
def test_saturation_tolerance_is_1e_12_relative(norm_limit):
    # A sample at u_max (1 - 1e-12) counts as saturated, the next float below it does not; in norm mode
    # a command (a, 0) has norm a exactly.
    edge = 0.07 * (1 - 1e-12)
    below = np.nextafter(edge, 0.0)
    u = np.array([[edge, below, 0.07, 0.0], [0.0, 0.0, 0.0, 0.0]])
    z = np.zeros((2, 4))
    m = compute_metrics(np.arange(4) * 0.5, z, z, u, [0.0, 1.0, 2.0], 0.07, norm_limit=norm_limit)
    assert m["saturated_fraction"] == pytest.approx(2 / 4, rel=1e-12)       # edge and 0.07 itself


def test_u_max_per_member_with_none_for_no_limit():
    # Batch limits as an object array, as np.array([s.actuator.u_max for s in scenarios]) gives: None is
    # "no limit" for that member only.
    u = np.stack([U, U, U], axis=1)                 # (1, 3, 7)
    p_d = np.stack([P_D, P_D, P_D], axis=1)
    p = np.stack([P, P, P], axis=1)
    m = compute_metrics(T, p_d, p, u, BOUNDS, np.array([0.05, None, 0.03], dtype=object))
    np.testing.assert_allclose(m["saturated_fraction"], [2 / 7, 0.0, 3 / 7], rtol=1e-12)
    assert compute_metrics(T, P_D, P, U, BOUNDS, None)["saturated_fraction"] == 0.0


# --------------------------------------------------------------------------------------------------
# Non-finite runs: the finite prefix, the last sample, a blow-up from the start
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("where, axis", [("p", 0), ("p", 1), ("u", 0), ("u", 1)])
def test_finite_prefix_per_sample_over_all_axes(where, axis):
    # A NaN on any one axis ends the prefix at that sample; the other members and samples are not touched.
    p, u = np.zeros((2, 2, 5)), np.zeros((2, 2, 5))
    (p if where == "p" else u)[axis, 1, 2] = np.nan
    np.testing.assert_array_equal(finite_prefix(p, u), [[True] * 5, [True, True, False, False, False]])


@pytest.mark.parametrize("k, fraction", [(1, 1 / 1), (3, 2 / 3), (6, 3 / 6), (None, 4 / 7)])
def test_saturated_fraction_counts_the_finite_samples_only(k, fraction):
    # u_max = 0.03 is reached at samples 0, 2, 5 and 6; the run blows up (p = NaN) at sample k.
    u = U.copy()
    u[0, 0] = 0.03
    p = P.copy()
    if k is not None:
        p[0, k] = np.nan
    m = compute_metrics(T, P_D, p, u, BOUNDS, 0.03)
    assert m["saturated_fraction"] == pytest.approx(fraction, rel=1e-12)
    assert m["diverged"] is (k is not None)


@pytest.mark.parametrize("k, peak", [(4, 0.3), (6, 0.4)])
@pytest.mark.parametrize("where", ["p", "u"])
def test_a_blow_up_is_scored_on_the_samples_before_it(where, k, peak):
    # Non-finite from sample k on (k = 6: only the last sample); peak over E_MM[:k].
    p, u = P.copy(), U.copy()
    (p if where == "p" else u)[0, k:] = np.nan
    m = compute_metrics(T, P_D, p, u, BOUNDS)
    assert m["peak_abs_error_mm"] == pytest.approx(peak, rel=1e-9)
    assert m["diverged"] is True
    assert m["wall_contact"] is True       # a blow-up cannot claim to have stayed clear of the wall


def test_a_run_non_finite_from_the_first_sample_is_scored_without_warnings():
    p = np.full((1, 7), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = compute_metrics(T, P_D, p, U, BOUNDS, 0.07)
    for key in ("error_min_mm", "error_max_mm", "transient_peak_mm", "hold_min_mm", "hold_max_mm",
                "peak_abs_error_mm", "max_abs_u", "rms_u", "min_wall_clearance_mm"):
        assert math.isnan(m[key]), key
    assert m["u_total_variation"] == 0.0 and m["saturated_fraction"] == 0.0
    assert m["diverged"] is True and m["wall_contact"] is True


def test_a_run_read_back_from_json_scores_the_same():
    # The project writes NaN and inf as null; lists with None must score like the NaN arrays.
    p, u = P.copy(), U.copy()
    p[0, 4], p[0, 5:] = np.inf, np.nan
    u[0, 5:] = np.nan
    clear = WALL_LIMIT - np.abs(P_D - p)[0]
    arrays = dict(t=T, p_d=P_D, p=p, u_sat=u, bounds=BOUNDS, clearance=clear)
    loaded = json.loads(to_json({k: np.asarray(v).tolist() for k, v in arrays.items()}))
    assert loaded["p"][0][4] is None and loaded["u_sat"][0][6] is None and loaded["clearance"][5] is None
    want = compute_metrics(**arrays, u_max=0.03)
    got = compute_metrics(**loaded, u_max=0.03)
    assert got == pytest.approx(want, rel=1e-15, nan_ok=True)
    assert got["peak_abs_error_mm"] == pytest.approx(0.3, rel=1e-9) and got["saturated_fraction"] == 0.25


@pytest.mark.parametrize("p_d, p, want", [
    ([[0.001, None]], [[0.0, 0.0]], [0.001, math.nan]),
    ([[0.001, 0.0]], [[0.0, None]], [0.001, math.nan]),
    ([[0.003, None], [0.004, 0.0]], [[0.0, 0.0], [0.0, 0.0]], [0.005, math.nan]),
    ([[0.003, 0.0], [0.004, 0.0]], [[0.0, 0.0], [0.0, None]], [0.005, math.nan]),
])
def test_tracking_error_reads_none_as_nan(p_d, p, want):
    np.testing.assert_allclose(tracking_error(p_d, p), want, rtol=1e-12)


# --------------------------------------------------------------------------------------------------
# A given wall clearance, and single-precision records
# --------------------------------------------------------------------------------------------------

CLEAR_MM = np.array([0.5, 0.4, 0.3, 0.2, 0.35, 0.45, 0.1])


@pytest.mark.parametrize("low, contact", [(0.1, False), (1e-9, False), (0.0, True), (-0.05, True)])
def test_given_clearance_is_its_minimum_in_mm(low, contact):
    c = CLEAR_MM.copy()
    c[6] = low
    m = compute_metrics(T, P_D, P, U, BOUNDS, clearance=c * 1e-3)
    assert m["min_wall_clearance_mm"] == pytest.approx(low, rel=1e-12)
    assert m["wall_contact"] is contact


def test_given_clearance_per_member_over_the_finite_samples():
    # Member 1 blows up at sample 5: its clearance there (-1 mm) and after (0.15 mm) is not counted.
    c = np.stack([CLEAR_MM, CLEAR_MM + 0.05]) * 1e-3
    c[1, 5] = -1e-3
    p = np.stack([P, P], axis=1)
    p[0, 1, 5:] = np.nan
    m = compute_metrics(T, np.stack([P_D, P_D], axis=1), p, np.stack([U, U], axis=1), BOUNDS, clearance=c)
    np.testing.assert_allclose(m["min_wall_clearance_mm"], [0.1, 0.25], rtol=1e-12)
    assert m["wall_contact"].tolist() == [False, True]


def test_single_precision_records_are_scored_in_double_precision():
    # float32 signals give the metrics of the same values widened to float64, not float32 arithmetic.
    rng = np.random.default_rng(1)
    p = (P + rng.uniform(-1e-4, 1e-4, P.shape)).astype(np.float32)
    u = (U + rng.uniform(-1e-3, 1e-3, U.shape)).astype(np.float32)
    c = (CLEAR_MM * 1e-3 + rng.uniform(0, 1e-5, 7)).astype(np.float32)
    single = compute_metrics(T, P_D.astype(np.float32), p, u, BOUNDS, 0.07, clearance=c)
    double = compute_metrics(T, P_D.astype(np.float32).astype(float), p.astype(float), u.astype(float),
                             BOUNDS, 0.07, clearance=c.astype(float))
    for key in METRIC_KEYS:
        assert single[key] == pytest.approx(double[key], rel=1e-15, abs=0.0), key


# --------------------------------------------------------------------------------------------------
# Arguments that mean nothing: refused naming the argument (before: IndexError, numpy's "duplicate value
# in 'axis'", broadcasting errors)
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("changes, message", [
    ({"p": 0.0, "p_d": 0.0, "u_sat": 0.0}, r"p of shape \(\): must be \(n_axes, \*batch, n_t\) .* n_t = 7"),
    ({"p": np.zeros((1, 6))}, r"p of shape \(1, 6\): must be .*n_t = 7 samples"),
    ({"p": np.zeros((4, 7)), "p_d": np.zeros((4, 7)), "u_sat": np.zeros((4, 7))}, r"1 to 3 axes"),
    ({"u_sat": np.zeros((1, 3))}, r"u_sat of shape \(1, 3\): must broadcast to \(1, 7\)"),
    ({"p_d": np.zeros((2, 7))}, r"p_d of shape \(2, 7\): must broadcast to \(1, 7\)"),
    ({"clearance": np.zeros(3)}, r"clearance of shape \(3,\): must broadcast to \(7,\)"),
    ({"u_max": [0.07, 0.07]}, r"u_max of shape \(2,\): must broadcast to \(\)"),
    ({"u_max": "0.07"}, r"u_max = '0.07': must be a number or a rectangular array"),
    ({"p": [[0.0] * 6 + ["x"]]}, r"p = .*: must be a number or a rectangular array of real numbers"),
    ({"p": [[0.0] * 7, [0.0]]}, r"p = .*rectangular"),
    ({"u_sat": U.astype(complex)}, r"u_sat = .*real numbers"),
    ({"t": T[:, None]}, r"t of shape \(7, 1\): must be a non-empty 1-D array"),
    ({"t": np.array([0.0, math.nan, 1, 1.5, 2, 2.5, 3])}, r"t\[1\] = nan: must be finite"),
    ({"bounds": [[0.0, 1.0]]}, r"bounds of shape \(1, 2\): must be a 1-D array"),
])
def test_meaningless_arguments_are_refused(changes, message):
    from mrcontrol.errors import ParameterError
    args = {"t": T, "p_d": P_D, "p": P, "u_sat": U, "bounds": BOUNDS, **changes}
    with pytest.raises(ParameterError, match=message):
        compute_metrics(**args)


def test_a_member_without_a_limit_and_one_with():
    # u_max per member, None meaning none: the member without one is never saturated
    p, pd, u = (np.stack([a, a], axis=1) for a in (P, P_D, U))
    got = compute_metrics(T, pd, p, u, BOUNDS, u_max=[0.03, None])
    assert got["saturated_fraction"].tolist() == [compute_metrics(T, P_D, P, U, BOUNDS, u_max=0.03)
                                                  ["saturated_fraction"], 0.0]
