"""Every public function of ``mrcontrol.blocks`` documents each parameter and carries a doctested example.

In the style of python-control's ``docstrings_test.py``: the numpydoc ``Parameters`` section must name
every argument of the signature (``a, b : type`` lines name several), and ``Examples`` must hold a
doctest; ``pytest --doctest-modules mrcontrol/blocks`` runs them.
"""

import importlib
import inspect
import re

import pytest

MODULES = ("kernel", "physics", "trajectory", "environment", "plant", "controller", "actuator", "sensor",
           "filters")


def _public_functions():
    for mod_name in MODULES:
        mod = importlib.import_module(f"mrcontrol.blocks.{mod_name}")
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.isfunction(obj) and obj.__module__ == mod.__name__:
                yield pytest.param(obj, id=f"{mod_name}.{name}")


def _section(doc, title):
    # The body of a numpydoc section: the lines after "title\n-----" up to the next section header.
    m = re.search(rf"^{title}\n-+\n(.*?)(?=^\w[\w ]*\n-+\n|\Z)", doc, re.S | re.M)
    return m.group(1) if m else None


def _documented(parameters):
    names = set()
    for line in parameters.splitlines():
        if line and not line[0].isspace():
            head = line.split(" : ")[0]
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


@pytest.mark.parametrize("func", list(_public_functions()))
def test_every_parameter_is_documented(func):
    doc = inspect.cleandoc(func.__doc__ or "")
    params = [p.name for p in inspect.signature(func).parameters.values()]
    if not params:
        return
    section = _section(doc, "Parameters")
    assert section is not None, f"{func.__qualname__}: no Parameters section"
    missing = [p for p in params if p not in _documented(section)]
    assert not missing, f"{func.__qualname__}: parameters not documented: {missing}"


@pytest.mark.parametrize("func", list(_public_functions()))
def test_every_public_function_has_a_doctest(func):
    section = _section(inspect.cleandoc(func.__doc__ or ""), "Examples")
    assert section is not None and ">>>" in section, f"{func.__qualname__}: no Examples section with a doctest"


def test_the_checker_finds_every_module():
    assert len(list(_public_functions())) > 40
