"""The public names of every release keep importing.

``tests/data/public_names.json`` holds, for every commit that changed ``mrcontrol/__init__.py`` (each
landed version of the package's face), its date and the ``__all__`` of mrcontrol and of each public
module of that tree, read from git history with :mod:`ast` (nothing imported). It is regenerated from a
git checkout by running this file: ``python tests/test_public_names.py``.

Every name of every version must still be reachable as ``getattr(module, name)``. Names that moved
or were replaced are deprecated aliases: reaching them warns with a ``DeprecationWarning`` that names
the replacement. Those are ``build_kernels`` (replaced by ``build_loop``'s kernels and parameters and
the batched runner) and the modules of the releases before the package was split into ``blocks/``
and ``studies/`` (``mrcontrol.loop``, ``mrcontrol.physics``, …).
"""

import ast
import importlib
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import mrcontrol

DATA = Path(__file__).parent / "data" / "public_names.json"

#: Names replaced rather than moved: reaching them warns, naming what to use instead.
REPLACED = {("mrcontrol", "build_kernels"): "build_loop", ("mrcontrol.diagram", "build_kernels"): "build_loop"}
#: A module of one early version whose name is now the function mrcontrol.sweep: its names are read from
#: its successor.
SUCCESSORS = {"mrcontrol.sweep": "mrcontrol.studies.sweep"}


def _git(*args):
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout


def _module_name(path):
    mod = path[:-3].replace("/", ".")
    return mod[: -len(".__init__")] if mod.endswith(".__init__") else mod


def _public_names(sha):
    """Module → sorted ``__all__`` of every public module of mrcontrol at ``sha``."""
    modules = {}
    for path in _git("ls-tree", "-r", "--name-only", sha, "mrcontrol").split():
        mod = _module_name(path)
        if not path.endswith(".py") or any(part.startswith("_") for part in mod.split(".")):
            continue
        for node in ast.parse(_git("show", f"{sha}:{path}")).body:
            if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
                names = ast.literal_eval(node.value)
                if names:
                    modules[mod] = sorted(names)
    return modules


def regenerate():
    """Write :data:`DATA` from the git history of ``mrcontrol/__init__.py`` (oldest first)."""
    versions = []
    for line in _git("log", "--reverse", "--format=%H %cI", "--", "mrcontrol/__init__.py").splitlines():
        sha, date = line.split()
        versions.append({"commit": sha, "date": date, "modules": _public_names(sha)})
    DATA.write_text(json.dumps(versions, indent=1) + "\n", encoding="utf-8")
    return versions


VERSIONS = json.loads(DATA.read_text(encoding="utf-8")) if DATA.exists() else []    # [] fails the first test
#: (module, name) → the first version (short commit) that made it public.
FIRST = {}
for _v in VERSIONS:
    for _mod, _names in _v["modules"].items():
        for _name in _names:
            FIRST.setdefault((_mod, _name), _v["commit"][:7])
MOVED = sorted({mod for mod, _ in FIRST if mod.rpartition(".")[2] in mrcontrol._MOVED_MODULES
                and mod.count(".") == 1})


