"""The sampled TDC / TDC+TSM law (eqs. 2-15, 2-28 to 2-33, 3-18, readings 4, 6, 7, 9, 11, 12) and its block."""

import dataclasses
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import mrcontrol as mc
from mrcontrol.blocks.controller import (
    CONTROLLER_STATES,
    ESTIMATION_MODES,
    ControlGains,
    Controller,
    ControllerState,
    Reference,
    control_gains,
    controller_block,
    controller_initial_state,
    controller_kernel,
    controller_law,
)
from mrcontrol.blocks.filters import filtered_derivative
from mrcontrol.errors import ParameterError

L = 0.002

# One sample worked by hand. Numbers chosen so every intermediate is a short decimal.
#   y = 1.0 mm, y1 = 0.9 mm, y2 = 0.84 mm, y3 = 0.8 mm; p_d = 1.2 mm, v_d = 0.08 m/s, a_d = 0.38 m/s²
#   u1 = 0.01 T/m, us1 = 0.008 T/m, I_{k-1} = 6.76e-5 m·s
#   differentiator states zv = 0.725 mm, za = 0.04 m/s; previous acceleration estimate a1 = 3 m/s²
#   Ḡ = 0.001, K_d = 20, K_p = 100, K_tsm = 120, γ = 0.5, λ = 50, K_aw = 2
#
# "difference" mode (eqs. 2-32, 2-33):
#   e      = 1.2e-3 - 1.0e-3                         = 2e-4 m
#   ė      = 0.08 - (1.0e-3 - 0.9e-3) / 0.002        = 0.08 - 0.05 = 0.03 m/s
#   p̈ delayed = (0.9 - 2*0.84 + 0.8) e-3 / 4e-6      = 0.02e-3 / 4e-6 = 5 m/s²
#   p̈ central = (1.0 - 2*0.9 + 0.84) e-3 / 4e-6      = 0.04e-3 / 4e-6 = 10 m/s²   (= a_now, returned)
#   I      = 6.76e-5 + 0.002 (2e-4 + 2 (0.008 - 0.01)) = 6.76e-5 + 0.002 (-3.8e-3) = 6.0e-5
#   x      = 0.03 + 20*2e-4 + 100*6e-5               = 0.03 + 0.004 + 0.006 = 0.04
#   TSM    = 120 * 0.04^0.5 * clip(50*0.04, -1, 1)   = 120 * 0.2 * 1 = 24
#   bracket (delayed) = 0.38 - 5 + 20*0.03 + 100*2e-4 + 24 = 0.38 - 5 + 0.6 + 0.02 + 24 = 20
#   u      = u1 + Ḡ * 20                             = 0.01 + 0.02 = 0.03 T/m
#   zv, za are passed through unchanged.
HAND = dict(y=1.0e-3, p_d=1.2e-3, v_d=0.08, a_d=0.38, y1=0.9e-3, y2=0.84e-3, y3=0.8e-3,
            u1=0.01, us1=0.008, integral=6.76e-5, zv=0.725e-3, za=0.04, a1=3.0)
HAND_CTRL = dict(Gbar=0.001, Kd=20.0, Kp=100.0, Ktsm=120.0, gamma=0.5, lam=50.0, Kaw=2.0)
STATE_ORDER = ("y1", "y2", "y3", "u1", "us1", "integral", "zv", "za", "a1")

# Filtered-differentiator modes (eq. 3-18, backward Euler), T_c = 0.008 s: α = L/(T_c+L) = 0.2.
#
# "velocity": z_k = 0.2 * 1.0e-3 + 0.8 * 0.725e-3 = 0.2e-3 + 0.58e-3 = 0.78e-3 m
#   v̂ = (y - z_k) / T_c = 0.22e-3 / 0.008 = 0.0275 m/s  ->  ė = 0.08 - 0.0275 = 0.0525
#   x = 0.0525 + 0.004 + 0.006 = 0.0625;  TSM = 120 * 0.0625^0.5 * 1 = 120 * 0.25 = 30
#   acceleration from differences: delayed 5, central 10 (a_now = 10)
#   bracket delayed = 0.38 - 5 + 20*0.0525 + 0.02 + 30 = 26.45 -> u = 0.01 + 0.02645 = 0.03645
#   bracket central = 0.38 - 10 + 1.05 + 0.02 + 30 = 21.45   -> u = 0.03145
#
# "acceleration": the filter acts on the velocity difference s = (y - y1)/L = 0.05 m/s
#   z_k = 0.2 * 0.05 + 0.8 * 0.04 = 0.042 m/s;  â = (0.05 - 0.042) / 0.008 = 1 m/s² (= a_now)
#   ė = 0.03, x = 0.04, TSM = 24 as in the difference mode
#   delayed: p̈_{t-L} is the previous estimate a1 = 3: bracket = 0.38 - 3 + 0.6 + 0.02 + 24 = 22 -> 0.032
#   central: p̈ = â = 1:                           bracket = 0.38 - 1 + 0.6 + 0.02 + 24 = 24 -> 0.034
#
# "external" (an estimator's v̂ = 0.0275 m/s, â = 2 m/s²; y is its position estimate):
#   ė = 0.0525, x = 0.0625, TSM = 30; zv, za unchanged; a_now = â = 2
#   delayed: p̈ = a1 = 3: bracket = 0.38 - 3 + 1.05 + 0.02 + 30 = 28.45 -> u = 0.03845
#   central: p̈ = â = 2:  bracket = 0.38 - 2 + 1.05 + 0.02 + 30 = 29.45 -> u = 0.03945
TC = 0.008
EXT = dict(v_hat=0.0275, a_hat=2.0)


