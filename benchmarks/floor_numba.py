"""The floor for the compiled engine: the 1-D thesis loop written by hand as one numba loop.

Issue 25 sets the compiled engine two targets against this loop: a single 5 s run at least 30x faster
than the default numpy engine (``mrcontrol.simulate``), and 1000 / 10 000 members within 1.5x of this
loop's time. This script is the yardstick those targets are measured with; it is not part of the package
(nothing under mrcontrol imports it, nor does the main test suite: ``tests/test_floor_numba.py`` checks
it on a short run when numba is installed).

It is a second copy of the math, on purpose: one ``numba.njit(parallel=True)`` function whose
``numba.prange`` runs over the members, each member a scalar time loop in which every block of the
Fig. 3-1 loop (``mrcontrol.closed_loop.build_loop``) is written out on floats, nothing allocated per
step: the quintic desired path (``blocks/trajectory.py``, Horner as ``_quintic``), the flow
``mean + amplitude sin(2 pi f t)`` along its direction and the disturbance step (``blocks/environment.py``),
the sensor ``y = p + n`` with the noise table played back (``blocks/sensor.py``), the TDC + TSM law of
``controller_kernel`` in the ``difference`` mode with the delayed acceleration estimate
(``blocks/controller.py``), the actuator clip (``blocks/actuator.py``), ``e = p_d - p``
(``blocks/error.py``) and the plant's RK4 zero-order-hold step (``blocks/plant.py`` ``_rk4``, the drag of
``blocks/physics.py`` ``drag_from_coefficients``). Every operation is in the order the numpy kernels do it,
so the floor gives the engine's bits (checked before any timing, to 1e-12 relative; the script exits
otherwise). It shares no hidden numbers: every constant is an argument, made in Python from the scenario
by mrcontrol's own functions (``plant_parameters(plant_constants(...))``, ``control_gains``,
``rk4_steps``, ``Trajectory.coefficients``, ``noise_table`` for each member's seeded table).

One operation needs care for the same bits: ``|x| ** gamma`` of the TSM term. numpy's power on float64
arrays goes, on a processor with AVX-512, through the SVML routine ``__svml_pow8_ha`` bundled in numpy,
which differs from the C library's ``pow`` (numba's ``**``) in the last bit for about 5 % of arguments.
When numpy does so here, the floor calls that same routine (the symbol exported by numpy's
``_multiarray_umath``) through a numba intrinsic, one 8-lane call per scalar; elsewhere it uses ``**``.
``--pow libm`` forces the C library's ``pow``: then most samples differ in their last bits, by at most
1e-14 relative to the signal over 0.5 s (``--quick``) and 3e-13 over the 5 s runs (the error e of the
per-member Gbar and K_tsm check), still within the tolerance.

What the floor is a floor of: one member per scalar time loop, as the compiled engine of issue 25 is
planned. Such a loop is latency-bound (each RK4 stage waits for the last one's square root and division:
some 220 ns per member-step here), while the numpy engine runs the members in its arrays' SIMD lanes, so
for 1000 members and more it comes within 1.5x of this floor's CPU time already (on a loaded 2-core
machine: simulate_batch 1.1x at 1000 members and 1.04x at 10 000, batch_response below it there).
A compiled loop that also puts several members in SIMD lanes beats this
floor: an experiment with 8 members per lane group, the same operations, gave the same bits at about
half its time.

Timed side by side, wall (``time.perf_counter``) and CPU (``time.process_time``, all threads), best of
``--repeats`` (the engine's batches and ``input_output_response`` once each): a single 5 s run of the default
scenario (Fig. 3-5b; the floor on one numba thread, as a single run needs no more, and on all: a parallel
region could cost a fixed 5 to 8 ms with numba's OpenMP layer on a loaded 2-core machine), and
1000 and 10 000 members of the noisy Fig. 3-12b scenario (Gbar 0.0002, K_tsm 370, uniform noise
±0.1 mm), each member its own seed and Gbar. For the floor the loop call alone (the compile timed apart,
after a warm-up) and with its setup (the members' constants and noise tables drawn in Python); for
``mrcontrol.simulate(sc)``, ``mrcontrol.simulate_batch`` and ``batch_response`` (the loop built, p, e
and u recorded); and one ``control.input_output_response`` of ``mrcontrol.build_loop(sc)``.

Run:  python benchmarks/floor_numba.py [--members 1000 10000] [--repeats 3] [--threads N]
Quick:  python benchmarks/floor_numba.py --quick     (0.5 s runs, 200 members, one repeat)
"""

