"""Issue 21: which crossovers each margin is chosen from, and every output of the margin records.

The loops the analysis meets have one gain crossover and one phase crossover, so a margin taken at the
*first* crossover instead of the smallest one, a gain-reduction margin taken as the smallest instead of
the largest, or a frequency reported from the wrong crossover, all pass the tests that check the
gain and phase margins of those loops. Here:

* seeded random loops with resonances, double integrators and delays (many of them with several gain
  crossovers and several phase crossovers on either side of k = 1) go through
  :func:`~mrcontrol.studies.linear_analysis.frequency_margins`, and every one of its five outputs is
  compared with an independent computation: ``L(e^{jωL})`` from the transfer function's polynomials
  (``numpy.polyval``, or ``(zI - A)⁻¹`` with ``numpy.linalg.solve``; not ``control.frequency_response``) on a
  grid ten times denser, every crossover
  refined with ``brentq``, then the documented choice (the smallest k > 1, the largest k < 1, the phase
  margin smallest in magnitude) made over all of them;
* the analysis's own records (:func:`loop_margins` in one axis, :func:`multiaxis_margins` in two, with
  ``smallest``) are checked key by key against the same computation on their ``L``: every margin, every
  crossover frequency, where the smallest is, ``S`` and ``T``, ``n_axes`` and the directions.
"""

import control
import numpy as np
import pytest
from scipy.optimize import brentq

from mrcontrol.scenario import scenario_from_dict
from mrcontrol.studies.linear.margins import _smallest
from mrcontrol.studies.linear_analysis import (
    frequency_margins,
    hover_scenario,
    loop_margins,
    margin_directions,
    multiaxis_margins,
)

DT = 0.002
REL = 1e-5          # the two evaluations differ by ~1e-6 where |L| >> 1; a wrong crossover differs by far more


def _evaluator(Lsys):
    """z ↦ L(z): from the polynomials of a transfer function, from (zI - A)⁻¹ for a state space (whose
    expanded polynomials near z = 1 would lose the double integrator to rounding)."""
    if isinstance(Lsys, control.StateSpace):
        A, B, C, D = (np.asarray(m, dtype=float) for m in (Lsys.A, Lsys.B, Lsys.C, Lsys.D))
        eye = np.eye(len(A))
        def at(z):
            z = np.atleast_1d(z)
            x = np.linalg.solve(z[:, None, None] * eye - A, np.broadcast_to(B, (len(z),) + B.shape))
            return (C @ x)[:, 0, 0] + D[0, 0]
        return at
    num, den = (np.asarray(v[0][0], dtype=float) for v in (Lsys.num, Lsys.den))
    return lambda z: np.polyval(num, z) / np.polyval(den, z)


def independent_margins(Lsys, n_grid=40000):
    """The documented margins of ``Lsys`` from its own matrices or polynomials, every crossover listed."""
    at = _evaluator(Lsys)
    dt = Lsys.dt
    w_n = np.pi / dt

    def L(w):
        out = at(np.exp(1j * np.asarray(w, dtype=float) * dt))
        return out if np.ndim(w) else out.reshape(-1)[0]

    w = np.logspace(-3, np.log10(w_n), n_grid)[:-1]

    def roots(f):
        v = f(w)
        idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
        return [brentq(f, w[i], w[i + 1], xtol=1e-14 * w[i], rtol=1e-15) for i in idx]

    phase = [x for x in roots(lambda x: L(x).imag) if L(x).real < 0]
    if L(w_n).real < 0:
        phase.append(w_n)
    ks = [(1.0 / abs(L(x)), x) for x in phase]
    gains = []
    for x in roots(lambda x: abs(L(x)) - 1.0):
        pm = 180.0 + np.degrees(np.angle(L(x)))
        gains.append((pm - 360.0 if pm > 180.0 else pm, x))
    up = [k for k in ks if k[0] > 1.0]
    down = [k for k in ks if k[0] < 1.0]
    gm = min(up) if up else (None, None)
    grm = max(down) if down else (None, None)
    pm = min(gains, key=lambda p: abs(p[0])) if gains else (None, None)
    return {"gain_margin": gm[0], "phase_crossover_rad_s": gm[1], "gain_reduction_margin": grm[0],
            "phase_margin_deg": pm[0], "gain_crossover_rad_s": pm[1],
            "_up": up, "_down": down, "_gains": gains, "L": L}


