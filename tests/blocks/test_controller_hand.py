"""Hand calculations that tell the TSM formula apart from its look-alikes, and the low-pass filter by hand.

The TSM term is ``K_tsm |x|^γ sat(λ x)`` with ``sat = clip(·, -1, 1)`` (eq. 2-28, reading 9; the
docstrings of :func:`~mrcontrol.blocks.controller.tsm_term` and
:func:`~mrcontrol.blocks.controller.controller_law`), and the command is
``u = u_prev + Ḡ (TDC term + TSM term)``. At γ = 0.5, ``|x|^γ = |x|^(1-γ)``, so a hand case at 0.5 cannot
tell the two apart; these cases use γ = 0.6 and γ = 0.3, with a λ that keeps λx in the linear zone of
sat and one that saturates it, both signs of x. The sliding variables are powers of two so that the
powers come out as short decimals: 2^-5 at γ = 0.6 (|x|^0.6 = 1/8, |x|^0.4 = 1/4) and 2^-10 at γ = 0.3
(|x|^0.3 = 1/8, |x|^0.7 = 1/128). Every expected value is computed here with plain Python floats, not
with the package's helpers, and compared to 1e-12.

The low-pass filter (eq. 2-36, reading 13) is checked through its kernel and its block, not its closed
form: DC gain exactly 1 and one step from rest equal to α u with α = L / (T_c + L).
"""

import control
import numpy as np
import pytest

from mrcontrol.blocks.controller import (
    Controller,
    ControllerState,
    Reference,
    control_gains,
    controller_block,
    controller_law,
    tsm_term,
)
from mrcontrol.blocks.filters import lowpass_block, lowpass_kernel

L = 0.002
TOL = 1e-12
KTSM = 120.0


def _sat(v):
    return max(-1.0, min(1.0, v))


def _tsm_by_hand(x, gamma, lam, ktsm=KTSM):
    """K_tsm |x|^γ sat(λx), plain floats."""
    return ktsm * abs(x) ** gamma * _sat(lam * x)


def _code_tsm(x, gamma, lam, ktsm=KTSM):
    g = control_gains(Controller(Ktsm=ktsm, gamma=gamma, lam=lam))
    return float(np.asarray(tsm_term(np.array([[x]]), g)).reshape(-1)[0])


# (x, γ, λ, λx, expected term worked by hand)
#   γ = 0.6, x = ±2^-5 = ±0.03125: |x|^0.6 = 2^-3 = 0.125
#     λ = 16: λx = ±0.5 (linear zone) -> ±120 * 0.125 * 0.5 = ±7.5
#     λ = 50: λx = ±1.5625 -> sat ±1    -> ±120 * 0.125     = ±15
#   γ = 0.3, x = ±2^-10 = ±0.0009765625: |x|^0.3 = 2^-3 = 0.125
#     λ = 512:  λx = ±0.5 -> ±7.5;  λ = 2048: λx = ±2 -> ±15
HAND_TSM = [
    (2.0**-5, 0.6, 16.0, 0.5, 7.5),
    (-(2.0**-5), 0.6, 16.0, -0.5, -7.5),
    (2.0**-5, 0.6, 50.0, 1.5625, 15.0),
    (-(2.0**-5), 0.6, 50.0, -1.5625, -15.0),
    (2.0**-10, 0.3, 512.0, 0.5, 7.5),
    (-(2.0**-10), 0.3, 512.0, -0.5, -7.5),
    (2.0**-10, 0.3, 2048.0, 2.0, 15.0),
    (-(2.0**-10), 0.3, 2048.0, -2.0, -15.0),
]
IDS = [f"gamma{g}-lam{lam:g}-{'pos' if x > 0 else 'neg'}" for x, g, lam, _, _ in HAND_TSM]


@pytest.mark.parametrize("x, gamma, lam, lam_x, expected", HAND_TSM, ids=IDS)
def test_tsm_term_by_hand(x, gamma, lam, lam_x, expected):
    assert lam * x == lam_x                                     # the zone the case claims
    assert abs(_tsm_by_hand(x, gamma, lam) - expected) <= TOL    # the float recipe matches the decimals
    assert abs(_code_tsm(x, gamma, lam) - expected) <= TOL


@pytest.mark.parametrize("x, gamma, lam, lam_x, expected", HAND_TSM, ids=IDS)
def test_tsm_term_is_not_the_one_minus_gamma_power(x, gamma, lam, lam_x, expected):
    # |x|^(1-γ): 2^-2 = 0.25 at γ = 0.6, 2^-7 at γ = 0.3, so the wrong formula gives 2x or 1/16 of the term.
    wrong = KTSM * abs(x) ** (1.0 - gamma) * _sat(lam * x)
    assert abs(wrong - expected) > 1e6 * TOL
    assert abs(_code_tsm(x, gamma, lam) - wrong) > 1e6 * TOL


