"""The benchmarks' reference loops (``benchmarks/reference_loops.py``) compute what mrcontrol computes.

Both references are second copies of the math kept as yardsticks for the engines' speed; these tests
keep them honest on a short run (0.3 s): the hand-fused numpy loop against ``simulate_batch`` on three
members with different seeds and Ḡ, the plain ``control.nlsys`` loop against ``simulate`` with and
without sensor noise, each to 1e-9 (m on p, T/m on u_sat).
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import mrcontrol as mr

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "reference_loops.py"
_spec = importlib.util.spec_from_file_location("reference_loops", _PATH)
reference_loops = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(reference_loops)

SHORT = {"simulation.duration": 0.3}
TOL = 1e-9


def _members():
    base = mr.Scenario().updated({**SHORT, "sensor.noise": "uniform"})
    return [base.updated({"simulation.seed": s, "controller.Gbar": g})
            for s, g in ((0, 0.0005), (7, 0.001), (12, 0.002))]


def test_hand_fused_equals_simulate_batch():
    scs = _members()
    ref = mr.simulate_batch(scs, record=("p", "p_d", "u_sat")).signals
    got = reference_loops.hand_fused(scs)
    n_t = len(scs[0].simulation.times)
    for name in ("p", "p_d", "u_sat"):
        assert got[name].shape == (n_t, 3)
        assert np.max(np.abs(got[name].T - ref[name][0])) <= TOL, name
    # the members really differ, and the commands are not trivially zero
    assert np.max(np.abs(got["u_sat"][:, 0] - got["u_sat"][:, 2])) > 1e-4
    assert np.max(np.abs(got["p"][:, 0] - got["p"][:, 1])) > 1e-6


@pytest.mark.parametrize("noise", ["none", "uniform"])
def test_plain_loop_equals_simulate(noise):
    sc = mr.Scenario().updated({**SHORT, "sensor.noise": noise})
    got = reference_loops.run_plain(sc)
    ref = mr.simulate(sc).response
    assert list(got.output_labels) == ["p[0]", "p_d[0]", "u_sat[0]"]
    for name in ("p", "p_d", "u_sat"):
        assert np.max(np.abs(mr.signal(got, name) - mr.signal(ref, name))) <= TOL, name
    assert np.max(np.abs(mr.signal(got, "u_sat"))) > 1e-3


def test_plain_loop_blocks():
    loop = reference_loops.plain_loop(mr.Scenario())
    dts = {s.name: s.dt for s in loop.syslist}
    assert dts == {"traj": None, "flow": None, "dist": None, "sensor": None, "ctrl": 0.002, "sat": None,
                   "plant": 0.002}
    assert loop.input_labels == ["n[0]"] and loop.nstates == 11


def test_other_structures_are_refused():
    with pytest.raises(ValueError, match="default 1-D structure"):
        reference_loops.hand_fused([mr.Scenario().updated({"filter.placement": "kalman"})])
    with pytest.raises(ValueError, match="differs from scenarios"):
        reference_loops.hand_fused([mr.Scenario(), mr.Scenario().updated(SHORT)])