def _law(controller, mode="difference", time_constant=None, ext=None, **over):
    """controller_law on one axis of the HAND numbers; returns (u, integral, zv, za, a_now) as floats."""
    args = {k: np.array([v]) for k, v in {**HAND, **over}.items()}
    ext = {k: np.array([v]) for k, v in (ext or {}).items()}
    out = controller_law(args["y"], Reference(args["p_d"], args["v_d"], args["a_d"]),
                         ControllerState(*(args[k] for k in STATE_ORDER)), control_gains(controller), L,
                         mode, time_constant, **ext)
    assert len(out) == 5
    return tuple(float(np.asarray(o).reshape(-1)[0]) for o in out)


@pytest.mark.parametrize("extra, u_expected", [
    ({}, 0.03),                                    # as worked above
    # TDC anti-windup: previous *saturated* command: 0.008 + 0.02
    ({"tdc_antiwindup": True}, 0.028),
    # central estimate: bracket 0.38 - 10 + 0.6 + 0.02 + 24 = 15 -> 0.01 + 0.015
    ({"acceleration_estimate": "central"}, 0.025),
    # plain TDC: bracket 0.38 - 5 + 0.6 + 0.02 = -4 -> 0.01 - 0.004
    ({"law": "tdc"}, 0.006),
    # plain TDC ignores K_tsm whatever its value
    ({"law": "tdc", "Ktsm": 5000.0}, 0.006),
    # Ḡ = 0.002 doubles the increment: 0.01 + 0.04
    ({"Gbar": 0.002}, 0.05),
])
def test_one_step_against_hand_calculation(extra, u_expected):
    c = Controller(**{**HAND_CTRL, **extra})
    u, integral, zv, za, a_now = _law(c)
    assert integral == pytest.approx(6.0e-5, rel=1e-10)
    assert u == pytest.approx(u_expected, rel=1e-10)
    # The difference mode leaves the differentiator states alone and returns the central difference.
    assert (zv, za) == (HAND["zv"], HAND["za"])
    assert a_now == pytest.approx(10.0, rel=1e-10)


@pytest.mark.parametrize("mode, extra, ext, u_expected, zv_expected, za_expected, a_now_expected", [
    # velocity: filtered v̂ = 0.0275, differences for p̈ (see the worked numbers above)
    ("velocity", {}, None, 0.03645, 0.78e-3, 0.04, 10.0),
    ("velocity", {"acceleration_estimate": "central"}, None, 0.03145, 0.78e-3, 0.04, 10.0),
    ("velocity", {"tdc_antiwindup": True}, None, 0.03445, 0.78e-3, 0.04, 10.0),   # 0.008 + 0.02645
    # acceleration: v̂ from the difference, â = 1 filtered; delayed uses the previous estimate a1 = 3
    ("acceleration", {}, None, 0.032, 0.725e-3, 0.042, 1.0),
    ("acceleration", {"acceleration_estimate": "central"}, None, 0.034, 0.725e-3, 0.042, 1.0),
    ("acceleration", {"law": "tdc"}, None, 0.01 + 0.001 * (0.38 - 3 + 0.6 + 0.02), 0.725e-3, 0.042, 1.0),
    # external estimates
    ("external", {}, EXT, 0.03845, 0.725e-3, 0.04, 2.0),
    ("external", {"acceleration_estimate": "central"}, EXT, 0.03945, 0.725e-3, 0.04, 2.0),
    ("external", {"law": "tdc"}, EXT, 0.01 + 0.001 * (0.38 - 3 + 1.05 + 0.02), 0.725e-3, 0.04, 2.0),
])
def test_estimation_modes_against_hand_calculation(mode, extra, ext, u_expected, zv_expected, za_expected,
                                                   a_now_expected):
    c = Controller(**{**HAND_CTRL, **extra})
    u, integral, zv, za, a_now = _law(c, mode, TC, ext)
    assert integral == pytest.approx(6.0e-5, rel=1e-10)     # the integral does not use the estimates
    assert u == pytest.approx(u_expected, rel=1e-10)
    assert zv == pytest.approx(zv_expected, rel=1e-12)
    assert za == pytest.approx(za_expected, rel=1e-12)
    assert a_now == pytest.approx(a_now_expected, rel=1e-10)


