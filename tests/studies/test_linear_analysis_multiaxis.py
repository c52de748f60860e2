"""Linear analysis with more than one axis: per-axis and vessel-frame margins, the Ḡ limit checked by
nonlinear runs displaced along and across the vessel, and the report built from the numbers."""

import functools
import json
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

import mrcontrol as mr
import mrcontrol.studies.analysis_report as an
from mrcontrol.cli import main
from mrcontrol.scenario import scenario_from_dict
from mrcontrol.studies.linear.common import dead_states
from mrcontrol.studies.linear.margins import _open_loop_linear
from mrcontrol.studies.linear_analysis import (
    AnalysisError,
    frequency_margins,
    gbar_critical,
    gbar_critical_nonlinear,
    hover_scenario,
    loop_margins,
    margin_directions,
    multiaxis_margins,
    run_from_operating_point,
    spectral_radius,
)

C60, S60 = np.cos(np.radians(60)), np.sin(np.radians(60))
SCENARIOS = {
    "1d": {},
    "45deg": {"simulation": {"axes": ["x", "z"]}, "trajectory": {"preset": "thesis-2d"},
              "vessel": {"direction": [1.0, 1.0]}},
    # up a 60° vessel in (x, z), norm limit, Gaussian noise, Kalman estimator
    "60deg": {"simulation": {"axes": ["x", "z"]},
              "trajectory": {"start": [0.0, 0.0], "segments": [{"to": [0.008 * C60, 0.008 * S60], "duration": 1.5}]},
              "vessel": {"direction": [C60, S60]}, "actuator": {"limit": "norm"},
              "sensor": {"noise": "gaussian"}, "filter": {"placement": "kalman"}},
}


@pytest.fixture(scope="module")
def cases():
    """Per scenario: the hover scenario, its margins and its linear critical Ḡ (computed once)."""
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")           # no warning may leak from the analysis
        for name, d in SCENARIOS.items():
            h = hover_scenario(scenario_from_dict(d))
            out[name] = {"hover": h, "margins": multiaxis_margins(h), "critical": gbar_critical(h)}
    return out


@pytest.mark.slow
def test_break_directions_are_the_axes_and_the_vessel_frame(cases):
    axes, frame = margin_directions(cases["60deg"]["hover"])
    assert list(axes) == ["x", "z"] and list(frame) == ["along", "across"]
    np.testing.assert_allclose(frame["along"], [C60, S60], atol=1e-12)       # up the vessel
    assert abs(frame["along"] @ frame["across"]) < 1e-12 and np.linalg.norm(frame["across"]) == pytest.approx(1)
    axes1, frame1 = margin_directions(cases["1d"]["hover"])
    assert list(axes1) == ["z"] and frame1 == {}


@pytest.mark.slow
@pytest.mark.parametrize("name, at", [("1d", "axis z"), ("45deg", "across"), ("60deg", "across")])
def test_smallest_gain_margin_times_gbar_is_the_critical_gbar(cases, name, at):
    c = cases[name]
    m = c["margins"]
    gbar = c["hover"].controller.Gbar
    assert m["smallest"]["gain_margin"] * gbar == pytest.approx(c["critical"], rel=0.01)
    assert m["smallest"]["gain_margin_at"] == at              # the cross-vessel mode sets the limit
    everything = list(m["axes"].values()) + list(m["vessel_frame"].values())
    assert m["smallest"]["gain_margin"] == min(v["gain_margin"] for v in everything)


def test_per_axis_break_is_not_the_gbar_limit_in_an_inclined_vessel(cases):
    # Breaking one axis with the other closed mixes the two modes: its margin lies between theirs.
    m = cases["45deg"]["margins"]
    along, across = m["vessel_frame"]["along"]["gain_margin"], m["vessel_frame"]["across"]["gain_margin"]
    for axis in ("x", "z"):
        assert across * 1.005 < m["axes"][axis]["gain_margin"] < along
    assert along == pytest.approx(cases["1d"]["margins"]["axes"]["z"]["gain_margin"], rel=1e-4)


