"""The README's Python examples run as written, and its Quickstart is the two commands."""

import re
from pathlib import Path

import numpy as np
import pytest

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")


def test_quickstart_is_the_two_commands():
    block = re.search(r"## Quickstart\s+```\n(.*?)```", README, re.S).group(1).strip().splitlines()
    assert block == ["pip install . && mrcontrol reproduce", "pip install '.[test]' && pytest"]


def _python_blocks():
    return re.findall(r"```python\n(.*?)```", README, re.S)


def test_the_readme_has_two_python_examples():
    assert len(_python_blocks()) == 2


def test_python_example_runs(capsys):
    code = _python_blocks()[1]
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)          # noqa: S102 - the README's own example
    assert len(namespace["table"]) == 30
    assert namespace["metrics"]["transient_peak_mm"] < 0.42
    assert "p[0]" in capsys.readouterr().out


def test_params_example_runs_and_equals_the_rebuilt_scenario(capsys):
    namespace = {}
    exec(compile(_python_blocks()[0], "README.md", "exec"), namespace)   # noqa: S102
    import mrcontrol as mr
    sc = namespace["sc"]
    ref = mr.simulate(sc.updated({"controller.Gbar": 0.0006})).response
    assert np.array_equal(mr.signal(namespace["resp"], "p"), mr.signal(ref, "p"))      # "to the last bit"
    assert capsys.readouterr().out.startswith("<BatchResult 3 members × 2501 samples (0–5 s); ")
    assert namespace["runs"].varying() == {"bead.radius": [2e-4, 3e-4, 4e-4]}


def test_python_control_s_own_response_needs_plot_inputs_false_as_the_readme_says():
    import control
    import matplotlib.pyplot as plt

    import mrcontrol as mr
    sc = mr.Scenario().updated({"simulation.duration": 0.02})
    loop = mr.build_loop(sc)
    resp = control.input_output_response(loop, sc.simulation.times, 0, mr.initial_state(sc, loop))
    with pytest.raises(ValueError, match="input plotting requested but no inputs"):
        resp.plot()
    assert resp.plot(plot_inputs=False).axes.shape == (len(loop.output_labels), 1)
    ours = mr.simulate(sc).response
    assert ours.plot().axes.shape == (len(loop.output_labels), 1)      # plain plot(), marked without inputs
    plt.close("all")
    assert "pass `plot_inputs=False`" in README
