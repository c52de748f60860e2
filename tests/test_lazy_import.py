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


def test_diagram_stays_the_function_when_its_module_is_imported():
    import mrcontrol.diagram  # noqa: F401 - the module that builds Fig. 3-1, imported after the package
    from mrcontrol.drawing import diagram
    assert mr.diagram is diagram and callable(mr.diagram)
    assert sys.modules["mrcontrol.diagram"].build_loop is mr.build_loop


def test_an_unknown_name_is_refused_naming_it():
    with pytest.raises(AttributeError, match=r"module 'mrcontrol' has no attribute 'no_such_name'"):
        mr.no_such_name  # noqa: B018
