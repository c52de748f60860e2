"""Desired trajectory: quintic segments (eqs. 3-6 to 3-13, reading 5) and the source block."""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrcontrol.blocks.trajectory import (
    TRAJECTORY_PRESETS,
    Segment,
    Trajectory,
    evaluate_trajectory,
    quintic_coefficients,
    trajectory_preset,
    trajectory_source,
)
from mrcontrol.errors import ParameterError


def poly(c, tau):
    """p, v, a of a quintic with coefficients c[k] (k = 0..5) at tau, written out independently."""
    p = sum(c[k] * tau**k for k in range(6))
    v = sum(k * c[k] * tau ** (k - 1) for k in range(1, 6))
    a = sum(k * (k - 1) * c[k] * tau ** (k - 2) for k in range(2, 6))
    return p, v, a


def q(t):
    """The first segment of eq. 3-13 from its exact coefficients: 0 -> 10 mm in 1.5 s."""
    s = t / 1.5
    return 0.01 * (10 * s**3 - 15 * s**4 + 6 * s**5)


# -- the thesis preset ------------------------------------------------------------------------------


def test_thesis_1d_first_segment_matches_printed_eq_3_13():
    c = trajectory_preset("thesis-1d").coefficients()
    assert c.shape == (3, 6, 1)
    a = c[0, :, 0]
    assert a[:3].tolist() == [0.0, 0.0, 0.0]
    # Exact: a3 = 20*0.01/(2*1.5³) = 0.029630, a4 = -30*0.01/(2*1.5⁴) = -0.029630,
    # a5 = 12*0.01/(2*1.5⁵) = 0.0079012.
    assert a[3] == pytest.approx(0.2 / 6.75, rel=1e-12)
    assert a[4] == pytest.approx(-0.3 / 10.125, rel=1e-12)
    assert a[5] == pytest.approx(0.12 / 15.1875, rel=1e-12)
    # The printed 0.029 t³ - 0.029 t⁴ + 0.0079 t⁵, to the printed (truncated) digits.
    assert math.floor(a[3] * 1e3) / 1e3 == pytest.approx(0.029)
    assert math.floor(-a[4] * 1e3) / 1e3 == pytest.approx(0.029)
    assert math.floor(a[5] * 1e4) / 1e4 == pytest.approx(0.0079)
    assert a[3] == pytest.approx(-a[4], rel=1e-12)


