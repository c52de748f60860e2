"""Issue 21: the public block functions refuse meaningless arguments in one line, and take every value
at the limit.

Each refusal is a :class:`~mrcontrol.errors.ParameterError` whose message names the function, the
argument (with the index of the first bad element) and what is allowed: never an IndexError, TypeError,
OverflowError, ZeroDivisionError, MemoryError, a numpy broadcasting error, or a NaN or inf returned in
silence. The kernels keep their unchecked math (``_saturate``, ``_magnetic_force``): checked here to give
the public functions' bits.
"""

import math

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol import limits
from mrcontrol.blocks import actuator, physics
from mrcontrol.errors import ParameterError

NAN, INF = math.nan, math.inf
R, RHO_B, RHO_F, ETA = 300e-6, 8000.0, 1060.0, 5e-3
TRAJ = mc.trajectory_preset("thesis-1d")


def rng():
    return np.random.default_rng(0)


REFUSED = [
    # saturate: the limit (finite or inf, > 0, one per member), the command, the mode
    ("sat-limit-nan", lambda: mc.saturate(0.0, NAN), r"saturate: u_max = nan: must be finite"),
    ("sat-limit-empty", lambda: mc.saturate([1.0, 2.0, 3.0], np.array([])),
     r"saturate: u_max has shape \(0,\): must be a number \(u has shape \(3,\)\)"),
    ("sat-limit-list", lambda: mc.saturate(0.0, []), r"saturate: u_max has shape \(0,\): must be a number"),
    ("sat-limit-members", lambda: mc.saturate(np.zeros((2, 3)), [0.1, 0.2]),
     r"saturate: u_max has shape \(2,\): must be a number or of shape \(3,\), one limit per member"),
    ("sat-limit-zero", lambda: mc.saturate(0.1, 0.0), r"saturate: u_max = 0\.0: must be > 0"),
    ("sat-limit-negative", lambda: mc.saturate([0.1], [[-0.07]]), r"saturate: u_max\[0, 0\] = -0\.07: must be > 0"),
    ("sat-limit--inf", lambda: mc.saturate(0.1, -INF), r"saturate: u_max = -inf: must be > 0"),
    ("sat-limit-str", lambda: mc.saturate(0.1, "0.07"), r"saturate: u_max = '0\.07': must be a real number"),
    ("sat-limit-bool", lambda: mc.saturate(0.1, True), r"saturate: u_max = True: must be a real number"),
    ("sat-u-inf", lambda: mc.saturate([0.1, INF], 0.07), r"saturate: u\[1\] = inf: must be finite"),
    ("sat-u-inf", lambda: mc.saturate([[INF]], 0.07, norm=True), r"saturate: u\[0, 0\] = inf: must be finite"),
    ("sat-u-complex", lambda: mc.saturate([1j], 0.07), r"saturate: u = \[1j\]: must be a real number"),
    ("sat-u-object", lambda: mc.saturate([0.1, None], 0.07), r"saturate: u\[1\] = None: must be a real number"),
    ("sat-u-ragged", lambda: mc.saturate([[0.1], [0.1, 0.2]], 0.07), r"saturate: u = .*: must be a real number or "
     r"a rectangular array"),
    ("sat-u-huge-int", lambda: mc.saturate([10**400], 0.07),
     r"saturate: u\[0\] = an integer of about 401 digits: must be finite"),
    ("sat-norm-str", lambda: mc.saturate(0.1, 0.07, "norm"), r"saturate: norm = 'norm': must be True or False"),
    ("sat-norm-int", lambda: mc.saturate(0.1, 0.07, 1), r"saturate: norm = 1: must be True or False"),
    # noise_table: the sensor, the sizes (capped), the generator
    ("noise-float-axes", lambda: mc.noise_table(mc.Sensor(), 0, 1.0, rng()), r"noise_table: n_samples = 0: "
     r"must be >= 1 and <= 1000001"),
    ("noise-negative", lambda: mc.noise_table(mc.Sensor(), -1, 1, rng()), r"noise_table: n_samples = -1"),
    ("noise-axes-huge", lambda: mc.noise_table(mc.Sensor(), 1, 2**40, rng()),
     r"noise_table: n_axes = 1099511627776: must be >= 1 and <= 3"),
    ("noise-axes-float", lambda: mc.noise_table(mc.Sensor(), 1, 1.0, rng()), r"noise_table: n_axes = 1\.0: must be an "
     r"integer"),
    ("noise-axes-zero", lambda: mc.noise_table(mc.Sensor(), 1, 0, rng()), r"noise_table: n_axes = 0: must be >= 1"),
    ("noise-samples-past", lambda: mc.noise_table(mc.Sensor(), limits.MAX_STEPS + 2, 1, rng()),
     r"noise_table: n_samples = 1000002: must be >= 1 and <= 1000001"),
    ("noise-samples-bool", lambda: mc.noise_table(mc.Sensor(), True, 1, rng()), r"noise_table: n_samples = True"),
    ("noise-samples-nan", lambda: mc.noise_table(mc.Sensor(), NAN, 1, rng()), r"noise_table: n_samples = nan"),
    ("noise-legacy-rng", lambda: mc.noise_table(mc.Sensor(), 3, 1, np.random.RandomState(0)),
     r"noise_table: rng = RandomState.*: must be a numpy\.random\.Generator"),
    ("noise-seed-as-rng", lambda: mc.noise_table(mc.Sensor(), 3, 1, 7), r"noise_table: rng = 7: must be a numpy"),
    ("noise-sensor-str", lambda: mc.noise_table("uniform", 3, 1, rng()), r"noise_table: sensor = 'uniform': must be "
     r"a Sensor"),
    ("noise-source-dt-zero", lambda: mc.noise_source(np.array([[1e-5]]), 0.0), r"noise source: dt = 0\.0: "
     r"must be >= 1e-06 and <= 1"),
    ("noise-kernel-dt-past", lambda: mc.sensor_noise_kernel(mc.Sensor(), 3, 1, math.nextafter(1.0, 2)),
     r"noise source: dt = 1\.0000000000000002"),
    ("noise-kernel-1d", lambda: mc.noise_kernel([1e-5], 0.002), r"noise_kernel: table has shape \(1,\): must be "
     r"\(n_axes, n_samples\), 1 to 3 axes and at least one sample"),
    ("noise-kernel-empty", lambda: mc.noise_kernel(np.zeros((1, 0)), 0.002), r"noise_kernel: table has shape \(1, 0\)"),
    ("noise-kernel-nan", lambda: mc.noise_kernel([[0.0, NAN]], 0.002), r"noise_kernel: table\[0, 1\] = nan"),
    # quintic_coefficients: the duration within the segment limits, the ends within MAX_POSITION
    ("quintic-zero", lambda: mc.quintic_coefficients(0.0, 0.0, 0.0), r"quintic_coefficients: tf = 0\.0: "
     r"must be >= 1e-06 and <= 1e\+06"),
    ("quintic-tiny", lambda: mc.quintic_coefficients(0.0, 1.0, 1e-300), r"quintic_coefficients: tf = 1e-300"),
    ("quintic-below", lambda: mc.quintic_coefficients(0.0, 0.01, math.nextafter(1e-6, 0)),
     r"quintic_coefficients: tf = 9\.99999999999\d*e-07"),
    ("quintic-above", lambda: mc.quintic_coefficients(0.0, 0.01, math.nextafter(1e6, INF)),
     r"quintic_coefficients: tf = 1000000\.0000000001"),
    ("quintic-nan", lambda: mc.quintic_coefficients(0.0, 0.01, NAN), r"quintic_coefficients: tf = nan: must be finite"),
    ("quintic-tf-array", lambda: mc.quintic_coefficients(0.0, 0.01, [1.5]), r"quintic_coefficients: tf = \[1\.5\]: "
     r"must be a real number"),
    ("quintic-far", lambda: mc.quintic_coefficients(0.0, math.nextafter(1.0, 2), 1.0),
     r"quintic_coefficients: pf = 1\.0000000000000002: must be >= -1 and <= 1"),
    ("quintic-far-axis", lambda: mc.quintic_coefficients([0.0, -1e300], 0.0, 1.0),
     r"quintic_coefficients: p0\[1\] = -1e\+300: must be >= -1 and <= 1"),
    ("quintic-v-nan", lambda: mc.quintic_coefficients(0.0, 0.01, 1.0, v0=NAN), r"quintic_coefficients: v0 = nan"),
    ("quintic-overflow", lambda: mc.quintic_coefficients(0.0, 0.01, 1e-6, af=1e300),
     r"quintic_coefficients: a coefficient overflows .*: v0, vf, a0 or af is too large for tf = 1e-06"),
    ("quintic-shapes", lambda: mc.quintic_coefficients([0.0, 0.1], [0.0, 0.0, 0.0], 1.0),
     r"quintic_coefficients: the shapes p0 \(2,\), pf \(3,\), .* do not broadcast"),
    # evaluate_trajectory
    ("traj-nan", lambda: mc.evaluate_trajectory(TRAJ, [0.0, NAN]),
     r"evaluate_trajectory: t\[1\] = nan: must be finite"),
    ("traj-str", lambda: mc.evaluate_trajectory(TRAJ, "1.0"), r"evaluate_trajectory: t = '1\.0': must be a real"),
    ("traj-complex", lambda: mc.evaluate_trajectory(TRAJ, 1j), r"evaluate_trajectory: t = 1j: must be a real"),
    ("traj-not-traj", lambda: mc.evaluate_trajectory("thesis-1d", 1.0),
     r"evaluate_trajectory: traj = 'thesis-1d': must be a Trajectory"),
    # physics: the ranges of Bead and Blood, finite kinematics, shapes that broadcast, no overflow
    ("drag-zeros", lambda: mc.drag_force(0.0, 0.0, 0.0, 0.0), r"drag_force: radius = 0\.0: must be >= 1e-07"),
    ("drag-inf-viscosity", lambda: mc.drag_force(1.0, R, RHO_F, INF), r"drag_force: viscosity = inf: must be finite"),
    ("drag-tiny-radius", lambda: mc.drag_force(1.0, 1e-300, INF, 1.0), r"drag_force: radius = 1e-300"),
    ("drag-negative-density", lambda: mc.drag_force(9e15, 1e300, -1e-10, 1e300),
     r"drag_force: fluid_density = -1e-10: must be >= 0\.001 and <= 100000"),
    ("drag-viscosity-past", lambda: mc.drag_force(1.0, R, RHO_F, math.nextafter(limits.MAX_VISCOSITY, INF)),
     r"drag_force: viscosity = 1000000\.0000000001: must be >= 1e-06 and <= 1e\+06"),
    ("drag-scale-negative", lambda: mc.drag_force(1.0, R, RHO_F, ETA, -0.5), r"drag_force: drag_scale = -0\.5: "
     r"must be >= 0"),
    ("drag-dv-nan", lambda: mc.drag_force([[0.1], [NAN]], R, RHO_F, ETA), r"drag_force: dv\[1, 0\] = nan"),
    ("drag-overflow", lambda: mc.drag_force([[1e200], [0.0]], R, RHO_F, ETA),
     r"drag_force: the force overflows \(past 1\.798e\+308\)"),
    ("drag-members", lambda: mc.drag_force([[0.1, 0.2]], [R, R, R], RHO_F, ETA),
     r"drag_force: the shapes radius \(3,\), .* do not broadcast into the members' shape \(2,\)"),
    ("drag-axis-radius", lambda: mc.drag_force([0.1, 0.2], [R, R], RHO_F, ETA),
     r"drag_force: the shapes radius \(2,\), .* into the members' shape \(\)"),
    ("volume-zero", lambda: mc.bead_volume(0.0), r"bead_volume: radius = 0\.0: must be >= 1e-07"),
    ("volume-below", lambda: mc.bead_volume(math.nextafter(physics.MIN_BEAD_RADIUS, 0)),
     r"bead_volume: radius = 9\.99999999999\d*e-08: must be >= 1e-07"),
    ("volume-overflow", lambda: mc.bead_volume(1e300), r"bead_volume: V overflows"),
    ("volume-str", lambda: mc.bead_volume("3e-4"), r"bead_volume: radius = '3e-4': must be a real number"),
    ("mass-density", lambda: mc.bead_mass(R, 1e6), r"bead_mass: density = 1000000\.0: must be >= 0\.001 and "
     r"<= 100000"),
    ("mass-shapes", lambda: mc.bead_mass([R, R], [RHO_B] * 3), r"bead_mass: the shapes radius \(2,\), density \(3,\) "
     r"do not broadcast"),
    ("weight-g", lambda: mc.apparent_weight(R, RHO_B, RHO_F, -9.81), r"apparent_weight: g = -9\.81: must be >= 0"),
    ("weight-fluid", lambda: mc.apparent_weight(R, RHO_B, 0.0), r"apparent_weight: fluid_density = 0\.0"),
    ("weight-overflow", lambda: mc.apparent_weight(1e300, RHO_B, RHO_F), r"apparent_weight: W_a overflows"),
    ("reynolds-speed", lambda: mc.reynolds_number(INF, R, RHO_F, ETA), r"reynolds_number: speed = inf: must be finite"),
    ("reynolds-viscosity", lambda: mc.reynolds_number(0.1, R, RHO_F, 0.0), r"reynolds_number: viscosity = 0\.0"),
    ("reynolds-overflow", lambda: mc.reynolds_number(1e307, R, RHO_F, 1e-6), r"reynolds_number: Re overflows"),
    ("magnetic-volume", lambda: mc.magnetic_force(0.06, 0.0, 1.95e6), r"magnetic_force: volume = 0\.0: must be > 0"),
    ("magnetic-m", lambda: mc.magnetic_force(0.06, 1e-10, -1.0), r"magnetic_force: magnetization = -1\.0: must be > 0"),
    ("magnetic-u", lambda: mc.magnetic_force([0.06, NAN], 1e-10, 1.95e6), r"magnetic_force: u\[1\] = nan"),
    ("magnetic-overflow", lambda: mc.magnetic_force(1e300, 1e300, 1.0), r"magnetic_force: F_m overflows"),
    ("magnetic-members", lambda: mc.magnetic_force(np.zeros((1, 2)), [1e-10] * 3, 1.0),
     r"magnetic_force: the shapes volume \(3,\), magnetization \(\) do not broadcast into the members' shape \(2,\)"),
]


