"""Bead and blood physics: the thesis's derived constants and the drag law (readings 3, 18)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import mrcontrol as mc
from mrcontrol.blocks.physics import (
    Bead,
    Blood,
    apparent_weight,
    bead_mass,
    bead_volume,
    drag_coefficients,
    drag_force,
    drag_from_coefficients,
    magnetic_force,
    reynolds_number,
)
from mrcontrol.errors import ParameterError

R, RHO_R, RHO_F, ETA, M = 300e-6, 8000.0, 1060.0, 5e-3, 1.95e6


def test_bead_volume_and_mass_match_errata_constants():
    # V = 4/3 π (3e-4)³ = 4/3 π 2.7e-11 = 1.1310e-10 m³; m = 8000 V = 9.048e-7 kg (reading 25).
    assert bead_volume(R) == pytest.approx(1.131e-10, rel=1e-3)
    assert bead_volume(R) == pytest.approx(4.0 / 3.0 * math.pi * 2.7e-11, rel=1e-12)
    assert bead_mass(R, RHO_R) == pytest.approx(9.048e-7, rel=1e-4)
    assert Bead().volume == pytest.approx(1.131e-10, rel=1e-3)
    assert Bead().mass == pytest.approx(9.048e-7, rel=1e-4)


def test_apparent_weight_matches_eq_3_14():
    # Eq. 3-14 prints W_a = 7.69e-6 N. The code uses g = 9.81, which gives
    # 1.13097e-10 * 6940 * 9.81 = 7.6998e-6 N, i.e. 0.13 % above the printed (truncated) value;
    # rel=2e-3 accepts that rounding of the printed figure but nothing larger.
    w = apparent_weight(R, RHO_R, RHO_F)
    assert w == pytest.approx(7.69e-6, rel=2e-3)
    assert w == pytest.approx(1.1309733552923e-10 * 6940.0 * 9.81, rel=1e-10)
    assert mc.GRAVITY == 9.81
    # g is a parameter: halving it halves the weight.
    assert apparent_weight(R, RHO_R, RHO_F, g=9.81 / 2) == pytest.approx(w / 2, rel=1e-12)


def test_drag_matches_eq_3_14_at_peak_relative_speed():
    # Reading 1: a 100 mm/s flow against a bead rising at 12.5 mm/s -> |Δv| = 112.5 mm/s -> 6.32e-6 N.
    f = drag_force([0.1125], R, RHO_F, ETA)
    assert f.shape == (1,)
    assert f[0] == pytest.approx(6.32e-6, rel=1e-3)


def test_drag_hand_calculation():
    # Re = 2*1060*0.1*3e-4/5e-3 = 12.72; C_d Re expanded:
    # coef = 6π η r + ½ ρ_f π r² |Δv| (6/(1+√Re) + 0.4)
    dv = 0.1
    re = 2 * 1060 * 0.1 * 3e-4 / 5e-3
    assert reynolds_number(dv, R, RHO_F, ETA) == pytest.approx(12.72, rel=1e-12)
    stokes = 6 * math.pi * 5e-3 * 3e-4 * dv                         # 2.827e-6 N
    inertial = 0.5 * 1060 * math.pi * 9e-8 * dv * dv * (6 / (1 + math.sqrt(re)) + 0.4)
    assert drag_force([dv], R, RHO_F, ETA)[0] == pytest.approx(stokes + inertial, rel=1e-12)
    # And it equals the textbook ½ ρ A C_d v² with C_d = 24/Re + 6/(1+√Re) + 0.4 (eq. 3-4).
    cd = 24 / re + 6 / (1 + math.sqrt(re)) + 0.4
    assert drag_force([dv], R, RHO_F, ETA)[0] == pytest.approx(0.5 * 1060 * math.pi * 9e-8 * cd * dv**2,
                                                                rel=1e-12)


@pytest.mark.parametrize("scale", [None, 1.0, 1.2])
def test_drag_coefficients_hand_values(scale):
    # stokes = 6π η r, form = 6 · ½ ρ_f π r², newton = 0.4 · ½ ρ_f π r², all times the scale (default 1);
    # reynolds_root = √(2 ρ_f r / η) = √(2·1060·3e-4/5e-3) = √127.2, whatever the scale.
    c = drag_coefficients(R, RHO_F, ETA) if scale is None else drag_coefficients(R, RHO_F, ETA, scale)
    s = 1.0 if scale is None else scale
    half_rho_area = 0.5 * 1060 * math.pi * 9e-8
    assert c.stokes == pytest.approx(s * 6 * math.pi * 5e-3 * 3e-4, rel=1e-12)
    assert c.form == pytest.approx(s * 6 * half_rho_area, rel=1e-12)
    assert c.newton == pytest.approx(s * 0.4 * half_rho_area, rel=1e-12)
    assert c.reynolds_root == pytest.approx(math.sqrt(127.2), rel=1e-12)


def test_1d_drag_is_finite_where_the_squared_speed_overflows():
    # One axis: the speed is |Δv|, never √(Δv²). At 1e155 m/s, Δv² overflows to inf, the force does not:
    # Δv (6π η r + Δv (6 · ½ ρ_f π r² / (1 + √Re) + 0.4 · ½ ρ_f π r²)) ≈ 5.99e305 N.
    dv = 1e155
    half_rho_area = 0.5 * 1060 * math.pi * 9e-8
    root_re = math.sqrt(127.2) * math.sqrt(dv)
    stokes, form, newton = 6 * math.pi * 5e-3 * 3e-4, 6 * half_rho_area, 0.4 * half_rho_area
    expected = dv * (stokes + dv * (form / (1 + root_re) + newton))
    f = drag_force([dv], R, RHO_F, ETA)[0]
    assert np.isfinite(f)
    assert f == pytest.approx(expected, rel=1e-12)


def test_drag_is_finite_and_stokes_like_at_zero_relative_speed():
    assert drag_force([0.0], R, RHO_F, ETA)[0] == 0.0
    assert drag_force(np.zeros((2, 3)), R, RHO_F, ETA).tolist() == [[0.0] * 3] * 2
    # Slope at 0 is the Stokes coefficient 6π η r (the 24/Re term of C_d).
    eps = 1e-12
    assert drag_force([eps], R, RHO_F, ETA)[0] / eps == pytest.approx(6 * math.pi * ETA * R, rel=1e-4)


def test_drag_scale_multiplies_the_whole_force():
    f1 = drag_force([0.05], R, RHO_F, ETA)
    f12 = drag_force([0.05], R, RHO_F, ETA, drag_scale=1.2)
    assert f12[0] == pytest.approx(1.2 * f1[0], rel=1e-14)


# No subnormals: coef * 5e-324 underflows to 0, a float artefact, not physics.
speeds = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False, allow_subnormal=False)
# For the 2-D norm, keep components away from the range where dv*dv underflows (|dv| < 1e-154 m/s,
# physically meaningless); zero stays in.
components = st.one_of(st.just(0.0), st.floats(1e-9, 2.0), st.floats(-2.0, -1e-9))


@given(dv=speeds)
def test_drag_is_odd_and_finite(dv):
    f = drag_force([dv], R, RHO_F, ETA)[0]
    assert np.isfinite(f)
    assert drag_force([-dv], R, RHO_F, ETA)[0] == -f
    assert np.sign(f) == np.sign(dv)


@given(a=speeds, b=speeds)
def test_drag_is_monotone(a, b):
    lo, hi = sorted((a, b))
    assert drag_force([lo], R, RHO_F, ETA)[0] <= drag_force([hi], R, RHO_F, ETA)[0]


@given(dx=components, dz=components)
def test_2d_drag_uses_the_norm_of_the_relative_velocity(dx, dz):
    dv = np.array([dx, dz])
    f = drag_force(dv, R, RHO_F, ETA)
    speed = math.hypot(dx, dz)
    f1 = drag_force([speed], R, RHO_F, ETA)[0]
    assert np.linalg.norm(f) == pytest.approx(f1, rel=1e-12, abs=1e-300)
    # Parallel to dv: the 2-D cross product vanishes and the dot product is |f||dv|.
    assert f[0] * dz - f[1] * dx == pytest.approx(0.0, abs=1e-12 * max(f1 * speed, 1e-300))
    assert f @ dv == pytest.approx(f1 * speed, rel=1e-12, abs=1e-300)


def test_2d_drag_is_not_per_axis_drag():
    # With per-axis |Δv| the x-component would be drag_1d(0.03); with the norm it is larger.
    f = drag_force([[0.03], [0.04]], R, RHO_F, ETA)
    coef = drag_force([0.05], R, RHO_F, ETA)[0] / 0.05
    assert f[:, 0] == pytest.approx([coef * 0.03, coef * 0.04], rel=1e-12)
    assert f[0, 0] > drag_force([0.03], R, RHO_F, ETA)[0] * 1.01


def test_2d_drag_takes_the_norm_per_batch_member():
    # Three 2-D members with speeds 0.05, 0.1 and 0.1 m/s: each column is its own drag, along its own dv.
    dv = np.array([[0.03, 0.0, -0.06], [0.04, 0.1, 0.08]])
    f = drag_force(dv, R, RHO_F, ETA)
    assert f.shape == (2, 3)
    for j, speed in enumerate([0.05, 0.1, 0.1]):
        coef = drag_force([speed], R, RHO_F, ETA)[0] / speed
        assert f[:, j] == pytest.approx(coef * dv[:, j], rel=1e-12)


def test_single_precision_inputs_are_computed_in_double():
    # float32 inputs are converted to float64 first: the results equal those of the same values as doubles.
    r32, u32 = np.float32(3e-4), np.float32(0.0635)
    dv32 = np.array([[0.1], [-0.07]], dtype=np.float32)
    r, u, dv = float(r32), float(u32), dv32.astype(float)
    v = bead_volume(r32)
    assert v.dtype == np.float64
    assert v == pytest.approx(4.0 / 3.0 * math.pi * r**3, rel=1e-15)
    fm = magnetic_force(u32, 2.0, 1.0)
    assert fm.dtype == np.float64
    assert fm == pytest.approx(2.0 * u, rel=1e-15)
    for rows in (slice(0, 1), slice(0, 2)):      # the 1-axis and the 2-axis path
        f = drag_force(dv32[rows], R, RHO_F, ETA)
        assert f.dtype == np.float64
        np.testing.assert_allclose(f, drag_force(dv[rows], R, RHO_F, ETA), rtol=1e-15, atol=0)


def test_drag_broadcasts_over_batched_parameters():
    dv = np.array([[0.01, 0.05, 0.1]])                 # (n_axes=1, batch=3)
    radius = np.array([100e-6, 300e-6, 500e-6])
    batch = drag_force(dv, radius, RHO_F, ETA)
    single = [drag_force([dv[0, i]], radius[i], RHO_F, ETA)[0] for i in range(3)]
    assert batch.shape == (1, 3)
    np.testing.assert_allclose(batch[0], single, rtol=1e-14)


@pytest.mark.parametrize("dv, radius", [
    (np.array([[0.01, -0.05, 0.1]]), 300e-6),                                  # one axis, a batch of 3
    (np.array([[0.01, -0.05, 0.1]]), np.array([100e-6, 300e-6, 500e-6])),     # batched coefficients
    (np.array([[0.01, -0.05], [0.02, 0.0], [-0.03, 0.04]]), 300e-6),          # three axes
])
def test_drag_written_in_place_equals_the_new_array(dv, radius):
    # out= runs the formula in the given array: the same bits as a new one, in that very array
    c = drag_coefficients(radius, RHO_F, ETA)
    out = np.full(np.broadcast(dv, *c).shape, np.nan)
    got = drag_from_coefficients(dv, c, out=out)
    assert got is out
    np.testing.assert_array_equal(out, drag_from_coefficients(dv, c))
    np.testing.assert_array_equal(out, drag_force(dv, radius, RHO_F, ETA))
    speed = np.sqrt(np.sum(dv * dv, axis=0))
    expected = dv * (c.stokes + speed * (c.form / (1.0 + c.reynolds_root * np.sqrt(speed)) + c.newton))
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=0)


def test_tdc_gain_and_magnetic_force():
    # True TDC gain m/(V M) = ρ_r / M = 8000 / 1.95e6 = 4.1026e-3 (T/m)/(m/s²).
    assert Bead().tdc_gain == pytest.approx(4.10e-3, rel=1e-3)
    assert Bead().tdc_gain == pytest.approx(Bead().mass / (Bead().volume * M), rel=1e-12)
    # Eq. 3-15: 14e-6 N / (M V) = 0.0635 T/m (no µ0, reading 3): F_m(0.0635) ≈ 14e-6 N.
    assert magnetic_force(0.0635, Bead().volume, M) == pytest.approx(14.0e-6, rel=2e-3)
    # Eq. 3-14 + 3-15: W_a + F_d(112.5 mm/s) over V M is 63.5 mT/m.
    need = (apparent_weight(R, RHO_R, RHO_F) + drag_force([0.1125], R, RHO_F, ETA)[0]) / (Bead().volume * M)
    assert need == pytest.approx(0.0635, rel=2e-3)


def test_defaults_are_table_3_1():
    b, bl = Bead(), Blood()
    assert (b.radius, b.density, b.magnetization) == (300e-6, 8000.0, 1.95e6)
    assert (bl.viscosity, bl.density, bl.drag_scale) == (5e-3, 1060.0, 1.0)


@pytest.mark.parametrize("cls, kwargs, text", [
    (Bead, dict(radius=1, density=8000, magnetization=2_000_000),
     "Bead(radius=1.0, density=8000.0, magnetization=2000000.0)"),
    (Blood, dict(viscosity=1, density=1000, drag_scale=2),
     "Blood(viscosity=1.0, density=1000.0, drag_scale=2.0)"),
])
def test_parameters_are_stored_as_floats(cls, kwargs, text):
    obj = cls(**kwargs)
    assert repr(obj) == text
    assert [type(getattr(obj, name)) for name in kwargs] == [float] * 3


@pytest.mark.parametrize("cls, field, value, pattern", [
    (Bead, "radius", 0.0, r"bead\.radius = 0\.0: must be >= 1e-07"),
    (Bead, "radius", -1e-4, r"bead\.radius = -0\.0001: must be >= 1e-07"),
    (Bead, "density", -5.0, r"bead\.density = -5\.0: must be >= 0\.001 and <= 100000"),
    (Bead, "magnetization", 0, r"bead\.magnetization = 0\.0: must be > 0"),
    (Blood, "viscosity", 0.0, r"blood\.viscosity = 0\.0: must be >= 1e-06 and <= 1e\+06"),
    (Blood, "density", -1.0, r"blood\.density = -1\.0: must be >= 0\.001 and <= 100000"),
    (Blood, "drag_scale", -0.1, r"blood\.drag_scale = -0\.1: must be >= 0"),
    (Bead, "radius", float("nan"), r"bead\.radius = nan: must be finite"),
    (Bead, "radius", "3e-4", r"bead\.radius = '3e-4': must be a real number"),
    (Blood, "viscosity", True, r"blood\.viscosity = True: must be a real number"),
])
def test_bad_physical_parameters_rejected(cls, field, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        cls(**{field: value})


def test_reynolds_number_is_not_on_the_model_path(monkeypatch):
    # The drag uses √Re = reynolds_root √|Δv|, made once; reynolds_number is for reports only.
    from mrcontrol.blocks import physics, plant

    def refuse(*args, **kwargs):
        raise RuntimeError("reynolds_number called on the model path")

    monkeypatch.setattr(physics, "reynolds_number", refuse)
    monkeypatch.setattr(mc, "reynolds_number", refuse)
    drag_force(np.array([[0.1]]), R, RHO_F, ETA)
    k = plant.plant_constants(Bead(), Blood(), [1.0])
    plant.rk4_hold_step(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.full((1, 1), -0.1), 0.0,
                        k, 0.002)
    c = physics.drag_coefficients(R, RHO_F, ETA)
    monkeypatch.undo()
    assert c.reynolds_root**2 * 0.1 == pytest.approx(reynolds_number(0.1, R, RHO_F, ETA), rel=1e-14)
