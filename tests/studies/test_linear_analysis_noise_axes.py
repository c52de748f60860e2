"""Noise paths with more than one axis: the predicted std is finite in 2-D and 3-D, equals the 1-D loop's
on an axis that is the 1-D loop, and matches a simulation of the whole linearised loop.

The H2 norm is taken over the states the noise reaches and that reach the output. The rest of the loop
(an estimator's covariance, which no measurement moves, the filtered differentiator's unused states
with their eigenvalue 1) is no part of the transfer: kept, a mode on the unit circle made the predicted
std inf although the loop is stable.
"""

import control
import numpy as np
import pytest
import scipy.linalg

import mrcontrol as mr
from mrcontrol.presets import NOISE_CASE, NOISE_SETTINGS
from mrcontrol.studies.linear.margins import _reduced
from mrcontrol.studies.linear.noise import _channel, _h2, _used_states
from mrcontrol.studies.linear_analysis import (
    LINEARIZE_EPS,
    AnalysisError,
    hover_scenario,
    noise_input_loop,
    noise_path,
)

MOVE_UP_Z = {"to": [0.0, 0.0, 0.01], "duration": 1.5}
SCENARIOS = {
    "1d": {},
    "1d still": {"blood": {"flow": {"mean": 0.0}}},
    "inclined-2d": None,                                   # examples/scenarios/inclined-2d.toml
    # three axes, a vessel along (1, 1, 2) as examples/three_axis_loop.py (per-axis Ktsm)
    "3d (1, 1, 2)": {"simulation": {"axes": ["x", "y", "z"]}, "vessel": {"direction": [1.0, 1.0, 2.0]},
                     "trajectory": {"start": [0.0, 0.0, 0.0], "segments": [{"to": [0.004, 0.004, 0.008],
                                                                            "duration": 1.5}]},
                     "controller": {"Ktsm": [120.0, 120.0, 150.0]}, "actuator": {"u_max": 0.07}},
    "2d along z": {"simulation": {"axes": ["x", "z"]}, "vessel": {"direction": [0.0, 1.0]},
                   "trajectory": {"start": [0.0, 0.0], "segments": [{"to": [0.0, 0.01], "duration": 1.5}]}},
    "3d along z": {"simulation": {"axes": ["x", "y", "z"]}, "vessel": {"direction": [0.0, 0.0, 1.0]},
                   "trajectory": {"start": [0.0, 0.0, 0.0], "segments": [MOVE_UP_Z]}},
    "3d still": {"simulation": {"axes": ["x", "y", "z"]}, "vessel": {"direction": [1.0, 1.0, 2.0]},
                 "blood": {"flow": {"mean": 0.0}},
                 "trajectory": {"start": [0.0, 0.0, 0.0], "segments": [{"to": [0.004, 0.004, 0.008],
                                                                        "duration": 1.5}]}},
}


def noisy(name, placement):
    """The hover scenario of ``name`` with ``placement`` and the noise ``analyze`` uses."""
    d = SCENARIOS[name]
    sc = mr.load_scenario("examples/scenarios/inclined-2d.toml") if d is None else mr.scenario_from_dict(d)
    return hover_scenario(sc).updated({**NOISE_SETTINGS[placement], "filter.placement": placement,
                                       "sensor.noise": NOISE_CASE["sensor.noise"],
                                       "sensor.amplitude": NOISE_CASE["sensor.amplitude"]})


def std(path):
    return np.sqrt(path["var_u"]), np.sqrt(path["var_e"])


@pytest.fixture(scope="module")
def one_d():
    """The 1-D loop's predicted (std u*, std e) per (flow, placement), computed once."""
    return {(name, p): std(noise_path(noisy(name, p))) for name in ("1d", "1d still") for p in ("none", "observer")}


@pytest.mark.parametrize("name, placement", [
    ("inclined-2d", "observer"), ("inclined-2d", "kalman"), ("3d (1, 1, 2)", "observer"), ("3d (1, 1, 2)", "none"),
])
def test_predicted_std_is_finite_in_2d_and_3d(name, placement, one_d):
    h = noisy(name, placement)
    u, e = std(noise_path(h, axis=h.n_axes - 1))
    assert np.isfinite(u) and np.isfinite(e)
    # of the size of the 1-D loop's (the drag couples the axes a little: within 10 %)
    if placement in ("none", "observer"):
        u1, e1 = one_d[("1d", placement)]
        assert u == pytest.approx(u1, rel=0.1) and e == pytest.approx(e1, rel=0.1)


@pytest.mark.parametrize("name, placement", [("2d along z", "none"), ("2d along z", "observer"),
                                             ("3d along z", "none")])
def test_the_axis_along_the_flow_is_the_1d_loop(name, placement, one_d):
    # A vessel along z: the z axis sees the flow as the 1-D loop does and the drag does not couple it to
    # the others (its Jacobian is diagonal along and across the flow), so its prediction is the 1-D one.
    h = noisy(name, placement)
    paths = [noise_path(h, axis=i) for i in range(h.n_axes)]
    np.testing.assert_allclose(std(paths[-1]), one_d[("1d", placement)], rtol=1e-6)
    # the axes across the flow are alike, and differ from the one along it (less drag damping)
    for p in paths[:-1]:
        np.testing.assert_allclose(std(p), std(paths[0]), rtol=1e-9)
    assert abs(std(paths[0])[1] / std(paths[-1])[1] - 1) > 0.01


