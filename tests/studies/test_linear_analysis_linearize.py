"""The public ``linearize`` (python-control's, without the states a loop does not use) and the judgement
of an operating point by a state update scaled to each state's size."""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.studies.linear.common import tdc_only
from mrcontrol.studies.linear.operating_point import _search, find_operating_state
from mrcontrol.studies.linear_analysis import (
    LINEARIZE_EPS,
    UPDATE_TOLERANCE,
    AnalysisError,
    hover_scenario,
    linearize,
    linearize_loop,
    operating_point,
)


@pytest.fixture(scope="module")
def thesis_tdc():
    """The thesis's loop at hover (Fig. 3-5b gains, Ḡ = 0.001) with the TSM term off, and its operating point."""
    sc = hover_scenario(mr.Scenario().updated({"controller.Ktsm": 0.0}))
    loop, xeq = operating_point(sc)
    return sc, loop, xeq


def rho(sys_):
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(sys_.A)))))


def test_plain_linearize_has_the_unused_states_on_the_unit_circle(thesis_tdc):
    _, loop, xeq = thesis_tdc
    plain = control.linearize(loop, xeq, [])
    assert plain.nstates == 11
    assert rho(plain) == pytest.approx(1.0, abs=1e-9)
    A = np.asarray(plain.A)
    for label in ("ctrl_integral[0]", "ctrl_zv[0]", "ctrl_za[0]"):
        i = loop.state_labels.index(label)
        assert A[i, i] == pytest.approx(1.0, abs=1e-9)                 # it holds its value …
        others = [j for j in range(A.shape[0]) if j != i]
        assert not np.any(A[others, i]) and not np.any(np.asarray(plain.C)[:, i])   # … and nothing reads it


@pytest.mark.parametrize("eps, printed", [(LINEARIZE_EPS, 0.9861), (1e-6, 0.9860)])   # 1e-6: python-control's
def test_mrcontrol_linearize_gives_the_loops_own_spectral_radius(thesis_tdc, eps, printed):
    sc, loop, xeq = thesis_tdc
    lin = linearize(loop, xeq, [], eps=eps)
    assert isinstance(lin, control.StateSpace) and lin.dt == sc.simulation.sample_time
    assert round(rho(lin), 4) == printed                                   # 0.9861: the README's value
    # the package's own analysis (step 1e-9); python-control's 1e-6 step is 3.7e-5 off it
    assert rho(lin) == pytest.approx(linearize_loop(sc).spectral_radius, abs=1e-4 if eps == 1e-6 else 1e-12)
    assert lin.state_labels == ["ctrl_y1[0]", "ctrl_y2[0]", "ctrl_y3[0]", "ctrl_u1[0]", "plant_p[0]", "plant_v[0]"]
    assert lin.output_labels == control.linearize(loop, xeq, []).output_labels


def test_linearize_keeps_the_input_output_behaviour():
    # The open-loop at the actuator input of the 1-D loop: the states removed feed no output, so the
    # frequency response is that of control.linearize.
    from mrcontrol.studies.linear_analysis import open_loop, trim_command
    sc = tdc_only(hover_scenario(mr.Scenario()))
    _, xeq = operating_point(sc)
    sys_ = open_loop(sc)
    full = control.linearize(sys_, xeq, trim_command(sc), eps=LINEARIZE_EPS)
    lin = linearize(sys_, xeq, trim_command(sc), copy_names=True, name="L")
    assert lin.nstates < full.nstates and lin.name == "L" and lin.input_labels == ["u_in[0]"]
    w = np.logspace(0, 3, 20)
    np.testing.assert_allclose(control.frequency_response(lin, w).complex,
                               control.frequency_response(full, w).complex, rtol=1e-9)


def _affine(c, a=0.1):
    """x_{k+1} = a x_k + c (fixed point c / (1 - a)) and a second state halving towards 0."""
    return control.nlsys(lambda t, x, u, params: np.array([a * x[0] + c, 0.5 * x[1]]),
                         lambda t, x, u, params: x, states=2, inputs=0, outputs=2, dt=0.002)


