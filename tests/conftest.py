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


def pytest_collection_modifyitems(config, items):
    """One ``xdist_group`` per module, or per costly session fixture (see the module docstring).

    A test's own ``xdist_group`` mark is kept. Without the plugin (``-p no:xdist``) nothing is marked; with
    ``-n 0`` the marks are inert.
    """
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
