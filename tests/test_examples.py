"""Every script in examples/ runs headless and writes its PNG, and what it prints is what it claims.

Each script runs once (a module fixture); its stdout is parsed and each printed number is checked: against
the README's number for the same quantity (at the README's precision), against the thesis figure the script
rebuilds, or against the batched runner on the same scenario.
"""

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol.presets import THESIS_GBARS
from mrcontrol.studies.reproduce import figure_scenario

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES_DIR = ROOT / "examples"
EXAMPLES = sorted(EXAMPLES_DIR.glob("*.py"))
README = " ".join((ROOT / "README.md").read_text(encoding="utf-8").split())     # line breaks collapsed
NUM = r"[−-]?\d+(?:\.\d+)?"


def _readme(pattern):
    """The groups of the first match of ``pattern`` in the README (fails naming the pattern)."""
    m = re.search(pattern, README)
    assert m, f"README.md: no match for {pattern!r}"
    return m.groups()


def _printed(pattern, out):
    """The groups of the first match of ``pattern`` in a script's stdout."""
    m = re.search(pattern, out)
    assert m, f"stdout has no match for {pattern!r}:\n{out}"
    return m.groups()


def _decimals(token):
    return len(token.split(".")[1]) if "." in token else 0


def _agree(pairs):
    """Each (name, printed token, README token): the printed value shown at the README's precision."""
    bad = []
    for name, printed, readme in pairs:
        readme = readme.replace("−", "-")
        shown = f"{float(printed):.{_decimals(readme)}f}"
        if _decimals(printed) < _decimals(readme) or shown != readme:
            bad.append(f"{name}: printed {printed}, README {readme}")
    assert not bad, "examples and README disagree:\n" + "\n".join(bad)