import argparse
import ctypes
import math
import sys
import time
from pathlib import Path

import control
import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

import mrcontrol as mr
from mrcontrol.blocks.controller import control_gains
from mrcontrol.blocks.plant import plant_constants, plant_parameters
from mrcontrol.sampling import rk4_steps

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import g4, machine_line  # noqa: E402

__all__ = ["TOL", "fig_3_12b", "floor_inputs", "floor_run", "engine_signals", "largest_difference", "POW"]

#: The floor must equal the engine's p, e and u to this, relative to each signal's largest magnitude.
TOL = 1e-12
SIGNALS = ("p", "e", "u")
_SVML_POW = "__svml_pow8_ha"


def fig_3_12b(seed=0, **changes):
    """The noisy scenario of Fig. 3-12b (Gbar 0.0002, K_tsm 370, uniform noise ±0.1 mm) with a seed."""
    return mr.Scenario().updated({"controller.Gbar": 0.0002, "controller.Ktsm": 370.0, "sensor.noise": "uniform",
                                  "sensor.amplitude": 1e-4, "simulation.seed": seed, **changes})


# --- |x| ** gamma as numpy computes it --------------------------------------------------------------------

def _svml_pow_intrinsic():
    """A numba intrinsic calling numpy's ``__svml_pow8_ha`` on one scalar (lane 0 of 8 equal lanes)."""
    @intrinsic
    def svml_pow(typingctx, x, y):
        def codegen(context, builder, signature, args):
            vec = ir.VectorType(ir.DoubleType(), 8)
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(vec, [vec, vec]), _SVML_POW)

            def lanes(value):
                v = ir.Constant(vec, ir.Undefined)
                for i in range(8):
                    v = builder.insert_element(v, value, ir.Constant(ir.IntType(32), i))
                return v
            return builder.extract_element(builder.call(fn, [lanes(args[0]), lanes(args[1])]),
                                           ir.Constant(ir.IntType(32), 0))
        return types.float64(types.float64, types.float64), codegen
    return svml_pow


@numba.njit(cache=False)
def _libm_pow(x, y):
    return x ** y


def _choose_pow():
    """The power function numba must call to give numpy's bits, and its name ("svml" or "libm")."""
    probe = np.abs(np.random.default_rng(25).normal(size=4096)) * 0.1
    numpy_bits = probe ** 0.6
    if np.array_equal(numpy_bits, [v ** 0.6 for v in probe.tolist()]):
        return _libm_pow, "libm"
    # numpy differs from the C library only where it dispatches to its AVX-512 SVML loops, so the
    # processor runs the 8-lane routine (and numba, compiling for this processor, passes it zmm registers)
    try:
        import llvmlite.binding as llvm
        from numpy._core import _multiarray_umath
        address = ctypes.cast(getattr(ctypes.CDLL(_multiarray_umath.__file__), _SVML_POW), ctypes.c_void_p).value
        llvm.add_symbol(_SVML_POW, address)
        svml = _svml_pow_intrinsic()

        @numba.njit(cache=False)
        def trial(a, g):
            return np.array([svml(v, g) for v in a])
        if np.array_equal(trial(probe, 0.6), numpy_bits):
            return svml, "svml"
    except (ImportError, AttributeError, OSError):
        pass
    return _libm_pow, "libm (numpy's array power differs from it here: expect last-bit differences)"


#: The power routine the floor calls (numba binds it at the first compile; ``main`` may switch it before).
_POW, POW = _choose_pow()


# --- the loop ---------------------------------------------------------------------------------------------