def _reach(module, name):
    """``getattr(import_module(module), name)`` and the DeprecationWarnings it gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        value = getattr(importlib.import_module(SUCCESSORS.get(module, module)), name)
    return value, [w for w in caught if issubclass(w.category, DeprecationWarning)]


def test_the_data_covers_every_release():
    # The first release, the one that had build_kernels, and the current tree's face are all there.
    assert len(VERSIONS) >= 12
    assert [v["date"] for v in VERSIONS] == sorted(v["date"] for v in VERSIONS)
    assert ("mrcontrol", "build_kernels") in FIRST and ("mrcontrol.loop", "build_kernels") in FIRST
    assert set(VERSIONS[0]["modules"]["mrcontrol"]) <= set(FIRST) | {n for m, n in FIRST}
    assert set(VERSIONS[-1]["modules"]["mrcontrol"]) <= set(mrcontrol.__all__)


@pytest.mark.parametrize("module,name,since", [(m, n, s) for (m, n), s in sorted(FIRST.items())],
                         ids=[f"{m}.{n}" for m, n in sorted(FIRST)])
def test_every_public_name_of_every_release_imports(module, name, since):
    moved = module in MOVED
    if moved:                         # a moved module warns once, when imported: import it afresh
        sys.modules.pop(module, None)
    value, caught = _reach(module, name)
    assert value is not None or name in {"__version__"}
    replaced = REPLACED.get((module, name)) or (REPLACED.get(("mrcontrol", name)) if moved else None)
    if replaced or moved:
        messages = " | ".join(str(w.message) for w in caught)
        assert caught, f"{module}.{name} (public since {since}) is deprecated but did not warn"
        assert (replaced or "mrcontrol.") in messages, messages
    else:
        assert not caught, f"{module}.{name}: {[str(w.message) for w in caught]}"


def test_top_level_names_of_every_release_import_from_mrcontrol():
    # What the brief of the first releases promised: getattr(mrcontrol, name) for every name of each
    # version's mrcontrol.__all__.
    for v in VERSIONS:
        for name in v["modules"]["mrcontrol"]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                assert hasattr(mrcontrol, name), (v["commit"][:7], name)


def test_build_kernels_warns_naming_its_replacement():
    with pytest.warns(DeprecationWarning, match=r"build_kernels is deprecated.*mrcontrol\.build_loop\(scenario\)"
                                                r".*simulate_batch or mrcontrol\.batch_response"):
        _ = mrcontrol.build_kernels
    with pytest.warns(DeprecationWarning, match="build_kernels is deprecated"):
        from mrcontrol import build_kernels  # noqa: F401
    assert "build_kernels" not in mrcontrol.__all__


def test_build_kernels_runs_as_it_did():
    # The first releases ran a batch as run_kernels(plan(loop, build_kernels(scenarios)), x0, t): each
    # member equals its own simulate run to the bit, and a kernel takes (t, x, u) without parameters.
    scs = [mrcontrol.Scenario().updated({"simulation.duration": 0.03, **extra})
           for extra in ({}, {"controller.Gbar": 2e-3, "sensor.noise": "uniform", "sensor.amplitude": 1e-5})]
    with pytest.warns(DeprecationWarning):
        kernels = mrcontrol.build_kernels(scs)
    loop = mrcontrol.build_loop(scs[0])
    assert sorted(kernels) == sorted(s.name for s in loop.syslist)
    x0 = np.stack([mrcontrol.initial_state(s, loop) for s in scs], axis=1)
    got = mrcontrol.run_kernels(mrcontrol.plan(loop, kernels), x0, scs[0].simulation.times, ["p", "u_sat"])
    for i, sc in enumerate(scs):
        response = mrcontrol.simulate(sc).response
        for name in ("p", "u_sat"):
            assert np.array_equal(got[name][:, i, :], mrcontrol.signal(response, name)), (i, name)
    plant = kernels["plant"]
    x = np.zeros((len(plant.states), 2))
    assert plant.update(0.0, x, np.zeros((len(plant.inputs), 2))).shape == (2, 2)


@pytest.mark.parametrize("bad,match", [
    ([], r"scenarios = \[\]: need at least one scenario"),
    ("default.toml", r"scenarios = 'default.toml': must be a Scenario or a list of them"),
    ([mrcontrol.Scenario(), mrcontrol.Scenario().updated({"filter.placement": "kalman"})],
     r"scenarios\[1\]: differs from scenarios\[0\] in structure"),
])
def test_build_kernels_refuses_what_it_cannot_batch(bad, match):
    with pytest.warns(DeprecationWarning), pytest.raises(mrcontrol.ParameterError, match=match):
        mrcontrol.build_kernels(bad)


def test_a_moved_module_warns_on_import_and_names_where_to_look():
    sys.modules.pop("mrcontrol.physics", None)
    with pytest.warns(DeprecationWarning, match=r"mrcontrol\.physics is deprecated: its names are in "
                                                r"mrcontrol\.blocks\.physics"):
        import mrcontrol.physics as old
    assert old.drag_force is mrcontrol.blocks.physics.drag_force
    with pytest.raises(AttributeError, match=r"'mrcontrol\.physics' has no attribute 'nope'.*blocks\.physics"):
        _ = old.nope


def test_the_function_sweep_is_not_shadowed_by_a_module():
    # mrcontrol.sweep was a module for one version; the name is the function now and stays one.
    assert callable(mrcontrol.sweep) and mrcontrol.sweep is mrcontrol.studies.sweep.sweep
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("mrcontrol.sweep")
    assert callable(mrcontrol.sweep)


if __name__ == "__main__":
    print(f"{DATA}: {len(regenerate())} versions")
