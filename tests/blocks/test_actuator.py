"""Actuator saturation (eq. 2-31): per-axis clip and norm scaling."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrcontrol.blocks.actuator import Actuator, saturate, saturation_block
from mrcontrol.errors import ParameterError


@pytest.mark.parametrize("u, u_max, expected", [
    ([0.05], 0.07, [0.05]),
    ([0.09], 0.07, [0.07]),
    ([-0.09], 0.07, [-0.07]),
    ([0.07], 0.07, [0.07]),
    ([0.1, -0.03], 0.05, [0.05, -0.03]),       # each axis on its own
    ([-0.2, 0.2, 0.01], 0.07, [-0.07, 0.07, 0.01]),
    ([1e3], np.inf, [1e3]),                    # no limit
])
def test_per_axis_saturation(u, u_max, expected):
    np.testing.assert_allclose(saturate(np.array(u), u_max), expected, rtol=1e-15)


@pytest.mark.parametrize("u, u_max, expected", [
    ([0.06, 0.08], 0.05, [0.03, 0.04]),        # |u| = 0.1 -> scaled by 1/2
    ([0.03, 0.04], 0.05, [0.03, 0.04]),        # on the limit: unchanged
    ([0.0, 0.0], 0.05, [0.0, 0.0]),            # zero stays zero (no 0/0)
    ([0.0, -0.2], 0.07, [0.0, -0.07]),
    ([0.1, 0.1], np.inf, [0.1, 0.1]),
])
def test_norm_saturation(u, u_max, expected):
    np.testing.assert_allclose(saturate(np.array(u), u_max, norm=True), expected, rtol=1e-14, atol=0)


def test_per_axis_differs_from_norm():
    u = np.array([0.06, 0.06])
    np.testing.assert_allclose(saturate(u, 0.07), [0.06, 0.06])
    np.testing.assert_allclose(np.linalg.norm(saturate(u, 0.07, norm=True)), 0.07, rtol=1e-14)


vec = st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=3)


@given(u=vec, u_max=st.floats(0.001, 0.5))
def test_norm_mode_keeps_direction_and_bounds_the_norm(u, u_max):
    u = np.array(u)
    s = saturate(u, u_max, norm=True)
    n, ns = np.linalg.norm(u), np.linalg.norm(s)
    assert ns <= u_max * (1 + 1e-12)
    if n <= u_max:
        np.testing.assert_array_equal(s, u)
    else:
        assert ns == pytest.approx(u_max, rel=1e-12)
        np.testing.assert_allclose(s * n, u * ns, rtol=1e-12, atol=1e-15)   # same direction


@given(u=vec, u_max=st.floats(0.001, 0.5))
def test_per_axis_mode_bounds_every_axis(u, u_max):
    u = np.array(u)
    s = saturate(u, u_max)
    assert np.all(np.abs(s) <= u_max)
    inside = np.abs(u) <= u_max
    np.testing.assert_array_equal(s[inside], u[inside])
    np.testing.assert_array_equal(s[~inside], np.sign(u[~inside]) * u_max)


def test_saturate_broadcasts_per_member_limits():
    u = np.array([[0.1, 0.1, -0.1], [0.0, 0.2, 0.0]])          # (n_axes=2, batch=3)
    lim = np.array([0.05, 0.07, 1.0])
    np.testing.assert_allclose(saturate(u, lim), [[0.05, 0.07, -0.1], [0.0, 0.07, 0.0]])
    s = saturate(u, lim, norm=True)
    for i in range(3):
        np.testing.assert_allclose(s[:, i], saturate(u[:, i], lim[i], norm=True), rtol=1e-15)


@pytest.mark.parametrize("actuator, u, expected", [
    (Actuator(), [5.0, -7.0], [5.0, -7.0]),                       # None: no limit
    (Actuator(u_max=0.07), [0.1, -0.02], [0.07, -0.02]),
    (Actuator(u_max=0.05, limit="norm"), [0.06, 0.08], [0.03, 0.04]),
])
def test_saturation_block(actuator, u, expected):
    blk = saturation_block(actuator, 2)
    assert blk.dt is None and blk.nstates == 0
    assert blk.input_labels == ["u[0]", "u[1]"] and blk.output_labels == ["u_sat[0]", "u_sat[1]"]
    np.testing.assert_allclose(blk.output(0.0, [], u), expected, rtol=1e-14)


def test_actuator_defaults():
    a = Actuator()
    assert a.u_max is None and a.limit == "per-axis"
    assert Actuator(u_max=0.07).u_max == 0.07


@pytest.mark.parametrize("kwargs, pattern", [
    ({"u_max": 0.0}, r"actuator\.u_max = 0\.0: must be > 0"),
    ({"u_max": -0.07}, r"actuator\.u_max = -0\.07: must be > 0"),
    ({"u_max": "70mT"}, r"actuator\.u_max = '70mT': must be a real number"),
    ({"limit": "l2"}, r"actuator\.limit = 'l2': must be one of 'per-axis' \| 'norm'"),
])
def test_bad_actuator_rejected(kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Actuator(**kwargs)


def test_limit_value_is_u_max_or_inf_and_the_block_uses_it():
    assert Actuator(u_max=0.07).limit_value == 0.07
    assert Actuator().limit_value == np.inf
    assert saturation_block(Actuator(), 1).output(0.0, [], [1e3]).tolist() == [1e3]
    assert saturation_block(Actuator(u_max=0.07), 1).output(0.0, [], [1e3]).tolist() == [0.07]