def _check_record(got, want, what):
    for key in ("gain_margin", "phase_crossover_rad_s", "gain_reduction_margin", "phase_margin_deg",
                "gain_crossover_rad_s"):
        if want[key] is None:
            assert got[key] is None, f"{what}: {key} = {got[key]!r}, but there is no such crossover"
        else:
            assert got[key] == pytest.approx(want[key], rel=REL, abs=1e-9), f"{what}: {key}"


def _random_loop(rng):
    """An integrator and a lag, one or two lightly damped resonances and a delay of 0 to 2 periods:
    several crossovers of each kind are common (the resonances lift |L| above 1 again and turn the phase
    past -180° and -540°)."""
    s = control.tf("s")
    G = 10 ** rng.uniform(0.5, 2.5) / (s * (s / 30 + 1))
    for _ in range(int(rng.integers(1, 3))):
        wr, zr = 10 ** rng.uniform(1.2, 2.8), 10 ** rng.uniform(-1.6, -0.8)
        G = G * (wr**2 / (s**2 + 2 * zr * wr * s + wr**2))
    Ld = control.c2d(G, DT, "zoh")
    delay = int(rng.integers(0, 3))
    return Ld * control.tf([1.0], [1.0] + [0.0] * delay, DT) if delay else Ld


def _two_resonances(K, w1, z1, w2, z2, delay):
    s = control.tf("s")
    G = K / (s * (s / 30 + 1)) * (w1**2 / (s**2 + 2 * z1 * w1 * s + w1**2)) * (w2**2 / (s**2 + 2 * z2 * w2 * s + w2**2))
    return control.c2d(G, DT, "zoh") * control.tf([1.0], [1.0] + [0.0] * delay, DT)


#: Loops whose first crossover is not the one to choose (checked by the first test below).
HAND_LOOPS = {
    # two phase crossovers (459 and 1226 rad/s), the later one the smaller gain margin (2.71 against 7.91)
    "later-gain-margin-smaller": control.tf([0.2], [1.0, -2 * 0.5 * np.cos(0.75 * np.pi), 0.25, 0.0, 0.0], DT),
    # the same loop five times larger: |L| > 1 at the later crossover (a gain-reduction margin) only
    "gain-and-reduction-margin": control.tf([1.0], [1.0, -2 * 0.5 * np.cos(0.75 * np.pi), 0.25, 0.0, 0.0], DT),
    # two crossovers with k < 1 (0.308 and 0.85): the later is the largest
    "two-reduction-margins": _two_resonances(287.88645904638724, 104.41857466911773, 0.030175395827887287,
                                             229.6015720913288, 0.014230390907045462, 2),
    # |L| crosses 1 three times, the first crossover not the smallest phase margin in magnitude
    "three-gain-crossovers": control.c2d(
        11.194 / (control.tf("s") * (control.tf("s") / 50 + 1))
        * control.tf([36.034**2], [1.0, 2 * 0.00564 * 36.034, 36.034**2]), DT, "zoh"),
}
LOOPS = list(HAND_LOOPS.values()) + [_random_loop(np.random.default_rng(seed)) for seed in range(20)]


@pytest.fixture(scope="module")
def loop_cases():
    return [(Lsys, independent_margins(Lsys)) for Lsys in LOOPS]


def test_the_loops_have_several_crossovers_and_the_first_is_not_the_one_chosen(loop_cases):
    firsts = {"phase margin": 0, "gain margin": 0, "gain-reduction margin": 0}
    for _, c in loop_cases:
        g, up, down = c["_gains"], c["_up"], c["_down"]
        firsts["phase margin"] += len(g) > 1 and abs(g[0][0]) > abs(c["phase_margin_deg"]) * 1.01
        firsts["gain margin"] += len(up) > 1 and up[0][0] > c["gain_margin"] * 1.01
        firsts["gain-reduction margin"] += len(down) > 1 and down[0][0] < c["gain_reduction_margin"] * 0.99
    assert all(n >= 1 for n in firsts.values()), firsts
    assert sum(len(c["_gains"]) > 1 for _, c in loop_cases) >= 5
    assert sum(len(c["_up"]) > 1 for _, c in loop_cases) >= 5


@pytest.mark.parametrize("i", range(len(LOOPS)), ids=list(HAND_LOOPS) + [f"random-{i}" for i in range(20)])
def test_frequency_margins_choose_the_documented_crossover(loop_cases, i):
    Lsys, want = loop_cases[i]
    _check_record(frequency_margins(Lsys), want, f"random loop {i}")


SCENARIOS = {
    "45deg": {"simulation": {"axes": ["x", "z"]}, "trajectory": {"preset": "thesis-2d"},
              "vessel": {"direction": [1.0, 1.0]}},
}


