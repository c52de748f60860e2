"""A member of a user's diagram equals its own single run to the bit, whatever else is in its batch.

The diagram sums inputs from three and four sources with gains other than 1 (a summing junction of
``control.interconnect``), and its loop outputs probe a subsystem input with a gain and sum three
outputs. The batched runner read such rows through a matrix product (BLAS), whose last bits follow the
batch's width (its blocking and fused multiply-adds differ between one column and three hundred); it
now sums each row over its sources in a fixed order, as ``mr.ordered``'s loop does in
``control.input_output_response``. Each member of batches of 1, 2, 3, 64 and 300 members, with its own
parameter values and initial state, is compared with ``np.array_equal`` against its batch of one and
against ``control.input_output_response(mr.ordered(loop), ...)``.
"""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.scheduling import FixedSum

DT = 0.05
T = np.arange(40) * DT


def _rotor(name):
    """A damped rotation (radius ``r``, angle ``theta``) of (x0, x1) driven by ``w``; no feedthrough."""
    def update(t, x, u, p):
        c, s = p[f"{name}.r"] * np.cos(p[f"{name}.theta"]), p[f"{name}.r"] * np.sin(p[f"{name}.theta"])
        return np.concatenate([c * x[0:1] - s * x[1:2] + 0.3 * u[0:1], s * x[0:1] + c * x[1:2]])

    k = mr.Kernel(inputs=("w[0]",), outputs=("y[0]",), states=("x0", "x1"), direct=(),
                  output=lambda t, x, u, p: x[0:1] + 0.37 * x[1:2], update=update,
                  params={f"{name}.r": 0.95, f"{name}.theta": 0.3})
    return mr.io_block(k, name=name, dt=DT)


def _mixer():
    """A static block of two inputs: z = k tanh(v) (direct feedthrough)."""
    k = mr.Kernel(inputs=("v[0]", "v[1]"), outputs=("z[0]", "z[1]"),
                  output=lambda t, x, u, p: p["mix.k"] * np.tanh(u), params={"mix.k": 1.1})
    return mr.io_block(k, name="mix", dt=None)


def _diagram():
    blocks = [_rotor("a"), _rotor("b"), _rotor("c"), _mixer()]
    return control.interconnect(
        blocks, name="junctions", inplist=[],
        connections=[["mix.v[0]", ("a", "y", 0.7), ("b", "y", -1.3), ("c", "y", 2.1)],
                     ["mix.v[1]", ("a", "y", 0.11), ("b", "y", 0.93), ("c", "y", -0.57)],
                     ["a.w", ("mix", "z[0]", 0.8), ("mix", "z[1]", -0.6)],
                     ["b.w", "mix.z[1]"], ["c.w", ("mix", "z[0]", -0.45), ("mix", "z[1]", 1.7), ("a", "y", 0.2)]],
        outlist=[("mix", "v[0]", 1.7), [("a", "y", 0.3), ("b", "y", -1.1), ("c", "y", 2.9)], "mix.z[1]"],
        outputs=["probe", "total", "z1"])


def _member(i):
    """Member i's parameter values and initial state (its own for every i below 12)."""
    params = {"a.r": 0.9 + 0.008 * i, "a.theta": 0.3 + 0.05 * i, "b.r": 0.97 - 0.005 * (i % 5),
              "b.theta": -0.4 + 0.03 * (i % 7), "c.r": 0.93, "c.theta": 0.21 * (1 + i % 3),
              "mix.k": 1.1 + 0.1 * (i % 4)}
    rng = np.random.default_rng(i)
    return params, rng.standard_normal(6) * (0.5 + i)


N_DISTINCT = 12
LOOP = _diagram()


@pytest.fixture(scope="module")
def references():
    """Per distinct member: (its batch of one, its input_output_response of mr.ordered(loop))."""
    loop = mr.ordered(LOOP)
    refs = []
    for i in range(N_DISTINCT):
        params, x0 = _member(i)
        alone = mr.batch_response(LOOP, T, x0, params=[params])
        resp = control.input_output_response(loop, T, 0, x0, params=params)
        refs.append((np.concatenate([alone.signals[b][:, 0] for b in ("probe", "total", "z1")]), resp.outputs))
    return refs


def test_the_diagram_sums_three_and_four_sources_with_gains():
    # the rows that were a matrix product: the runner's general branch for mix's inputs and the outputs
    plan_ = mr.plan(LOOP)
    assert next(r for r in plan_.blocks if r.name == "mix").gather is None
    cm = np.asarray(LOOP.connect_map)
    assert sorted(np.count_nonzero(cm, axis=1).tolist()) == [1, 2, 3, 3, 3]
    assert np.any(np.asarray(LOOP.output_map)[:, cm.shape[1]:])            # a probed input


def test_the_batch_of_one_equals_the_ordered_loops_input_output_response(references):
    for alone, resp in references:
        assert np.all(np.isfinite(alone)) and np.max(np.abs(alone)) > 1e-2
        assert np.array_equal(alone, resp)


@pytest.mark.parametrize("width, shift", [(1, 0), (2, 5), (3, 1), (64, 7), (300, 3)])
def test_each_member_has_the_bits_of_its_own_run_whatever_the_width(references, width, shift):
    which = [(j + shift) % N_DISTINCT for j in range(width)]
    members = [_member(i) for i in which]
    res = mr.batch_response(LOOP, T, np.stack([x0 for _, x0 in members], axis=1), params=[p for p, _ in members])
    for j, i in enumerate(which):
        got = np.concatenate([res.signals[b][:, j] for b in ("probe", "total", "z1")])
        assert np.array_equal(got, references[i][0]), (width, j)


@pytest.mark.parametrize("B", [1, 2, 3, 64, 300])
def test_a_fixed_sum_column_does_not_depend_on_the_width(B):
    # the repro: a sparse (5, 8) map on (8, B); a matrix product differs per column with B
    rng = np.random.default_rng(B)
    M = rng.standard_normal((5, 8)) * (rng.random((5, 8)) < 0.6)
    M[0, :] = 0.0                                                      # an unconnected row gives 0
    Z = rng.standard_normal((8, B)) * 10.0 ** rng.integers(-3, 4, (8, 1))
    together, f = FixedSum(M)(Z), FixedSum(M)
    for b in range(B):
        assert np.array_equal(f(Z[:, b]), together[:, b])
        assert np.array_equal(f(np.array(Z[:, b:b + 1]))[:, 0], together[:, b])
    np.testing.assert_allclose(together, M @ Z, rtol=1e-14, atol=1e-300)
    assert not together[0].any()