@numba.njit(parallel=True, fastmath=False, cache=False)
def floor_loop(times, bounds, coef, noise, gbar, ktsm, kd, kp, gamma, lam, kaw, aw, L, L2, u_max,
               flow_unit, flow_mean, flow_amp, flow_w, up, d_force, d_start, force_gain, weight, inv_mass,
               stokes, newton, form_per_root, inverse_root, h, half, sixth, two, n_sub, p0, out_p, out_e, out_u):
    """Run B members of the 1-D loop; write p, e, u (each (B, n_t)). ``noise`` is (B or 1, n_t)."""
    n_t, n_seg, own_noise = times.shape[0], coef.shape[0], noise.shape[0] > 1
    for j in numba.prange(gbar.shape[0]):
        row = j * own_noise                         # (an int: 0 if j else j would unify to float)
        g_j, k_j = gbar[j], ktsm[j]
        p, v, y1, y2, y3, u1, us1, integral = p0, 0.0, p0, p0, p0, 0.0, 0.0, 0.0
        for k in range(n_t):
            t = times[k]
            # traj: the segment (searchsorted right - 1, clipped), tau, Horner as trajectory._quintic
            i = 0
            while i < n_seg - 1 and t >= bounds[i + 1]:
                i += 1
            tau = min(max(t, 0.0), bounds[n_seg]) - bounds[i]
            c0, c1, c2, c3, c4, c5 = coef[i, 0], coef[i, 1], coef[i, 2], coef[i, 3], coef[i, 4], coef[i, 5]
            p_d = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
            v_d = c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
            a_d = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))
            # flow, dist
            v_f = flow_unit * (flow_mean + flow_amp * math.sin(flow_w * t))
            d = up * (d_force if t >= d_start - 1e-12 else 0.0)
            # sensor, ctrl (output), sat, err
            y = p + noise[row, k]
            e = p_d - y
            acc = (y1 - 2.0 * y2 + y3) / L2
            e_dot = v_d - (y - y1) / L
            if kaw == 0.0:
                integral = integral + L * e
            else:
                integral = integral + L * (e + kaw * (us1 - u1))
            x = e_dot + kd * e + kp * integral
            s = lam * x
            if s < -1.0:
                s = -1.0
            elif s > 1.0:
                s = 1.0
            tsm = k_j * _POW(abs(x), gamma) * s
            if aw == 0.0:
                u_prev = u1
            elif aw == 1.0:
                u_prev = us1
            else:
                u_prev = aw * us1 + (1.0 - aw) * u1
            u = u_prev + g_j * (((a_d - acc) + kd * e_dot + kp * e) + tsm)
            u_sat = u
            if u_sat < -u_max:
                u_sat = -u_max
            elif u_sat > u_max:
                u_sat = u_max
            out_p[j, k], out_e[j, k], out_u[j, k] = p, p_d - p, u
            # ctrl (update): the delays, the commands (u_cmd is ctrl.u), the integral
            y3, y2, y1, u1, us1 = y2, y1, y, u, u_sat
            # plant (update): RK4 over L with u_sat, v_f, d held, stage sums (k1 + k4) + 2 (k2 + k3)
            held = (force_gain * u_sat - weight + d) * inv_mass
            for _ in range(n_sub):
                dv = v - v_f
                sp = abs(dv)
                a1 = held - dv * (stokes + sp * (form_per_root / (inverse_root + math.sqrt(sp)) + newton))
                v2 = v + half * a1
                dv = v2 - v_f
                sp = abs(dv)
                a2 = held - dv * (stokes + sp * (form_per_root / (inverse_root + math.sqrt(sp)) + newton))
                v3 = v + half * a2
                dv = v3 - v_f
                sp = abs(dv)
                a3 = held - dv * (stokes + sp * (form_per_root / (inverse_root + math.sqrt(sp)) + newton))
                v4 = v + h * a3
                dv = v4 - v_f
                sp = abs(dv)
                a4 = held - dv * (stokes + sp * (form_per_root / (inverse_root + math.sqrt(sp)) + newton))
                p = p + sixth * ((v + v4) + two * (v2 + v3))
                v = v + sixth * ((a1 + a4) + two * (a2 + a3))


# --- inputs from the scenarios, runs, checks ---------------------------------------------------------------

