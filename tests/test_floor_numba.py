"""The compiled floor of issue 25 (``benchmarks/floor_numba.py``) computes what mrcontrol's numpy engine does.

The floor is a hand-written second copy of the 1-D loop in one numba function, kept as the yardstick of
the compiled engine's speed; this test keeps it honest on a short run (0.2 s): three noisy Fig. 3-12b
members, each with its own seed and Ḡ, against ``simulate_batch``, to 1e-12 relative on p, e and u.
Skipped without numba. Not marked slow: 2 to 4 s here, numba's compile of the parallel loop included.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

import mrcontrol as mr  # noqa: E402

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "floor_numba.py"


def _floor():
    mod = sys.modules.get("floor_numba")
    if mod is None:
        spec = importlib.util.spec_from_file_location("floor_numba", _PATH)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["floor_numba"] = mod
        spec.loader.exec_module(mod)
    return mod


def test_floor_equals_simulate_batch_per_member_gbar_noisy():
    floor = _floor()
    scs = [floor.fig_3_12b(seed, **{"simulation.duration": 0.2, "controller.Gbar": g})
           for seed, g in ((0, 0.0002), (7, 0.0005), (12, 0.001))]
    got = floor.floor_run(floor.floor_inputs(scs))
    ref = floor.engine_signals(scs)
    n_t = len(scs[0].simulation.times)
    for name in ("p", "e", "u"):
        assert got[name].shape == ref[name].shape == (3, n_t)
        scale = np.max(np.abs(ref[name]))
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-12 * scale, name
    # the members really differ (their seeds and gains), and the commands are not trivially zero
    assert np.min(np.abs(np.diff(got["u"], axis=0)).max(axis=1)) > 1e-4
    assert np.max(np.abs(got["u"])) > 1e-3


def test_floor_refuses_members_that_differ_in_more_than_gains_and_noise():
    floor = _floor()
    short = {"simulation.duration": 0.2}
    with pytest.raises(ValueError, match=r"scenarios\[1\] differs"):
        floor.floor_inputs([mr.Scenario().updated(short), mr.Scenario().updated({**short, "bead.radius": 2e-4})])
