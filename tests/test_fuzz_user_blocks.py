"""A fuzzer over a user's python-control diagram in the batched engine: hypothesis draws the external
inputs, the initial states, the per-member params, and what a user's nlsys function returns. Each call
ends in a BatchResult whose members equal control.input_output_response, or in a MrcontrolError (one line);
any other exception fails the test. Derandomised and database-less, as tests/test_fuzz_api.py."""

import control
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import mrcontrol as mr
from mrcontrol import MrcontrolError

FUZZ = settings(derandomize=True, deadline=None, database=None, max_examples=60,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
DT = 0.01
T = np.arange(6) * DT
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e300, 5e-324]),
                    st.integers(-10**30, 10**30))
HOSTILE = st.one_of(
    NUMBERS, st.none(), st.text(max_size=3), st.binary(max_size=3), st.booleans(),
    st.lists(NUMBERS, max_size=8), st.lists(st.lists(NUMBERS, max_size=7), max_size=3),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=7),
               elements=st.one_of(st.floats(), st.sampled_from([1e300, 5e-324, -0.0]))),
    hnp.arrays(np.complex128, st.just((2, 6))), st.just(np.zeros((2, 0, 6))), st.just(object()),
)


def _loop(out=None):
    plant = control.ss(control.c2d(control.tf([1.0], [0.5, 1.0]), DT), name="plant", inputs="u", outputs="y")
    gain = control.nlsys(None, out or (lambda t, x, u, p: p["k"] * u), inputs="e", outputs="u", name="gain",
                         dt=DT, params={"k": 2.0})
    err = control.summing_junction(inputs=["r", "-y", "d"], output="e", name="err")
    return control.interconnect([plant, gain, err], inplist=["err.r", "err.d"], inputs=["r", "d"],
                                outlist=["plant.y"], outputs=["y"])


def _ends_well(call):
    try:
        return call()
    except MrcontrolError as exc:
        assert "\n" not in str(exc), f"a message of more than one line: {exc}"
        return None


@FUZZ
@given(u=HOSTILE)
def test_any_inputs_run_or_are_refused_in_one_line(u):
    loop = _loop()
    res = _ends_well(lambda: mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=u))
    if res is not None:
        m = res.n_members - 1
        shared = 0.0 if u is None else np.asarray(u, dtype=float) if not isinstance(u, list) else u   # None: zeros
        per = isinstance(shared, np.ndarray) and shared.ndim == 3       # a list: python-control's per-input rows
        ref = control.input_output_response(loop, T, shared[:, m] if per else shared, 0)
        np.testing.assert_array_equal(res.signals["y"][0, m], ref.outputs[0])


@FUZZ
@given(x0=HOSTILE, k=HOSTILE)
def test_any_initial_states_and_params_run_or_are_refused_in_one_line(x0, k):
    loop = _loop()
    _ends_well(lambda: mr.batch_response(loop, T, x0, params={"k": k}, inputs=1.0))


@FUZZ
@given(value=HOSTILE)
def test_whatever_a_users_function_returns_runs_or_is_refused_in_one_line(value):
    loop = _loop(lambda t, x, u, p: value)
    _ends_well(lambda: mr.batch_response(loop, T, np.zeros(loop.nstates), params={"k": [1.0, 2.0]}, inputs=0.5))


@pytest.mark.parametrize("exc", [ZeroDivisionError, KeyError, IndexError, RecursionError])
def test_whatever_a_users_function_raises_is_refused_naming_the_block(exc):
    def out(t, x, u, p):
        raise exc("boom")
    with pytest.raises(MrcontrolError, match=r"^block 'gain': its output function raised " + exc.__name__):
        mr.batch_response(_loop(out), T, np.zeros(1), inputs=0.5)
