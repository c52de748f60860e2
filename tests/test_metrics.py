"""Run metrics on hand-made arrays with known answers (reading 14 for the 2-D error)."""

import math

import numpy as np
import pytest

from mrcontrol.metrics import DIVERGENCE_LIMIT, METRIC_KEYS, WALL_LIMIT, compute_metrics, tracking_error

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
