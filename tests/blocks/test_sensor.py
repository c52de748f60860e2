"""Sensor y = p + n and the seeded measurement-noise table (reading 17)."""

import numpy as np
import pytest

from mrcontrol.blocks.sensor import Sensor, noise_source, noise_table, sensor_block
from mrcontrol.errors import ParameterError


def rng(seed):
    return np.random.default_rng(seed)


@pytest.mark.parametrize("kind", ["uniform", "gaussian"])
def test_same_seed_same_table_different_seed_different_table(kind):
    s = Sensor(noise=kind)
    a = noise_table(s, 500, 2, rng(7))
    b = noise_table(s, 500, 2, rng(7))
    c = noise_table(s, 500, 2, rng(8))
    assert a.shape == (2, 500)
    np.testing.assert_array_equal(a, b)
    assert np.mean(a == c) < 0.01


def test_uniform_noise_is_within_amplitude_and_uniform():
    amp = 1e-4
    n = noise_table(Sensor(noise="uniform", amplitude=amp), 200_000, 1, rng(1))[0]
    assert np.all(np.abs(n) <= amp)
    # U(-a, a): mean 0, variance a²/3. Standard errors: a/sqrt(3N) = 1.3e-7 on the mean, etc.
    assert abs(np.mean(n)) < 1e-6
    assert np.var(n) == pytest.approx(amp**2 / 3, rel=0.02)
    # Both ends are reached (not, e.g., U(0, a) or a narrower range) and the histogram is flat.
    assert n.min() < -0.999 * amp and n.max() > 0.999 * amp
    counts, _ = np.histogram(n, bins=10, range=(-amp, amp))
    np.testing.assert_allclose(counts / len(n), 0.1, atol=0.005)


def test_gaussian_noise_std_is_amplitude():
    amp = 5e-5
    n = noise_table(Sensor(noise="gaussian", amplitude=amp), 200_000, 1, rng(2))[0]
    assert np.std(n) == pytest.approx(amp, rel=0.01)
    assert abs(np.mean(n)) < 1e-6
    assert np.mean(np.abs(n) > 2 * amp) == pytest.approx(0.0455, abs=0.003)   # two-sigma tail


def test_noise_is_independent_across_axes_and_samples():
    t = noise_table(Sensor(noise="uniform"), 50_000, 3, rng(3))
    assert not np.array_equal(t[0], t[1])
    corr = np.corrcoef(t)
    np.testing.assert_allclose(corr[np.triu_indices(3, 1)], 0.0, atol=0.02)
    lag1 = np.corrcoef(t[0, :-1], t[0, 1:])[0, 1]
    assert abs(lag1) < 0.02


def test_none_gives_zeros_and_consumes_no_randomness():
    g = rng(4)
    z = noise_table(Sensor(), 100, 2, g)
    assert Sensor().noise == "none" and Sensor().amplitude == 1e-4
    np.testing.assert_array_equal(z, np.zeros((2, 100)))
    assert g.uniform() == rng(4).uniform()


def test_noise_source_plays_table_column_k_at_k_dt():
    table = np.arange(12.0).reshape(2, 6)
    blk = noise_source(table, 0.002)
    assert blk.dt is None and blk.ninputs == 0 and blk.output_labels == ["n[0]", "n[1]"]
    for k in range(6):
        np.testing.assert_array_equal(blk.output(k * 0.002, [], []), table[:, k])
    # Round-off in k*dt does not shift the sample, and past the end the last column is held.
    np.testing.assert_array_equal(blk.output(3 * 0.002 * (1 + 1e-12), [], []), table[:, 3])
    np.testing.assert_array_equal(blk.output(3 * 0.002 * (1 - 1e-12), [], []), table[:, 3])
    np.testing.assert_array_equal(blk.output(1.0, [], []), table[:, 5])
    np.testing.assert_array_equal(blk.output(-1.0, [], []), table[:, 0])
    # The block copies the table: later edits do not leak in.
    table[:, 2] = -1.0
    np.testing.assert_array_equal(blk.output(0.004, [], []), [2.0, 8.0])


def test_sensor_adds_noise_to_position():
    blk = sensor_block(2)
    assert blk.dt is None and blk.nstates == 0
    assert blk.input_labels == ["p[0]", "p[1]", "n[0]", "n[1]"]
    assert blk.output_labels == ["y[0]", "y[1]"]
    np.testing.assert_allclose(blk.output(0.0, [], [0.01, -0.002, 1e-4, -5e-5]), [0.0101, -0.00205], rtol=1e-14)


@pytest.mark.parametrize("kwargs, pattern", [
    ({"noise": "white"}, r"sensor\.noise = 'white': must be one of 'none' \| 'uniform' \| 'gaussian'"),
    ({"amplitude": -1e-4}, r"sensor\.amplitude = -0\.0001: must be >= 0"),
])
def test_bad_sensor_rejected(kwargs, pattern):
    with pytest.raises(ParameterError, match=pattern):
        Sensor(**kwargs)


@pytest.mark.parametrize("kind, n_axes", [("uniform", 1), ("gaussian", 3), ("none", 2)])
def test_the_noise_tables_of_a_batch_are_each_members_table(kind, n_axes):
    # prepare_batch writes each member's table straight into the batch's: the same bits as preparing
    # each member and stacking them, with the kind, amplitude and seed of each member
    from mrcontrol.blocks.kernel import stack_members
    from mrcontrol.blocks.sensor import sensor_noise_kernel
    k = sensor_noise_kernel(Sensor(kind, 1e-4), 50, n_axes, 0.002)
    members = [{**k.params, "simulation.seed": s, "sensor.amplitude": a} for s, a in [(0, 1e-4), (7, 2e-4), (7, 0.0)]]
    batch = k.prepare_batch(members)
    assert batch.shape == (n_axes, 50, 3)
    np.testing.assert_array_equal(k.prepare_batch(members, block=2), batch)     # drawn two members at a time
    np.testing.assert_array_equal(batch, np.broadcast_to(stack_members([k.prepared(m) for m in members]), batch.shape))
    np.testing.assert_array_equal(batch[:, :, 1], noise_table(Sensor(kind, 2e-4), 50, n_axes, np.random.default_rng(7)))
    assert not batch[:, :, 2].any()                                         # amplitude 0
    assert (kind == "none") == np.array_equal(batch[:, :, 0], batch[:, :, 1])