def test_a_large_state_is_judged_relative_to_its_size():
    # The fixed point 6.107e8 is not a float: the nearest state still moves by one unit in the last place,
    # 1.19e-7 > 1e-8, and the root finder says it converged. The old absolute test called that "no
    # operating point found … (state update 1.19e-07: The solution converged.)".
    c = 549598191.7361828
    x0 = np.array([c / 0.9 * (1 + 1e-3), 1e-3])
    found = _search(_affine(c), x0)
    assert found.message == "The solution converged."
    assert abs(found.update) == pytest.approx(1.1920928955078125e-07) and abs(found.update) > UPDATE_TOLERANCE
    assert found.ratio < 1.0                                          # 1.2e-7 against 1e-8 × 6.1e8
    np.testing.assert_allclose(find_operating_state(_affine(c), x0), [c / 0.9, 0.0], rtol=1e-15, atol=1e-12)


def test_no_fixed_point_is_said_without_contradiction():
    drift = control.nlsys(lambda t, x, u, params: np.array([x[0] + 1e-3, 0.5 * x[1]]),
                          lambda t, x, u, params: x, states=2, inputs=0, outputs=2, dt=0.002)
    with pytest.raises(AnalysisError, match=r"no operating point found for this scenario: where the search "
                                            r"stopped, state x\[0\] = \S+ still moves by 0\.001 per period, "
                                            r"more than its tolerance 1e-08 .*the root finder's own verdict"):
        find_operating_state(drift, np.array([1.0, 1e-3]))


def test_a_search_that_wanders_off_is_not_judged_more_leniently():
    # From x = 1 the drift's search ends far away (|x| ~ 1e5), where 1e-8 |x| would let 0.001 pass: the
    # tolerance takes the smaller of the sizes at the start and at the end.
    drift = control.nlsys(lambda t, x, u, params: np.array([x[0] + 1e-3, 0.5 * x[1]]),
                          lambda t, x, u, params: x, states=2, inputs=0, outputs=2, dt=0.002)
    found = _search(drift, np.array([1.0, 1e-3]))
    assert abs(found.state[0]) > 10.0 and found.ratio == pytest.approx(1e-3 / UPDATE_TOLERANCE, rel=1e-6)


def test_every_hover_search_of_the_3d_loop_meets_the_tolerance():
    sc = mr.scenario_from_dict({"simulation": {"axes": ["x", "y", "z"]}, "vessel": {"direction": [1.0, 1.0, 2.0]},
                                "trajectory": {"start": [0.0, 0.0, 0.0],
                                               "segments": [{"to": [0.004, 0.004, 0.008], "duration": 1.5}]},
                                "filter": {"placement": "kalman"}, "sensor": {"noise": "gaussian"}})
    loop, xeq = operating_point(hover_scenario(sc))
    step = loop._rhs(0.0, xeq, np.zeros(0)) - xeq
    assert np.all(np.abs(step) <= UPDATE_TOLERANCE * np.maximum(1.0, np.abs(xeq)))
    assert xeq[loop.state_labels.index("ctrl_us1[2]")] == pytest.approx(
        mr.studies.linear_analysis.trim_command(hover_scenario(sc))[2], rel=1e-7)


@pytest.mark.parametrize("eps, printed", [(1e-6, 0.9977), (1e-9, 0.9994)])
def test_with_the_tsm_term_on_finite_differences_see_its_slope(eps, printed):
    # the README's numbers: K_tsm |x|^γ has derivative 0 at x = 0, but a step h sees h^(γ-1) instead
    sc = hover_scenario(mr.Scenario())
    loop, xeq = operating_point(sc)
    assert round(rho(linearize(loop, xeq, [], eps=eps)), 4) == printed


def test_mrcontrol_linearize_is_this_function():
    assert mr.linearize is linearize and "linearize" in mr.__all__