def test_external_mode_uses_y_as_the_position_estimate_and_ignores_the_delay_line():
    c = Controller(**HAND_CTRL)
    base = _law(c, "external", None, EXT)
    # The delay line y1, y2, y3 and the filter states play no role with external estimates.
    other = _law(c, "external", None, EXT, y1=5e-3, y2=-1e-3, y3=7e-3, zv=1.0, za=-4.0)
    assert other[0] == base[0] and other[3:] == (-4.0, 2.0) and other[2] == 1.0
    # e = p_d - y: moving y by 0.1 mm changes the bracket by -K_p * 1e-4 and the TSM term through x.
    u_moved = _law(c, "external", None, EXT, y=1.1e-3)[0]
    # I = 6.76e-5 + 0.002 (1e-4 - 0.004) = 5.98e-5; x = 0.0525 + 0.002 + 0.00598 = 0.06048
    x = 0.0525 + 20 * 1e-4 + 100 * 5.98e-5
    assert u_moved == pytest.approx(0.01 + 0.001 * (0.38 - 3 + 1.05 + 100 * 1e-4 + 120 * x**0.5), rel=1e-10)


def test_filtered_derivative_one_step_by_hand():
    # α = 0.002 / (0.008 + 0.002) = 0.2: z = 0.2 * 1.0 + 0.8 * 0.5 = 0.6; derivative (1.0 - 0.6) / 0.008 = 50
    d, z = filtered_derivative(1.0, 0.5, 0.008, L)
    assert z == pytest.approx(0.6, rel=1e-14)
    assert d == pytest.approx(50.0, rel=1e-12)


def test_integral_without_anti_windup_is_the_rectangle_rule():
    # K_aw = 0: I = 6.76e-5 + 0.002 * 2e-4 = 6.8e-5; x = 0.03 + 0.004 + 0.0068 = 0.0408.
    c = Controller(**{**HAND_CTRL, "Kaw": 0.0})
    u, integral, *_ = _law(c)
    assert integral == pytest.approx(6.8e-5, rel=1e-12)
    tsm = 120 * 0.0408**0.5                       # λx = 2.04 > 1, sat = 1
    assert u == pytest.approx(0.01 + 0.001 * (0.38 - 5 + 0.6 + 0.02 + tsm), rel=1e-12)


def test_boundary_layer_inside_the_saturation():
    # Make x small: I_{k-1} so that I = -3.9e-4 -> x = 0.03 + 0.004 - 0.039 = -0.005, λx = -0.25.
    # TSM = 120 * 0.005^0.5 * (-0.25) = -2.1213203...; bracket = -4 + TSM.
    integral0 = -3.9e-4 - 0.002 * (2e-4 - 0.004)
    c = Controller(**HAND_CTRL)
    u, integral, *_ = _law(c, integral=integral0)
    assert integral == pytest.approx(-3.9e-4, rel=1e-10)
    tsm = -120 * 0.005**0.5 * 0.25
    assert tsm == pytest.approx(-2.12132034, rel=1e-8)
    assert u == pytest.approx(0.01 + 0.001 * (-4.0 + tsm), rel=1e-9)


def test_tdc_law_ignores_ktsm():
    assert control_gains(Controller(law="tdc", Ktsm=120.0)).Ktsm == 0.0
    assert control_gains(Controller(law="tdc-tsm", Ktsm=120.0)).Ktsm == 120.0
    u_a = _law(Controller(**{**HAND_CTRL, "law": "tdc", "Ktsm": 0.0}))[0]
    u_b = _law(Controller(**{**HAND_CTRL, "law": "tdc", "Ktsm": 300.0}))[0]
    u_c = _law(Controller(**{**HAND_CTRL, "law": "tdc-tsm", "Ktsm": 300.0}))[0]
    assert u_a == u_b
    assert u_c != pytest.approx(u_a, rel=1e-3)


def test_defaults_are_fig_3_5b():
    c = Controller()
    assert (c.law, c.Gbar, c.Kd, c.Kp, c.Ktsm, c.gamma, c.lam, c.Kaw, c.tdc_antiwindup,
            c.acceleration_estimate) == ("tdc-tsm", 0.001, 20.0, 100.0, 120.0, 0.6, 50.0, 0.0, False, "delayed")
    g = control_gains(c)
    assert g.tdc_antiwindup == 0.0 and g.central is False
    assert control_gains(dataclasses.replace(c, tdc_antiwindup=True)).tdc_antiwindup == 1.0
    assert control_gains(dataclasses.replace(c, acceleration_estimate="central")).central is True