def test_thesis_1d_hold_and_third_segment():
    traj = trajectory_preset("thesis-1d")
    assert traj.boundaries.tolist() == [0.0, 1.5, 3.5, 5.0]
    t_hold = np.linspace(1.5, 3.5, 41)
    p, v, a = traj(t_hold)
    np.testing.assert_allclose(p[0], 0.01, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(a[0], 0.0, atol=1e-15)
    # Reading 5: the third segment is 0.01 - q(t - 3.5), not the printed -0.029 t³ + ...
    t3 = np.linspace(3.5, 5.0, 61)
    p3, _, _ = traj(t3)
    np.testing.assert_allclose(p3[0], 0.01 - q(t3 - 3.5), rtol=0, atol=1e-15)
    printed = -0.029 * t3**3 + 0.029 * t3**4 - 0.0079 * t3**5
    assert abs(printed[0] - 0.01) > 0.5       # the printed form does not even start at 10 mm


def test_thesis_1d_first_segment_values():
    traj = trajectory_preset("thesis-1d")
    t = np.linspace(0, 1.5, 31)
    p, v, a = traj(t)
    np.testing.assert_allclose(p[0], q(t), rtol=0, atol=1e-15)
    # Mid-move: half way, peak speed 15/8 * 10 mm / 1.5 s = 12.5 mm/s (reading 1), zero acceleration.
    p, v, a = traj(0.75)
    assert p[0] == pytest.approx(0.005, abs=1e-15)
    assert v[0] == pytest.approx(0.0125, rel=1e-12)
    assert a[0] == pytest.approx(0.0, abs=1e-12)


def test_thesis_2d_moves_both_axes_like_the_first_segment():
    traj = TRAJECTORY_PRESETS["thesis-2d"]()
    assert traj.n_axes == 2
    t = np.array([0.0, 0.3, 0.75, 1.2, 1.5, 2.0])
    p, _, _ = traj(t)
    np.testing.assert_allclose(p[0], q(np.minimum(t, 1.5)), atol=1e-15)
    np.testing.assert_array_equal(p[0], p[1])


def test_default_trajectory_is_the_thesis_1d_preset():
    assert Trajectory() == trajectory_preset("thesis-1d")


@pytest.mark.parametrize("traj_name", ["thesis-1d", "thesis-2d"])
def test_every_segment_meets_its_boundary_conditions(traj_name):
    traj = trajectory_preset(traj_name)
    points = [traj.start] + [s.to for s in traj.segments]
    for i, seg in enumerate(traj.segments):
        c = traj.coefficients()[i]
        for tau, target in ((0.0, points[i]), (seg.duration, points[i + 1])):
            p, v, a = poly(c, tau)
            np.testing.assert_allclose(p, target, rtol=0, atol=1e-15)
            np.testing.assert_allclose(v, 0.0, atol=1e-14)
            np.testing.assert_allclose(a, 0.0, atol=1e-13)


# -- general trajectories (hypothesis) ---------------------------------------------------------------

coord = st.floats(-0.05, 0.05, allow_nan=False)
durations = st.floats(0.05, 5.0, allow_nan=False)


@st.composite
def trajectories(draw):
    n = draw(st.integers(1, 3))
    start = tuple(draw(st.lists(coord, min_size=n, max_size=n)))
    segs = tuple(Segment(tuple(draw(st.lists(coord, min_size=n, max_size=n))), draw(durations))
                 for _ in range(draw(st.integers(1, 4))))
    return Trajectory(start, segs)


@given(traj=trajectories())
def test_random_trajectory_boundary_conditions(traj):
    points = [traj.start] + [s.to for s in traj.segments]
    t_ends = traj.boundaries
    for i, seg in enumerate(traj.segments):
        c = traj.coefficients()[i]
        scale = max(1e-3, float(np.max(np.abs(np.subtract(points[i + 1], points[i])))))
        for tau, target in ((0.0, points[i]), (seg.duration, points[i + 1])):
            p, v, a = poly(c, tau)
            np.testing.assert_allclose(p, target, rtol=0, atol=1e-12 * scale)
            np.testing.assert_allclose(v, 0.0, atol=1e-11 * scale / seg.duration)
            np.testing.assert_allclose(a, 0.0, atol=1e-10 * scale / seg.duration**2)
        # evaluate_trajectory at the segment's start time gives its start point at rest.
        p, v, a = evaluate_trajectory(traj, t_ends[i])
        np.testing.assert_allclose(p, points[i], rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(v, 0.0, atol=1e-11 * scale / seg.duration)
    # Holding after the end and at the start before 0.
    p, v, a = evaluate_trajectory(traj, np.array([t_ends[-1], t_ends[-1] + 0.1, t_ends[-1] + 100.0]))
    np.testing.assert_allclose(p, np.repeat(np.array(points[-1])[:, None], 3, axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
    np.testing.assert_allclose(a, 0.0, atol=1e-7)
    p, v, a = evaluate_trajectory(traj, -1.0)
    np.testing.assert_allclose(p, traj.start, rtol=0, atol=1e-15)
    np.testing.assert_allclose(v, 0.0, atol=1e-15)


@given(p0=coord, pf=coord, tf=durations,
       v0=st.floats(-0.1, 0.1), vf=st.floats(-0.1, 0.1), a0=st.floats(-1, 1), af=st.floats(-1, 1))
def test_quintic_meets_nonzero_boundary_conditions(p0, pf, tf, v0, vf, a0, af):
    # Eqs. 3-7 to 3-12 with 30 p0 - 30 pf in a4 (the printed sign of eq. 3-11 is wrong).
    c = quintic_coefficients(p0, pf, tf, v0, vf, a0, af)
    assert c.shape == (6,)
    scale = 1.0 + abs(pf - p0) / tf**3 + (abs(v0) + abs(vf)) / tf**2 + abs(a0) + abs(af)
    for tau, (pt, vt, at) in ((0.0, (p0, v0, a0)), (tf, (pf, vf, af))):
        p, v, a = poly(c, tau)
        assert p == pytest.approx(pt, abs=1e-12 * scale * max(1, tf**3))
        assert v == pytest.approx(vt, abs=1e-12 * scale * max(1, tf**2))
        assert a == pytest.approx(at, abs=1e-11 * scale * max(1, tf))


def test_quintic_of_single_precision_inputs_is_computed_in_double():
    # float32 ends are converted to float64 first: the same coefficients as for the same values as doubles.
    p0, pf = np.float32(0.002), np.float32(0.01)
    c = quintic_coefficients(p0, pf, 1.5, np.float32(0.003))
    assert c.dtype == np.float64
    np.testing.assert_allclose(c, quintic_coefficients(float(p0), float(pf), 1.5, float(np.float32(0.003))),
                               rtol=1e-15, atol=0)


def test_evaluation_uses_all_six_coefficients():
    # Trajectory segments are rest-to-rest (a_1 = a_2 = 0); give one a general quintic (v0, a0 != 0)
    # and the evaluation must still be p, v, a of all six terms, written out independently by poly().
    traj = Trajectory((0.001,), (Segment((0.01,), 1.2),))
    c = quintic_coefficients(0.001, 0.01, 1.2, v0=0.02, vf=-0.01, a0=0.3, af=-0.2)
    traj.__dict__["_coef"] = c[None, :, None]                     # the cached (n_seg, 6, n_axes)
    for tau in (0.0, 0.4, 1.2):
        expected = poly(c, tau)
        np.testing.assert_allclose(np.ravel(traj(tau)), expected, rtol=1e-13, atol=1e-17)
        np.testing.assert_allclose(np.ravel(traj(np.array([tau]))), expected, rtol=1e-13, atol=1e-17)
    # At the ends: the boundary conditions themselves.
    np.testing.assert_allclose(np.ravel(traj(0.0)), [0.001, 0.02, 0.3], rtol=1e-12)
    np.testing.assert_allclose(np.ravel(traj(1.2)), [0.01, -0.01, -0.2], rtol=1e-12)


@pytest.mark.parametrize("t", [0.75, Fraction(3, 4), [Fraction(3, 4)], np.float32(0.75), [0.75]])
def test_any_real_time_gives_float_results(t):
    # Half way through the first thesis segment: 5 mm, 12.5 mm/s, 0 m/s², in float64 whatever t's type.
    p, v, a = trajectory_preset("thesis-1d")(t)
    assert p.dtype == v.dtype == a.dtype == np.float64
    np.testing.assert_allclose(np.ravel([p, v, a]), [0.005, 0.0125, 0.0], rtol=1e-12, atol=1e-15)


def test_velocity_and_acceleration_agree_with_finite_differences():
    traj = Trajectory((0.0, 0.002), (Segment((0.01, -0.003), 1.5), Segment((0.004, 0.006), 0.8)))
    t = np.linspace(0.01, 2.29, 97)
    h = 1e-5
    p_plus, v_plus, _ = traj(t + h)
    p_minus, v_minus, _ = traj(t - h)
    _, v, a = traj(t)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), v, rtol=0, atol=1e-8)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), a, rtol=0, atol=1e-6)
    assert np.max(np.abs(v)) > 0.005            # the comparison is not between zeros


