"""The gallery of python-control's own examples (examples/gallery/): each loop runs batched and every member
equals control.input_output_response; each script runs headless, writes its PNG and prints numbers that an
independent computation confirms; each figure is readable."""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from figcheck import assert_readable

import mrcontrol as mr

GALLERY = Path(__file__).resolve().parent.parent / "examples" / "gallery"
NUM = r"([-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"


def _module(name):
    """Import ``examples/gallery/<name>.py`` (its ``main`` does not run), once."""
    key = f"gallery_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, GALLERY / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[key] = module
    return sys.modules[key]


#: Each gallery loop: its script, a small grid (grid_params' keywords), samples kept, and the output whose
#: scale measures another's difference (tau_c = sat(u): a rounding in u passes to tau_c unscaled).
SMALL = [
    ("cruise_control", {"masses": [1000.0, 1600.0], "kps": [0.5], "kaws": [0.0, 2.0]}, 250, {}),
    ("dc_motor", {"umaxes": [2.0, np.inf], "y0s": [-0.2, 0.0]}, 800, {"tau_c": "u"}),
    ("pendulum", {"theta0s": [0.3, 1.2], "umaxes": [0.5, 2.0]}, 300, {}),
]


@pytest.fixture(scope="module")
def small_runs():
    """``name -> (module, loop, t, X0, params, BatchResult)`` of each loop over its small grid, run once."""
    done = {}
    for name, grid, n_t, _ in SMALL:
        mod = _module(name)
        loop = mod.build_loop()
        params, X0 = mod.grid_params(**grid)
        t = mod.T[:n_t]
        done[name] = (mod, loop, t, X0, params, mr.batch_response(loop, t, X0, params=params))
    return done


def _member(params, m):
    return {k: v[m] for k, v in params.items()}


@pytest.mark.parametrize("name, grid, n_t, scale_of", SMALL, ids=[row[0] for row in SMALL])
def test_every_member_equals_input_output_response(small_runs, name, grid, n_t, scale_of):
    mod, loop, t, X0, params, res = small_runs[name]
    assert X0.shape[1] == 4 == len(next(iter(params.values())))
    for m in range(X0.shape[1]):
        ref = control.input_output_response(loop, t, 0, X0[:, m], params=_member(params, m))
        outputs = dict(zip(loop.output_labels, ref.outputs))
        for label, series in outputs.items():
            scale = np.max(np.abs(outputs[scale_of.get(label, label)]))
            diff = np.max(np.abs(res.signals[label][0, m] - series))
            assert diff <= 1e-12 * scale, f"{name} member {m} {label}: |diff| {diff:.3g}, scale {scale:.3g}"
    y = res.signals[loop.output_labels[0]][0]
    assert not np.array_equal(y[0], y[-1])                   # the members differ: params and states reach them


@pytest.mark.parametrize("name", ["cruise_control"])
def test_members_run_one_at_a_time_give_the_same_bits(small_runs, name):
    """A loop of nlsys blocks only, declared member by member (``mr.vectorized(block, False)``): each member
    runs the very functions input_output_response runs, on the same values: the same bits."""
    vectorized = getattr(mr, "vectorized", None)
    if vectorized is None:
        pytest.skip("mrcontrol.vectorized is not there")
    mod, _, t, X0, params, _ = small_runs[name]
    loop = mod.build_loop()
    blocks = [s for s in loop.syslist if not isinstance(s, control.StateSpace)]
    assert len(blocks) == len(loop.syslist)
    for block in blocks:
        vectorized(block, False)
    res = mr.batch_response(loop, t, X0, params=params)
    assert set(res.member_by_member) == {b.name for b in blocks}
    for m in (0, X0.shape[1] - 1):
        ref = control.input_output_response(loop, t, 0, X0[:, m], params=_member(params, m))
        for i, label in enumerate(loop.output_labels):
            np.testing.assert_array_equal(res.signals[label][0, m], ref.outputs[i], err_msg=f"{name} {label}")


@pytest.mark.parametrize("declared", [None, False])
def test_a_source_blocks_params_vary_per_member(declared):
    """The road (a source: no inputs) takes each member's hill, broadcast or declared member by member."""
    mod = _module("cruise_control")
    loop = mod.build_loop()
    road = next(s for s in loop.syslist if s.name == "road")
    if declared is not None:
        mr.vectorized(road, declared)
    X0 = np.tile(mod.grid_params([1600.0], [0.5], [2.0])[1], (1, 2))
    t = mod.T[:100]
    res = mr.batch_response(loop, t, X0, params={"hill": [2.0, 6.0]}, record=["theta", "v"])
    np.testing.assert_allclose(res.signals["theta"][0, :, -1], np.radians([2.0, 6.0]), rtol=1e-12)
    ref = control.input_output_response(loop, t, 0, X0[:, 1], params={"hill": 6.0})
    np.testing.assert_allclose(res.signals["v"][0, 1], ref.outputs[0], rtol=1e-12)


