"""The package's one docstring checker, in the style of python-control's ``docstrings_test.py``.

It finds the modules itself (every module of the package, :mod:`pkgutil`), and checks three rules:

- every public function (listed in its module's ``__all__`` and defined there) names each parameter of
  its signature in its numpydoc ``Parameters`` section, as ``name : type`` or in a shared ``a, b : type``
  line (``self``, ``*args`` and ``**kwargs`` are exempt); so does a public class's ``__init__``;
- every public function of a block module (:mod:`mrcontrol.blocks`) carries a doctest in ``Examples``;
- every module's doctests run and pass (as ``--doctest-modules`` would run them).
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
BLOCK_MODULES = [m for m in MODULES if m.startswith("mrcontrol.blocks.")]


def _public_callables(modules):
    for name in modules:
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            obj = getattr(module, attr)
            if inspect.isfunction(obj) and obj.__module__ == name:
                yield f"{name}.{attr}", obj
            elif inspect.isclass(obj) and obj.__module__ == name and "__init__" in vars(obj) \
                    and not hasattr(obj, "__dataclass_fields__") and not hasattr(obj, "_fields"):
                yield f"{name}.{attr}", obj.__init__


def _section(doc, title):
    """The body of a numpydoc section: the lines after ``title`` and its underline, up to the next header."""
    m = re.search(rf"^{title}\n-+\n(.*?)(?=^\w[\w ]*\n-+\n|\Z)", doc or "", re.S | re.M)
    return m.group(1) if m else None


def _documented(doc):
    """Names listed in the Parameters section of a numpydoc docstring (``a, b : type`` names both)."""
    names = set()
    for line in (_section(doc, "Parameters") or "").splitlines():
        if line and not line[0].isspace():
            names.update(n.strip().lstrip("*") for n in line.split(" : ")[0].split(","))
    return names


def _parameters(fn):
    return [p.name for p in inspect.signature(fn).parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


CALLABLES = dict(_public_callables(MODULES))
BLOCK_FUNCTIONS = {q: f for q, f in _public_callables(BLOCK_MODULES) if inspect.isfunction(f) and
                   f.__name__ != "__init__"}


@pytest.mark.parametrize("qualname", sorted(CALLABLES))
def test_every_parameter_is_documented(qualname):
    fn = CALLABLES[qualname]
    missing = [p for p in _parameters(fn) if p not in _documented(inspect.getdoc(fn))]
    assert not missing, f"{qualname}: parameters without a line in its Parameters section: {missing}"


@pytest.mark.parametrize("qualname", sorted(BLOCK_FUNCTIONS))
def test_every_public_block_function_has_a_doctest(qualname):
    section = _section(inspect.getdoc(BLOCK_FUNCTIONS[qualname]), "Examples")
    assert section is not None and ">>>" in section, f"{qualname}: no Examples section with a doctest"


def test_the_checker_finds_the_modules_itself():
    assert {"mrcontrol.blocks.observer", "mrcontrol.blocks.kalman", "mrcontrol.blocks.error",
            "mrcontrol.studies.linear.margins"} <= set(MODULES)
    assert len(BLOCK_FUNCTIONS) > 40 and any(q.startswith("mrcontrol.blocks.observer.") for q in BLOCK_FUNCTIONS)


def test_the_checker_sees_a_missing_parameter_and_a_shared_line():
    def f(a, b, c, *args, **kwargs):
        """Add.

        Parameters
        ----------
        a : float
            One.
        b, c : float
            Two.
            An indented line : not a name.
        """
    assert _documented(inspect.getdoc(f)) == {"a", "b", "c"} and _parameters(f) == ["a", "b", "c"]

    def g(a, b):
        """Add.

        Parameters
        ----------
        a : float
            One.

        Returns
        -------
        b : float
        """
    assert _documented(inspect.getdoc(g)) == {"a"}


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(module, name):             # globals: the module's own, as --doctest-modules
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} doctest(s) failed"