def _shared_constants(sc):
    """The floor's scalar arguments of one scenario, made by mrcontrol's own functions (a dict)."""
    sim, L = sc.simulation, sc.simulation.sample_time
    if sc.n_axes != 1 or sc.filter.placement != "none" or sc.flow.function is not None \
            or sc.controller.acceleration_estimate != "delayed":
        raise ValueError("the floor covers the 1-D loop without filter, with the sine flow and the delayed "
                         "acceleration estimate")
    g = control_gains(sc.controller)
    pp = plant_parameters(plant_constants(sc.bead, sc.blood, sc.up))
    c = pp.drag_per_mass
    h, half, sixth, two = (float(a) for a in rk4_steps(L, sim.substeps))
    direction = np.asarray(sc.flow_direction, dtype=float)
    f = sc.flow
    return dict(kd=float(g.Kd), kp=float(g.Kp), gamma=float(g.gamma), lam=float(g.lam), kaw=float(g.Kaw),
                aw=float(g.tdc_antiwindup), L=L, L2=L**2, u_max=float(sc.actuator.limit_value),
                flow_unit=float((direction / np.linalg.norm(direction))[0]), flow_mean=float(f.mean),
                flow_amp=float(f.amplitude), flow_w=2.0 * np.pi * f.frequency, up=float(np.asarray(sc.up)[0]),
                d_force=float(sc.disturbance.force), d_start=float(sc.disturbance.start),
                force_gain=float(pp.constants.force_gain), weight=float(np.asarray(pp.constants.weight)[0, 0]),
                inv_mass=float(pp.inv_mass), stokes=float(c.stokes), newton=float(c.newton),
                form_per_root=float(c.form_per_root), inverse_root=float(c.inverse_root),
                h=h, half=half, sixth=sixth, two=two, n_sub=int(sim.substeps), p0=float(sc.trajectory.start[0]))


def _per_member_key(sc):
    # what the floor takes as one value for every member: everything but Gbar, K_tsm and the noise
    d = _shared_constants(sc)
    return tuple(sorted(d.items())), sc.trajectory, sc.simulation.duration


def floor_inputs(scenarios):
    """The floor's arguments for structurally equal 1-D scenarios that differ in Gbar, K_tsm and noise.

    Parameters
    ----------
    scenarios : list of Scenario

    Returns
    -------
    dict
        Keyword arguments of :func:`floor_loop` but the outputs: times (n_t,), bounds, coefficients
        (n_seg, 6), the noise tables (B, n_t) (one shared row of zeros without noise), Gbar and K_tsm (B,),
        and the shared scalars.
    """
    scs = list(scenarios)
    sc0 = scs[0]
    key = _per_member_key(sc0)
    for i, sc in enumerate(scs[1:], 1):
        if _per_member_key(sc) != key:
            raise ValueError(f"scenarios[{i}] differs from scenarios[0] in more than Gbar, Ktsm, the noise and seed")
    times = sc0.simulation.times
    n_t = len(times)
    if all(sc.sensor.noise == "none" for sc in scs):
        noise = np.zeros((1, n_t))
    else:
        noise = np.empty((len(scs), n_t))
        for j, sc in enumerate(scs):
            noise[j] = mr.noise_table(sc.sensor, n_t, 1, np.random.default_rng(sc.simulation.seed))[0]
    gains = [control_gains(sc.controller) for sc in scs]
    return dict(times=times, bounds=np.ascontiguousarray(sc0.trajectory.boundaries),
                coef=np.ascontiguousarray(sc0.trajectory.coefficients()[:, :, 0]), noise=noise,
                gbar=np.array([float(g.Gbar) for g in gains]), ktsm=np.array([float(g.Ktsm) for g in gains]),
                **_shared_constants(sc0))


def floor_run(inputs):
    """Run :func:`floor_loop` on :func:`floor_inputs`; returns {"p", "e", "u"} each (B, n_t)."""
    B, n_t = len(inputs["gbar"]), len(inputs["times"])
    out = {name: np.empty((B, n_t)) for name in SIGNALS}
    floor_loop(**inputs, out_p=out["p"], out_e=out["e"], out_u=out["u"])
    return out


def engine_signals(scenarios):
    """mrcontrol's numpy engine on the same members: p, e, u each (B, n_t), from ``simulate_batch``."""
    sig = mr.simulate_batch(list(scenarios), record=SIGNALS).signals
    return {name: np.asarray(sig[name][0]) for name in SIGNALS}


def largest_difference(got, ref):
    """Per signal: max |got - ref| / max |ref| and the number of samples whose bits differ."""
    out = {}
    for name in SIGNALS:
        a, b = got[name], ref[name]
        scale = float(np.max(np.abs(b)))
        out[name] = (float(np.max(np.abs(a - b))) / scale if scale else float(np.max(np.abs(a))),
                     int(np.count_nonzero(a != b)))
    return out


def _check(label, scenarios, failures):
    """Compare the floor with simulate_batch on ``scenarios``; print the differences."""
    diff = largest_difference(floor_run(floor_inputs(scenarios)), engine_signals(scenarios))
    size = len(scenarios) * len(scenarios[0].simulation.times)
    parts = ", ".join(f"{n} {g4(r)} ({k}/{size} not bit-equal)" for n, (r, k) in diff.items())
    print(f"  {label}: {parts}")
    worst = max(r for r, _ in diff.values())
    if not worst <= TOL:
        failures.append(f"{label}: largest relative difference {worst!r} > {TOL:g}")
    return worst