def test_the_sampled_servomechanism_is_control_c2d():
    mod = _module("dc_motor")
    plant = mod.plant_ss()
    sampled, exact = mr.sampled(plant, mod.DT), control.c2d(plant, mod.DT, "zoh")
    for a, b in ((sampled.A, exact.A), (sampled.B, exact.B), (sampled.C, exact.C), (sampled.D, exact.D)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert sampled.dt == mod.DT and sampled.input_labels == ["tau_c"] and sampled.output_labels == ["y"]
    from scipy.linalg import expm
    np.testing.assert_allclose(sampled.A, expm(np.asarray(plant.A) * mod.DT), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name, grid, n_t, scale_of", SMALL, ids=[row[0] for row in SMALL])
def test_the_figure_is_readable(small_runs, name, grid, n_t, scale_of):
    import matplotlib.pyplot as plt
    mod, _, _, _, _, res = small_runs[name]
    fig = mod.figure(res, **grid)
    try:
        assert len(fig.axes) >= 4
        assert_readable(fig)
    finally:
        plt.close(fig)


@pytest.fixture(scope="module")
def run_script(tmp_path_factory):
    """``run(name) -> (stdout, png path)``: each script run once, headless, in its own folder."""
    done = {}

    def run(name):
        if name not in done:
            folder = tmp_path_factory.mktemp(name)
            png = folder / f"{name}.png"
            proc = subprocess.run([sys.executable, str(GALLERY / f"{name}.py"), "--out", str(png)], cwd=folder,
                                  env={**os.environ, "MPLBACKEND": "Agg"}, capture_output=True, text=True,
                                  timeout=300)
            assert proc.returncode == 0, proc.stderr
            assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
            done[name] = (proc.stdout, png)
        return done[name]
    return run


def _printed(pattern, out):
    m = re.search(pattern, out)
    assert m, f"stdout has no match for {pattern!r}:\n{out}"
    return [float(g) if re.fullmatch(NUM, g) else g for g in m.groups()]


def test_cruise_control_script_settles_at_python_controls_operating_point(run_script):
    out, _ = run_script("cruise_control")
    (diff,) = _printed(r"max relative difference batch vs input_output_response \(members [^)]*\): " + NUM, out)
    dv, du, lo, hi = _printed(r"max \|v - vref\| = " + NUM + r" m/s; max \|u - u_trim\| = " + NUM
                              + r" \(trim throttle .*?: " + NUM + r" \.\.\. " + NUM + r"\)", out)
    assert diff < 1e-12 and dv < 2e-3 and du < 2e-3
    mod = _module("cruise_control")
    vehicle = control.nlsys(mod.vehicle_update, None, inputs=["u", "gear", "theta"], outputs=["v"], states=["v"],
                            params=dict(mod.VEHICLE_PARAMS))
    for m, printed in ((1000.0, lo), (1600.0, hi)):      # python-control's own solver: dv/dt = 0 at 20 m/s
        _, u0 = control.find_operating_point(vehicle, [20.0], [0.5, 4, np.radians(6.0)], iu=[1, 2], y0=[20.0],
                                             iy=[0], params={"m": m})
        assert f"{u0[0]:.4g}" == f"{printed:.4g}"
    over0, over2 = (_printed(rf"kaw = {k} 1/s: speed drop {NUM} m/s, overshoot {NUM} m/s", out)[1] for k in (0, 2))
    assert over0 > 0.3 > 0.01 > over2                       # Example 11.5 winds up; 11.6's anti-windup does not


def test_dc_motor_script_settles_on_the_reference_as_the_linear_loop_predicts(run_script):
    out, _ = run_script("dc_motor")
    (diff,) = _printed(r"max relative difference batch vs input_output_response \(members [^)]*\): " + NUM, out)
    (lin,) = _printed(r"against control.feedback \+ forced_response: " + NUM, out)
    err, step = _printed(r"max \|y\(t = 60 ms\) - r\| = " + NUM + r" cm \(step " + NUM + " cm\\)", out)
    mod = _module("dc_motor")
    closed = control.feedback(control.c2d(mod.pid_ss(), mod.DT, "tustin") * control.c2d(mod.plant_ss(), mod.DT))
    assert abs(control.dcgain(closed) - 1.0) < 1e-9           # integral action: y settles on r
    assert diff < 1e-12 and lin < 1e-12 and err < 1e-5 and step == pytest.approx(np.radians(7.5), rel=1e-3)


def test_pendulum_script_recovers_exactly_where_full_torque_holds_it(run_script):
    out, _ = run_script("pendulum")
    (diff,) = _printed(r"max relative difference batch vs input_output_response \(members [^)]*\): " + NUM, out)
    up, total, holds, agree = _printed(r"members back at the upright .*?: (\d+) of (\d+); "
                                       r"theta0 < arctan\(umax / m g\) for (\d+); the two sets agree: (True|False)",
                                       out)
    (final,) = _printed(r"their largest \|theta\| at t = 30 s: " + NUM, out)
    (hang,) = _printed(r"max \|theta - that\| at t = 30 s = " + NUM, out)
    mod = _module("pendulum")
    theta0, umax = np.meshgrid(mod.THETA0S, mod.UMAXES)
    assert up == holds == np.sum(theta0 < np.arctan(umax)) and total == theta0.size and agree == "True"
    assert diff < 1e-12 and final < 1e-6 and hang < 0.01
    P = control.c2d(mod.invpend().linearize([0, 0], [0]), mod.DT)   # the LQR loop is stable about the upright
    assert np.max(np.abs(np.linalg.eigvals(P.A - P.B @ mod.lqr_gain()))) < 1