@pytest.mark.parametrize("x, gamma, lam, lam_x, expected", HAND_TSM, ids=IDS)
def test_tsm_term_is_neither_sign_nor_unscaled_sat(x, gamma, lam, lam_x, expected):
    # The other look-alikes: sign(x) instead of sat(λx) (differs in the linear zone), sat(x) without λ.
    code = _code_tsm(x, gamma, lam)
    if abs(lam_x) < 1:
        assert abs(code - KTSM * abs(x) ** gamma * np.sign(x)) > 1e6 * TOL
    assert abs(code - KTSM * abs(x) ** gamma * _sat(x)) > 1e6 * TOL


# --------------------------------------------------------------------------------------------------
# The whole law at γ = 0.6 and 0.3: u = u1 + Ḡ (p̈_d - p̈_{t-L} + K_d ė + K_p e + K_tsm |x|^γ sat(λx))
# --------------------------------------------------------------------------------------------------
#
# One axis, difference mode, delayed acceleration, no anti-windup (K_aw = 0, u_prev = u1):
#   y = 1.0 mm, y1 = 0.9 mm, y2 = 0.84 mm, y3 = 0.8 mm; p_d = 1.2 mm, v_d = 0.08 m/s, a_d = 0.38 m/s²
#   u1 = 0.01 T/m, us1 = 0.008 T/m; Ḡ = 0.001, K_d = 20, K_p = 100, K_tsm = 120
#   e = 2e-4 m, ė = 0.08 - 0.05 = 0.03 m/s, p̈_{t-L} = (0.9 - 1.68 + 0.8) e-3 / 4e-6 = 5 m/s²
#   TDC term = 0.38 - 5 + 20 * 0.03 + 100 * 2e-4 = -4
#   I_{k-1} is chosen so that I_k = I_{k-1} + L e makes x = ė + K_d e + K_p I_k the case's x:
#   x = ±2^-5 (γ = 0.6) or ±2^-10 (γ = 0.3), so the TSM term is the table's ±7.5 or ±15 and
#   u = 0.01 + 0.001 (-4 + TSM): 0.0135, 0.001, 0.021, -0.009.
HAND = dict(y=1.0e-3, p_d=1.2e-3, v_d=0.08, a_d=0.38, y1=0.9e-3, y2=0.84e-3, y3=0.8e-3,
            u1=0.01, us1=0.008, zv=1.0e-3, za=0.0, a1=0.0)
GAINS = dict(Gbar=0.001, Kd=20.0, Kp=100.0, Ktsm=KTSM, Kaw=0.0)
STATE_ORDER = ("y1", "y2", "y3", "u1", "us1", "integral", "zv", "za", "a1")


def _integral_for(x):
    h = HAND
    e = h["p_d"] - h["y"]
    e_dot = h["v_d"] - (h["y"] - h["y1"]) / L
    return (x - e_dot - GAINS["Kd"] * e) / GAINS["Kp"] - L * e


def _law_by_hand(integral0, gamma, lam, tsm_power=None):
    """The command worked forward from the inputs with plain floats (eqs. 2-15, 2-28, 2-30, 2-32)."""
    h, g = HAND, GAINS
    e = h["p_d"] - h["y"]
    e_dot = h["v_d"] - (h["y"] - h["y1"]) / L
    acc = (h["y1"] - 2.0 * h["y2"] + h["y3"]) / L**2
    integral = integral0 + L * (e + g["Kaw"] * (h["us1"] - h["u1"]))
    x = e_dot + g["Kd"] * e + g["Kp"] * integral
    power = gamma if tsm_power is None else tsm_power
    tsm = g["Ktsm"] * abs(x) ** power * _sat(lam * x)
    tdc = h["a_d"] - acc + g["Kd"] * e_dot + g["Kp"] * e
    return h["u1"] + g["Gbar"] * (tdc + tsm), x, tdc, tsm


def _law_by_code(integral0, gamma, lam):
    args = {k: np.array([v]) for k, v in {**HAND, "integral": integral0}.items()}
    c = Controller(**GAINS, gamma=gamma, lam=lam)
    step = controller_law(args["y"], Reference(args["p_d"], args["v_d"], args["a_d"]),
                          ControllerState(*(args[k] for k in STATE_ORDER)), control_gains(c), L)
    return float(np.asarray(step.u).reshape(-1)[0]), c


