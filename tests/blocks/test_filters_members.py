"""Issue 21: the Kalman filter's and the observer's R, Q and b̄ of each member of one batch, by hand.

Members of one batch differ in the sensor (uniform or Gaussian noise, its amplitude), in Ḡ, in the
observer's own settings and in the bead. Each member's estimates are recomputed here by a filter written
out by hand from the member's own scenario: R = a²/3 (uniform ±a) or σ² (Gaussian) unless
``filter.measurement_variance`` is set, Q = q [[L⁵/20, L⁴/8, L³/6], [L⁴/8, L³/3, L²/2], [L³/6, L²/2, L]],
b̄ = 1/Ḡ (per axis) unless ``filter.input_gain`` is set, P_0 = diag(R, 1e-4, 1e2), run on the member's own
measured ``y`` (and, for the observer, its own ``u_sat``). A filter that takes any of them from another
member, or from the scenario the loop was built from, gives other estimates.
"""

import numpy as np
import pytest

import mrcontrol as mr

L = 0.002
BASE = {"simulation.duration": 0.1, "sensor.noise": "uniform", "sensor.amplitude": 1e-4, "simulation.seed": 2,
        "disturbance.force": -2.5e-6, "disturbance.start": 0.02}
#: Each member's changes from the base; member 0 is the base itself.
MEMBERS = [
    {},
    {"sensor.amplitude": 3e-4},
    {"sensor.noise": "gaussian"},
    {"sensor.noise": "gaussian", "sensor.amplitude": 5e-5},
    {"sensor.noise": "none"},                          # R at its floor, 1e-12 m²
    {"filter.measurement_variance": 2e-8},             # R set: the sensor no longer sets it
    {"filter.process_noise": 1e4},
    {"controller.Gbar": 0.0008},                       # the observer's b̄ = 1250
    {"filter.input_gain": 900.0},                      # b̄ set: Ḡ no longer sets it
    {"bead.radius": 2.5e-4, "bead.density": 7000.0},   # the plant changes, R, Q and b̄ do not
]


def hand_r(sc):
    f, s = sc.filter, sc.sensor
    if f.measurement_variance is not None:
        return f.measurement_variance
    r = {"uniform": s.amplitude**2 / 3.0, "gaussian": s.amplitude**2}.get(s.noise, 0.0)
    return max(r, 1e-12)


def hand_q(sc):
    q = sc.filter.process_noise
    return q * np.array([[L**5 / 20, L**4 / 8, L**3 / 6], [L**4 / 8, L**3 / 3, L**2 / 2], [L**3 / 6, L**2 / 2, L]])


def hand_b(sc):
    if sc.filter.input_gain is not None:
        return np.full(sc.n_axes, sc.filter.input_gain)
    return 1.0 / np.broadcast_to(np.asarray(sc.controller.Gbar, dtype=float), (sc.n_axes,))


def hand_filter(y, u_sat, sc, p0, observer):
    """The member's estimates, one axis: [p_hat, v_hat, a_hat (, d_hat)] over time."""
    F = np.array([[1.0, L, L * L / 2], [0.0, 1.0, L], [0.0, 0.0, 1.0]])
    Bv = np.array([L * L / 2, L, 0.0])
    R, Q = hand_r(sc), hand_q(sc)
    x, P, u_prev = np.array([p0, 0.0, 0.0]), np.diag([R, 1e-4, 1e2]), 0.0
    b = hand_b(sc)[0] if observer else 0.0
    out = []
    for k in range(len(y)):
        x = F @ x + Bv * b * u_prev
        P = F @ P @ F.T + Q
        K = P[:, 0] / (P[0, 0] + R)
        x = x + K * (y[k] - x[0])
        IKH = np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])
        P = IKH @ P @ IKH.T + np.outer(K, K) * R
        out.append([x[0], x[1], b * u_prev + x[2], x[2]] if observer else [x[0], x[1], x[2]])
        u_prev = u_sat[k]
    return np.array(out).T


def _batch(placement, extra=None, members=MEMBERS):
    base = mr.Scenario().updated({**BASE, **(extra or {}), "filter.placement": placement})
    scs = [base.updated(m) for m in members]
    loop = mr.build_loop(base)
    x0 = np.stack([mr.initial_state(s, loop) for s in scs], axis=1)
    params = [mr.scenario_params(s, loop.params) for s in scs]
    return scs, mr.batch_response(loop, base.simulation.times, x0, params=params)


@pytest.mark.parametrize("placement", ["kalman", "observer"])
def test_each_members_estimates_are_those_of_its_own_r_q_and_b(placement):
    scs, batch = _batch(placement)
    obs = placement == "observer"
    names = ("p_hat", "v_hat", "a_hat", "d_hat") if obs else ("p_hat", "v_hat", "a_hat")
    for i, sc in enumerate(scs):
        want = hand_filter(batch.signals["y"][0, i], batch.signals["u_sat"][0, i], sc, sc.trajectory.start[0], obs)
        for j, name in enumerate(names):
            got = batch.signals[name][0, i]
            np.testing.assert_allclose(got, want[j], rtol=1e-9, atol=1e-9 * np.max(np.abs(want[j])),
                                       err_msg=f"{placement}, member {i} {MEMBERS[i]}: {name}")


def test_the_members_differ_in_what_they_should():
    rs = [hand_r(mr.Scenario().updated({**BASE, **m})) for m in MEMBERS]
    assert rs[0] == pytest.approx(1e-8 / 3) and rs[1] == pytest.approx(9e-8 / 3)
    assert rs[2] == pytest.approx(1e-8) and rs[3] == pytest.approx(2.5e-9) and rs[4] == 1e-12 and rs[5] == 2e-8
    assert len(set(rs)) == 6 and rs[6:] == [rs[0]] * 4


def test_per_axis_gbar_gives_each_axis_its_own_b_in_two_axes():
    members = [{}, {"controller.Gbar": [0.0008, 0.0012]}, {"controller.Gbar": [0.0012, 0.0008]},
               {"sensor.noise": "gaussian", "controller.Gbar": [0.001, 0.0009]}]
    scs, batch = _batch("observer", {"trajectory.preset": "thesis-2d"}, members)
    for i, sc in enumerate(scs):
        for axis in range(2):
            one = sc.updated({"controller.Gbar": float(hand_b(sc)[axis]) ** -1})
            want = hand_filter(batch.signals["y"][axis, i], batch.signals["u_sat"][axis, i], one,
                               sc.trajectory.start[axis], True)
            for j, name in enumerate(("p_hat", "v_hat", "a_hat", "d_hat")):
                np.testing.assert_allclose(batch.signals[name][axis, i], want[j], rtol=1e-9,
                                           atol=1e-9 * np.max(np.abs(want[j])),
                                           err_msg=f"member {i} {members[i]}, axis {axis}: {name}")
