"""Shared fixtures for the mrcontrol test suite.

The full 5 s thesis run costs about 2 s, so it is computed once per session and shared by the tests
that only read it (the Fig. 3-5b reproduction, the convergence test, the anti-windup comparison).
The full ``mrcontrol reproduce`` costs about 60 s and is shared the same way (``reproduced``).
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