def _module(name):
    """Import ``examples/<name>.py`` (its ``main`` does not run)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES_DIR / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def run_example(tmp_path_factory):
    """``run(name) -> (CompletedProcess, png path)``: each script run once, headless, in its own folder."""
    done = {}

    def run(name):
        if name not in done:
            folder = tmp_path_factory.mktemp(name)
            png = folder / f"{name}.png"
            env = {**os.environ, "MPLBACKEND": "Agg"}
            done[name] = (subprocess.run([sys.executable, str(EXAMPLES_DIR / f"{name}.py"), "--out", str(png)],
                                         cwd=folder, env=env, capture_output=True, text=True, timeout=600), png)
        return done[name]
    return run


def _stdout(run_example, name):
    proc, _ = run_example(name)
    assert proc.returncode == 0, f"{name}.py failed:\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc.stdout


def test_examples_found():
    # Guard against a vacuous pass if the directory moves or the glob breaks.
    assert len(EXAMPLES) >= 3, f"expected at least 3 examples in {EXAMPLES_DIR}, found {EXAMPLES}"


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, run_example):
    proc, png = run_example(script.stem)
    assert proc.returncode == 0, f"{script.name} failed:\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert png.is_file(), f"{script.name} did not write {png}"
    assert png.stat().st_size > 0, f"{script.name} wrote an empty {png}"
    assert re.search(r"\bFig\. 3-\d+", script.read_text(encoding="utf-8")), f"{script.name} cites no figure"


# --- analysis_gbar_limit.py: Fig. 3-4c predicted -----------------------------------------------------

def test_analysis_desired_dynamics(run_example):
    out = _stdout(run_example, "analysis_gbar_limit")
    poles, zeta, wn, settling = _printed(r"desired poles \[(.*?)\], zeta (\S+), wn (\S+) rad/s, "
                                         r"2 % settling (\S+) s", out)
    assert [complex(p) for p in poles.split()] == [-10.0, -10.0]        # README: a double pole at −10
    r_pole, r_wn, r_zeta, r_settling = _readme(rf"a double pole at ({NUM}), ω_n = ({NUM}) rad/s, ζ = ({NUM}), "
                                               rf"2 % settling ({NUM}) s")
    assert float(r_pole.replace("−", "-")) == -10.0
    _agree([("omega_n", wn, r_wn), ("zeta", zeta, r_zeta), ("settling", settling, r_settling)])


def test_analysis_trim_and_limits(run_example):
    out = _stdout(run_example, "analysis_gbar_limit")
    trim = _printed(r"trim command \(hand force balance\) (\S+) mT/m", out)[0]
    delayed = _printed(r"delayed: critical Gbar \(spectral radius 1\) = (\S+)", out)[0]
    central = _printed(r"central: critical Gbar \(spectral radius 1\) = (\S+)", out)[0]
    nonlin, pct = _printed(r"nonlinear simulation limit \(delayed\) = (\S+) \(\+(\S+) % from linear\)", out)
    r = _readme(rf"critical Ḡ = ({NUM}) with the delayed estimate \(nonlinear simulation: ({NUM}), \+({NUM}) %\), "
                rf"({NUM}) with the central one")
    _agree([("trim (mT/m)", trim, _readme(rf"trim ({NUM}) mT/m")[0]), ("critical, delayed", delayed, r[0]),
            ("critical, nonlinear", nonlin, r[1]), ("nonlinear vs linear (%)", pct, r[2]),
            ("critical, central", central, r[3])])


def test_analysis_predicts_fig_3_4(run_example):
    out = _stdout(run_example, "analysis_gbar_limit")
    rho = dict(_printed_all(r"Gbar = (\S+): spectral radius (\S+)", out))
    assert [float(g) for g in rho] == list(THESIS_GBARS)                # Fig. 3-4b's 0.003, Fig. 3-4c's 0.004
    stable, unstable = rho.values()
    assert float(stable) < 1.0 < float(unstable)
    delayed = float(_printed(r"delayed: critical Gbar \(spectral radius 1\) = (\S+)", out)[0])
    assert THESIS_GBARS[0] < delayed < THESIS_GBARS[1]
    r = _readme(rf"Ḡ = 0\.003 is stable \(ρ = ({NUM})\) and 0\.004 is not \(ρ = ({NUM})\)")
    _agree([("rho at 0.003", stable, r[0]), ("rho at 0.004", unstable, r[1])])


def _printed_all(pattern, out):
    found = re.findall(pattern, out)
    assert found, f"stdout has no match for {pattern!r}:\n{out}"
    return found


def test_analysis_margins(run_example):
    out = _stdout(run_example, "analysis_gbar_limit")
    gm, pm = _printed(r"Gbar = 0\.001: gain margin (\S+), phase margin (\S+) deg", out)
    r_gm, r_pm = _readme(rf"loop margins at the actuator input \(Ḡ = 0\.001\): gain margin ({NUM}) \(× 0\.001 = the "
                         rf"critical Ḡ\), phase margin ({NUM})°")
    _agree([("gain margin", gm, r_gm), ("phase margin", pm, r_pm)])
    delayed = _printed(r"delayed: critical Gbar \(spectral radius 1\) = (\S+)", out)[0]
    # GM printed to 3 decimals, times 0.001: 6 decimals, as many as the printed critical Ḡ
    _agree([("gain margin x 0.001 = critical Gbar", f"{float(gm) * 0.001:.{_decimals(gm) + 3}f}", delayed)])


# --- fig_3_10_antiwindup.py: Fig. 3-10a/b/c ----------------------------------------------------------

@pytest.mark.parametrize("tag", ["a", "b", "c"])
def test_fig_3_10_excursions(run_example, tag):
    out = _stdout(run_example, "fig_3_10_antiwindup")
    printed = re.search(rf"^3-10{tag} .*? ({NUM}) +{NUM}%$", out, re.M)
    assert printed, f"no 3-10{tag} line:\n{out}"
    printed = printed.group(1)
    readme = _readme(rf"\| 3-10{tag} \| [^|]* \| excursion ({NUM}) \|")[0]
    _agree([(f"3-10{tag} excursion", printed, readme)])


@pytest.mark.parametrize("tag", ["a", "b", "c"])
def test_fig_3_10_runs_the_figures_scenarios(tag):
    module = _module("fig_3_10_antiwindup")
    changes = {c[0]: c[2] for c in module.CASES}[tag]
    assert mc.Scenario().updated({**module.BASE, **changes}) == figure_scenario(f"3-10{tag}")


# --- fig_3_5b_tdc_tsm.py: Fig. 3-5b ------------------------------------------------------------------

def _metrics(out):
    """The ``  key value`` lines of a script's stdout, as a dict of strings."""
    return dict(re.findall(r"^  (\w+) +(\S+)$", out, re.M))


def test_fig_3_5b_metrics(run_example):
    out = _stdout(run_example, "fig_3_5b_tdc_tsm")
    m = _metrics(out)
    assert set(mc.METRIC_KEYS) <= set(m)
    peak, lo, hi = _readme(rf"\| 3-5b \| [^|]* \| peak ({NUM}), hold ({NUM}) … ({NUM}) \|")
    max_u = _readme(rf"= 3-5b \(({NUM}), ({NUM})\)")[1]
    _agree([("peak", m["transient_peak_mm"], peak), ("hold min", m["hold_min_mm"], lo),
            ("hold max", m["hold_max_mm"], hi), ("max |u| (mT/m)", str(float(m["max_abs_u"]) * 1e3), max_u)])
    # one axis along the vessel: the clearance is R - r - max|e| (README, "wall_contact")
    assert float(m["min_wall_clearance_mm"]) == pytest.approx(0.7 - float(m["peak_abs_error_mm"]), abs=1e-12)
    assert (m["wall_contact"], m["diverged"]) == ("False", "False")