def _rho_with_gain(lin, direction, k):
    """Spectral radius of the linear loop with the command along ``direction`` scaled by ``k``."""
    n = lin.ninputs
    P = np.outer(direction, direction)
    K = np.eye(n) + (k - 1.0) * P
    A, B, C = (np.asarray(x, dtype=float) for x in (lin.A, lin.B, lin.C))
    Acl = A + B @ K @ C[:n]
    keep = dead_states(Acl, C[:n])
    return np.max(np.abs(np.linalg.eigvals(Acl[np.ix_(keep, keep)])))


@pytest.mark.parametrize("name, group, key", [("45deg", "axes", "x"), ("45deg", "vessel_frame", "along"),
                                              ("60deg", "axes", "z"), ("60deg", "vessel_frame", "across")])
def test_gain_margin_is_where_the_loop_with_that_command_scaled_goes_unstable(cases, name, group, key):
    h = cases[name]["hover"]
    lin = _open_loop_linear(h)
    assert np.allclose(lin.D, 0.0)                            # u_in reaches u_sat only through states
    d = (dict(zip(h.axes, np.eye(h.n_axes))) if group == "axes" else margin_directions(h)[1])[key]
    gm = cases[name]["margins"][group][key]["gain_margin"]
    k_star = brentq(lambda k: _rho_with_gain(lin, d, k) - 1.0, 0.99 * gm, 1.01 * gm, xtol=1e-9)
    # 1e-5: the margin of a break with the other axes left open differs by 6e-5 (45°, x) to 1.5e-4 (60°, z)
    assert gm == pytest.approx(k_star, rel=1e-5)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_phase_margins_are_finite_at_a_positive_crossover(cases, name):
    m, h = cases[name]["margins"], cases[name]["hover"]
    records = list(m["axes"].values()) + list(m["vessel_frame"].values()) + [m["smallest"]]
    nyquist = np.pi / h.simulation.sample_time
    for v in records:
        assert 0.0 < v["phase_margin_deg"] <= 180.0
        assert 0.0 < v["gain_crossover_rad_s"] < nyquist and 0.0 < v["phase_crossover_rad_s"] <= nyquist
    # the 60° Kalman loop used to report "PM 360° at 0 rad/s"
    assert m["smallest"]["phase_margin_deg"] == pytest.approx({"1d": 81.72, "45deg": 75.40, "60deg": 63.98}[name],
                                                              abs=0.05)


def test_frequency_margins_without_a_gain_crossover():
    import control
    small = control.ss([[0.5]], [[1.0]], [[0.1]], [[0.0]], 0.002)    # |L| <= 0.2: never crosses 1
    m = frequency_margins(small)
    assert m["phase_margin_deg"] is None and m["gain_crossover_rad_s"] is None
    # L(-1) = 0.1 / (-1.5): the Nyquist frequency is the phase crossover, GM = 15
    assert m["gain_margin"] == pytest.approx(15.0) and m["phase_crossover_rad_s"] == pytest.approx(np.pi / 0.002)
    rec = loop_margins(hover_scenario(mr.Scenario()), direction=[1.0])
    assert rec["gain_margin"] == pytest.approx(3.570, rel=1e-3)


@pytest.mark.parametrize("name", ["45deg", "60deg"])
def test_nonlinear_limit_perturbs_along_and_across_the_vessel(cases, name):
    c = cases[name]
    h, g_lin = c["hover"], c["critical"]
    grid = np.linspace(0.97, 1.04, 15) * g_lin                   # 0.5 % steps, one batch per call
    g_nl, growth = gbar_critical_nonlinear(h, grid)
    assert abs(g_nl / g_lin - 1) < 0.01
    assert growth[0] < 1.0 < growth[-1]
    along, across = margin_directions(h)[1].values()
    # displaced along the vessel only (what equal displacements on both axes do at 45°), the bead never
    # excites the cross-vessel mode and the limit comes out too high
    g_along = gbar_critical_nonlinear(h, grid, directions=[along])[0]
    assert g_along > 1.015 * g_lin
    assert abs(gbar_critical_nonlinear(h, grid, directions=[across])[0] / g_lin - 1) < 0.01


