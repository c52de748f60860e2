"""The README's linear-analysis numbers, read out of README.md and recomputed by the package.

Every number is taken from the README text with a regular expression and compared with the package's
value rounded to the digits the README prints, so a change in the code or in the README fails here. A
pattern that no longer matches fails with the pattern named. The expensive claims (``tune``, the
three-axis ``analyze``, the command times) are checked by ``benchmarks/readme_numbers.py``.
"""

import importlib.util
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mrcontrol as mr
import mrcontrol.studies.analysis_report as an
import mrcontrol.studies.linear_analysis as la
from mrcontrol._format import as_printed as at_precision
from mrcontrol._format import parse_number as to_float
from mrcontrol._format import significant_digits as significant
from mrcontrol.scenario import scenario_from_dict
from mrcontrol.studies.linear import limit

HERE = Path(__file__).resolve().parent
README = (HERE.parent.parent / "README.md").read_text(encoding="utf-8")
NUM = r"([−+-]?\d+(?:\.\d+)?(?:e[−+-]?\d+)?)"


def _multiaxis_scenarios():
    """The scenarios of ``test_linear_analysis_multiaxis.py`` (imported by path, not copied)."""
    spec = importlib.util.spec_from_file_location("_multiaxis_cases", HERE / "test_linear_analysis_multiaxis.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SCENARIOS


SCENARIOS = _multiaxis_scenarios()


def section(title):
    """The README's ``## title`` section, up to the next ``## `` heading."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", README, re.S | re.M)
    assert m, f"README.md has no section '## {title}'"
    return m.group(1)


LINEAR = section("Linear analysis")


def quote(pattern, text=LINEAR):
    """The groups of the first match of ``pattern`` (whitespace-tolerant) in ``text``; fails if none."""
    m = re.search(pattern.replace(" ", r"\s+"), text)
    assert m, f"README.md no longer matches {pattern!r}: update the pattern or the README"
    return m.groups()



def assert_printed(value, text, what):
    """The README's ``text`` is ``value`` at the precision it is printed with."""
    assert at_precision(value, text) == pytest.approx(to_float(text), rel=1e-12, abs=1e-300), (
        f"{what}: README.md says {text}, the package gives {value:.6g} "
        f"({at_precision(value, text):#.{significant(text)}g} at the printed precision)")


def test_printed_precision_helper():
    assert [significant(t) for t in ("0.00357", "1.040", "370", "43.667", "0.0035", "1.768e-4", "−10")] == \
        [3, 4, 2, 5, 2, 4, 1]
    assert at_precision(374.0, "370") == 370.0 and at_precision(0.0035749, "0.00358") == 0.00357


# --- the 1-D report: everything ``mrcontrol analyze`` computes for the thesis's scenario ---------------

FLOW = r"rises from " + NUM + r" in still blood to " + NUM + r" at " + NUM + r" m/s"


@pytest.fixture(scope="module")
def report():
    """``analyze`` of the thesis's scenario as ``mrcontrol analyze`` runs it, at the README's flow speeds
    (still blood and the top speed; the mean is always added; the benchmark prints the full table)."""
    _, _, top = quote(FLOW)
    return an.analyze(mr.Scenario(), progress=False, flow_speeds=(0.0, to_float(top)))


def _rho(r, gbar):
    return next(c["spectral_radius"] for c in r["thesis_gbar_checks"] if c["gbar"] == gbar)


def _nonlinear_pct(r):
    return (r["gbar_critical_nonlinear"]["delayed"] / r["gbar_critical"]["delayed"] - 1) * 100


# (what, pattern with one number group, the package's value from the report)
REPORT_CLAIMS = [
    ("natural frequency", r"ω_n = " + NUM + r" rad/s", lambda r: r["natural_frequency"]),
    ("damping ratio", r"ζ = " + NUM + r", 2 %", lambda r: r["damping_ratio"]),
    ("2 % settling time", r"2 % settling " + NUM + r" s", lambda r: r["settling_time_2pct"]),
    ("trim (mT/m)", r"trim " + NUM + r" mT/m", lambda r: r["operating_point"]["trim_command_found"][0] * 1e3),
    ("spectral radius", r"spectral radius " + NUM + r"\.", lambda r: r["closed_loop_spectral_radius"]),
    ("critical Ḡ, delayed", r"critical Ḡ = " + NUM + r" with the delayed", lambda r: r["gbar_critical"]["delayed"]),
    ("critical Ḡ, nonlinear", r"nonlinear simulation: " + NUM + r",",
     lambda r: r["gbar_critical_nonlinear"]["delayed"]),
    ("nonlinear vs linear (%)", r"nonlinear simulation: [\d.]+, " + NUM + r" %", _nonlinear_pct),
    ("critical Ḡ, central", NUM + r" with the central one", lambda r: r["gbar_critical"]["central"]),
    ("m/(V M)", r"true gain m/\(V M\) = " + NUM, lambda r: r["true_tdc_gain"]),
    ("2 m/(V M)", r"classical 2 m/\(V M\) = " + NUM, lambda r: r["classical_tdc_limit"]),
    ("ρ at Ḡ = 0.003", r"0\.003 is stable \(ρ = " + NUM + r"\)", lambda r: _rho(r, 0.003)),
    ("ρ at Ḡ = 0.004", r"0\.004 is not \(ρ = " + NUM + r"\)", lambda r: _rho(r, 0.004)),
    ("limit / (m/(V M))", r"limit falls to " + NUM + r" m/\(V M\)",
     lambda r: r["gbar_critical"]["delayed"] / r["true_tdc_gain"]),
    ("gain margin", r"gain margin " + NUM + r" \(×", lambda r: r["gain_margin"]),
    ("gain margin × Ḡ", r"gain margin [\d.]+ \(× " + NUM + r" = the critical",
     lambda r: r["margin_check"]["gbar"]),
    ("phase margin (°)", r"phase\s+margin " + NUM + r"°", lambda r: r["phase_margin"]),
]


def _ascii(name):
    return name.replace("Ḡ", "Gbar").replace("ρ", "rho").replace("°", "deg")


@pytest.mark.parametrize("what, pattern, measure", REPORT_CLAIMS, ids=[_ascii(c[0]) for c in REPORT_CLAIMS])
def test_linear_analysis_number(report, what, pattern, measure):
    (text,) = quote(pattern)
    assert_printed(measure(report), text, what)


def test_gbar_limit_rises_with_the_flow_speed(report):
    low, high, speed = quote(FLOW)
    rows = report["gbar_critical_by_flow"]
    assert (rows[0]["flow_speed"], rows[-1]["flow_speed"]) == (0.0, to_float(speed)), "not the README's speeds"
    assert np.all(np.diff([row["delayed"] for row in rows]) > 0), "the limit does not rise with the flow"
    assert_printed(rows[0]["delayed"], low, "critical Ḡ in still blood")
    assert_printed(rows[-1]["delayed"], high, f"critical Ḡ at {speed} m/s")


def test_desired_dynamics_polynomial_and_manifold():
    kd, kp, pole = quote(r"desired dynamics s² \+ " + NUM + r" s \+ " + NUM + r": a double pole at " + NUM)
    c = mr.Scenario().controller
    assert (to_float(kd), to_float(kp)) == (c.Kd, c.Kp), "README's polynomial is not the thesis's K_d, K_p"
    d = la.desired_dynamics(c.Kd, c.Kp)
    for p in d["poles"]:
        assert_printed(p.real, pole, "desired pole")
        assert abs(p.imag) < 1e-9
    mkd, mkp = quote(r"manifold e → x is \(s² \+ " + NUM + r" s \+ " + NUM + r"\)/s")
    sm = la.sliding_manifold(c.Kd, c.Kp)
    np.testing.assert_allclose(sm.num[0][0], [1.0, to_float(mkd), to_float(mkp)])
    np.testing.assert_allclose(sm.den[0][0], [1.0, 0.0])


def test_trim_equals_the_hand_force_balance(report):
    (tol,) = quote(r"V M u = W_a \+ F_d to " + NUM)
    op = report["operating_point"]
    # read as T/m: the difference is 6e-13 T/m (1.4e-11 relative)
    assert abs(op["trim_command_found"][0] - op["trim_command_hand"][0]) <= to_float(tol)


def test_gain_margin_times_gbar_is_the_critical_gbar(report):
    (gm,) = quote(r"gain margin " + NUM + r" \(×")
    (crit,) = quote(r"critical Ḡ = " + NUM + r" with the delayed")
    chk = report["margin_check"]
    assert_printed(chk["gbar_times_gain_margin"], crit, "Ḡ × gain margin")
    assert_printed(chk["gbar"] * to_float(gm), crit, "Ḡ × the printed gain margin")


def test_coarse_linearize_step_error(monkeypatch):
    """python-control's default step put ρ at Ḡ = 0.003 off by the amount the README quotes."""
    (err,) = quote(r"put ρ at Ḡ = 0\.003 off by " + NUM)
    h = an._with(la.hover_scenario(mr.Scenario()), Gbar=0.003)
    fine = la.spectral_radius(h)
    monkeypatch.setattr(limit, "LINEARIZE_EPS", 1e-6)            # the step the linearisation reads
    assert_printed(abs(la.spectral_radius(h) - fine), err, "error of the 1e-6 step")


# --- noise paths ------------------------------------------------------------------------------------

NOISE = r"matches a Monte-Carlo run of the loop with\s+the TSM off within " + NUM + r" %"


def test_noise_prediction_matches_monte_carlo_with_the_tsm_off(report):
    (pct,) = quote(NOISE)
    paths = report["noise_paths"]
    off = {p: d["monte_carlo_tdc_std_u"] / d["predicted_std_u"] - 1 for p, d in paths.items()}
    worst = max(off, key=lambda p: abs(off[p]))
    assert abs(off[worst]) * 100 <= to_float(pct), (
        f"README.md says within {pct} %; {worst} is off by {off[worst] * 100:+.3g} %")


def test_the_observer_is_the_quietest_and_the_furthest_off(report):
    std, off = quote(r"the observer is the quietest,\s+" + NUM + r" mT/m, and the furthest off, " + NUM + " %")
    d = report["noise_paths"]["observer"]
    assert report["noise_ranking_predicted"][0] == "observer"
    assert_printed(d["predicted_std_u"] * 1e3, std, "observer's predicted std of u, mT/m")
    assert_printed(100 * (d["monte_carlo_tdc_std_u"] / d["predicted_std_u"] - 1), off, "observer's offset, %")


def test_noise_prediction_ranks_the_placements_as_monte_carlo(report):
    quote(NOISE + r" and ranks the placements identically")
    assert report["noise_ranking_predicted"] == report["noise_ranking_monte_carlo_tdc"]
    assert len(report["noise_ranking_predicted"]) == len(an.NOISE_SETTINGS) >= 2


def test_noise_with_the_tsm_on_is_that_much_noisier(report):
    lo, hi = quote(r"with the TSM on the command is " + NUM + r"–" + NUM + r"× noisier than predicted")
    ratios = [d["monte_carlo_std_u"] / d["predicted_std_u"] for d in report["noise_paths"].values()]
    assert_printed(min(ratios), lo, "least TSM-on / predicted std")
    assert_printed(max(ratios), hi, "largest TSM-on / predicted std")


# --- margins with more than one axis ----------------------------------------------------------------

ROWS = {"1d": r"1-D", "45deg": r"45° vessel \(x, z\)", "60deg": r"60° vessel, norm limit, Gaussian noise, Kalman"}
ROW = (r"\| {label} \| {n} \((\w+)\) \| {n}° at {n} rad/s \| {n} / {n} / {n} \|")
COLUMNS = ("smallest GM", "break", "PM (°)", "gain crossover (rad/s)", "Ḡ × GM", "critical Ḡ, spectral radius",
           "critical Ḡ, nonlinear")


@pytest.fixture(scope="module")
def multiaxis(report):
    """Per scenario of the README's table: its hover scenario and the numbers of that row (1-D: the report's)."""
    h = la.hover_scenario(mr.Scenario())
    out = {"1d": {"hover": h, "margins": report["margins"], "critical": report["gbar_critical"]["delayed"],
                  "nonlinear": report["gbar_critical_nonlinear"]["delayed"], "gbar": h.controller.Gbar}}
    assert SCENARIOS["1d"] == {}, "the 1-D row is the thesis's scenario"
    for name, d in SCENARIOS.items():
        if name == "1d":
            continue
        h = la.hover_scenario(scenario_from_dict(d))
        m = la.multiaxis_margins(h)
        gbar, gm = h.controller.Gbar, m["smallest"]["gain_margin"]
        # bracketed around Ḡ × GM (fewer bisection steps); gbar_critical returns NaN or raises if outside
        crit = la.gbar_critical(h, lo=0.8 * gbar * gm, hi=1.25 * gbar * gm)
        nonlinear = la.gbar_critical_nonlinear(h, an._NONLINEAR_GRID * crit)[0]   # as analyze does
        out[name] = {"hover": h, "margins": m, "critical": crit, "nonlinear": nonlinear, "gbar": gbar}
    return out


def _row_values(c):
    s = c["margins"]["smallest"]
    at = s["gain_margin_at"].removeprefix("axis ")
    return (s["gain_margin"], at, s["phase_margin_deg"], s["gain_crossover_rad_s"], c["gbar"] * s["gain_margin"],
            c["critical"], c["nonlinear"])


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ROWS))
@pytest.mark.parametrize("column", range(len(COLUMNS)), ids=[_ascii(c) for c in COLUMNS])
def test_multiaxis_margins_table(multiaxis, name, column):
    texts = quote(ROW.format(label=ROWS[name], n=NUM), README)
    value, text = _row_values(multiaxis[name])[column], texts[column]
    if isinstance(value, str):
        assert value == text, f"{name}: README.md says the smallest margin is at {text}, the package: {value}"
    else:
        assert_printed(value, text, f"{name}, {COLUMNS[column]}")


