"""Every public function documents each of its parameters (in the style of python-control's
``docstrings_test.py``), and the package's doctested ``Examples`` run (``--doctest-modules``).

A public function is one that a module lists in its ``__all__`` and defines itself. Each of its
parameters must appear in the numpydoc ``Parameters`` section as ``name : type`` (or in a shared line
``a, b : type``); ``self``, ``*args`` and ``**kwargs`` are exempt.
"""

import doctest
import importlib
import inspect
import pkgutil
import re

import pytest

import mrcontrol

MODULES = sorted(m.name for m in pkgutil.walk_packages(mrcontrol.__path__, "mrcontrol.")
                 if m.name != "mrcontrol.__main__")


def _public_callables():
    for name in MODULES:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            if inspect.isfunction(obj) and obj.__module__ == name:
                yield f"{name}.{attr}", obj
            elif inspect.isclass(obj) and obj.__module__ == name and "__init__" in vars(obj) \
                    and not hasattr(obj, "__dataclass_fields__") and not hasattr(obj, "_fields"):
                yield f"{name}.{attr}", obj.__init__


def _documented(doc):
    """Names listed in the Parameters section of a numpydoc docstring."""
    match = re.search(r"\n\s*Parameters\n\s*-{3,}\n(.*?)(\n\s*\n\s*[A-Z][a-z]+\n\s*-{3,}|\Z)", doc or "", re.S)
    if not match:
        return set()
    names = set()
    for line in match.group(1).splitlines():
        head = re.match(r"\s{0,8}([*\w][\w, *]*?)\s*(:|$)", line)
        if head and not line.startswith(" " * 8):
            names.update(n.strip().lstrip("*") for n in head.group(1).split(","))
    return names


CALLABLES = dict(_public_callables())


@pytest.mark.parametrize("qualname", sorted(CALLABLES))
def test_every_parameter_is_documented(qualname):
    fn = CALLABLES[qualname]
    params = [p.name for p in inspect.signature(fn).parameters.values()
              if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    if not params:
        return
    missing = [p for p in params if p not in _documented(inspect.getdoc(fn))]
    assert not missing, f"{qualname}: parameters without a line in its Parameters section: {missing}"


def test_the_checker_sees_a_missing_parameter():
    def f(a, b):
        """Add.

        Parameters
        ----------
        a : float
            One.
        """
    assert _documented(inspect.getdoc(f)) == {"a"}


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(module, name):             # globals: the module's own, as --doctest-modules
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} doctest(s) failed"