@pytest.mark.parametrize("call, pattern", [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED])
def test_a_meaningless_argument_is_refused_in_one_line_naming_it(call, pattern):
    with np.errstate(all="raise"):                  # no numpy warning on the way to the refusal either
        with pytest.raises(ParameterError, match=pattern) as info:
            call()
    assert "\n" not in str(info.value)


ACCEPTED = [
    # the limits themselves, and the edge values that mean something
    ("sat-inf-limit", lambda: mc.saturate([1e3, -1e3], INF), [1e3, -1e3]),
    ("sat-tiny-limit", lambda: mc.saturate([1.0, -1.0], 5e-324), [5e-324, -5e-324]),
    ("sat-members", lambda: mc.saturate([[0.1, 0.1]], [0.05, INF]), [[0.05, 0.1]]),
    ("sat-one-axis-norm", lambda: mc.saturate(-0.3, 0.1, norm=True), -0.1),
    ("sat-numpy-bool", lambda: mc.saturate([0.3, 0.4], 0.05, np.True_), [0.03, 0.04]),
    ("sat-norm-huge", lambda: mc.saturate([3e300, 4e300], 5.0, norm=True), [3.0, 4.0]),
    ("sat-norm-huge-unlimited", lambda: mc.saturate([1.7e308, 1.7e308], INF, norm=True), [1.7e308, 1.7e308]),
    ("sat-norm-tiny", lambda: mc.saturate([3e-200, 4e-200], 1e-200, norm=True), [6e-201, 8e-201]),
    ("sat-norm-zero", lambda: mc.saturate([[0.0], [0.0]], 1e-300, norm=True), [[0.0], [0.0]]),
    ("sat-no-axes", lambda: mc.saturate(np.zeros((2, 0)), 1.0, norm=True), np.zeros((2, 0))),
    ("sat-minus-zero", lambda: mc.saturate(-0.0, 0.07), -0.0),
    ("quintic-shortest", lambda: mc.quintic_coefficients(0.0, 0.0, limits.MIN_SEGMENT_DURATION)[5], 0.0),
    ("quintic-longest", lambda: mc.quintic_coefficients(-1.0, 1.0, limits.MAX_SEGMENT_DURATION)[3], 2e-17),
    ("quintic-ends", lambda: mc.quintic_coefficients([-1.0, 1.0], [1.0, -1.0], 1.0)[0], [-1.0, 1.0]),
    ("quintic-int-duration", lambda: mc.quintic_coefficients(0.0, 0.0, 1)[3], 0.0),
    ("traj-inf", lambda: mc.evaluate_trajectory(TRAJ, [-INF, INF])[0], [[0.0, TRAJ(5.0)[0][0]]]),
    ("traj-empty", lambda: mc.evaluate_trajectory(TRAJ, [])[0], np.zeros((1, 0))),
    ("volume-smallest", lambda: mc.bead_volume(physics.MIN_BEAD_RADIUS), 4 / 3 * math.pi * 1e-21),
    ("drag-at-rest", lambda: mc.drag_force([[0.0], [-0.0]], R, RHO_F, ETA), [[0.0], [0.0]]),
    ("drag-one-axis-number", lambda: mc.drag_force(0.1, R, RHO_F, ETA), mc.drag_force([0.1], R, RHO_F, ETA)[0]),
    ("drag-limits", lambda: np.isfinite(mc.drag_force(
        np.full((2, 2, 2), 1e100), limits.MAX_POSITION, [limits.MIN_DENSITY, limits.MAX_DENSITY],
        [[limits.MIN_VISCOSITY], [limits.MAX_VISCOSITY]], 0.0)).all(), True),
    ("weight-no-gravity", lambda: mc.apparent_weight(R, RHO_B, RHO_F, 0.0), 0.0),
    ("weight-density-limits", lambda: mc.apparent_weight(R, limits.MAX_DENSITY, limits.MIN_DENSITY) > 0, True),
    ("reynolds-negative-speed", lambda: mc.reynolds_number(-0.1, R, RHO_F, ETA),
     mc.reynolds_number(0.1, R, RHO_F, ETA)),
    ("noise-largest", lambda: mc.noise_table(mc.Sensor("gaussian", 1.0), limits.MAX_STEPS + 1, 1, rng()).shape,
     (1, limits.MAX_STEPS + 1)),
    ("noise-kernel-limits", lambda: mc.noise_kernel(np.zeros((3, 1)), limits.MIN_SAMPLE_TIME).output(
        limits.MAX_SAMPLE_TIME, None, None)[:, 0], [0.0, 0.0, 0.0]),
    ("noise-three-axes-one-sample", lambda: mc.noise_table(mc.Sensor("uniform"), 1, np.int8(3), rng()).shape, (3, 1)),
]


