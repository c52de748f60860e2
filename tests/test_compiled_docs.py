"""docs/compiled-engine.md: its example kernel compiles and gives the numpy engine's numbers, and without its
``@mr.jitable`` mark the run falls back to numpy with the warning the page quotes."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import mrcontrol as mr

PAGE = (Path(__file__).resolve().parent.parent / "docs" / "compiled-engine.md").read_text(encoding="utf-8")
CODE = re.findall(r"```python\n(.*?)```", PAGE, re.S)


def _run(code):
    # the page's example, and the fallback warnings it gave (python-control also warns of the summing
    # junction's spare output)
    namespace = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exec(compile(code, "docs/compiled-engine.md", "exec"), namespace)   # noqa: S102 - the page's own example
    fell = [str(w.message) for w in caught if issubclass(w.category, mr.CompiledFallbackWarning)]
    return namespace, fell


def test_the_page_has_one_example_and_names_the_modules_it_describes():
    assert len(CODE) == 1
    for path in ("mrcontrol/compiled.py", "mrcontrol/compiled_cache.py", "tests/test_compiled_agreement.py"):
        assert f"`{path}`" in PAGE and (Path(__file__).resolve().parent.parent / path).is_file()


@pytest.mark.slow
def test_the_example_compiles_and_gives_the_numpy_engines_numbers(capsys):
    pytest.importorskip("numba")
    ns, fell = _run(CODE[0])
    fast, slow = ns["fast"], ns["slow"]
    assert fell == []
    assert fast.engine == "compiled" and slow.engine == "numpy"
    np.testing.assert_allclose(fast.signals["y"], slow.signals["y"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(slow.signals["y"][0, :, -1], 0.8, atol=1e-4)      # "settle y at 4/5"
    assert capsys.readouterr().out.startswith("compiled ")


@pytest.mark.slow
def test_without_the_mark_the_run_falls_back_with_the_warning_the_page_quotes():
    pytest.importorskip("numba")
    quoted = re.search(r"such as `(mrcontrol: ran numpy .*?): \.\.\.\)\)`", PAGE, re.S).group(1)
    quoted = " ".join(quoted.split())
    ns, fell = _run(CODE[0].replace("@mr.jitable\n", ""))
    assert len(fell) == 1 and fell[0].startswith(quoted)
    assert ns["fast"].engine.startswith("numpy (the compiled engine fell back: block 'lag': its update does not "
                                        "compile (Untyped global name 'lag_step'")
    np.testing.assert_array_equal(ns["fast"].signals["y"], ns["slow"].signals["y"])
