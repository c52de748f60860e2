"""The compiled engine gives the numpy engine's numbers, to within 1e-12 relative, on every scenario that
`mrcontrol reproduce` runs and on loops it does not run (2-D, 3-D, every filter placement), with members
that differ in their noise seed and their gains. Skipped without numba (``pip install 'mrcontrol[compiled]'``).

Not bit for bit: numba's ``**`` calls the C library's pow, where numpy's float64 array power may take a
vectorised routine that differs in the last bit (benchmarks/floor_numba.py says where)."""

import os

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.studies.reproduce import figure_ids, figure_scenario

numba = pytest.importorskip("numba")
pytestmark = pytest.mark.slow            # the first run of each structure compiles it (seconds)

OFF_THE_THESIS = [
    {"filter.placement": "kalman", "sensor.noise": "uniform"},
    {"filter.placement": "observer", "sensor.noise": "uniform"},
    {"trajectory.preset": "thesis-2d", "sensor.noise": "uniform"},
]


def _close(a, b, what):
    scale = max(float(np.max(np.abs(b))), 1e-300)
    err = float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / scale
    assert err <= 1e-12, f"{what}: largest difference {err:.3g} of the largest value"


def _members(sc):
    # two members that differ in the noise seed and in Gbar
    gbar = sc.controller.Gbar
    return [sc.updated({"simulation.seed": 0}), sc.updated({"simulation.seed": 1, "controller.Gbar": gbar * 1.1})]


def _agree(sc):
    members = _members(sc.updated({"simulation.duration": min(sc.simulation.duration, 2.0)}))
    fast = mr.simulate_batch(members, record=("p", "e", "u_sat", "p_d"), engine="compiled")
    slow = mr.simulate_batch(members, record=("p", "e", "u_sat", "p_d"))
    assert fast.engine == "compiled", fast.engine
    for name in ("p", "e", "u_sat"):
        _close(fast.signals[name], slow.signals[name], name)
    for k, v in slow.metrics.items():
        if v.dtype == bool:
            np.testing.assert_array_equal(fast.metrics[k], v, err_msg=k)
        else:
            np.testing.assert_allclose(fast.metrics[k], v, rtol=1e-9, atol=1e-12, err_msg=k)


#: A figure for each kind of loop the thesis runs (as tests/test_agreement.py's EVERY_STRUCTURE): TDC + TSM
#: with the limit, noise, a low-pass filter, the filtered differentiator, 2-D with noise. Each new structure
#: compiles for a minute or more, so the other figures run with MRCONTROL_COMPILED_EVERY_FIGURE=1.
STRUCTURES = ("3-10a", "3-12b", "3-15b", "3-17b", "3-19d-f")
EVERY = os.environ.get("MRCONTROL_COMPILED_EVERY_FIGURE") == "1"


@pytest.mark.parametrize("fig", [f for f in figure_ids() if EVERY or f in STRUCTURES])
def test_reproduced_figures(fig):
    _agree(figure_scenario(fig))


@pytest.mark.parametrize("change", OFF_THE_THESIS, ids=["kalman", "observer", "2-D"])
def test_loops_the_thesis_never_ran(change):
    _agree(mr.Scenario().updated(change))


def test_three_axes_with_per_axis_gains_and_the_limit_on_the_norm():
    end = (10e-3 * np.array([1.0, 1.0, 2.0]) / np.sqrt(6.0)).tolist()
    sc = mr.scenario_from_dict({
        "simulation": {"duration": 1.0, "axes": ["x", "y", "z"]}, "vessel": {"direction": [1.0, 1.0, 2.0]},
        "trajectory": {"start": [0.0, 0.0, 0.0], "segments": [{"to": end, "duration": 1.0}]},
        "controller": {"Ktsm": [120.0, 120.0, 150.0]}, "actuator": {"u_max": 0.07, "limit": "norm"},
        "sensor": {"noise": "uniform"}})
    _agree(sc)


def test_a_single_compiled_run_is_the_batched_one():
    sc = mr.Scenario()
    fast, slow = mr.simulate(sc, engine="compiled"), mr.simulate(sc)
    _close(fast.response.outputs, slow.response.outputs, "outputs")
    _close(fast.response.states, slow.response.states, "states")
    assert fast.response.output_labels == slow.response.output_labels
