"""The engines against each other on every scenario that `mrcontrol reproduce` runs.

* ``simulate``'s two engines, the batched kernels with one member (the default) and
  ``control.input_output_response``, give the same response to the last bit: time points, outputs,
  states, labels and metrics.
* A member of a batch equals ``control.input_output_response``'s run within 1e-9 m in position and
  1e-9 T/m in command: noise figures run as a two-member batch (seeds 0 and 1) and member 1 is compared,
  so that batching members with different noise is covered too. (A member equals its own batch of one
  to the bit, whatever else is in its batch: ``tests/test_member_identity.py`` and
  ``tests/test_member_identity_diagrams.py``.)

What this proves, and what it does not: the engines call the same kernels and score them with the
same metrics, so their agreement proves the scheduling, the signal routing and the adapters (the
python-control side runs the blocks of the public factories, the batched side the same kernels with each
member's parameter values prepared and stacked), not the physics, the law, the filters or the metrics
themselves. Those are checked against hand calculations and independent computations in
``tests/blocks/`` and ``tests/studies/``; members that differ in every per-member parameter are
``tests/test_batch_members.py``, and the runner's general diagram branches are
``tests/test_batch_diagrams.py``.
"""

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.studies.reproduce import figure_ids, figure_scenario, thesis_figures

SEEDED = {f["id"] for f in thesis_figures()["figures"] if f.get("seeds")}


def _same_response(a, b):
    assert np.array_equal(a.time, b.time)
    assert a.output_labels == b.output_labels and a.state_labels == b.state_labels
    assert a.outputs.dtype == b.outputs.dtype == np.float64
    np.testing.assert_array_equal(a.outputs, b.outputs)
    np.testing.assert_array_equal(a.states, b.states)
    assert a.sysname == b.sysname and a.inputs.shape == b.inputs.shape


def _same_metrics(a, b):
    assert a.keys() == b.keys()
    for k in a:                                   # NaN (an empty hold segment) equals NaN here
        assert a[k] == b[k] or (np.isnan(a[k]) and np.isnan(b[k])), k


#: In plain ``pytest`` a figure for each kind of loop the thesis runs: TDC + TSM with the limit, noise, a
#: low-pass filter, the filtered differentiator, 2-D with noise. The rest are marked slow (CI runs them).
EVERY_STRUCTURE = ("3-10a", "3-12b", "3-15b", "3-17b", "3-19d-f")


@pytest.mark.parametrize("fig", [f if f in EVERY_STRUCTURE else pytest.param(f, marks=pytest.mark.slow)
                                 for f in figure_ids()])
def test_both_engines_and_a_batch_member_agree(fig):
    seed = 1 if fig in SEEDED else None
    sc = figure_scenario(fig, seed=seed) if seed is not None else figure_scenario(fig)
    ref = mr.simulate(sc, engine="python-control")
    fast = mr.simulate(sc)
    _same_response(fast.response, ref.response)
    _same_metrics(fast.metrics, ref.metrics)
    members = [figure_scenario(fig, seed=0), sc] if seed is not None else [sc]
    j = len(members) - 1
    batch = mr.simulate_batch(members, record=("p", "u_sat", "p_d"))
    p_err = np.max(np.abs(batch.signals["p"][:, j] - mr.signal(ref.response, "p")))
    u_err = np.max(np.abs(batch.signals["u_sat"][:, j] - mr.signal(ref.response, "u_sat")))
    assert p_err <= 1e-9 and u_err <= 1e-9, (p_err, u_err)
    for k, v in ref.metrics.items():
        b = batch.metrics[k][j]
        assert (b == v) if isinstance(v, bool) else b == pytest.approx(v, rel=1e-9, abs=1e-12, nan_ok=True), k


@pytest.mark.parametrize("change", [
    {"filter.placement": "kalman", "sensor.noise": "uniform"},
    {"filter.placement": "observer", "sensor.noise": "uniform", "simulation.duration": 1.0},
    {"trajectory.preset": "thesis-2d", "simulation.duration": 1.0, "sensor.noise": "uniform"},
    {"controller.Gbar": 0.02, "simulation.duration": 1.0},                      # diverges: the finite part
])
def test_both_engines_agree_off_the_thesis(change):
    sc = mr.Scenario().updated(change)
    ref, fast = mr.simulate(sc, engine="python-control"), mr.simulate(sc)
    _same_response(fast.response, ref.response)
    _same_metrics(fast.metrics, ref.metrics)


def test_an_unknown_engine_is_refused():
    with pytest.raises(mr.ParameterError, match=r"simulate\(engine='numba'\): must be one of 'batched', "
                                                r"'python-control'"):
        mr.simulate(mr.Scenario(), engine="numba")
