"""Multi-axis motion and the vessel: geometry, clearance, flow along the vessel, per-axis gains."""

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import ParameterError
from mrcontrol.vessel import Vessel, centreline_distance, path_direction, wall_clearance

SQ = 1 / np.sqrt(2)
PLANE = {"trajectory.preset": "thesis-2d", "simulation.duration": 0.3, "vessel.direction": [1.0, 1.0]}


@pytest.mark.parametrize("p, point, unit, d", [
    ([0.0, 0.0], [0.0, 0.0], [0.0, 1.0], 0.0),
    ([1e-3, 5e-3], [0.0, 0.0], [0.0, 1.0], 1e-3),          # sideways of a vertical vessel
    ([1e-3, 0.0], [0.0, 0.0], [SQ, SQ], SQ * 1e-3),        # 45 deg vessel
    ([2e-3, 2e-3], [0.0, 0.0], [SQ, SQ], 0.0),             # on the 45 deg centre line
    ([0.0, 0.0, 3e-4], [0.0, 4e-4, 0.0], [0.0, 0.0, 1.0], 4e-4),
])
def test_centreline_distance(p, point, unit, d):
    assert centreline_distance(np.array(p), np.array(point), np.array(unit)) == pytest.approx(d, abs=1e-15)


def test_centreline_distance_broadcasts_over_time_and_batch():
    p = np.zeros((2, 3, 4))
    p[0] = 1e-3
    out = centreline_distance(p, np.zeros(2), np.array([0.0, 1.0]))
    assert out.shape == (3, 4) and np.allclose(out, 1e-3)


def test_one_axis_clearance_is_the_thesis_rule():
    # One axis along the vessel: the error counts as the offset, so contact is |e| >= R - r = 0.7 mm.
    e = np.array([[0.0, 0.3e-3, -0.7e-3, 0.69e-3]])
    c = wall_clearance(np.zeros((1, 4)), e, 1e-3, 0.3e-3, np.zeros(1), np.ones(1))
    np.testing.assert_allclose(c, [0.7e-3, 0.4e-3, 0.0, 0.01e-3], atol=1e-15)


def test_default_vessel_runs_through_the_start_along_the_path():
    sc = mr.Scenario()
    point, unit = sc.geometry
    assert point.tolist() == [0.0] and unit.tolist() == [1.0]
    assert sc.flow_direction.tolist() == [-1.0]
    # The thesis-2d preset brings its vessel: the 45° path of Fig. 3-19, not a vertical one it leaves.
    sc2 = mr.Scenario().updated({"trajectory.preset": "thesis-2d"})
    point, unit = sc2.geometry
    assert sc2.axes == ("x", "z") and point.tolist() == [0.0, 0.0]
    np.testing.assert_allclose(unit, [SQ, SQ], rtol=1e-15)
    np.testing.assert_allclose(sc2.geometry[1], mr.Scenario().updated(PLANE).geometry[1], rtol=1e-15)