def test_offsets_must_match_the_axes(cases):
    h = cases["45deg"]["hover"]
    with pytest.raises(AnalysisError, match=r"offset of shape \(3,\): must be a float, \(2,\) or \(2, 1\)"):
        run_from_operating_point([h], ("p",), offset=np.zeros(3))
    with pytest.raises(AnalysisError, match="must be a finite non-zero vector of 2 value"):
        loop_margins(h, direction=[0.0, 0.0])


@pytest.fixture(scope="module")
def report_45(tmp_path_factory):
    """A cut-down ``analyze`` of the 45° vessel (one flow speed, one placement), written to disk."""
    out = tmp_path_factory.mktemp("an45")
    sc = scenario_from_dict(SCENARIOS["45deg"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = an.analyze(sc, out=out, progress=False, seeds=2, flow_speeds=(0.045,), placements=("none",))
    return r, out


@pytest.mark.slow
def test_report_has_per_axis_margins_and_a_pole_table(report_45):
    r, out = report_45
    data = json.loads((out / "analysis.json").read_text())
    m = data["margins"]
    assert set(m["axes"]) == {"x", "z"} and set(m["vessel_frame"]) == {"along", "across"}
    assert data["gain_margin"] == m["smallest"]["gain_margin"] == pytest.approx(3.496, rel=1e-3)
    assert data["phase_margin"] == m["smallest"]["phase_margin_deg"]
    assert data["margin_check"]["gbar_times_gain_margin"] == pytest.approx(data["gbar_critical"]["delayed"], rel=0.01)
    md = (out / "analysis.md").read_text()
    assert m["definition"] in md
    margins_md = md.split("## Loop margins")[1].split("## Noise paths")[0]
    for bad in ("inf", "nan", "None", "360"):
        assert bad not in margins_md, bad
    poles = md.split("## The sampled closed loop")[1].split("Linearisation and the TSM")[0]
    rows = [ln for ln in poles.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(rows) == len(data["closed_loop_eigenvalues"]) == 12
    assert rows[0].split("|")[3].strip() == f"{data['closed_loop_spectral_radius']:.4g}"


@pytest.mark.slow
def test_report_prose_follows_the_numbers(report_45):
    r, _ = report_45
    h = hover_scenario(scenario_from_dict(SCENARIOS["45deg"]))
    rho3 = spectral_radius(an._with(h, Gbar=0.003))
    assert rho3 == pytest.approx(0.98287, abs=1e-4)
    md = an.analysis_markdown(r)
    assert f"Ḡ = 0.003 is stable (ρ = {rho3:.4g})" in md and "as the thesis found" in md
    # the same text from numbers where 0.003 is unstable says so
    flipped = {**r, "thesis_gbar_checks": [{"gbar": 0.003, "spectral_radius": 1.06},
                                           {"gbar": 0.004, "spectral_radius": 1.13}]}
    md2 = an.analysis_markdown(flipped)
    assert "Ḡ = 0.003 is unstable (ρ = 1.06)" in md2 and "0.003 is stable" not in md2
    assert "not the thesis's 1-D verdict" in md2


@pytest.mark.slow
def test_no_gain_crossover_is_said_in_words(report_45, tmp_path, monkeypatch, capsys):
    r, _ = report_45
    small = {**r["margins"]["smallest"], "phase_margin_deg": None, "gain_crossover_rad_s": None,
             "phase_margin_at": None}
    none = {**r, "margins": {**r["margins"], "smallest": small}, "phase_margin": None}
    assert "there is no gain crossover and no phase margin" in an.analysis_markdown(none)
    # wraps: the stand-in keeps analyze's signature, which the command line reads its defaults from
    monkeypatch.setattr(an, "analyze", functools.wraps(an.analyze)(lambda *a, **k: none))
    assert main(["analyze", "--quiet", "--out", str(tmp_path)]) == 0
    line = capsys.readouterr().out
    assert "PM none (no gain crossover)" in line and "GM 3.496 (broken across the vessel, 417.2 rad/s)" in line
    assert "spectral radius 0.9861 (stable)" in line and "nan" not in line and "inf" not in line


def test_analyze_rejects_an_unknown_placement():
    with pytest.raises(mr.ParameterError, match="placements must be of"):
        an.analyze(mr.Scenario(), progress=False, placements=("sideways",))
