"""The linear analysis is one idea per module (issue 23): the old paths still export every name, no
module-private name crosses the modules, the diagram's private pieces are imported in one place only,
and each module stays under 450 lines."""

import ast
import importlib
from pathlib import Path

import pytest

import mrcontrol.studies.analysis_report as an
import mrcontrol.studies.linear_analysis as la

STUDIES = Path(la.__file__).parent
MODULES = sorted(STUDIES.glob("linear/*.py")) + [STUDIES / f"{m}.py" for m in (
    "linear_analysis", "analysis_report", "analysis_figures", "analysis_text")]


def _imports(path):
    """(module, name) of every ``from module import name`` of a file."""
    tree = ast.parse(path.read_text())
    return [("." * node.level + (node.module or ""), alias.name)
            for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) for alias in node.names]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_each_module_is_short_and_imports_no_private_name(path):
    lines = len(path.read_text().splitlines())
    assert lines < 450, f"{path.name}: {lines} lines"
    private = [(m, n) for m, n in _imports(path) if n.startswith("_") and m.strip(".")]   # not a submodule
    assert private == [], f"{path.name} imports private names {private}"


def test_the_diagrams_pieces_come_through_its_public_names_in_one_place():
    pieces = ("loop_connections", "scenario_kalman_design")
    sites = [p.name for p in MODULES if any(m.endswith("closed_loop") and n in pieces for m, n in _imports(p))]
    assert sites == ["common.py"]


@pytest.mark.parametrize("name", sorted(la.__all__))
def test_the_old_path_exports_the_object_of_the_new_module(name):
    obj = getattr(la, name)
    home = getattr(obj, "__module__", None)
    if home and home.startswith("mrcontrol.studies.linear."):
        assert getattr(importlib.import_module(home), name) is obj
        assert name in importlib.import_module(home).__all__


@pytest.mark.parametrize("module, names", [
    (la, ["AnalysisError", "desired_dynamics", "sliding_manifold", "hover_scenario", "trim_command",
          "operating_point", "run_from_operating_point", "linearize_loop", "LinearLoop", "spectral_radius",
          "gbar_critical", "gbar_critical_nonlinear", "perturbation_directions", "open_loop",
          "MARGIN_DEFINITION", "margin_directions", "loop_margins", "multiaxis_margins", "frequency_margins",
          "noise_input_loop", "noise_path", "linearize", "UPDATE_TOLERANCE"]),
    (an, ["FLOW_SPEEDS", "NOISE_SETTINGS", "THESIS_GBARS", "analyze", "analysis_markdown"]),
])
def test_the_old_all_is_unchanged(module, names):
    assert module.__all__ == names
