"""The bead plant's RK4 hold step is mrcontrol.sampling.rk4_hold specialised to eq. 3-1: on the same
derivative (dp/dt = v, dv/dt = plant_acceleration) both give the same bits, for one member and for a batch
past the in-place threshold, in 1-D and in 3-D."""

import numpy as np
import pytest

from mrcontrol.blocks.physics import Bead, Blood
from mrcontrol.blocks.plant import IN_PLACE_MEMBERS, plant_acceleration, plant_constants, rk4_hold_step
from mrcontrol.sampling import rk4_hold, rk4_steps

CASES = [  # (axes' up components, members)
    ([1.0], 1),
    ([1.0], IN_PLACE_MEMBERS + 3),
    ([0.0, 0.6, 0.8], 5),
    ([0.0, 0.6, 0.8], IN_PLACE_MEMBERS),
]


@pytest.mark.parametrize("up, B", CASES)
def test_the_plants_rk4_is_the_generic_hold_step_bit_for_bit(up, B):
    rng = np.random.default_rng(7)
    n = len(up)
    k = plant_constants(Bead(), Blood(), up)
    p, v = rng.normal(0, 1e-3, (n, B)), rng.normal(0, 5e-3, (n, B))
    u, v_f, d = rng.normal(0, 0.1, (n, B)), rng.normal(0, 0.05, (n, B)), rng.normal(0, 1e-9, (n, B))
    kb = k._replace(weight=np.broadcast_to(np.asarray(k.weight, dtype=float)[:, None], (n, B)))

    def f(t, x, held):
        return np.concatenate([x[n:], plant_acceleration(x[n:], held, v_f, d, kb)])

    p1, v1 = rk4_hold_step(p, v, u, v_f, d, kb, 0.002, 10)
    x = rk4_hold(f, 0.0, np.concatenate([p, v]), u, 0.002, 10)
    np.testing.assert_array_equal(x[:n], p1)
    np.testing.assert_array_equal(x[n:], v1)
    assert not np.array_equal(p1, p)


def test_the_step_constants_are_read_only_and_shared():
    a = rk4_steps(0.002, 10)
    assert a is rk4_steps(0.002, 10)
    assert [float(c) for c in a] == [0.0002, 0.0001, 0.0002 / 6.0, 2.0]
    with pytest.raises(ValueError, match="read-only"):
        a[0][...] = 1.0
