"""examples/scenarios/: complete scenario files that load to their presets, are current, and run."""

import importlib.util
import json
import re
import tomllib
from pathlib import Path

import pytest

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.studies.reproduce import figure_ids, figure_members
from mrcontrol.toml_text import default_scenario_toml, key_descriptions

FOLDER = Path(__file__).resolve().parent.parent / "examples" / "scenarios"
_spec = importlib.util.spec_from_file_location("regenerate", FOLDER / "regenerate.py")
regenerate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(regenerate)
NAMES = sorted(regenerate.SCENARIOS)


def test_every_file_is_listed():
    assert sorted(p.name for p in FOLDER.glob("*.toml")) == NAMES
    assert len(NAMES) >= 5


@pytest.mark.parametrize("name", NAMES)
def test_file_loads_to_its_preset_and_says_what_it_is(name):
    what, build = regenerate.SCENARIOS[name]
    text = (FOLDER / name).read_text(encoding="utf-8")
    assert mr.load_scenario(FOLDER / name) == build()
    assert text.startswith(f"# {what}\n")
    # complete: every key of the scenario is written (None means "absent"), not left to the defaults
    assert tomllib.loads(text) == json.loads(json.dumps(_without_none(build().to_dict())))


def _without_none(d):
    return {k: _without_none(v) if isinstance(v, dict) else v for k, v in d.items() if v is not None}


FIGURE_FILES = sorted(p.name for p in FOLDER.glob("fig-*.toml"))


def test_the_figure_files_are_figures():
    assert FIGURE_FILES == ["fig-3-12b.toml", "fig-3-5b.toml"]
    assert {n.removeprefix("fig-").removesuffix(".toml") for n in FIGURE_FILES} <= set(figure_ids())


@pytest.mark.parametrize("name", FIGURE_FILES)
def test_a_figure_file_is_the_run_reproduce_draws_for_it(name):
    """Issue 22: fig-3-12b.toml added u_max = 70 mT/m (wall contact over 50 seeds 36 %, not the figure's 28 %)."""
    fig_id = name.removeprefix("fig-").removesuffix(".toml")
    assert mr.load_scenario(FOLDER / name) == figure_members(fig_id)[0]


#: Run by plain ``pytest``: the default scenario and a 2-D one; the other files are marked slow (CI runs them).
QUICK_FILES = ("fig-3-5b.toml", "inclined-2d.toml")


@pytest.mark.parametrize("name", [n if n in QUICK_FILES else pytest.param(n, marks=pytest.mark.slow) for n in NAMES])
def test_file_runs_with_mrcontrol_simulate(name, tmp_path, capsys):
    assert main(["simulate", str(FOLDER / name), "--out", str(tmp_path / "out")]) == 0
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["diverged"] is False and metrics["wall_contact"] is False
    assert 0.1 < metrics["peak_abs_error_mm"] < 0.7


def test_defaults_loads_back_to_the_default_exactly(tmp_path, capsys):
    assert main(["defaults"]) == 0
    text = capsys.readouterr().out
    assert text == default_scenario_toml()
    (tmp_path / "d.toml").write_text(text, encoding="utf-8")
    assert mr.load_scenario(tmp_path / "d.toml") == mr.Scenario()


def _commented_keys(text):
    """Dotted key → the comment block just above its line, from the text of ``mrcontrol defaults``."""
    out, section, block = {}, "", []
    for line in text.splitlines():
        header = re.fullmatch(r"\[\[?([\w.]+)\]\]?", line)
        key = re.fullmatch(r"(?:# )?(\w+) = .*", line)
        if header:
            section, block = header.group(1), []
        elif key and not line.startswith("#   "):
            out.setdefault(f"{section}.{key.group(1)}", " ".join(block))
            block = []
        elif line.startswith("#"):
            block.append(line.lstrip("#").strip())
        else:
            block = []
    return out


def test_defaults_describe_every_key_above_its_line():
    found = _commented_keys(default_scenario_toml())
    described = key_descriptions()
    table_array = described.pop("trajectory.segments")         # described above its first [[...]]
    assert f"{table_array}\n\n[[trajectory.segments]]" in default_scenario_toml().replace("# ", "")
    assert set(described) <= set(found)
    for key, text in described.items():
        assert found[key] == text, key
    assert "(T/m)/(m/s²) (> 0). Default 0.001." in found["controller.Gbar"]
    assert found["controller.Kp"] == found["controller.Kd"]           # "Kd, Kp : float" in the docstring
    assert "None (default) means no limit" in found["actuator.u_max"]


def test_every_scenario_key_has_a_description():
    described = set(key_descriptions())
    flat = {f"{s}.{k}" for s, table in mr.Scenario().to_dict().items() for k in table if not isinstance(table[k], dict)}
    flat |= {f"blood.flow.{k}" for k in mr.Scenario().to_dict()["blood"]["flow"]}
    assert flat - described == set()