@pytest.mark.parametrize("call, expected", [c[1:] for c in ACCEPTED], ids=[c[0] for c in ACCEPTED])
def test_a_value_at_the_limit_is_taken(call, expected):
    got = call()
    if isinstance(expected, (bool, tuple)):
        assert got == expected
    else:
        np.testing.assert_allclose(got, expected, rtol=1e-14, atol=0)
        assert np.shape(got) == np.shape(expected)


def test_saturate_minus_zero_keeps_its_sign():
    assert math.copysign(1.0, float(mc.saturate(-0.0, 0.07))) == -1.0


@pytest.mark.parametrize("norm", [False, True])
@pytest.mark.parametrize("u, u_max", [
    (np.array([0.3, -0.01]), 0.07),                                     # (n_axes,)
    (np.array([[0.1, -0.2, 0.0], [0.05, 0.3, 0.0]]), 0.07),             # (n_axes, B), one limit
    (np.array([[0.1, -0.2, 0.0], [0.05, 0.3, 0.0]]), np.array([0.07, INF, 1e-3])),   # one limit per member
    (np.array([[[0.1, 0.2]], [[0.3, -0.4]]]), np.array([[0.05, 0.5]])),             # (n_axes, B1, B2)
])
def test_saturate_gives_the_kernels_bits(u, u_max, norm):
    np.testing.assert_array_equal(mc.saturate(u, u_max, norm), actuator._saturate(u, u_max, norm))