def test_scalar_and_array_time_agree():
    traj = trajectory_preset("thesis-1d")
    t = np.array([-0.5, 0.0, 0.4, 1.5, 2.2, 3.5, 4.1, 5.0, 7.0])
    pa, va, aa = traj(t)
    for j, tj in enumerate(t):
        ps, vs, as_ = traj(float(tj))
        assert ps.shape == (1,)
        np.testing.assert_allclose([ps[0], vs[0], as_[0]], [pa[0, j], va[0, j], aa[0, j]], rtol=1e-14,
                                   atol=1e-17)


def test_source_block_outputs_and_time_base():
    traj = Trajectory((0.0, 0.0), (Segment((0.01, -0.004), 1.5),))
    blk = trajectory_source(traj, name="desired")
    assert blk.dt is None
    assert blk.ninputs == 0 and blk.nstates == 0
    assert blk.name == "desired"
    assert trajectory_source(traj).name == "traj"                 # the default name
    assert blk.output_labels == ["p_d[0]", "p_d[1]", "v_d[0]", "v_d[1]", "a_d[0]", "a_d[1]"]
    for t in (0.0, 0.3, 1.1, 2.0):
        p, v, a = evaluate_trajectory(traj, t)
        np.testing.assert_array_equal(blk.output(t, [], []), np.concatenate([p, v, a]))
    out = blk.output(0.75, [], [])
    assert out[0] == pytest.approx(0.005) and out[1] == pytest.approx(-0.002)
    assert out[2] == pytest.approx(0.0125) and out[3] == pytest.approx(-0.005)