def test_fig_3_5b_loop_and_gains(run_example):
    out = _stdout(run_example, "fig_3_5b_tdc_tsm")
    n_out, dt = _printed(r"loop: \d+ inputs, \d+ states, (\d+) outputs, dt = (\S+) s", out)
    labels = ast.literal_eval(_readme(r"print\(loop\.output_labels\) +# (\['.*?'\])")[0])
    assert int(n_out) == len(labels) == 7
    assert float(dt) == float(_readme(r"a control\.InterconnectedSystem, dt = (\S+)")[0])
    gbar, ktsm = _printed(r"Fig\. 3-5b +\(Gbar = (\S+), Ktsm = (\S+), gamma = \S+\)", out)
    r_gbar, r_ktsm = _readme(r"\| 3-5b \| Ḡ = (\S+), K_tsm = (\S+) \|")
    assert (float(gbar), float(ktsm)) == (float(r_gbar), float(r_ktsm))
    assert mc.Scenario() == figure_scenario("3-5b")                     # "the thesis default is the Fig. 3-5b run"


# --- custom_diagram.py: Fig. 3-1 by hand, Fig. 3-12b scenario ------------------------------------------

def test_custom_diagram_equals_simulate(run_example):
    out = _stdout(run_example, "custom_diagram")
    diff = _printed(r"max \|p_custom - p_simulate\| = (\S+) m", out)[0]
    assert "equal to `simulate` to the last bit" in README
    assert float(diff) == 0.0


def test_custom_diagram_metrics_are_fig_3_12b_seed_0(run_example):
    out = _stdout(run_example, "custom_diagram")
    peak, lo, hi = _printed(rf"Fig\. 3-12b metrics: transient peak ({NUM}) mm, "
                            rf"hold band ({NUM}) \.\.\. ({NUM}) mm", out)
    ref = mc.simulate_batch([figure_scenario("3-12b", seed=0)]).metrics       # the batched runner
    for token, key in ((peak, "transient_peak_mm"), (lo, "hold_min_mm"), (hi, "hold_max_mm")):
        assert token == f"{ref[key][0]:.{_decimals(token)}f}", key


# --- three_axis_loop.py: Fig. 3-19 in three axes -------------------------------------------------------

def test_three_axis_loop_metrics(run_example):
    out = _stdout(run_example, "three_axis_loop")
    m = _metrics(out)
    assert set(mc.METRIC_KEYS) <= set(m)
    sc = _module("three_axis_loop").scenario()
    ref = {k: np.asarray(v)[0] for k, v in mc.simulate_batch([sc]).metrics.items()}   # the batched runner
    for key in mc.METRIC_KEYS:
        shown = str(bool(ref[key])) if ref[key].dtype == bool else f"{float(ref[key]):.4g}"
        assert m[key] == shown, key
    assert float(m["min_wall_clearance_mm"]) > 0.0 and m["wall_contact"] == "False" and m["diverged"] == "False"
    assert float(m["max_abs_u"]) <= sc.actuator.u_max and float(m["saturated_fraction"]) > 0.0


def test_three_axis_loop_scenario():
    sc = _module("three_axis_loop").scenario()
    assert sc.axes == ("x", "y", "z") and sc.actuator.limit == "per-axis" and sc.actuator.u_max == 0.07
    point, unit = sc.geometry
    assert np.allclose(unit, np.array([1.0, 1.0, 2.0]) / np.sqrt(6.0))   # the vessel along (1, 1, 2)
    assert tuple(sc.controller.Ktsm) == (120.0, 120.0, 150.0)           # a larger K_tsm on z


NOTEBOOK = EXAMPLES_DIR / "quickstart.ipynb"


def test_quickstart_notebook_is_committed_without_outputs():
    import nbformat
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert len(code) >= 6
    assert all(c.outputs == [] and c.execution_count is None for c in code)


@pytest.mark.slow
def test_quickstart_notebook_runs_and_shows_the_thesis_numbers():
    import nbclient
    import nbformat
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3").execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream" and o.name == "stdout")
    assert "ctrl.u[0]    -> ctrl.u_cmd[0]" in text                       # the diagram's connections
    assert re.search(r"transient_peak_mm\s+0\.2875", text)               # Fig. 3-5b
    assert "<SweepTable 27 rows; grid controller.Gbar, controller.Ktsm" in text
    assert "critical Gbar 0.00357" in text                               # Fig. 3-4's limit
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 4                  # the diagram, resp.plot(), the thesis figure, the heat map


def test_coil_lag_numbers_are_the_readmes(run_example):
    out = _stdout(run_example, "coil_lag")
    free, = _printed(r"transient peak \|e\| without the lag: (" + NUM + ") mm", out)
    lag, = _printed(r"with the coil lag \(tau = 5 ms\): (" + NUM + ") mm", out)
    lo, hi = _printed(r"hold band with the lag: (" + NUM + r") \.\.\. (" + NUM + ") mm", out)
    r_free, r_lag, r_lo, r_hi = _readme(r"transient peak grows from (" + NUM + ") mm to (" + NUM + r") mm, and "
                                        r"the error does not settle: over the hold it swings between (" + NUM +
                                        ") and (" + NUM + ") mm")
    _agree([("peak without the lag", free, r_free), ("peak with the lag", lag, r_lag),
            ("hold band low", lo, r_lo), ("hold band high", hi, r_hi)])
    assert "max |p_input_output_response - p_batch| at tau = 5 ms = 0.000 m" in out