@pytest.mark.slow
def test_multiaxis_nonlinear_limit_agrees_within_the_quoted_percentage(multiaxis):
    (pct,) = quote(r"it agrees with the\s+linear limit within " + NUM + r" %")
    for name, c in multiaxis.items():
        assert abs(c["nonlinear"] / c["critical"] - 1) * 100 <= to_float(pct), name


@pytest.mark.slow
def test_per_axis_break_lies_between_the_modes_at_45_degrees(multiaxis):
    axis, across, along = quote(r"lies between theirs \(" + NUM + r" at 45°, against " + NUM + r" across and "
                                + NUM + r" along\)")
    m = multiaxis["45deg"]["margins"]
    for gm in (v["gain_margin"] for v in m["axes"].values()):
        assert_printed(gm, axis, "45°, per-axis break")
    assert_printed(m["vessel_frame"]["across"]["gain_margin"], across, "45°, across")
    assert_printed(m["vessel_frame"]["along"]["gain_margin"], along, "45°, along")


@pytest.mark.slow
def test_the_60_degree_report_calls_the_thesis_gbar_unstable(multiaxis):
    (rho,) = quote(r"in the 60° vessel it says that Ḡ = 0\.003 is unstable \(ρ = " + NUM + r"\)")
    h = multiaxis["60deg"]["hover"]
    value = la.spectral_radius(replace(h, controller=replace(h.controller, Gbar=0.003)))
    assert value > 1.0
    assert_printed(value, rho, "60°, ρ at Ḡ = 0.003")