@pytest.mark.slow
def test_antiwindup_without_saturation_equals_the_plain_law(thesis_run):
    # No actuator.u_max: u* = u, so K_aw (u* - u) = 0 and the previous saturated command is the
    # unsaturated one. The whole 5 s run must be the same.
    sc = mc.Scenario().updated({"controller.tdc_antiwindup": True, "controller.Kaw": 2.0})
    assert sc.actuator.u_max is None
    res = mc.simulate(sc)
    p_aw, p_plain = mc.signal(res.response, "p"), mc.signal(thesis_run.response, "p")
    assert p_aw.shape == p_plain.shape == (1, 2501)
    np.testing.assert_allclose(p_aw, p_plain, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mc.signal(res.response, "u"), mc.signal(thesis_run.response, "u"),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("field, value, pattern", [
    ("gamma", 1.0, r"controller\.gamma = 1\.0: must be > 0 and < 1"),
    ("gamma", 0.0, r"controller\.gamma = 0\.0: must be > 0 and < 1"),
    ("gamma", 1.5, r"controller\.gamma = 1\.5: must be > 0 and < 1"),
    ("gamma", -0.2, r"controller\.gamma = -0\.2: must be > 0 and < 1"),
    ("Gbar", 0.0, r"controller\.Gbar = 0\.0: must be > 0"),
    ("Gbar", -0.001, r"controller\.Gbar = -0\.001: must be > 0"),
    ("law", "pid", r"controller\.law = 'pid': must be one of 'tdc' \| 'tdc-tsm'"),
    ("law", "TDC", r"controller\.law = 'TDC': must be one of 'tdc' \| 'tdc-tsm'"),
    ("acceleration_estimate", "forward",
     r"controller\.acceleration_estimate = 'forward': must be one of 'delayed' \| 'central'"),
    ("Kd", -1.0, r"controller\.Kd = -1\.0: must be >= 0"),
    ("Ktsm", -120.0, r"controller\.Ktsm = -120\.0: must be >= 0"),
    ("Kaw", -2.0, r"controller\.Kaw = -2\.0: must be >= 0"),
    ("lam", 0.0, r"controller\.lam = 0\.0: must be > 0"),
    ("tdc_antiwindup", 1, r"controller\.tdc_antiwindup = 1: must be true or false"),
])
def test_validation_messages(field, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Controller(**{field: value})


def test_unknown_estimation_mode_rejected():
    assert ESTIMATION_MODES == ("difference", "velocity", "acceleration", "external")
    with pytest.raises(ParameterError, match=r"controller estimation mode = 'kalman': must be one of "
                                             r"'difference' \| 'velocity' \| 'acceleration' \| 'external'"):
        controller_kernel(Controller(), 1, L, mode="kalman")


@pytest.mark.parametrize("mode, inputs", [
    ("difference", ("y", "p_d", "v_d", "a_d", "u_sat", "u_cmd")),
    ("velocity", ("y", "p_d", "v_d", "a_d", "u_sat", "u_cmd")),
    ("acceleration", ("y", "p_d", "v_d", "a_d", "u_sat", "u_cmd")),
    ("external", ("y", "p_d", "v_d", "a_d", "u_sat", "u_cmd", "v_hat", "a_hat")),
])
def test_block_signals_and_initial_state(mode, inputs):
    blk = controller_block(Controller(), 2, L, mode=mode, time_constant=TC)
    assert blk.dt == L
    assert CONTROLLER_STATES == ("y1", "y2", "y3", "u1", "us1", "integral", "zv", "za", "a1")
    assert blk.state_labels == [f"{s}[{i}]" for s in CONTROLLER_STATES for i in range(2)]
    assert blk.input_labels == [f"{s}[{i}]" for s in inputs for i in range(2)]
    assert blk.output_labels == ["u[0]", "u[1]"]
    x0 = controller_initial_state([0.001, -0.002])
    # y1, y2, y3 and zv start at p0; u1, us1, integral, za and a1 at 0.
    np.testing.assert_array_equal(x0, [0.001, -0.002] * 3 + [0.0] * 6 + [0.001, -0.002] + [0.0] * 4)
    assert x0.shape == (blk.nstates,)


def _hand_state():
    return [HAND[k] for k in STATE_ORDER]


@pytest.mark.parametrize("mode, ext, u_expected, next_filters", [
    # next zv, za, a1 (see the worked numbers at the top)
    ("difference", [], 0.03, [0.725e-3, 0.04, 10.0]),
    ("velocity", [], 0.03645, [0.78e-3, 0.04, 10.0]),
    ("acceleration", [], 0.032, [0.725e-3, 0.042, 1.0]),
    ("external", [EXT["v_hat"], EXT["a_hat"]], 0.03845, [0.725e-3, 0.04, 2.0]),
])
def test_block_step_matches_the_law_and_shifts_the_delay_line(mode, ext, u_expected, next_filters):
    c = Controller(**HAND_CTRL)
    blk = controller_block(c, 1, L, mode=mode, time_constant=TC)
    x = _hand_state()
    u_sat_in = 0.025                                 # the actuator's saturation of this step's command
    u_cmd_in = 0.027                                 # the command as sent on (e.g. after a command filter)
    inp = [HAND["y"], HAND["p_d"], HAND["v_d"], HAND["a_d"], u_sat_in, u_cmd_in] + ext
    assert blk.output(0.0, x, inp)[0] == pytest.approx(u_expected, rel=1e-10)
    nxt = blk.dynamics(0.0, x, inp)
    # y1 <- y, y2 <- y1, y3 <- y2, u1 <- u_cmd (not ctrl.u), us1 <- u_sat, integral <- I_k, then filters
    np.testing.assert_allclose(nxt, [1.0e-3, 0.9e-3, 0.84e-3, 0.027, 0.025, 6.0e-5] + next_filters,
                               rtol=1e-10)
    # The output depends neither on u_sat nor on u_cmd (no algebraic loop through actuator or filter).
    other = list(inp)
    other[4], other[5] = 123.0, -45.0
    assert blk.output(0.0, x, other)[0] == blk.output(0.0, x, inp)[0]


def test_acceleration_mode_delays_its_estimate_by_one_sample():
    # Two samples of the block: the delayed acceleration term at k = 1 is the filtered estimate of k = 0.
    c = Controller(**{**HAND_CTRL, "Ktsm": 0.0, "law": "tdc"})
    blk = controller_block(c, 1, L, mode="acceleration", time_constant=TC)
    x = _hand_state()
    inp = [HAND["y"], HAND["p_d"], HAND["v_d"], HAND["a_d"], 0.0, 0.0]
    x1 = blk.dynamics(0.0, x, inp)
    assert x1[8] == pytest.approx(1.0, rel=1e-10)                  # â_0 = 1 m/s² stored in a1
    # k = 1: y = 1.06 mm. s = (1.06 - 1.0)e-3 / 0.002 = 0.03; z = 0.2*0.03 + 0.8*0.042 = 0.0396
    # â_1 = (0.03 - 0.0396)/0.008 = -1.2; the law uses a1 = 1 (delayed): e = 1.4e-4, ė = 0.08 - 0.03 = 0.05
    inp1 = [1.06e-3, 1.2e-3, 0.08, 0.38, 0.0, 0.0]
    u1 = blk.output(L, x1, inp1)[0]
    assert u1 == pytest.approx(0.0 + 0.001 * (0.38 - 1.0 + 20 * 0.05 + 100 * 1.4e-4), rel=1e-10)
    x2 = blk.dynamics(L, x1, inp1)
    assert x2[7] == pytest.approx(0.0396, rel=1e-10)
    assert x2[8] == pytest.approx(-1.2, rel=1e-9)


def test_at_rest_on_target_the_first_command_is_the_feedforward():
    # Start at rest at p0 = p_d with the initial state: e = ė = p̈ = I = 0, x = 0, so
    # u_0 = Ḡ a_d(0). The thesis's bead then sinks under its weight (reading 8).
    for mode in ("difference", "velocity", "acceleration"):
        blk = controller_block(Controller(), 1, L, mode=mode, time_constant=0.01)
        x0 = controller_initial_state([0.0])
        assert blk.output(0.0, x0, [0.0, 0.0, 0.0, 0.5, 0.0, 0.0])[0] == pytest.approx(0.001 * 0.5, rel=1e-14)


gain_arrays = st.lists(st.floats(0.0002, 0.004), min_size=3, max_size=3)


@given(Gbar=gain_arrays, Ktsm=st.lists(st.floats(0.0, 400.0), min_size=3, max_size=3),
       gamma=st.lists(st.floats(0.3, 0.9), min_size=3, max_size=3),
       y=st.lists(st.floats(-1e-3, 1e-3), min_size=3, max_size=3),
       aw=st.lists(st.sampled_from([0.0, 1.0]), min_size=3, max_size=3),
       tc=st.lists(st.floats(0.001, 0.1), min_size=3, max_size=3),
       central=st.booleans(), mode=st.sampled_from(ESTIMATION_MODES))
def test_controller_law_broadcasts_over_a_trailing_batch_axis(Gbar, Ktsm, gamma, y, aw, tc, central, mode):
    B = 3
    gb = ControlGains(Gbar=np.array(Gbar), Kd=20.0, Kp=100.0, Ktsm=np.array(Ktsm), gamma=np.array(gamma),
                      lam=50.0, Kaw=np.array([0.0, 1.0, 3.0]), tdc_antiwindup=np.array(aw), central=central)
    y = np.array(y)[None, :]
    rest = dict(p_d=np.full((1, B), 5e-4), v_d=np.full((1, B), 0.01), a_d=np.full((1, B), 0.1),
                y1=y - 1e-5, y2=y - 3e-5, y3=y - 4e-5, u1=np.full((1, B), 0.04),
                us1=np.full((1, B), 0.035), integral=np.array([[1e-6, -2e-6, 0.0]]),
                zv=y - 2e-5, za=np.array([[0.01, -0.02, 0.0]]), a1=np.array([[0.5, -1.0, 2.0]]))
    ext = dict(v_hat=np.array([[0.01, 0.02, -0.01]]), a_hat=np.array([[1.0, 0.0, -3.0]])) \
        if mode == "external" else {}
    ref = Reference(rest["p_d"], rest["v_d"], rest["a_d"])
    state = ControllerState(*(rest[k] for k in STATE_ORDER))
    outb = controller_law(y, ref, state, gb, L, mode, np.array(tc), **ext)
    assert all(np.shape(o) == (1, B) for o in outb)
    for i in range(B):
        gi = ControlGains(Gbar=Gbar[i], Kd=20.0, Kp=100.0, Ktsm=Ktsm[i], gamma=gamma[i], lam=50.0,
                          Kaw=[0.0, 1.0, 3.0][i], tdc_antiwindup=aw[i], central=central)
        outi = controller_law(y[:, i], Reference(*(r[:, i] for r in ref)),
                              ControllerState(*(x[:, i] for x in state)), gi, L, mode, tc[i],
                              **{k: v[:, i] for k, v in ext.items()})
        for ob, oi in zip(outb, outi):
            assert ob[0, i] == pytest.approx(np.asarray(oi).reshape(-1)[0], rel=1e-13, abs=1e-18)


def test_state_names_are_the_fields_of_controller_state():
    assert CONTROLLER_STATES == ControllerState._fields
    names = mc.blocks.controller.CONTROLLER_STATE_NAMES
    assert names.us1 == "us1" and names.integral == "integral" and tuple(names) == CONTROLLER_STATES


def test_the_law_is_the_sum_of_its_named_terms():
    # u = u_prev + Ḡ (TDC term + TSM term), with the integral updated with K_aw (readings 11, 12, 20):
    # the named terms give the HAND numbers worked at the top, and the law is their composition to the bit.
    from mrcontrol.blocks.controller import (
        controller_estimates,
        integral_update,
        previous_command,
        sliding_variable,
        tdc_term,
        tsm_term,
    )
    g = control_gains(Controller(**{**HAND_CTRL, "tdc_antiwindup": True}))
    h = {k: np.array([v]) for k, v in HAND.items()}
    ref = Reference(h["p_d"], h["v_d"], h["a_d"])
    state = ControllerState(*(h[k] for k in STATE_ORDER))
    assert previous_command(h["u1"], h["us1"], g)[0] == 0.008
    integral = integral_update(h["integral"], 2e-4, h["u1"], h["us1"], g, L)
    assert integral[0] == pytest.approx(6.0e-5, rel=1e-10)
    x = sliding_variable(2e-4, 0.03, integral, g)
    assert x[0] == pytest.approx(0.04, rel=1e-10)
    assert tsm_term(x, g)[0] == pytest.approx(24.0, rel=1e-10)
    assert tdc_term(0.38, 5.0, 2e-4, 0.03, g) == pytest.approx(-4.0, rel=1e-12)
    est = controller_estimates(h["y"], ref, state, g, L)
    step = controller_law(h["y"], ref, state, g, L)
    bracket = tdc_term(ref.a_d, est.acc, est.e, est.e_dot, g) + tsm_term(
        sliding_variable(est.e, est.e_dot, est.integral, g), g)
    assert step.u[0] == previous_command(state.u1, state.us1, g)[0] + g.Gbar * bracket[0]
    assert step.u[0] == pytest.approx(0.028, rel=1e-10)
    assert (step.integral, step.zv, step.za, step.a_now) == (est.integral, est.zv, est.za, est.a_now)


# --------------------------------------------------------------------------------------------------
# Settings become numbers; the kernel's checks, defaults, feedthrough and batch columns
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("field, value", [
    ("Gbar", [1, 3]), ("Kd", [0, 20]), ("Kp", [100, 50]), ("Ktsm", [120, 0]), ("gamma", [0.25, 0.5]),
    ("lam", [50, 8]), ("Kaw", [2, 0]),
])
def test_per_axis_gain_is_a_float_tuple_and_a_column_of_control_gains(field, value):
    assert field in Controller.PER_AXIS
    c = Controller(**{field: value})
    stored = getattr(c, field)
    assert stored == tuple(float(v) for v in value) and all(type(v) is float for v in stored)
    column = getattr(control_gains(c), field)
    assert column.shape == (2, 1) and column.dtype == np.float64
    np.testing.assert_array_equal(column[:, 0], value)


@pytest.mark.parametrize("field, value", [("Gbar", 1), ("Kd", 20), ("Kp", 100), ("lam", 50), ("Kaw", 2)])
def test_integer_gain_is_stored_as_a_float(field, value):
    stored = getattr(Controller(**{field: value}), field)
    assert type(stored) is float and stored == value


def test_per_axis_gains_give_each_axis_its_own_command():
    # Two axes of the HAND numbers with Ḡ = (0.001, 0.002): u = 0.01 + Ḡ * 20 = 0.03, 0.05 (see the top).
    c = Controller(**{**HAND_CTRL, "Gbar": [0.001, 0.002]})
    h = {k: np.array([[v], [v]]) for k, v in HAND.items()}
    step = controller_law(h["y"], Reference(h["p_d"], h["v_d"], h["a_d"]),
                          ControllerState(*(h[k] for k in STATE_ORDER)), control_gains(c), L)
    np.testing.assert_allclose(step.u[:, 0], [0.03, 0.05], rtol=1e-10)


def test_initial_state_is_float_for_integer_positions():
    x0 = controller_initial_state([0, 1])
    assert x0.dtype == np.float64
    np.testing.assert_array_equal(x0, [0.0, 1.0] * 3 + [0.0] * 6 + [0.0, 1.0] + [0.0] * 4)


@pytest.mark.parametrize("kwargs, name", [({}, "ctrl"), ({"name": "ctrl2"}, "ctrl2")])
def test_block_name(kwargs, name):
    assert controller_block(Controller(), 1, L, **kwargs).name == name


def test_kernel_default_mode_is_difference():
    c = Controller(**HAND_CTRL)
    k, kd = controller_kernel(c, 1, L), controller_kernel(c, 1, L, mode="difference")
    assert k.inputs == kd.inputs == ("y[0]", "p_d[0]", "v_d[0]", "a_d[0]", "u_sat[0]", "u_cmd[0]")
    x = np.array(_hand_state())[:, None]
    u = np.array([[HAND["y"]], [HAND["p_d"]], [HAND["v_d"]], [HAND["a_d"]], [0.0], [0.0]])
    assert k.output(0.0, x, u)[0, 0] == pytest.approx(0.03, rel=1e-10)


@pytest.mark.parametrize("mode, tc, pattern", [
    ("velocity", None, r"controller estimation mode 'velocity': needs the filter's time_constant \(s\)"),
    ("acceleration", None, r"controller estimation mode 'acceleration': needs the filter's time_constant"),
    ("velocity", 0.0, r"filter\.time_constant = 0\.0: must be > 0"),
    ("acceleration", 0.0, r"filter\.time_constant = 0\.0: must be > 0"),
    ("velocity", -0.01, r"filter\.time_constant = -0\.01: must be > 0"),
    ("acceleration", [0.01, 0.0], r"filter\.time_constant = \[0\.01, 0\.0\]: must be > 0"),   # one member
])
def test_kernel_rejects_a_missing_or_non_positive_time_constant(mode, tc, pattern):
    with pytest.raises(ParameterError, match=pattern):
        controller_kernel(Controller(), 1, L, mode=mode, time_constant=tc)


@pytest.mark.parametrize("mode, tc", [("velocity", 1e-9), ("acceleration", [0.01, 1e-9]),
                                      ("difference", None), ("external", None), ("difference", 0.0)])
def test_kernel_accepts_a_positive_time_constant_and_ignores_it_without_a_filter(mode, tc):
    k = controller_kernel(Controller(), 1, L, mode=mode, time_constant=tc)
    assert k.outputs == ("u[0]",)


@pytest.mark.parametrize("mode, direct", [
    ("difference", ("y", "p_d", "v_d", "a_d")),
    ("velocity", ("y", "p_d", "v_d", "a_d")),
    ("external", ("y", "p_d", "v_d", "a_d", "v_hat", "a_hat")),
])
def test_kernel_feedthrough_excludes_the_fed_back_commands(mode, direct):
    # u_sat and u_cmd only enter the state update, so the loop has no algebraic loop through them.
    k = controller_kernel(Controller(), 2, L, mode=mode, time_constant=TC)
    assert [k.inputs[i] for i in k.direct_inputs()] == [f"{s}[{i}]" for s in direct for i in range(2)]


@pytest.mark.parametrize("mode, ext", [("difference", []), ("external", [EXT["v_hat"], EXT["a_hat"]])])
def test_kernel_on_batch_columns_equals_each_column_alone(mode, ext):
    k = controller_kernel(Controller(**HAND_CTRL), 1, L, mode=mode)
    x1 = np.array(_hand_state())
    u1 = np.array([HAND["y"], HAND["p_d"], HAND["v_d"], HAND["a_d"], 0.025, 0.027] + ext)
    shift = np.array([0.0, 1e-4, -2e-4])                 # three members: y (and y1) moved
    x = x1[:, None] + np.outer(np.eye(x1.size)[0], shift)
    u = u1[:, None] + np.outer(np.eye(u1.size)[0], shift)
    out, nxt = k.output(0.0, x, u), k.update(0.0, x, u)
    assert out.shape == (1, 3) and nxt.shape == (9, 3)
    for b in range(3):
        np.testing.assert_array_equal(out[:, b], k.output(0.0, x[:, b:b + 1], u[:, b:b + 1])[:, 0])
        np.testing.assert_array_equal(nxt[:, b], k.update(0.0, x[:, b:b + 1], u[:, b:b + 1])[:, 0])
    assert out[0, 0] == pytest.approx(0.03 if mode == "difference" else 0.03845, rel=1e-10)
    assert len(set(out[0])) == 3


@pytest.mark.parametrize("func", ["controller_law", "controller_estimates"])
@pytest.mark.parametrize("mode", ["DIFFERENCE", "kalman", "", None])
def test_an_unknown_estimation_mode_is_refused_not_run_as_difference(func, mode):
    import mrcontrol.blocks.controller as c
    x0 = c.ControllerState(*c.controller_initial_state([0.0]).reshape(len(c.CONTROLLER_STATES), 1))
    g = c.control_gains(c.Controller())
    with pytest.raises(ParameterError, match=rf"controller estimation mode = {re.escape(repr(mode))}: must be one of "
                                             r"'difference'"):
        getattr(c, func)(np.array([1e-4]), c.Reference(0.0, 0.0, 0.0), x0, g, 0.002, mode=mode)


@pytest.mark.parametrize("values", [None, {"controller.Gbar": 0.002}])
def test_kernel_keeps_the_central_estimate_when_its_parameters_change(values):
    # The form of the acceleration estimate is structure: prepared gains keep it for any parameter values.
    k = controller_kernel(Controller(acceleration_estimate="central"), 1, L)
    assert k.prepared(values)[0].central is True
    assert controller_kernel(Controller(), 1, L).prepared(values)[0].central is False



# The kernel computes, for the command and for the state update, only what each needs; it must give what
# the public controller_law and controller_estimates give, in every estimation mode and both forms of the
# acceleration estimate, with the anti-windup terms on and off.
KERNEL_CASES = [(mode, estimate, aw) for mode in ESTIMATION_MODES for estimate in ("delayed", "central")
                for aw in (False, True)]


@pytest.mark.parametrize("mode, estimate, antiwindup", KERNEL_CASES)
def test_the_kernel_gives_controller_law_and_its_state_update(mode, estimate, antiwindup):
    from mrcontrol.blocks.controller import CONTROLLER_INPUTS, ESTIMATE_INPUTS
    c = Controller(acceleration_estimate=estimate, tdc_antiwindup=antiwindup, Kaw=2.0 if antiwindup else 0.0)
    tc = 0.01 if mode in ("velocity", "acceleration") else None
    n, B, dt = 2, 3, 0.002
    k = controller_kernel(c, n, dt, mode=mode, time_constant=tc)
    rng = np.random.default_rng(7)
    x = rng.normal(size=(len(k.states), B)) * 1e-3
    u = rng.normal(size=(len(k.inputs), B)) * 1e-3
    names = CONTROLLER_INPUTS + (ESTIMATE_INPUTS if mode == "external" else ())
    us = dict(zip(names, u.reshape(len(names), n, B)))
    state = ControllerState(*x.reshape(len(CONTROLLER_STATES), n, B))
    ext = {s: us[s] for s in ESTIMATE_INPUTS if s in us}
    step = controller_law(us["y"], Reference(us["p_d"], us["v_d"], us["a_d"]), state, control_gains(c), dt,
                          mode, tc, **ext)
    p = k.prepared()
    np.testing.assert_array_equal(k.output(0.1, x, u, p), step.u)
    expected = np.concatenate(ControllerState(y1=us["y"], y2=state.y1, y3=state.y2, u1=us["u_cmd"],
                                              us1=us["u_sat"], integral=step.integral, zv=step.zv, za=step.za,
                                              a1=step.a_now))
    np.testing.assert_array_equal(k.update(0.1, x, u, p), expected)
    assert np.array_equal(step.zv, state.zv) == (mode != "velocity")           # only velocity moves zv


def test_a_term_whose_gain_is_exactly_zero_is_left_out_even_when_it_is_not_finite():
    from mrcontrol.blocks.controller import integral_update, previous_command
    off, on = control_gains(Controller()), control_gains(Controller(tdc_antiwindup=True))
    assert previous_command(0.01, np.inf, off) == 0.01            # 0 x inf would be NaN
    assert previous_command(np.nan, 0.008, on) == 0.008
    half = off._replace(tdc_antiwindup=0.5)
    assert previous_command(0.01, 0.02, half) == pytest.approx(0.015)
    assert integral_update(1e-5, 2e-4, 0.0, np.inf, off, 0.002) == 1e-5 + 0.002 * 2e-4   # K_aw = 0
    with_aw = control_gains(Controller(Kaw=2.0))
    assert integral_update(1e-5, 2e-4, 0.01, 0.008, with_aw, 0.002) == pytest.approx(1e-5 + 0.002 * (2e-4 - 0.004))