@pytest.mark.parametrize("points, axes, expected", [
    ([[0, 0], [0.01, 0.01]], ("x", "z"), (SQ, SQ)),
    ([[0, 0], [-0.01, -0.01]], ("x", "z"), (SQ, SQ)),             # descending: still points up
    ([[0, 0], [0.02, 0.0], [0.01, 0.0]], ("x", "z"), (1.0, 0.0)),  # horizontal, back and forth
    ([[0, 0, 0], [0.0, 0.03, 0.04]], ("x", "y", "z"), (0.0, 0.6, 0.8)),
    ([[0, 0], [0.01, 0.0], [0.01, 0.01]], ("x", "z"), None),       # a bend
    ([[0.001, 0.0], [0.001, 0.0]], ("x", "z"), None),              # no motion
])
def test_path_direction(points, axes, expected):
    d = path_direction(points, axes)
    if expected is None:
        assert d is None
    else:
        np.testing.assert_allclose(d, expected, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("changes, message", [
    # The desired path leaves a vertical vessel: refused with the fix named (every segment end is
    # checked; the segments are straight between them).
    ({"trajectory.preset": "thesis-2d", "vessel.direction": [0.0, 1.0]},
     r"trajectory.segments\[0\].to = \[0.01, 0.01\]: outside the vessel .*10 mm from the centre line; "
     r"at most 0.7 mm fits\); move the path or set \[vessel\] direction"),
    ({"trajectory.start": [0.0, 0.0], "trajectory.segments": [{"to": [0.0, 0.01], "duration": 1.0},
                                                              {"to": [0.0008, 0.02], "duration": 1.0},
                                                              {"to": [0.0, 0.03], "duration": 1.0}],
      "simulation.axes": ["x", "z"]},
     r"trajectory.segments\[1\].to = \[0.0008, 0.02\]: outside the vessel \(the bead's centre would be 0.8 mm"),
])
def test_a_path_that_leaves_the_vessel_is_refused(changes, message):
    with pytest.raises(ParameterError, match=message):
        mr.Scenario().updated(changes)


def test_vessel_point_in_1d_is_refused():
    with pytest.raises(ParameterError, match=r"vessel.point = \[0.001\]: only for two or three axes"):
        mr.Scenario().updated({"vessel.point": [0.001]})


def test_flow_runs_down_an_inclined_vessel():
    sc = mr.Scenario().updated(PLANE)
    np.testing.assert_allclose(sc.flow_direction, [-SQ, -SQ])
    flow = mr.build_blocks(sc)["flow"]
    v = flow.output(0.25, [], [])                           # flow peak 0.1 m/s
    np.testing.assert_allclose(v, [-0.1 * SQ, -0.1 * SQ], rtol=1e-12)


@pytest.mark.parametrize("changes, message", [
    ({"vessel.direction": [0.0, 0.0]}, r"vessel.direction = \[0.0, 0.0\]: must be a non-zero vector"),
    ({"vessel.direction": [1.0]}, r"vessel.direction = \[1.0\]: must have 2 value"),
    ({"vessel.radius": 2e-4}, r"bead.radius = 0.0003: must be smaller than vessel.radius"),
    ({"vessel.point": [0.0, 1e-3]}, r"trajectory.(start|segments\[0\].to) = \[0.0.*: outside the vessel"),
    ({"vessel.radius": -1e-3}, r"vessel.radius = -0.001: must be > 0"),
    ({"simulation.axes": ["x", "w"]}, r"simulation.axes = 'w': must be one of"),
    ({"controller.Gbar": [0.001, 0.001, 0.001]}, r"controller.Gbar = \[0.001, 0.001, 0.001\]: must be one number or 2"),
    ({"controller.gamma": [0.6, 1.5]}, r"controller.gamma\[1\] = 1.5: must be > 0 and < 1"),
])
def test_bad_vessel_and_axes_rejected(changes, message):
    with pytest.raises(ParameterError, match=message):
        mr.Scenario().updated({**PLANE, **changes})


def test_vessel_section_from_toml(tmp_path):
    f = tmp_path / "v.toml"
    f.write_text('[simulation]\naxes = ["x", "z"]\nduration = 0.3\n[trajectory]\npreset = "thesis-2d"\n'
                 '[vessel]\nradius = 1.5e-3\ndirection = [1.0, 1.0]\npoint = [0.0, 0.0]\n')
    sc = mr.load_scenario(f)
    assert sc.vessel == Vessel(1.5e-3, (1.0, 1.0), (0.0, 0.0))
    with pytest.raises(mr.UnknownKeyError, match="unknown key vessel.diameter"):
        mr.scenario_from_dict({"vessel": {"diameter": 2e-3}})


def _three_axis(sc1):
    d = sc1.to_dict()
    d["simulation"]["axes"] = ["x", "y", "z"]
    d["trajectory"] = {"start": [0.0, 0.0, 0.0],
                       "segments": [{"to": [0.0, 0.0, s["to"][0]], "duration": s["duration"]}
                                    for s in d["trajectory"]["segments"]]}
    return mr.scenario_from_dict(d)


@pytest.mark.parametrize("changes", [
    {},
    {"actuator.u_max": 0.07, "disturbance.force": -2.5e-6, "controller.tdc_antiwindup": True, "controller.Kaw": 2.0},
])
def test_one_axis_run_equals_z_axis_of_three_axis_model(changes):
    sc1 = mr.Scenario().updated({"simulation.duration": 2.0, **changes})
    sc3 = _three_axis(sc1)
    r1, r3 = mr.simulate_batch([sc1]), mr.simulate_batch([sc3])
    np.testing.assert_array_equal(r1.signals["p"][0], r3.signals["p"][2])
    np.testing.assert_array_equal(r1.signals["u_sat"][0], r3.signals["u_sat"][2])
    assert not np.any(r3.signals["p"][:2]) and not np.any(r3.signals["u_sat"][:2])
    # The unsigned metrics agree; the signed ones differ by definition (the 3-D error is a norm).
    for k in ("transient_peak_mm", "peak_abs_error_mm", "max_abs_u", "rms_u", "saturated_fraction"):
        assert r1.metrics[k][0] == r3.metrics[k][0], k
    assert r1.metrics["u_total_variation"][0] == pytest.approx(r3.metrics["u_total_variation"][0], rel=1e-14)


def test_python_control_path_agrees_for_three_axes():
    sc3 = _three_axis(mr.Scenario().updated({"simulation.duration": 0.4}))
    r = mr.simulate(sc3)
    b = mr.simulate_batch([sc3])
    np.testing.assert_allclose(mr.signal(r.response, "p"), b.signals["p"][:, 0], atol=1e-12)
    assert r.response.output_labels[:3] == ["p[0]", "p[1]", "p[2]"]


def test_per_axis_gains():
    same = mr.Scenario().updated({**PLANE, "controller.Gbar": [0.001, 0.001]})
    scalar = mr.Scenario().updated(PLANE)
    mixed = mr.Scenario().updated({**PLANE, "controller.Gbar": [0.001, 0.0005]})
    low = mr.Scenario().updated({**PLANE, "controller.Gbar": 0.0005})
    r = mr.simulate_batch([same, scalar, mixed, low])
    u = r.signals["u_sat"]
    np.testing.assert_array_equal(u[:, 0], u[:, 1])
    assert not np.array_equal(u[:, 2], u[:, 1]) and not np.array_equal(u[:, 2], u[:, 3])
    single = mr.simulate_batch([mixed])
    np.testing.assert_array_equal(single.signals["u_sat"][:, 0], u[:, 2])   # batching keeps per-axis gains


def test_norm_limit_keeps_the_vector_inside_the_limit():
    sc = mr.Scenario().updated({**PLANE, "actuator.u_max": 0.05, "actuator.limit": "norm"})
    r = mr.simulate_batch([sc])
    norm = np.linalg.norm(r.signals["u_sat"][:, 0], axis=0)
    assert norm.max() == pytest.approx(0.05, rel=1e-12)
    assert r.metrics["saturated_fraction"][0] > 0


def test_wall_clearance_metric_in_the_plane():
    sc = mr.Scenario().updated(PLANE)
    r = mr.simulate_batch([sc])
    p = r.signals["p"][:, 0]
    point, unit = sc.geometry
    expected = (1e-3 - 3e-4 - centreline_distance(p, point, unit)).min() * 1e3
    assert r.metrics["min_wall_clearance_mm"][0] == pytest.approx(expected, rel=1e-12)
    assert r.metrics["wall_contact"][0] == (expected <= 0)
    # A vessel too narrow for the start-up sink: the bead touches the wall.
    narrow = mr.simulate_batch([sc.updated({"vessel.radius": 4.5e-4})])
    assert narrow.metrics["wall_contact"][0] and narrow.metrics["min_wall_clearance_mm"][0] <= 0