def test_in_still_blood_every_axis_is_the_1d_loop(one_d):
    # No flow: the drag's Jacobian at rest is the Stokes drag on every axis alike, the weight adds a
    # constant only, so each axis of a 3-D loop in an inclined vessel is the 1-D loop in still blood.
    h = noisy("3d still", "none")
    for i in range(3):
        np.testing.assert_allclose(std(noise_path(h, axis=i)), one_d[("1d still", "none")], rtol=1e-5)


def test_prediction_matches_the_whole_linearised_loop_under_noise_on_every_axis():
    # Independent of the state selection and of the H2 sum: control.forced_response of the full
    # linearisation (every state, the unit-circle ones included) driven by independent white noise on
    # both axes of the inclined 2-D loop.
    h = noisy("inclined-2d", "none")
    sys, xeq = noise_input_loop(h)
    lin = control.linearize(sys, xeq, np.zeros(2), eps=LINEARIZE_EPS)
    rng = np.random.default_rng(1)
    a = NOISE_CASE["sensor.amplitude"]
    T = np.arange(120000) * h.simulation.sample_time
    out = control.forced_response(lin, T, rng.uniform(-a, a, (2, T.size))).outputs[:, 5000:]
    path = noise_path(h, axis=0)
    # outputs u_sat[0], u_sat[1], e[0], e[1], …; at 45° both axes are alike (noise_path of axis 1 is equal)
    assert np.var(out[0]) == pytest.approx(path["var_u"], rel=0.03)
    # e has a slow mode (|z| = 0.994, some 170 periods): its sample variance is the less certain
    assert 0.5 * (np.var(out[2]) + np.var(out[3])) == pytest.approx(path["var_e"], rel=0.05)
    assert std(noise_path(h, axis=1)) == pytest.approx(std(path), rel=1e-6)


def test_h2_sum_equals_the_lyapunov_solution():
    path = noise_path(noisy("inclined-2d", "observer"))
    for sys_ in (path["to_u"], path["to_e"]):
        A, B, C, D = (np.asarray(m) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
        W = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
        assert _h2(sys_) == pytest.approx((C @ W @ C.T + D @ D.T).item(), rel=1e-8)
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0


def test_the_estimator_covariance_is_no_part_of_the_noise_path():
    # The observer's covariance states are moved by no state (their rows of A are exactly 0); they feed
    # the gains only through rounding of the finite differences (~1e-18).
    h = noisy("inclined-2d", "observer")
    sys, xeq = noise_input_loop(h)
    lin = control.linearize(sys, xeq, np.zeros(2), eps=LINEARIZE_EPS)
    A, B, C = (np.asarray(m) for m in (lin.A, lin.B, lin.C))
    used = {sys.state_labels[i] for i in _used_states(A, B[:, :1], C[:1])}
    cov = {lab for lab in sys.state_labels if lab.startswith("obs_Q")}
    assert len(cov) == 18 and not used & cov
    assert {"plant_p[0]", "plant_p[1]", "obs_d_obs[0]"} <= used
    assert _reduced(lin, 0, 0).nstates - _channel(lin, 0, [0]).nstates == 18


def _with_unreached_unit_mode(coupling):
    """A stable 2-state channel (poles 0.5, 0.8) plus a state at eigenvalue 1 that no input reaches but
    that feeds the output (``coupling`` into state 0, and the output directly)."""
    A = np.array([[0.5, 0.1, coupling], [0.0, 0.8, 0.0], [0.0, 0.0, 1.0]])
    B = np.array([[0.0], [1.0], [0.0]])
    C = np.array([[1.0, 0.0, 1.0]])
    return control.ss(A, B, C, [[0.0]], 0.002)


@pytest.mark.parametrize("coupling", [0.0, 6e-18, 1.0])
def test_an_unreached_mode_on_the_unit_circle_leaves_the_h2_norm_finite(coupling):
    lin = _with_unreached_unit_mode(coupling)
    assert _h2(_reduced(lin, 0, 0)) == float("inf")        # what the noise path did before
    # by hand: h_k = C A^(k-1) B = 0.1 (0.8^(k-1) - 0.5^(k-1)) / 0.3, k >= 1; Σ h_k² in closed form
    c = 0.1 / 0.3
    exact = c**2 * (1 / (1 - 0.64) - 2 / (1 - 0.4) + 1 / (1 - 0.25))
    assert _channel(lin, 0, [0]).nstates == 2
    assert _h2(_channel(lin, 0, [0])) == pytest.approx(exact, rel=1e-12)


def test_a_reached_mode_on_the_unit_circle_is_an_infinite_variance():
    A = np.array([[0.5, 0.1], [0.0, 1.0]])
    lin = control.ss(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0.002)
    assert _h2(_channel(lin, 0, [0])) == float("inf")


@pytest.mark.parametrize("axis", [2, -1, 0.0, True])
def test_noise_path_axis_must_be_one_of_the_scenarios(axis):
    with pytest.raises(AnalysisError, match=r"axis = .*: must be an integer from 0 to 1 \(the scenario's axes x, z\)"):
        noise_path(noisy("2d along z", "none"), axis=axis)
