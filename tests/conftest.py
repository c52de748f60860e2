"""Shared fixtures for the mrcontrol test suite.

The full 5 s thesis run costs about 2 s, so it is computed once per session and shared by the tests
that only read it (the Fig. 3-5b reproduction, the convergence test, the anti-windup comparison).
The full ``mrcontrol reproduce`` costs about 30 s and is shared the same way (``reproduced``).

Plain ``pytest`` runs on pytest-xdist workers (``addopts`` in pyproject.toml: ``-n auto --dist
loadgroup``). Every module is one ``xdist_group``, so a module's tests, and so its module-scoped
fixtures, stay on one worker (like ``--dist loadfile``); the modules that use ``reproduced`` share one
group (and those using ``thesis_run`` another), so such a session fixture is computed once per run
rather than once per worker. ``pytest -n 0`` runs in a single process.
"""

import os

import pytest
from hypothesis import settings

import mrcontrol as mc
from mrcontrol.studies.reproduce import reproduce

# No deadline: hypothesis's per-example deadline is a timing assertion, which this suite avoids.
settings.register_profile("mrcontrol", deadline=None)
# A longer search on demand: pytest --hypothesis-profile=thorough
settings.register_profile("thorough", deadline=None, max_examples=2000)
settings.load_profile("mrcontrol")


@pytest.fixture(scope="session")
def thesis_run():
    """``simulate(Scenario())``: the thesis's Fig. 3-5b run, 5 s, default sub-steps."""
    return mc.simulate(mc.Scenario())


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory):
    """``(out, table)`` of ``reproduce(out=out, progress=False)``: every thesis figure, written to ``out``."""
    out = tmp_path_factory.mktemp("repro")
    table = reproduce(out=out, progress=False)
    return out, table


# Session fixtures too costly to compute once per xdist worker: the modules using one share a group.
SHARED_SESSION_FIXTURES = ("reproduced", "thesis_run")


#: Set to 1 to run the tests marked slow too (``.ci/run`` does); ``-m`` chooses for itself.
SLOW_ENV = "MRCONTROL_SLOW"


#: Fixtures so costly that every test using one is marked slow: the whole ``mrcontrol reproduce``, and each
#: example script run as a user runs it (tests/test_examples.py).
SLOW_FIXTURES = ("reproduced", "run_example")


def _slow_chosen(config):
    # whether this run chooses the slow tests itself: MRCONTROL_SLOW=1, or a -m expression
    return bool(config.getoption("markexpr")) or os.environ.get(SLOW_ENV) == "1"


def _deselect_slow(config, items):
    # Plain ``pytest`` leaves out the tests marked slow unless MRCONTROL_SLOW=1 or a -m expression is given.
    for item in items:
        if any(f in getattr(item, "fixturenames", ()) for f in SLOW_FIXTURES):
            item.add_marker(pytest.mark.slow)
    if _slow_chosen(config):
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]


def pytest_report_header(config):
    if not _slow_chosen(config):
        return f"tests marked slow left out: run them with {SLOW_ENV}=1 pytest (CI does), or pytest -m slow"
    return None


def pytest_collection_modifyitems(config, items):
    """Leave out the slow tests (see :data:`SLOW_ENV`); one ``xdist_group`` per module, or per costly
    session fixture (see the module docstring).

    A test's own ``xdist_group`` mark is kept. Without the plugin (``-p no:xdist``) nothing is marked; with
    ``-n 0`` the marks are inert.
    """
    _deselect_slow(config, items)
    if not config.pluginmanager.hasplugin("xdist"):
        return
    group = {}
    for item in items:
        module = item.nodeid.split("::")[0]
        shared = [f for f in SHARED_SESSION_FIXTURES if f in getattr(item, "fixturenames", ())]
        if shared and module not in group:
            group[module] = f"session-{shared[0]}"
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            module = item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(group.get(module, module)))
