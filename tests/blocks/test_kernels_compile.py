"""The blocks' kernels compile with numba and give the numpy kernels' numbers (issue 25).

The compiled engine registers every function defined at module level in :mod:`mrcontrol.blocks` and
:mod:`mrcontrol.sampling` with ``numba.extending.register_jitable`` and compiles each kernel's ``output`` and
``update`` with ``numba.njit``; this test does the same for the kernels of a few loops (the default, one per
filter placement, three axes with per-axis gains) and compares, at random states and inputs, the compiled
functions with the numpy ones, for one member's ``p`` and (default loop) two members' stacked ``p``. The trajectory is
left out: every member shares it, and the numpy code tabulates it through its ``timeline``.
"""

import importlib
import pkgutil
import types

import numpy as np
import pytest

import mrcontrol as mr
import mrcontrol.blocks
from mrcontrol.blocks.kernel import stack_members
from mrcontrol.placements import PLACEMENTS

numba = pytest.importorskip("numba")

pytestmark = pytest.mark.slow          # some 200 compilations

#: Relative agreement of the compiled and the numpy numbers (of the largest size of each result).
RTOL = 1e-12


def _register():
    from numba.extending import register_jitable

    modules = ["mrcontrol.sampling"] + [f"mrcontrol.blocks.{m.name}"
                                        for m in pkgutil.iter_modules(mrcontrol.blocks.__path__)]
    for name in modules:
        for obj in list(vars(importlib.import_module(name)).values()):
            if isinstance(obj, types.FunctionType) and obj.__module__.startswith("mrcontrol"):
                register_jitable(obj)


def _three_axes():
    end = (10e-3 * np.array([1.0, 1.0, 2.0]) / np.sqrt(6.0)).tolist()
    return mr.scenario_from_dict({
        "simulation": {"duration": 1.0, "axes": ["x", "y", "z"]}, "vessel": {"direction": [1.0, 1.0, 2.0]},
        "trajectory": {"start": [0.0, 0.0, 0.0], "segments": [{"to": end, "duration": 1.0}]},
        "controller": {"Ktsm": [120.0, 120.0, 150.0]}, "actuator": {"u_max": 0.07},
        "sensor": {"noise": "uniform"}, "disturbance": {"force": -2.5e-6}})


LOOPS = [("default", mr.Scenario)] + \
    [(p, lambda p=p: mr.Scenario().updated({"filter.placement": p})) for p in PLACEMENTS if p != "none"] + \
    [("three axes", _three_axes)]
#: The blocks a filter placement changes (the others are the default loop's); compiling costs seconds each.
PLACEMENT_BLOCKS = ("ctrl", "yfilt", "ufilt", "kf", "obs")


def _perturbed(kernel):
    """A second member's values: each float parameter 3 % larger."""
    return {k: v * 1.03 for k, v in kernel.params.items() if type(v) is float}


def _agree(compiled, reference, what):
    scale = max(float(np.max(np.abs(reference), initial=0.0)), 1e-300)
    assert compiled.shape == reference.shape, what
    np.testing.assert_allclose(compiled, reference, rtol=RTOL, atol=RTOL * scale, err_msg=what)


@pytest.mark.parametrize("name, scenario", LOOPS, ids=[n for n, _ in LOOPS])
def test_compiled_kernels_give_the_numpy_numbers(name, scenario):
    _register()
    rng = np.random.default_rng(25)
    loop = mr.build_loop(scenario())
    for block in loop.syslist:
        k = block.kernel
        if block.name == "traj" or name in PLACEMENTS and block.name not in PLACEMENT_BLOCKS:
            continue
        one = k.prepared(None) if k.params else 0.0
        cases = [(one, 3), (one, 300)]         # 300: the plant's RK4 in place (IN_PLACE_MEMBERS)
        if k.params and name == "default":     # members that differ: their p stacked
            cases.append((stack_members([k.prepared(None), k.prepared(_perturbed(k))]), 2))
        for what in ("output", "update"):
            f = getattr(k, what)
            if f is None:
                continue
            jitted = numba.njit(f)
            for p, members in cases:
                for t in (0.37, 1.2):
                    x = 1e-2 * rng.standard_normal((len(k.states), members))
                    u = 1e-2 * rng.standard_normal((len(k.inputs), members))
                    _agree(jitted(t, x, u, p), f(t, x, u, p), f"{name}: {block.name}.{what}, B={members}, t={t}")