def test_trajectory_without_segments_holds_its_start():
    traj = Trajectory((0.001, -0.002), ())
    p, v, a = traj(np.array([0.0, 1.0, 10.0]))
    assert p.dtype == v.dtype == a.dtype == np.float64
    np.testing.assert_array_equal(p, [[0.001] * 3, [-0.002] * 3])
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(a, 0.0)
    for t in (-1.0, 0.0, 10.0):                                   # the scalar path too
        p, v, a = traj(t)
        np.testing.assert_array_equal(np.concatenate([p, v, a]), [0.001, -0.002, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("build, text", [
    (lambda: Segment([1], 2), "Segment(to=(1.0,), duration=2.0)"),
    (lambda: Trajectory([0], [{"to": [1], "duration": 2}]),
     "Trajectory(start=(0.0,), segments=(Segment(to=(1.0,), duration=2.0),))"),
])
def test_fields_are_stored_as_float_tuples_and_segments(build, text):
    # Lists and ints become tuples of floats; a segment given as a dict becomes a Segment.
    assert repr(build()) == text


@pytest.mark.parametrize("build, pattern", [
    (lambda: Segment((0.01,), 0.0), r"trajectory\.segments\.duration = 0\.0: must be >= 1e-06 and <= 1e\+06"),
    (lambda: Segment((0.01,), -1.5), r"trajectory\.segments\.duration = -1\.5: must be >= 1e-06"),
    (lambda: Segment((), 1.0), r"trajectory\.segments\.to = \[\]: must not be empty"),
    (lambda: Segment("ab", 1.0), r"trajectory\.segments\.to = 'ab': must be a list of numbers"),
    (lambda: Trajectory((0.0, 0.0), (Segment((0.01,), 1.0),)),
     r"trajectory\.segments\[0\]\.to = \[0\.01\]: must have 2 value\(s\)"),
    (lambda: Trajectory((float("inf"),), ()), r"trajectory\.start\[0\] = inf: must be finite"),
    (lambda: trajectory_preset("thesis-3d"),
     r"trajectory\.preset = 'thesis-3d': must be one of 'thesis-1d' \| 'thesis-2d'"),
])
def test_bad_trajectories_rejected(build, pattern):
    with pytest.raises(ParameterError, match=pattern):
        build()
