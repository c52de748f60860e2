"""``import mrcontrol`` and ``mrcontrol --version`` import only what they need (PEP 562 re-exports)."""

import subprocess
import sys
from pathlib import Path

import pytest

import mrcontrol as mr

HEAVY = ("control", "scipy", "matplotlib")
ROOT = Path(__file__).resolve().parent.parent


def _imported_after(code):
    # the heavy packages a fresh interpreter holds after running ``code``
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT)
    return out.stdout.split("\n")[-2].split()


@pytest.mark.parametrize(("code", "heavy"), [
    ("import mrcontrol", []),
    ("import mrcontrol\nmrcontrol.ParameterError", []),
    ("from mrcontrol.cli import main\nassert main(['--version']) == 0", []),
    ("from mrcontrol.cli import main\nassert main(['defaults']) == 0", []),
    ("import mrcontrol\nmrcontrol.load_scenario('examples/scenarios/inclined-2d.toml')", []),
    ("import mrcontrol\nmrcontrol.build_loop", ["control", "scipy", "matplotlib"]),
])
def test_what_an_import_brings_in(code, heavy):
    assert _imported_after(code) == heavy


def test_every_public_name_resolves_to_its_module_s_object():
    from importlib import import_module
    for name, module in mr._WHERE.items():
        assert getattr(mr, name) is getattr(import_module(f"mrcontrol.{module}"), name), name
    assert set(mr._WHERE) | set(mr._SUBMODULES) | {"__version__"} == set(mr.__all__)


def test_no_module_shares_a_public_name():
    # the trap of earlier releases: ``import mrcontrol.diagram as d`` gave the drawing function
    import pkgutil
    modules = {m.name.rpartition(".")[2] for m in pkgutil.iter_modules(mr.__path__)}
    assert modules & set(mr.__all__) == {"presets"}          # the one module that is a public name itself
    import mrcontrol.closed_loop as loop_module
    assert loop_module.build_loop is mr.build_loop and callable(mr.diagram)


def test_the_renamed_modules_still_import_with_a_warning():
    import warnings
    for old, new in [("diagram", "closed_loop"), ("simulation", "single_run"), ("scenario_toml", "toml_text")]:
        sys.modules.pop(f"mrcontrol.{old}", None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from importlib import import_module
            alias = import_module(f"mrcontrol.{old}")
        assert any(f"mrcontrol.{new}" in str(w.message) for w in caught if w.category is DeprecationWarning)
        name = {"diagram": "build_loop", "simulation": "simulate", "scenario_toml": "scenario_toml"}[old]
        assert getattr(alias, name) is getattr(mr, name)
    from mrcontrol.drawing import diagram
    assert mr.diagram is diagram                              # the alias module does not replace the function


def test_an_unknown_name_is_refused_naming_it():
    with pytest.raises(AttributeError, match=r"module 'mrcontrol' has no attribute 'no_such_name'"):
        mr.no_such_name  # noqa: B018
