"""The pictures of ``mrcontrol analyze``: what a reader needs is on them (the desired double pole in a
zoom, |L| in dB, a phase in (-360°, 0°] on 90° ticks, the Nyquist frequency named, units on every axis),
and nothing is clipped, overlapping or under a legend (``figcheck``)."""

import matplotlib
import numpy as np
import pytest
from figcheck import assert_readable

import mrcontrol as mr
import mrcontrol.studies.analysis_figures as figures
import mrcontrol.studies.analysis_report as an
import mrcontrol.studies.analysis_text as text

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def report():
    """A cheap ``analyze`` of the inclined 2-D scenario: one flow speed, two placements, one seed."""
    sc = mr.load_scenario("examples/scenarios/inclined-2d.toml")
    return an.analyze(sc, progress=False, seeds=1, flow_speeds=(0.045,), placements=["none", "observer"])


@pytest.fixture
def draw():
    import matplotlib.pyplot as plt
    figs = []

    def make(fn, result):
        figs.append(fn(result))
        return figs[-1]
    yield make
    for fig in figs:
        plt.close(fig)


def _legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


def test_pole_map_zooms_on_the_desired_double_pole(report, draw):
    fig = draw(figures._plot_desired, report)
    assert_readable(fig)
    _, full, zoom = fig.axes
    assert full.get_xscale() == "symlog" and full.get_xlim()[0] <= -8000       # the -8.8e3 1/s poles are in
    lo, hi = zoom.get_xlim()
    assert -100 < lo < -10 < 0 < hi                                           # -10 shown, -200 and below not
    notes = [t.get_text() for t in zoom.texts]
    assert any(n.startswith("desired double pole\ns = -10 (×2)") for n in notes), notes
    assert any("of the 12 poles are faster, outside this view" in n for n in notes), notes
    for ax in (full, zoom):
        assert "1/s" in ax.get_xlabel() and "rad/s" in ax.get_ylabel()


def test_bode_is_in_db_with_a_wrapped_phase_on_90_degree_ticks(report, draw):
    fig = draw(figures._plot_bode, report)
    assert_readable(fig)
    mag, ph = fig.axes
    assert mag.get_ylabel() == "|L| (dB)" and ph.get_ylabel() == "arg L (deg)"
    assert ph.get_xlabel() == "ω (rad/s)"
    # the magnitude is 20 log10 |L|: 0 dB at the gain crossover of the smallest phase margin
    small = report["margins"]["smallest"]
    line = next(li for li in mag.get_lines() if li.get_label() == "broken across the vessel")
    w, db = line.get_xdata(), line.get_ydata()
    assert np.interp(small["gain_crossover_rad_s"], w, db) == pytest.approx(0.0, abs=0.01)
    for line in ph.get_lines()[:len(report["_systems"]["loops"])]:
        y = np.asarray(line.get_ydata(), dtype=float)
        y = y[np.isfinite(y)]
        assert np.all((y > -360.0) & (y <= 0.0)) and y.min() < -300    # wrapped, not running to -405°
    ticks = [t for t in ph.get_yticks() if -360 <= t <= 0]
    assert ticks == [-360.0, -270.0, -180.0, -90.0, 0.0]
    labels = _legend_texts(mag)
    assert "Nyquist frequency π/L = 1571 rad/s" in labels
    breaks = {"broken at axis x", "broken at axis z", "broken along the vessel", "broken across the vessel"}
    assert breaks <= set(labels)
    assert not any(lab.startswith("axes ") for lab in labels)
    assert any(lab.startswith("phase crossover 417.2 rad/s: GM 3.496, broken across the vessel") for lab in labels)


def test_stability_has_units_and_the_nyquist_frequency_named(report, draw):
    fig = draw(figures._plot_stability, report)
    assert_readable(fig)
    limit, loop = fig.axes
    assert limit.get_ylabel() == "critical Ḡ ((mT/m)/(m/s²))" and limit.get_xlabel() == "flow speed (mm/s)"
    assert loop.get_ylabel() == "magnitude (dB)"
    assert "Nyquist frequency π/L = 1571 rad/s" in _legend_texts(loop)
    assert loop.get_title().startswith("loop broken across the vessel: GM 3.496")
    # the plotted limit is the report's, in (mT/m)/(m/s²)
    y = limit.get_lines()[0].get_ydata()
    assert y[0] == pytest.approx(report["gbar_critical_by_flow"][0]["delayed"] * 1e3)


def test_noise_paths_in_db_per_placement(report, draw):
    fig = draw(figures._plot_noise, report)
    assert_readable(fig)
    to_u, to_e = fig.axes
    assert to_u.get_title() == "sensor noise → command u*, axis x"
    assert "dB" in to_u.get_ylabel() and "(T/m)/m" in to_u.get_ylabel() and "dB" in to_e.get_ylabel()
    assert _legend_texts(to_e)[:2] == ["none", "observer"]


def test_wrapped_phase_breaks_the_line_at_each_wrap():
    theta = np.radians(np.linspace(-170.0, -410.0, 25))          # 10° steps, falling past -360°
    ph, jumps = figures._wrapped_phase(np.exp(1j * theta))
    finite = ph[np.isfinite(ph)]
    assert len(jumps) == 1 and np.isnan(ph[jumps[0] + 1])
    np.testing.assert_allclose(finite[:20], np.linspace(-170.0, -360.0, 20)[:-1].tolist() + [0.0], atol=1e-9)
    assert np.all((finite > -360.0) & (finite <= 0.0))


@pytest.mark.parametrize("paths, predicted, expected", [
    ({"a": 1.0, "b": 2.0}, ["a", "b"], "With the TSM off the linear prediction ranks the placements as"),
    ({"a": 1.0, "b": 2.0}, ["b", "a"], "Even with the TSM off the linear prediction ranks the placements differently"),
    ({"a": float("inf"), "b": 2.0}, ["b", "a"], "The linear model predicts no finite std for a (a mode of its noise "
                                                "path does not decay), so it cannot rank that placement; the others "
                                                "it ranks as the TSM-off runs"),
])
def test_the_ranking_sentence_follows_the_numbers(paths, predicted, expected):
    r = {"noise_paths": {p: {"predicted_std_u": v} for p, v in paths.items()},
         "noise_ranking_predicted": predicted, "noise_ranking_monte_carlo_tdc": ["a", "b"]}
    assert text._ranking_verdict(r).startswith(expected)


def test_the_2d_report_ranks_with_finite_predictions(report):
    text = an.analysis_markdown(report)
    paths = report["noise_paths"]
    assert all(np.isfinite(d["predicted_std_u"]) and np.isfinite(d["predicted_std_e"]) for d in paths.values())
    assert "inf" not in text.split("## Noise paths")[1]
    assert "(axis x)" in text and "on every axis" in text