def test_loop_margins_every_output_in_one_axis():
    h = hover_scenario(scenario_from_dict({}))
    m = loop_margins(h)
    want = independent_margins(m["L"])
    _check_record({"gain_margin": m["gain_margin"], "phase_crossover_rad_s": m["wg"],
                   "gain_reduction_margin": m["gain_reduction_margin"], "phase_margin_deg": m["phase_margin"],
                   "gain_crossover_rad_s": m["wp"]}, want, "loop_margins 1-D")
    assert m["n_axes"] == 1
    w = np.array([1.0, 30.0, 115.0, 800.0])
    Lw = want["L"](w)
    np.testing.assert_allclose(np.squeeze(control.frequency_response(m["S"], w).complex), 1 / (1 + Lw), rtol=1e-7)
    np.testing.assert_allclose(np.squeeze(control.frequency_response(m["T"], w).complex), Lw / (1 + Lw), rtol=1e-7)


@pytest.fixture(scope="module")
def multi():
    h = hover_scenario(scenario_from_dict(SCENARIOS["45deg"]))
    return h, multiaxis_margins(h)


@pytest.mark.slow                   # the 2-D linearisation: about 6 s idle
def test_multiaxis_margins_every_record_and_the_smallest(multi):
    h, m = multi
    axes, frame = margin_directions(h)
    assert list(m["axes"]) == list(axes) and list(m["vessel_frame"]) == list(frame)
    records = {}
    for group, names, label in (("axes", axes, "axis {}"), ("vessel_frame", frame, "{}")):
        for name in names:
            Lsys = m["_systems"][f"{group}:{name}"]
            want = independent_margins(Lsys)
            _check_record(m[group][name], want, f"{group} {name}")
            records[label.format(name)] = want
            if group == "vessel_frame":
                np.testing.assert_allclose(m[group][name]["direction"], frame[name], atol=1e-15)
    g = min((r for r in records if records[r]["gain_margin"] is not None), key=lambda r: records[r]["gain_margin"])
    p = min((r for r in records if records[r]["phase_margin_deg"] is not None),
            key=lambda r: records[r]["phase_margin_deg"])
    sm = m["smallest"]
    assert sm["gain_margin_at"] == g and sm["phase_margin_at"] == p
    assert sm["gain_margin"] == pytest.approx(records[g]["gain_margin"], rel=REL)
    assert sm["phase_crossover_rad_s"] == pytest.approx(records[g]["phase_crossover_rad_s"], rel=REL)
    assert sm["phase_margin_deg"] == pytest.approx(records[p]["phase_margin_deg"], rel=REL)
    assert sm["gain_crossover_rad_s"] == pytest.approx(records[p]["gain_crossover_rad_s"], rel=REL)
    assert set(sm) == {"gain_margin", "gain_margin_at", "phase_crossover_rad_s", "phase_margin_deg",
                       "phase_margin_at", "gain_crossover_rad_s"}


def _rec(gm, wg, pm, wp):
    return {"gain_margin": gm, "phase_crossover_rad_s": wg, "gain_reduction_margin": None,
            "phase_margin_deg": pm, "gain_crossover_rad_s": wp}


@pytest.mark.parametrize("records, want", [
    # the smallest gain margin and the smallest phase margin at different breaks, neither listed first
    ({"axis x": _rec(5.0, 400.0, 30.0, 50.0), "along": _rec(2.0, 300.0, 60.0, 40.0),
      "across": _rec(3.0, 200.0, 20.0, 70.0)},
     {"gain_margin": 2.0, "gain_margin_at": "along", "phase_crossover_rad_s": 300.0,
      "phase_margin_deg": 20.0, "phase_margin_at": "across", "gain_crossover_rad_s": 70.0}),
    # a break without a gain crossover is skipped for the phase margin only
    ({"axis x": _rec(1.5, 410.0, None, None), "axis z": _rec(4.0, 350.0, 45.0, 33.0)},
     {"gain_margin": 1.5, "gain_margin_at": "axis x", "phase_crossover_rad_s": 410.0,
      "phase_margin_deg": 45.0, "phase_margin_at": "axis z", "gain_crossover_rad_s": 33.0}),
    # none has any: every output None
    ({"axis z": _rec(None, None, None, None)},
     {"gain_margin": None, "gain_margin_at": None, "phase_crossover_rad_s": None,
      "phase_margin_deg": None, "phase_margin_at": None, "gain_crossover_rad_s": None}),
])
def test_the_smallest_over_breaks_reports_each_margin_with_its_own_break_and_crossover(records, want):
    assert _smallest(records) == want