def test_saturate_keeps_nan_for_a_diverged_command():
    # a command that blew up is data: NaN stays NaN per axis, and turns the whole vector NaN under the norm
    got = mc.saturate([0.1, NAN], 0.07)
    assert got[0] == 0.07 and np.isnan(got[1])
    assert np.isnan(mc.saturate([0.1, NAN], 0.07, norm=True)).all()


def test_the_saturation_kernel_keeps_nan_for_a_diverged_command():
    # the kernel's per-step path is unchecked: a NaN command (a diverged run) stays NaN
    k = mc.saturation_kernel(mc.Actuator(u_max=0.07, limit="norm"), 2)
    assert np.isnan(k.output(0.0, None, np.array([[NAN], [0.0]]))).all()


def test_the_physics_functions_give_the_plants_bits():
    u = np.array([[0.05, -0.02]])
    assert np.array_equal(mc.magnetic_force(u, 1e-10, 1.95e6), physics.unchecked_magnetic_force(u, 1e-10, 1.95e6))
    dv = np.array([[0.1, -0.3], [0.02, 0.0]])
    c = physics.drag_coefficients(R, RHO_F, ETA, 1.2)
    assert np.array_equal(mc.drag_force(dv, R, RHO_F, ETA, 1.2), physics.drag_from_coefficients(dv, c))
    bead = mc.Bead()
    assert mc.bead_volume(bead.radius) == bead.volume and mc.bead_mass(bead.radius, bead.density) == bead.mass
