"""The bead model (eq. 3-1): acceleration, the RK4 zero-order-hold step, both blocks, and the sub-step
convergence test that chose DEFAULT_SUBSTEPS."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import mrcontrol as mc
from mrcontrol.blocks.physics import Bead, Blood, apparent_weight, drag_force
from mrcontrol.blocks.plant import (
    DEFAULT_SUBSTEPS,
    PLANT_NAME,
    PlantConstants,
    continuous_plant,
    plant_acceleration,
    plant_constants,
    plant_kernel,
    plant_parameters,
    rk4_hold_step,
    sampled_plant,
)

L = 0.002
K = plant_constants(Bead(), Blood(), [1.0])
#: The plant blocks' arguments for the default bead and blood, vertical vessel.
BB = (Bead(), Blood(), [1.0])
VM = Bead().volume * Bead().magnetization          # 2.2054e-4 N/(T/m)


def test_plant_constants_of_the_thesis():
    assert K.mass == pytest.approx(9.048e-7, rel=1e-4)
    assert K.force_gain == pytest.approx(1.1309733552923e-10 * 1.95e6, rel=1e-12)
    np.testing.assert_allclose(K.weight, [apparent_weight(300e-6, 8000, 1060)], rtol=1e-15)
    assert (K.radius, K.fluid_density, K.viscosity, K.drag_scale) == (300e-6, 1060.0, 5e-3, 1.0)
    k2 = plant_constants(Bead(), Blood(), [0.0, 1.0])
    np.testing.assert_array_equal(k2.weight, [0.0, K.weight[0]])


@pytest.mark.parametrize("g, up", [
    (None, [1.0]),
    (9.81 / 2, [0.0, 1.0]),
    (None, np.array([0.0, 1.0], dtype=np.float32)),            # a float32 up is used in double precision
])
def test_plant_constants_hand_values(g, up):
    # m = 8000 · 4/3 π r³ = 9.0478e-7 kg, V M = 1.1310e-10 · 1.95e6 = 2.2054e-4 N/(T/m),
    # W_a = V (8000 - 1060) g along up; made here, not at import, so that every call is checked.
    k = plant_constants(Bead(), Blood(), up) if g is None else plant_constants(Bead(), Blood(), up, g)
    volume = 4.0 / 3.0 * np.pi * 300e-6**3
    assert k.mass == pytest.approx(8000.0 * volume, rel=1e-12)
    assert k.force_gain == pytest.approx(volume * 1.95e6, rel=1e-12)
    w = volume * 6940.0 * (9.81 if g is None else g)
    assert k.weight.dtype == np.float64
    np.testing.assert_allclose(k.weight, w * np.asarray(up, dtype=float), rtol=1e-14, atol=0)


def test_acceleration_hand_calculation():
    # a = (V M u - F_d(v - v_f) - W_a + d) / m with u = 0.05, v = 0.01, v_f = -0.02, d = -1e-6.
    v, u, vf, d = 0.01, 0.05, -0.02, -1e-6
    fd = drag_force([v - vf], 300e-6, 1060.0, 5e-3)[0]
    w = apparent_weight(300e-6, 8000.0, 1060.0)
    expected = (VM * u - fd - w + d) / Bead().mass
    got = plant_acceleration(np.array([v]), np.array([u]), np.array([vf]), np.array([d]), K)
    assert got[0] == pytest.approx(expected, rel=1e-14)
    # Free fall in still blood, at rest: -W_a/m = -(1 - 1060/8000) g = -8.50 m/s².
    a0 = plant_acceleration(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), K)[0]
    assert a0 == pytest.approx(-(1 - 1060 / 8000) * 9.81, rel=1e-12)


@pytest.mark.parametrize("v_f", [-0.1, -0.045, 0.0, 0.01, 0.1])
def test_force_balance_gives_zero_acceleration(v_f):
    # Bead at rest (v = 0) in a constant flow v_f along z: Δv = -v_f, so it needs
    # u = (W_a + F_d(-v_f)) / (V M). At the flow peak (v_f = -0.1) that is
    # (7.700 + 5.396) µN / 2.2054e-4 = 59.4 mT/m.
    w = apparent_weight(300e-6, 8000.0, 1060.0)
    u = (w + drag_force([-v_f], 300e-6, 1060.0, 5e-3)[0]) / VM
    args = (np.zeros(1), np.array([u]), np.array([v_f]), np.zeros(1), K)
    assert plant_acceleration(*args)[0] == pytest.approx(0.0, abs=1e-9)
    p, v = rk4_hold_step(np.array([0.004]), *args, L)
    assert p[0] == pytest.approx(0.004, abs=1e-15)
    assert v[0] == pytest.approx(0.0, abs=1e-12)
    if v_f == -0.1:
        assert u == pytest.approx(0.0594, rel=2e-3)


CASES = [
    # (p0, v0), (u, v_f, d): held inputs of one period; smooth: Δv stays away from 0
    ((0.0, 0.0), (0.07, -0.1, 0.0), True),              # lifting against the peak flow
    ((0.003, 0.0125), (0.05, -0.02, -2.5e-6), True),    # moving up with the disturbance
    ((0.01, -0.01), (0.0635, -0.045, 0.0), True),
    # Sinking from rest in still blood: Δv starts at 0, where the drag's |Δv|^(3/2) term is not C²,
    # so RK4 drops to about third order (error ratio ~8 per halving) and the error is larger.
    ((0.0, 0.0), (0.0, 0.0, 0.0), False),
]


@pytest.mark.parametrize("x0, inputs, smooth", CASES)
def test_sampled_plant_matches_continuous_plant_over_one_period(x0, inputs, smooth):
    cont = continuous_plant(*BB, 1)
    assert cont.dt == 0
    sol = solve_ivp(lambda t, x: cont.dynamics(t, x, inputs), (0.0, L), x0, method="DOP853",
                    rtol=1e-13, atol=1e-18)
    exact = sol.y[:, -1]
    errors = {}
    for n in sorted({1, 2, 4, 32, DEFAULT_SUBSTEPS}):
        samp = sampled_plant(*BB, 1, L, n_substeps=n)
        assert samp.dt == L
        errors[n] = np.abs(samp.dynamics(0.0, x0, inputs) - exact)
    # 32 sub-steps agree with the tight-tolerance integration to 3e-14 m and 1e-11 m/s.
    assert errors[32][0] < 3e-14 and errors[32][1] < 1e-11, errors
    # The default: within 2e-11 m and 3e-9 m/s per period (2e-10 m and 6e-8 m/s from Δv = 0).
    tol_p, tol_v = (2e-11, 3e-9) if smooth else (2e-10, 6e-8)
    d = errors[DEFAULT_SUBSTEPS]
    assert d[0] < tol_p and d[1] < tol_v, errors
    # Classical RK4 is fourth order: halving h divides the error by about 16 (about 8 when not C²).
    lo, hi = (12, 20) if smooth else (6, 12)
    assert lo < errors[1][1] / errors[2][1] < hi, errors
    assert lo < errors[2][1] / errors[4][1] < hi, errors
    # Output is the state, no feedthrough.
    samp = sampled_plant(*BB, 1, L)
    np.testing.assert_array_equal(samp.output(0.0, x0, inputs), x0)


def test_plant_block_signals():
    for blk in (continuous_plant(Bead(), Blood(), [0, 1], 2), sampled_plant(Bead(), Blood(), [0, 1], 2, L)):
        assert blk.state_labels == ["p[0]", "p[1]", "v[0]", "v[1]"]
        assert blk.output_labels == ["p[0]", "p[1]", "v[0]", "v[1]"]
        assert blk.input_labels == ["u[0]", "u[1]", "v_f[0]", "v_f[1]", "d[0]", "d[1]"]


@pytest.mark.parametrize("make, default", [(continuous_plant, PLANT_NAME), (sampled_plant, "plant")])
def test_plant_block_names(make, default):
    args = (*BB, 1) if make is continuous_plant else (*BB, 1, L)
    assert make(*args).name == default
    assert make(*args, name="bead").name == "bead"


@pytest.mark.parametrize("dt", [None, L])
def test_plant_has_no_feedthrough(dt):
    # The output is the state: no input reaches it directly (the batched runner orders blocks by this).
    kern = plant_kernel(*BB, 1, dt)
    assert kern.direct == ()
    assert kern.direct_inputs() == []


def test_plant_blocks_keep_batched_constants():
    # A batch of 3 beads (weight of shape (n_axes, B) = (1, 3)): the blocks' kernels step all members,
    # as rk4_hold_step and plant_acceleration do.
    ks = [plant_constants(Bead(radius=r), Blood(), [1.0]) for r in (100e-6, 300e-6, 500e-6)]
    kb = PlantConstants(
        mass=np.array([k.mass for k in ks]), force_gain=np.array([k.force_gain for k in ks]),
        radius=np.array([100e-6, 300e-6, 500e-6]), fluid_density=1060.0, viscosity=5e-3, drag_scale=1.0,
        weight=np.stack([k.weight for k in ks], axis=-1))
    x = np.array([[0.0, 0.001, 0.002], [0.01, 0.0, -0.01]])
    u = np.array([[0.05, 0.06, 0.07], [-0.1, 0.0, 0.02], [0.0, 1e-6, -1e-6]])
    p, v = rk4_hold_step(x[:1], x[1:], u[:1], u[1:2], u[2:], kb, L)
    pb = plant_parameters(kb)
    np.testing.assert_array_equal(sampled_plant(*BB, 1, L).kernel.update(0.0, x, u, pb), np.concatenate([p, v]))
    a = plant_acceleration(x[1:], u[:1], u[1:2], u[2:], kb)
    np.testing.assert_array_equal(continuous_plant(*BB, 1).kernel.update(0.0, x, u, pb),
                                  np.concatenate([x[1:], a]))
    assert np.all(np.diff(a[0]) != 0)                 # the members really differ


def test_sampled_plant_runs_rk4_hold_step():
    k2 = plant_constants(Bead(), Blood(), [0.0, 1.0])
    blk = sampled_plant(Bead(), Blood(), [0.0, 1.0], 2, L, n_substeps=3)
    x0 = np.array([0.001, 0.002, 0.003, -0.004])
    u = np.array([0.01, 0.06, 0.0, -0.08, 1e-6, -2e-6])
    p, v = rk4_hold_step(x0[:2], x0[2:], u[:2], u[2:4], u[4:], k2, L, 3)
    np.testing.assert_array_equal(blk.dynamics(0.0, x0, u), np.concatenate([p, v]))


def test_continuous_plant_dynamics_is_eq_3_1():
    cont = continuous_plant(*BB, 1)
    x, u = [0.002, 0.01], [0.05, -0.02, -1e-6]
    a = plant_acceleration(np.array([0.01]), np.array([0.05]), np.array([-0.02]), np.array([-1e-6]), K)
    np.testing.assert_allclose(cont.dynamics(0.0, x, u), [0.01, a[0]], rtol=1e-15)


@pytest.mark.slow
def test_convergence_of_the_substeps_over_the_thesis_run(thesis_run):
    """THE CONVERGENCE TEST: DEFAULT_SUBSTEPS is within 1e-9 m of a 32-sub-step reference over 5 s."""
    assert mc.Scenario().simulation.substeps == DEFAULT_SUBSTEPS   # thesis_run uses the default
    p_default = mc.signal(thesis_run.response, "p")
    p = {k: mc.signal(mc.simulate(mc.Scenario().updated({"simulation.substeps": k})).response, "p")
         for k in (1, 32)}
    assert p_default.shape == p[32].shape == (1, 2501)
    diff = {k: float(np.max(np.abs(p[k] - p[32]))) for k in (1,)}
    diff[DEFAULT_SUBSTEPS] = float(np.max(np.abs(p_default - p[32])))
    msg = (f"max |p - p_32| over 5 s: 1 sub-step {diff[1]:.3e} m, "
           f"{DEFAULT_SUBSTEPS} sub-steps (default) {diff[DEFAULT_SUBSTEPS]:.3e} m")
    print(msg)
    assert diff[DEFAULT_SUBSTEPS] < 1e-9, msg
    # The test can tell the sub-step counts apart: one sub-step is measurably worse.
    assert diff[1] > diff[DEFAULT_SUBSTEPS], msg


@pytest.mark.slow
def test_the_readme_substep_figures():
    """The README's convergence figures, to their two digits: largest |p - p_32| over the 5 s thesis run
    is 1.7e-8 m with 1 sub-step, 9.8e-10 with 2, 1.9e-10 with 3 and 5.9e-11 with 4 (batched runner)."""
    p = {k: mc.simulate_batch([mc.Scenario().updated({"simulation.substeps": k})]).signals["p"][:, 0]
         for k in (1, 2, 3, 4, 32)}
    quoted = {1: 1.7e-8, 2: 9.8e-10, 3: 1.9e-10, 4: 5.9e-11}
    for k, value in quoted.items():
        assert float(np.max(np.abs(p[k] - p[32]))) == pytest.approx(value, rel=0.03), k
    # 2 sub-steps meet 1e-9 m only just (98 % of it); 3, the default, meet it five times over.


@given(u=st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4),
       vf=st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4),
       radius=st.lists(st.floats(100e-6, 500e-6), min_size=4, max_size=4))
def test_rk4_hold_step_batch_equals_separate_calls(u, vf, radius):
    B = 4
    beads = [Bead(radius=r) for r in radius]
    ks = [plant_constants(b, Blood(), [1.0]) for b in beads]
    kb = PlantConstants(
        mass=np.array([k.mass for k in ks]), force_gain=np.array([k.force_gain for k in ks]),
        radius=np.array(radius), fluid_density=1060.0, viscosity=5e-3, drag_scale=1.0,
        weight=np.stack([k.weight for k in ks], axis=-1))       # (1, B)
    p0 = np.linspace(0.0, 0.003, B)[None, :]
    v0 = np.linspace(-0.01, 0.02, B)[None, :]
    ub, vfb, db = np.array(u)[None, :], np.array(vf)[None, :], np.full((1, B), -1e-6)
    pb, vb = rk4_hold_step(p0, v0, ub, vfb, db, kb, L)
    assert pb.shape == vb.shape == (1, B)
    for i in range(B):
        ps, vs = rk4_hold_step(p0[:, i], v0[:, i], ub[:, i], vfb[:, i], db[:, i], ks[i], L)
        np.testing.assert_allclose([pb[0, i], vb[0, i]], [ps[0], vs[0]], rtol=1e-13, atol=1e-18)


def test_rk4_hold_step_batch_over_u_only():
    u = np.array([[0.0, 0.03, 0.0635, 0.09]])
    z = np.zeros((1, 4))
    pb, vb = rk4_hold_step(z, z, u, z - 0.1, z, K, L)
    for i in range(4):
        ps, vs = rk4_hold_step(np.zeros(1), np.zeros(1), u[:, i], np.array([-0.1]), np.zeros(1), K, L)
        assert pb[0, i] == pytest.approx(ps[0], rel=1e-14, abs=1e-20)
        assert vb[0, i] == pytest.approx(vs[0], rel=1e-14, abs=1e-20)
    # More lift gives a higher bead: the batch members really differ.
    assert np.all(np.diff(pb[0]) > 0)


def test_the_plant_computes_the_magnetic_force_with_physics_magnetic_force(monkeypatch):
    from mrcontrol.blocks import physics, plant
    calls = []

    def spy(*args):                                 # the unchecked formula of physics.magnetic_force
        calls.append(args)
        return physics.unchecked_magnetic_force(*args)

    monkeypatch.setattr(plant, "unchecked_magnetic_force", spy)
    v, u = np.array([[0.01], [-0.02]]), np.array([[0.05], [0.03]])
    vf, d = np.array([[0.0], [-0.05]]), np.array([[0.0], [1e-6]])
    k = plant_constants(Bead(), Blood(), [0.0, 1.0])
    k = k._replace(weight=k.weight[:, None])        # a column, as the blocks use it
    a = plant_acceleration(v, u, vf, d, k)
    assert calls
    # Bit-identical to V M u written out: (V M u - W_a ẑ + d) / m - F_d / m, the drag's coefficients
    # divided by m once.
    im, c = 1.0 / k.mass, k.drag
    per_mass = c._replace(stokes=c.stokes * im, form=c.form * im, newton=c.newton * im,
                          form_per_root=c.form_per_root * im)
    expected = (k.force_gain * u - k.weight + d) * im - physics.drag_from_coefficients(v - vf, per_mass)
    np.testing.assert_array_equal(a, expected)
    calls.clear()
    sampled_plant(Bead(), Blood(), [0.0, 1.0], 2, L).dynamics(0.0, [0.0, 0.0, 0.0, 0.0],
                                                              [0.05, 0.03, 0.0, 0.0, 0.0, 0.0])
    assert len(calls) == 1                          # once per period: the held force


@pytest.mark.parametrize("dt", [None, L])
def test_plant_kernel_default_p_is_its_prepared_parameters(dt):
    # Calling the kernel without p uses the values it was built with, as prepared() makes them.
    k = plant_kernel(Bead(radius=2e-4), Blood(viscosity=4e-3), [1.0], 1, dt)
    x, u = np.array([[1e-4], [2e-3]]), np.array([[0.03], [-0.045], [1e-7]])
    np.testing.assert_array_equal(k.update(0.0, x, u), k.update(0.0, x, u, k.prepared()))
    assert not np.array_equal(k.update(0.0, x, u), k.update(0.0, x, u, k.prepared({"bead.radius": 3e-4})))



def test_plant_parameters_hold_the_drag_and_the_drag_per_unit_mass():
    from mrcontrol.blocks.physics import drag_coefficients
    k = plant_constants(Bead(radius=4e-4), Blood(viscosity=4e-3), [1.0])
    p = plant_parameters(k)
    c = drag_coefficients(4e-4, Blood().density, 4e-3)
    assert p.drag == c and p.inv_mass == 1.0 / k.mass
    m = k.mass
    for name in ("stokes", "form", "newton", "form_per_root"):
        assert getattr(p.drag_per_mass, name) == pytest.approx(getattr(c, name) / m, rel=1e-14), name
    assert (p.drag_per_mass.reynolds_root, p.drag_per_mass.inverse_root) == (c.reynolds_root, c.inverse_root)
    assert c.form_per_root == pytest.approx(c.form / c.reynolds_root) and c.inverse_root == 1.0 / c.reynolds_root


@pytest.mark.parametrize("n_axes, B, shared_flow", [(1, 300, True), (1, 300, False), (3, 257, True), (2, 5, False)])
def test_the_rk4_in_place_and_with_new_arrays_give_the_same_bits(monkeypatch, n_axes, B, shared_flow):
    # From plant.IN_PLACE_MEMBERS members on the RK4 works in a workspace; both ways are the same
    # operations in the same order. Force each way on the same members and compare every bit.
    from mrcontrol.blocks import plant
    up = np.eye(n_axes)[-1]
    k = plant.plant_kernel(Bead(), Blood(), up, n_axes, L)
    rng = np.random.default_rng(n_axes + B)
    x = np.concatenate([rng.normal(0.0, 1e-3, (n_axes, B)), rng.normal(0.0, 2e-2, (n_axes, B))])
    v_f = np.full((n_axes, 1), 0.01) if shared_flow else rng.normal(0.0, 0.02, (n_axes, B))
    u = np.concatenate([rng.normal(0.0, 0.05, (n_axes, B)), np.broadcast_to(v_f, (n_axes, B)),
                        np.full((n_axes, B), -1e-6)])
    results = {}
    for threshold in (1, 10**9):
        monkeypatch.setattr(plant, "IN_PLACE_MEMBERS", threshold)
        results[threshold] = k.update(0.0, x, u, k.prepared())
    assert results[1].shape == (2 * n_axes, B)
    np.testing.assert_array_equal(results[1], results[10**9])
    assert np.all(results[1] != x)                                          # it moved


def test_the_plant_parameters_hold_the_drag_per_mass_as_arrays_and_a_batch_stacks_them():
    # 0-d arrays (faster operands than numbers), the per-mass values; members with other beads stack
    # them into one value per member
    from mrcontrol.blocks import plant
    from mrcontrol.blocks.kernel import stack_members
    ps = [plant.plant_parameters(plant_constants(Bead(radius=r), Blood(), [1.0])) for r in (200e-6, 300e-6)]
    for p in ps:
        assert all(type(f) is np.ndarray and f.ndim == 0 for f in p.drag_per_mass)
        assert float(p.drag_per_mass.stokes) == pytest.approx(float(p.drag.stokes) * float(p.inv_mass), rel=1e-15)
    batch = stack_members(ps)
    np.testing.assert_array_equal(batch.drag_per_mass.newton, [float(p.drag_per_mass.newton) for p in ps])


def test_the_rk4_works_in_place_from_in_place_members_on(monkeypatch):
    from mrcontrol.blocks import plant
    calls = []
    original = plant._rk4_in_place
    monkeypatch.setattr(plant, "_rk4_in_place", lambda *a: calls.append(a[-2][0].shape) or original(*a))
    k = plant.plant_kernel(Bead(), Blood(), [1.0], 1, L)
    for B in (plant.IN_PLACE_MEMBERS - 1, plant.IN_PLACE_MEMBERS, 1):
        k.update(0.0, np.zeros((2, B)), np.zeros((3, B)), k.prepared())
    assert len(calls) == 1 and plant.IN_PLACE_MEMBERS == 256
    k.update(0.0, np.zeros(2), np.zeros(3), k.prepared())                   # 1-D: one member
    assert len(calls) == 1


@pytest.mark.parametrize("wide", ["p", "v", "u", "v_f", "d", "radius", "drag_scale"])
def test_the_rk4_in_place_takes_its_shape_from_every_operand(monkeypatch, wide):
    # one operand has 300 members, the others one: both ways of the RK4 broadcast to (1, 300), alike
    from mrcontrol.blocks import plant
    B = 300
    col = {"p": 1e-3, "v": -0.01, "u": 0.02, "v_f": 0.005, "d": -1e-6}
    args = {k: np.full((1, 1), x) for k, x in col.items()}
    if wide in col:
        args[wide] = col[wide] * np.linspace(0.5, 1.5, B)[None, :]
        k = plant_constants(Bead(), Blood(), [1.0])
    else:                  # other beads, or other drag (the same weight: only the drag coefficients differ)
        ks = ([plant_constants(Bead(radius=r), Blood(), [1.0]) for r in np.linspace(200e-6, 400e-6, B)]
              if wide == "radius" else
              [plant_constants(Bead(), Blood(drag_scale=f), [1.0]) for f in np.linspace(0.5, 2.0, B)])
        from mrcontrol.blocks.kernel import stack_members
        k = stack_members([plant.plant_parameters(c) for c in ks]).constants
    got = {}
    for threshold in (1, 10**9):
        monkeypatch.setattr(plant, "IN_PLACE_MEMBERS", threshold)
        got[threshold] = np.concatenate(plant.rk4_hold_step(args["p"], args["v"], args["u"], args["v_f"],
                                                            args["d"], k, L))
    assert got[1].shape == (2, B)
    np.testing.assert_array_equal(got[1], got[10**9])