@pytest.mark.parametrize("x, gamma, lam, lam_x, expected", HAND_TSM, ids=IDS)
def test_controller_law_by_hand(x, gamma, lam, lam_x, expected):
    integral0 = _integral_for(x)
    u_hand, x_hand, tdc, tsm = _law_by_hand(integral0, gamma, lam)
    assert abs(x_hand - x) <= 1e-15                      # the sliding variable is the case's x
    assert abs(tdc - (-4.0)) <= 1e-9 and abs(tsm - expected) <= 1e-9
    assert abs(u_hand - (0.01 + 0.001 * (-4.0 + expected))) <= TOL
    u_code, c = _law_by_code(integral0, gamma, lam)
    assert abs(u_code - u_hand) <= TOL
    # The block (its kernel on one column) gives the same command.
    blk = controller_block(c, 1, L)
    state = [HAND["y1"], HAND["y2"], HAND["y3"], HAND["u1"], HAND["us1"], integral0, HAND["zv"], HAND["za"],
             HAND["a1"]]
    inputs = [HAND["y"], HAND["p_d"], HAND["v_d"], HAND["a_d"], HAND["us1"], HAND["u1"]]
    assert abs(float(blk.output(0.0, state, inputs)[0]) - u_hand) <= TOL
    # |x|^(1-γ) in the law would move u by Ḡ K_tsm (|x|^(1-γ) - |x|^γ) |sat|, far beyond the tolerance.
    u_wrong = _law_by_hand(integral0, gamma, lam, tsm_power=1.0 - gamma)[0]
    assert abs(u_code - u_wrong) > 1e6 * TOL


def test_at_gamma_one_half_the_two_powers_agree_which_is_why_these_cases_avoid_it():
    x = 2.0**-4                                          # |x|^0.5 = 0.25 either way
    code = _code_tsm(x, 0.5, 8.0)
    assert abs(code - KTSM * 0.25 * 0.5) <= TOL
    assert abs(code - KTSM * abs(x) ** (1 - 0.5) * _sat(8.0 * x)) <= TOL
    assert abs(_tsm_by_hand(x, 0.6, 8.0) - KTSM * abs(x) ** 0.4 * _sat(8.0 * x)) > 1e6 * TOL


# --------------------------------------------------------------------------------------------------
# The low-pass filter by hand: y_k = α u_k + (1 - α) y_{k-1}, α = L / (T_c + L)
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tc, u", [(0.01, 0.7), (0.008, -1.3), (0.05, 2.5e-3)])
def test_lowpass_one_step_from_rest_is_alpha_u(tc, u):
    alpha = L / (tc + L)                                # 1/6, 0.2, 0.0384615…
    k = lowpass_kernel(tc, 1, L, signal="y")
    x0, u0 = np.zeros((1, 1)), np.array([[u]])
    y0 = float(k.output(0.0, x0, u0)[0, 0])
    assert abs(y0 - alpha * u) <= TOL
    assert abs(y0 - u) > 1e6 * TOL * abs(u)             # a pass-through would fail
    x1 = k.update(0.0, x0, u0)
    assert abs(float(x1[0, 0]) - alpha * u) <= TOL      # the state holds the output
    y1 = float(k.output(L, x1, u0)[0, 0])
    assert abs(y1 - (alpha * u + (1 - alpha) * alpha * u)) <= TOL
    blk = lowpass_block(tc, 1, L)
    assert abs(float(blk.output(0.0, [0.0], [u])[0]) - alpha * u) <= TOL


@pytest.mark.parametrize("tc, u", [(0.01, 0.7), (0.008, -1.3), (0.05, 2.5)])
def test_lowpass_constant_input_converges_to_exactly_the_input(tc, u):
    # The error after k steps from rest is (1 - α)^k u: below 1e-40 |u| after 3000 steps for these T_c.
    k = lowpass_kernel(tc, 1, L)
    x, uu = np.zeros((1, 1)), np.array([[u]])
    for _ in range(3000):
        y = k.output(0.0, x, uu)
        x = k.update(0.0, x, uu)
    assert abs(float(y[0, 0]) - u) <= TOL
    assert abs(float(x[0, 0]) - u) <= TOL
    assert abs(0.99 * u - u) > 1e6 * TOL                 # a DC gain of 0.99 would fail by far


def test_lowpass_block_dc_gain_through_input_output_response():
    blk = lowpass_block(0.01, 1, L)
    t = np.arange(800) * L                             # (5/6)^800 ≈ 1e-63
    resp = control.input_output_response(blk, t, np.full(t.size, 0.7), [0.0])
    y = np.asarray(resp.outputs).reshape(-1)
    assert abs(y[0] - L / (0.01 + L) * 0.7) <= TOL
    assert abs(y[-1] - 0.7) <= TOL