def check_all(duration=None):
    """The floor against the engine: default scenario, Fig. 3-12b over seeds, per-member Gbar and K_tsm."""
    change = {} if duration is None else {"simulation.duration": duration}
    sc = mr.Scenario().updated(change)
    failures = []
    print("floor = numpy engine? max |floor - engine| / max |engine| per signal (tolerance "
          f"{g4(TOL)}); pow: {POW}")
    single = floor_run(floor_inputs([sc]))
    resp = mr.simulate(sc).response
    ref = {name: np.asarray(mr.signal(resp, name)) for name in SIGNALS}
    diff = largest_difference(single, ref)
    print("  default scenario vs mr.simulate: "
          + ", ".join(f"{n} {g4(r)} ({k}/{single[n].size} not bit-equal)" for n, (r, k) in diff.items()))
    if not max(r for r, _ in diff.values()) <= TOL:
        failures.append("default scenario vs simulate")
    _check("default scenario vs simulate_batch", [sc], failures)
    _check("Fig. 3-12b, seeds 0..4", [fig_3_12b(s, **change) for s in range(5)], failures)
    gbars = (0.0002, 0.0005, 0.001, 0.002)
    _check("Fig. 3-12b, per-member Gbar and K_tsm, seeds 0..3",
           [fig_3_12b(s, **change, **{"controller.Gbar": g, "controller.Ktsm": 370.0 - 50 * s})
            for s, g in enumerate(gbars)], failures)
    _check("default scenario (no noise), per-member Gbar", [sc.updated({"controller.Gbar": g}) for g in gbars],
           failures)
    if failures:
        raise SystemExit("the floor and the engine disagree: " + "; ".join(failures))


# --- timing -------------------------------------------------------------------------------------------------

def _timed(fn, repeats):
    """Best wall time of ``repeats`` calls with the CPU time of that call (s, s) and the last result."""
    best, result = None, None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        if best is None or wall < best[0]:
            best = (wall, cpu)
    return best, result


def batch_members(n, duration=None):
    """B noisy Fig. 3-12b members, member j with seed j and its own Gbar (0.0001 to 0.0004)."""
    change = {} if duration is None else {"simulation.duration": duration}
    return [fig_3_12b(j, **change, **{"controller.Gbar": float(g)})
            for j, g in enumerate(np.linspace(0.0001, 0.0004, n))]


def _batch_response(scs):
    loop = mr.build_loop(scs[0])
    params = [mr.scenario_params(s, loop.params) for s in scs]
    x0 = np.stack([mr.initial_state(s, loop) for s in scs], axis=1)
    return mr.batch_response(loop, scs[0].simulation.times, x0, params=params, record=list(SIGNALS))


def _row(rows, label, wall_cpu, base=None):
    rows.append((label, wall_cpu, base))


def _print_rows(title, rows, n_steps):
    print(f"\n{title}")
    w = max(len(r[0]) for r in rows) + 2
    print(f"  {'path':<{w}}{'wall (s)':>10}{'CPU (s)':>10}{'ns/member-step':>16}{'x floor':>10}")
    floor_wall = rows[0][1][0]
    for label, (wall, cpu), members in rows:
        print(f"  {label:<{w}}{g4(wall):>10}{g4(cpu):>10}{g4(wall / (members * n_steps) * 1e9):>16}"
              f"{g4(wall / floor_wall):>10}")


def _one_thread(fn):
    """``fn`` run with numba on one thread (the previous thread count restored after)."""
    def call():
        n = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            return fn()
        finally:
            numba.set_num_threads(n)
    return call


