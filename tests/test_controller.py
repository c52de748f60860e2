"""The sampled TDC / TDC+TSM law (eqs. 2-15, 2-28 to 2-33, errata 4, 6, 7, 9, 11, 12) and its block."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, strategies as st

import mrcontrol as mc
from mrcontrol.controller import (
    CONTROLLER_STATES, ControlGains, Controller, control_gains, controller_block,
    controller_initial_state, controller_law,
)
from mrcontrol.errors import ParameterError

L = 0.002

# One sample worked by hand. Numbers chosen so every intermediate is a short decimal.
#   y = 1.0 mm, y1 = 0.9 mm, y2 = 0.84 mm, y3 = 0.8 mm; p_d = 1.2 mm, v_d = 0.08 m/s, a_d = 0.38 m/s²
#   u1 = 0.01 T/m, us1 = 0.008 T/m, I_{k-1} = 6.76e-5 m·s
#   Ḡ = 0.001, K_d = 20, K_p = 100, K_tsm = 120, γ = 0.5, λ = 50, K_aw = 2
#
#   e      = 1.2e-3 - 1.0e-3                         = 2e-4 m
#   ė      = 0.08 - (1.0e-3 - 0.9e-3) / 0.002        = 0.08 - 0.05 = 0.03 m/s
#   p̈ delayed = (0.9 - 2*0.84 + 0.8) e-3 / 4e-6      = 0.02e-3 / 4e-6 = 5 m/s²
#   p̈ central = (1.0 - 2*0.9 + 0.84) e-3 / 4e-6      = 0.04e-3 / 4e-6 = 10 m/s²
#   I      = 6.76e-5 + 0.002 (2e-4 + 2 (0.008 - 0.01)) = 6.76e-5 + 0.002 (-3.8e-3) = 6.0e-5
#   x      = 0.03 + 20*2e-4 + 100*6e-5               = 0.03 + 0.004 + 0.006 = 0.04
#   TSM    = 120 * 0.04^0.5 * clip(50*0.04, -1, 1)   = 120 * 0.2 * 1 = 24
#   bracket (delayed) = 0.38 - 5 + 20*0.03 + 100*2e-4 + 24 = 0.38 - 5 + 0.6 + 0.02 + 24 = 20
#   u      = u1 + Ḡ * 20                             = 0.01 + 0.02 = 0.03 T/m
HAND = dict(y=1.0e-3, p_d=1.2e-3, v_d=0.08, a_d=0.38, y1=0.9e-3, y2=0.84e-3, y3=0.8e-3,
            u1=0.01, us1=0.008, integral=6.76e-5)
HAND_CTRL = dict(Gbar=0.001, Kd=20.0, Kp=100.0, Ktsm=120.0, gamma=0.5, lam=50.0, Kaw=2.0)


def _law(controller, **over):
    args = {k: np.array([v]) for k, v in {**HAND, **over}.items()}
    u, integral = controller_law(args["y"], args["p_d"], args["v_d"], args["a_d"], args["y1"], args["y2"],
                                 args["y3"], args["u1"], args["us1"], args["integral"],
                                 control_gains(controller), L)
    return u[0], integral[0]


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
    u, integral = _law(c)
    assert integral == pytest.approx(6.0e-5, rel=1e-10)
    assert u == pytest.approx(u_expected, rel=1e-10)


def test_integral_without_anti_windup_is_the_rectangle_rule():
    # K_aw = 0: I = 6.76e-5 + 0.002 * 2e-4 = 6.8e-5; x = 0.03 + 0.004 + 0.0068 = 0.0408.
    c = Controller(**{**HAND_CTRL, "Kaw": 0.0})
    u, integral = _law(c)
    assert integral == pytest.approx(6.8e-5, rel=1e-12)
    tsm = 120 * 0.0408**0.5                       # λx = 2.04 > 1, sat = 1
    assert u == pytest.approx(0.01 + 0.001 * (0.38 - 5 + 0.6 + 0.02 + tsm), rel=1e-12)


def test_boundary_layer_inside_the_saturation():
    # Make x small: I_{k-1} so that I = -3.9e-4 -> x = 0.03 + 0.004 - 0.039 = -0.005, λx = -0.25.
    # TSM = 120 * 0.005^0.5 * (-0.25) = -2.1213203...; bracket = -4 + TSM.
    integral0 = -3.9e-4 - 0.002 * (2e-4 - 0.004)
    c = Controller(**HAND_CTRL)
    u, integral = _law(c, integral=integral0)
    assert integral == pytest.approx(-3.9e-4, rel=1e-10)
    tsm = -120 * 0.005**0.5 * 0.25
    assert tsm == pytest.approx(-2.12132034, rel=1e-8)
    assert u == pytest.approx(0.01 + 0.001 * (-4.0 + tsm), rel=1e-9)


def test_tdc_law_ignores_ktsm():
    assert control_gains(Controller(law="tdc", Ktsm=120.0)).Ktsm == 0.0
    assert control_gains(Controller(law="tdc-tsm", Ktsm=120.0)).Ktsm == 120.0
    u_a, _ = _law(Controller(**{**HAND_CTRL, "law": "tdc", "Ktsm": 0.0}))
    u_b, _ = _law(Controller(**{**HAND_CTRL, "law": "tdc", "Ktsm": 300.0}))
    u_c, _ = _law(Controller(**{**HAND_CTRL, "law": "tdc-tsm", "Ktsm": 300.0}))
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


def test_block_signals_and_initial_state():
    blk = controller_block(Controller(), 2, L)
    assert blk.dt == L
    assert CONTROLLER_STATES == ("y1", "y2", "y3", "u1", "us1", "integral")
    assert blk.state_labels == [f"{s}[{i}]" for s in CONTROLLER_STATES for i in range(2)]
    assert blk.input_labels == [f"{s}[{i}]" for s in ("y", "p_d", "v_d", "a_d", "u_sat") for i in range(2)]
    assert blk.output_labels == ["u[0]", "u[1]"]
    x0 = controller_initial_state([0.001, -0.002])
    np.testing.assert_array_equal(x0, [0.001, -0.002] * 3 + [0.0] * 6)
    assert x0.shape == (blk.nstates,)


def test_block_step_matches_the_law_and_shifts_the_delay_line():
    c = Controller(**HAND_CTRL)
    blk = controller_block(c, 1, L)
    x = [HAND[k] for k in ("y1", "y2", "y3", "u1", "us1", "integral")]
    u_sat_in = 0.025                                 # the actuator's saturation of this step's u
    inp = [HAND["y"], HAND["p_d"], HAND["v_d"], HAND["a_d"], u_sat_in]
    assert blk.output(0.0, x, inp)[0] == pytest.approx(0.03, rel=1e-10)
    nxt = blk.dynamics(0.0, x, inp)
    # y1 <- y, y2 <- y1, y3 <- y2, u1 <- u, us1 <- u_sat, integral <- I_k
    np.testing.assert_allclose(nxt, [1.0e-3, 0.9e-3, 0.84e-3, 0.03, 0.025, 6.0e-5], rtol=1e-10)
    # The output does not depend on the u_sat input (no algebraic loop through the actuator).
    assert blk.output(0.0, x, inp[:4] + [123.0])[0] == blk.output(0.0, x, inp)[0]


def test_at_rest_on_target_the_first_command_is_the_feedforward():
    # Start at rest at p0 = p_d with the initial state: e = ė = p̈ = I = 0, x = 0, so
    # u_0 = Ḡ a_d(0). The thesis's bead then sinks under its weight (errata 8).
    blk = controller_block(Controller(), 1, L)
    x0 = controller_initial_state([0.0])
    assert blk.output(0.0, x0, [0.0, 0.0, 0.0, 0.5, 0.0])[0] == pytest.approx(0.001 * 0.5, rel=1e-14)


gain_arrays = st.lists(st.floats(0.0002, 0.004), min_size=3, max_size=3)


@given(Gbar=gain_arrays, Ktsm=st.lists(st.floats(0.0, 400.0), min_size=3, max_size=3),
       gamma=st.lists(st.floats(0.3, 0.9), min_size=3, max_size=3),
       y=st.lists(st.floats(-1e-3, 1e-3), min_size=3, max_size=3),
       aw=st.lists(st.sampled_from([0.0, 1.0]), min_size=3, max_size=3),
       central=st.booleans())
def test_controller_law_broadcasts_over_a_trailing_batch_axis(Gbar, Ktsm, gamma, y, aw, central):
    B = 3
    gb = ControlGains(Gbar=np.array(Gbar), Kd=20.0, Kp=100.0, Ktsm=np.array(Ktsm), gamma=np.array(gamma),
                      lam=50.0, Kaw=np.array([0.0, 1.0, 3.0]), tdc_antiwindup=np.array(aw), central=central)
    y = np.array(y)[None, :]
    rest = dict(p_d=np.full((1, B), 5e-4), v_d=np.full((1, B), 0.01), a_d=np.full((1, B), 0.1),
                y1=y - 1e-5, y2=y - 3e-5, y3=y - 4e-5, u1=np.full((1, B), 0.04),
                us1=np.full((1, B), 0.035), integral=np.array([[1e-6, -2e-6, 0.0]]))
    order = ("p_d", "v_d", "a_d", "y1", "y2", "y3", "u1", "us1", "integral")
    ub, ib = controller_law(y, *(rest[k] for k in order), gb, L)
    assert ub.shape == ib.shape == (1, B)
    for i in range(B):
        gi = ControlGains(Gbar=Gbar[i], Kd=20.0, Kp=100.0, Ktsm=Ktsm[i], gamma=gamma[i], lam=50.0,
                          Kaw=[0.0, 1.0, 3.0][i], tdc_antiwindup=aw[i], central=central)
        ui, ii = controller_law(y[:, i], *(rest[k][:, i] for k in order), gi, L)
        assert ub[0, i] == pytest.approx(ui[0], rel=1e-13, abs=1e-18)
        assert ib[0, i] == pytest.approx(ii[0], rel=1e-13, abs=1e-20)