def time_single(repeats, duration):
    """Single run of the default scenario: floor (1 thread, all threads), simulate, input_output_response."""
    sc = mr.Scenario() if duration is None else mr.Scenario().updated({"simulation.duration": duration})
    inputs, n = floor_inputs([sc]), numba.get_num_threads()
    rows = []
    _row(rows, "floor: floor_loop call, 1 thread", _timed(_one_thread(lambda: floor_run(inputs)), repeats)[0], 1)
    _row(rows, f"floor: floor_loop call, {n} threads", _timed(lambda: floor_run(inputs), repeats)[0], 1)
    _row(rows, "floor + setup (floor_inputs), 1 thread",
         _timed(_one_thread(lambda: floor_run(floor_inputs([sc]))), repeats)[0], 1)
    _row(rows, "mr.simulate(sc) (default engine)", _timed(lambda: mr.simulate(sc), repeats)[0], 1)
    loop = mr.build_loop(sc)
    x0, t = mr.initial_state(sc, loop), sc.simulation.times
    _row(rows, "control.input_output_response(build_loop(sc)) (once)",
         _timed(lambda: control.input_output_response(loop, t, 0, x0), 1)[0], 1)
    _print_rows(f"single run, default scenario (Fig. 3-5b), {g4(sc.simulation.duration)} s, "
                f"{len(t)} steps", rows, len(t))
    print(f"  mr.simulate / floor loop (1 thread): {g4(rows[3][1][0] / rows[0][1][0])}x wall, "
          f"{g4(rows[3][1][1] / rows[0][1][1])}x CPU   (issue 25's target for the compiled engine: a single run "
          ">= 30x faster than mr.simulate)")


def time_batch(n, repeats, duration):
    """B members of Fig. 3-12b: floor (all threads, one thread, with setup), simulate_batch, batch_response."""
    scs = batch_members(n, duration)
    n_t, threads = len(scs[0].simulation.times), numba.get_num_threads()
    rows = []
    inputs = floor_inputs(scs)
    _row(rows, f"floor: floor_loop call, {threads} threads", _timed(lambda: floor_run(inputs), repeats)[0], n)
    _row(rows, "floor: floor_loop call, 1 thread", _timed(_one_thread(lambda: floor_run(inputs)), repeats)[0], n)
    inputs = None                                   # its noise tables freed before the next rows
    _row(rows, f"floor + setup (floor_inputs: constants, noise tables), {threads} threads",
         _timed(lambda: floor_run(floor_inputs(scs)), repeats)[0], n)
    _row(rows, "mr.simulate_batch(scs) (once)", _timed(lambda: mr.simulate_batch(scs), 1)[0], n)
    _row(rows, "build_loop + batch_response(p, e, u) (once)", _timed(lambda: _batch_response(scs), 1)[0], n)
    _print_rows(f"B = {n} members, Fig. 3-12b with a seed and a Gbar each, {n_t} steps", rows, n_t)
    (w_all, c_all), (w_one, c_one), (w_sb, c_sb) = rows[0][1], rows[1][1], rows[3][1]
    print(f"  simulate_batch / floor loop: wall {g4(w_sb / w_all)}x ({threads} threads), {g4(w_sb / w_one)}x "
          f"(1 thread); CPU {g4(c_sb / c_all)}x, {g4(c_sb / c_one)}x   (issue 25's target for the compiled "
          "engine: within 1.5x of the floor loop)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, nargs="+", default=None,
                    help="member counts B (default: 1000 10000; --quick: 200)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repetitions (default: 3; --quick: 1)")
    ap.add_argument("--quick", action="store_true", help="0.5 s runs, 200 members, one repeat")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's, one per core)")
    ap.add_argument("--pow", choices=("auto", "libm"), default="auto",
                    help="|x|**gamma: auto (numpy's own routine where numpy uses SVML) or the C library's pow")
    args = ap.parse_args(argv)
    members = args.members or ([200] if args.quick else [1000, 10000])
    repeats = args.repeats or (1 if args.quick else 3)
    duration = 0.5 if args.quick else None
    if repeats < 1 or min(members) < 1:
        ap.error("--repeats and --members must be at least 1")
    if args.threads:
        numba.set_num_threads(args.threads)
    if args.pow == "libm":                            # before the first compile, which binds _POW
        global _POW, POW
        _POW, POW = _libm_pow, "libm (forced)"
    print(machine_line())
    print(f"numba {numba.__version__}, numba.get_num_threads() = {numba.get_num_threads()}; pow: {POW}; "
          f"started {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    w0, c0 = time.perf_counter(), time.process_time()
    floor_run(floor_inputs([mr.Scenario().updated({"simulation.duration": 0.01})]))
    print(f"compile (first call, parallel=True): wall {g4(time.perf_counter() - w0)} s, "
          f"CPU {g4(time.process_time() - c0)} s; threading layer {numba.threading_layer()}")
    check_all(duration)
    time_single(repeats, duration)
    for n in members:
        time_batch(n, repeats, duration)


if __name__ == "__main__":
    main()
