"""Prototypes of a compiled engine: the plant and the controller kernels in numba and in JAX, measured.

The question (issue 25): which compiler should run mrcontrol's kernels (:class:`mrcontrol.Kernel`) and the
engine's schedule as one compiled loop? The prototypes compile **the kernels' own functions**: each
function object (``plant_kernel(...).update``, ``controller_kernel(...).output`` / ``.update`` and every
mrcontrol function they call) is cloned with :func:`rebind`, the same code object with ``np`` bound to the
target namespace (numpy for numba, ``jax.numpy`` for JAX) and its callees cloned likewise. Only the
functions a compiler refuses are replaced, by the versions :func:`overrides_numba` and :func:`overrides_jax`
name; :func:`survey` prints which of the existing functions compile as they are and why the others do not.
The results and the choice: ``docs/performance.md``.

The loop closed here: constant flow v_f = 0.045 m/s, no disturbance, no sensor noise, saturation
``np.clip(u, -0.07, 0.07)`` T/m, the ``thesis-1d`` quintic tabulated beforehand, one axis, member j
starting at ``-1e-4 j / B`` m (so the members differ), parameters shared by all members. Variants:

* ``numpy``: the kernels as they are, called once per step for all members, as the engine calls them;
* ``numba array``: the same functions compiled (njit), on (n, B) arrays, the step loop compiled too;
* ``numba members``: per-member scalar loops (serial, and ``prange`` over members), the step loop inside;
* ``jax scan``: ``jax.jit`` of a ``lax.scan`` over steps on (n, B) arrays (float64);
* ``jax vmap``: the same scan for one member, ``jax.vmap`` over members.

Run: ``python benchmarks/compiler_prototypes.py`` (numba part in the project venv; the JAX part runs when
``jax`` imports, else it says it is skipped). ``--members 1 1000 10000`` and ``--steps 2500`` are the
defaults; ``--survey`` prints only the compile-as-is table. To measure the kernels of one commit while the
working tree changes: ``git archive <commit> mrcontrol | tar -x -C /tmp/snap`` and ``PYTHONPATH=/tmp/snap``.
"""

import argparse
import inspect
import os
import sys
import time
import types
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import g4, machine_line  # noqa: E402

from mrcontrol.blocks import controller as C  # noqa: E402
from mrcontrol.blocks import physics as PH  # noqa: E402
from mrcontrol.blocks import plant as P  # noqa: E402
from mrcontrol.blocks.physics import Bead, Blood  # noqa: E402
from mrcontrol.blocks.trajectory import evaluate_trajectory, trajectory_preset  # noqa: E402
from mrcontrol.sampling import rk4_steps  # noqa: E402

try:
    import numba
except ImportError:                      # pragma: no cover - the project venv has it
    numba = None
try:
    import jax
    import jax.numpy as jnp
    jax.config.update("jax_enable_x64", True)      # float64: without it JAX computes in float32
except ImportError:
    jax = jnp = None

L, U_MAX, V_F, N_SUB = 0.002, 0.07, 0.045, P.DEFAULT_SUBSTEPS


# ---------------------------------------------------------------- the kernels and the loop's data
def setup(n_steps):
    """The kernels, their prepared ``p``, the tabulated desired path (shared by every member)."""
    pk = P.plant_kernel(Bead(), Blood(), [1.0], 1, L, N_SUB)
    ck = C.controller_kernel(C.Controller(), 1, L)
    times = np.arange(n_steps) * L
    p_d, v_d, a_d = evaluate_trajectory(trajectory_preset("thesis-1d"), times)       # (1, n_t) each
    return types.SimpleNamespace(pk=pk, ck=ck, pp=pk.prepared(), pc=ck.prepared(), times=times,
                                 ref=np.ascontiguousarray(np.concatenate([p_d, v_d, a_d])))  # (3, n_t)


def initial(B):
    """Plant state (2, B) and controller state (9, B): member j at rest at -1e-4 j / B m."""
    p0 = -1e-4 * np.arange(B) / B
    xc = np.stack([C.controller_initial_state([p]) for p in p0], axis=1)
    return np.stack([p0, np.zeros(B)]), np.ascontiguousarray(xc)


def numpy_loop(s, B):
    """The kernels as they are: each step the engine's order (outputs, saturation, updates). Returns P (n_t, B)."""
    xp, xc = initial(B)
    pk, ck, pp, pc = s.pk, s.ck, s.pp, s.pc
    n_t = s.ref.shape[1]
    uc, up = np.zeros((6, B)), np.zeros((3, B))
    up[1] = V_F
    rec = np.empty((n_t, B))
    for k in range(n_t):
        t = s.times[k]
        y = pk.output(t, xp, None, pp)[:1]
        uc[0], uc[1:4] = y, s.ref[:, k:k + 1]
        u = ck.output(t, xc, uc, pc)
        u_sat = np.clip(u, -U_MAX, U_MAX)
        uc[4], uc[5] = u_sat, u
        rec[k] = y
        xc = ck.update(t, xc, uc, pc)
        up[0] = u_sat
        xp = pk.update(t, xp, up, pp)
    return rec


# ---------------------------------------------------------------- one source, several namespaces
def rebind(f, ns, wrap, overrides, memo=None):
    """``f`` cloned with ``np`` bound to ``ns``; every mrcontrol function it calls (global or closure
    cell) is cloned likewise, or taken from ``overrides`` (original function -> replacement source),
    and each clone is passed through ``wrap`` (``numba.njit``, or nothing for JAX)."""
    memo = {} if memo is None else memo
    if f in memo:
        return memo[f]
    src = overrides.get(f, f)
    g = dict(src.__globals__)
    g["np"] = ns
    for name in _names(src.__code__):
        obj = g.get(name)
        if _ours(obj):
            g[name] = rebind(obj, ns, wrap, overrides, memo)
    cells = None
    if src.__closure__:
        cells = tuple(types.CellType(rebind(c.cell_contents, ns, wrap, overrides, memo)
                                     if _ours(c.cell_contents) else c.cell_contents) for c in src.__closure__)
    memo[f] = wrap(types.FunctionType(src.__code__, g, src.__name__, src.__defaults__, cells))
    return memo[f]


def _names(code):
    # the global names a code object and the functions defined inside it read
    inner = (c for c in code.co_consts if isinstance(c, types.CodeType))
    return set(code.co_names).union(*(_names(c) for c in inner))


def _ours(obj):
    return isinstance(obj, types.FunctionType) and (obj.__module__ or "").startswith(("mrcontrol", __name__))


def closure_cell(f, name):
    """The function held in closure cell ``name`` of ``f`` (the kernels' inner ``split``)."""
    return f.__closure__[f.__code__.co_freevars.index(name)].cell_contents


# What had to change. Each replaces one existing function; the comment says what the compiler refused.
def rk4_fixed(p, v, u, v_f, d, params, dt, n_substeps):
    # plant._rk4 (commit 31c5096) without np.broadcast / the in-place branch; the step constants as floats
    # (numba cannot call the lru_cache'd rk4_steps; they are the same values)
    h = dt / n_substeps
    return rk4_fixed_steps(p, v, u, v_f, d, params, (h, 0.5 * h, h / 6.0, 2.0), n_substeps)


def rk4_fixed_steps(p, v, u, v_f, d, params, steps, n_substeps):
    # the same for a later plant._rk4 that takes the step constants (JAX: still no np.broadcast, no out=)
    k = params.constants
    held = _held_acceleration(u, d, k.force_gain, k.weight, params.inv_mass)
    p, v = P.rk4_substeps(p, v, v_f, held, params.drag_per_mass, steps, n_substeps)
    return np.concatenate((p, v))


def _rk4_takes_dt():
    return "dt" in inspect.signature(P._rk4).parameters


def magnetic_force_fixed(u, volume, magnetization):
    # physics.unchecked_magnetic_force: numba refuses np.asarray(u, dtype=float) (the builtin float as dtype)
    return volume * magnetization * u


def drag_fixed(dv, c, out=None):
    # physics.drag_from_coefficients: numba has no np.sum(..., keepdims=True) and types both branches of
    # `dv.shape[0] == 1` (a scalar has no shape): the one-axis speed |dv| here; an n-axis build would
    # choose the norm over the axes when the kernel is built, not per call
    speed = np.abs(dv)
    return dv * (c.stokes + speed * (c.form_per_root / (c.inverse_root + np.sqrt(speed)) + c.newton))


def rate_difference(y, state, dt, mode, time_constant, v_hat):
    # controller._rate: numba types every branch of the run-time string `mode`, and filtered_derivative
    # with time_constant=None does not type (None + float); the mode must be chosen when the kernel is built
    return (y - state.y1) / dt, state.zv


def acceleration_now_difference(y, state, dt, mode, time_constant, a_hat):
    # controller._acceleration_now: the same
    return (y - 2.0 * state.y1 + state.y2) / dt**2, state.za


def delayed_difference(state, dt, mode):
    # controller._delayed_acceleration: compiles as it is at commit 31c5096; later it looks the mode up in a
    # dict of functions, which numba cannot type (the kernels themselves pick the mode's function when built)
    return (state.y1 - 2.0 * state.y2 + state.y3) / dt**2


def split_fixed(x, u):
    # controller_kernel's split: numba refuses ControllerState(*array) (star-args of an array)
    s, n_in = x.reshape(9, 1, -1), u.shape[0]
    return C.ControllerState(s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]), u.reshape(n_in, 1, -1)


drag_from_coefficients = PH.drag_from_coefficients
_held_acceleration = P._held_acceleration


def overrides_numba(s, scalars=False):
    """Original function -> replacement, for numba: those of commit 31c5096, fewer for a later tree."""
    ov = {C._rate: rate_difference, C._acceleration_now: acceleration_now_difference,
          C._delayed_acceleration: delayed_difference}
    if _rk4_takes_dt() or scalars:         # commit 31c5096's plant (later ones compile on arrays as they are)
        ov.update({PH.unchecked_magnetic_force: magnetic_force_fixed, PH.drag_from_coefficients: drag_fixed})
    if _rk4_takes_dt():
        ov[P._rk4] = rk4_fixed
    if "split" in s.ck.output.__code__.co_freevars:       # the kernel's inner split (up to commit 31c5096)
        ov[closure_cell(s.ck.output, "split")] = split_fixed
    return ov


def overrides_jax(s):
    # jax.numpy has no broadcast(); out= does not exist in JAX
    return {P._rk4: rk4_fixed if _rk4_takes_dt() else rk4_fixed_steps}


# ---------------------------------------------------------------- numba
def numba_array_loop(s):
    """The engine's step loop compiled with the kernels' functions (njit clones), on (n, B) arrays."""
    ov = overrides_numba(s)
    memo = {}
    plant_out, plant_up = (rebind(f, np, numba.njit, ov, memo) for f in (s.pk.output, s.pk.update))
    ctrl_out, ctrl_up = (rebind(f, np, numba.njit, ov, memo) for f in (s.ck.output, s.ck.update))

    @numba.njit
    def loop(xp, xc, ref, times, pp, pc, u_max, v_f):
        B, n_t = xp.shape[1], ref.shape[1]
        uc, up = np.zeros((6, B)), np.zeros((3, B))
        up[1] = v_f
        rec = np.empty((n_t, B))
        for k in range(n_t):
            t = times[k]
            y = plant_out(t, xp, None, pp)[:1]
            uc[0] = y[0]
            uc[1:4] = ref[:, k:k + 1]
            u = ctrl_out(t, xc, uc, pc)
            u_sat = np.minimum(np.maximum(u, -u_max), u_max)       # np.clip's values
            uc[4], uc[5] = u_sat[0], u[0]
            rec[k] = y[0]
            xc = ctrl_up(t, xc, uc, pc)
            up[0] = u_sat[0]
            xp = plant_up(t, xp, up, pp)
        return rec

    def run(B):
        xp, xc = initial(B)
        return loop(xp, xc, s.ref, s.times, s.pp, s.pc, U_MAX, V_F)
    return run


def numba_member_loop(s, parallel=True):
    """Per-member scalar loops, prange over members: the kernels' elementwise functions compiled as they
    are on scalars (the controller's estimates, integral, TDC and TSM terms, previous command), the
    plant's substeps by ``plant.rk4_substeps`` (its drag overridden by :func:`drag_fixed`)."""
    ov = overrides_numba(s, scalars=True)
    memo = {}
    command, integral_update = (rebind(f, np, numba.njit, ov, memo) for f in (C._command, C.integral_update))
    rate, acc_now, acc_delayed = (rebind(f, np, numba.njit, ov, memo)
                                  for f in (C._rate, C._acceleration_now, C._delayed_acceleration))
    held_acc, core = (rebind(f, np, numba.njit, ov, memo) for f in (P._held_acceleration, P.rk4_substeps))
    State = C.ControllerState
    k, g = s.pp.constants, s.pc[0]
    plant = (float(k.force_gain), float(k.weight[0, 0]), float(s.pp.inv_mass))
    c = PH.DragCoefficients(*(float(f) for f in s.pp.drag_per_mass))
    h = L / N_SUB
    steps = (h, 0.5 * h, h / 6.0, 2.0)

    @numba.njit(parallel=parallel)
    def loop(x0p, x0c, ref, g, c, plant, steps, u_max, v_f, dt, n_sub):
        B, n_t = x0p.shape[1], ref.shape[1]
        rec = np.empty((B, n_t))                       # a member's record contiguous: no false sharing
        for j in numba.prange(B):
            p, v = x0p[0, j], x0p[1, j]
            st = State(x0c[0, j], x0c[1, j], x0c[2, j], x0c[3, j], x0c[4, j], x0c[5, j], x0c[6, j],
                       x0c[7, j], x0c[8, j])
            for i in range(n_t):
                y, p_d, v_d, a_d = p, ref[0, i], ref[1, i], ref[2, i]
                e = p_d - y                                   # controller_kernel's output, on scalars
                acc = acc_delayed(st, dt, "difference")
                e_dot = v_d - rate(y, st, dt, "difference", None, None)[0]
                integral = integral_update(st.integral, e, st.u1, st.us1, g, dt)
                u = command(e, e_dot, acc, integral, a_d, st, g)
                u_sat = min(max(u, -u_max), u_max)
                rec[j, i] = y
                a_now, za = acc_now(y, st, dt, "difference", None, None)   # controller_kernel's update
                st = State(y, st.y1, st.y2, u, u_sat, integral, st.zv, za, a_now)
                held = held_acc(u_sat, 0.0, plant[0], plant[1], plant[2])
                p, v = core(p, v, v_f, held, c, steps, n_sub)
        return rec

    def run(B):
        xp, xc = initial(B)
        return loop(xp, xc, s.ref, g, c, plant, steps, U_MAX, V_F, L, N_SUB).T
    return run


# ---------------------------------------------------------------- JAX
def _jax_kernels(s):
    """The four kernel functions cloned with ``np`` -> ``jax.numpy`` (the parameters closed over: static)."""
    ov, memo, ident = overrides_jax(s), {}, (lambda f: f)
    po, pu, co, cu = (rebind(f, jnp, ident, ov, memo) for f in (s.pk.output, s.pk.update, s.ck.output, s.ck.update))
    pp, pc = s.pp, s.pc
    return (lambda t, x: po(t, x, None, pp)), (lambda t, x, u: pu(t, x, u, pp)), \
        (lambda t, x, u: co(t, x, u, pc)), (lambda t, x, u: cu(t, x, u, pc))


def _jax_step(kernels):
    """One step of the engine's schedule as a ``lax.scan`` body on (n, B) arrays."""
    plant_out, plant_up, ctrl_out, ctrl_up = kernels

    def step(carry, inp):
        xp, xc = carry
        t, r = inp                                           # r: (3,) p_d, v_d, a_d
        y = plant_out(t, xp)[:1]
        ones = jnp.ones_like(y)
        uc = jnp.concatenate([y, r[:, None] * ones, ones, ones])      # u_sat, u_cmd rows not read by output
        u = ctrl_out(t, xc, uc)
        u_sat = jnp.clip(u, -U_MAX, U_MAX)
        uc = jnp.concatenate([uc[:4], u_sat, u])
        xc = ctrl_up(t, xc, uc)
        xp = plant_up(t, xp, jnp.concatenate([u_sat, V_F * ones, 0.0 * ones]))
        return (xp, xc), y[0]
    return step


def jax_scan_loop(s):
    """``jax.jit`` of a ``lax.scan`` over the steps, the members on the trailing axis."""
    step = _jax_step(_jax_kernels(s))

    @jax.jit
    def loop(xp, xc, times, ref):
        return jax.lax.scan(step, (xp, xc), (times, ref.T))[1]          # (n_t, B)

    def run(B):
        xp, xc = initial(B)
        return np.asarray(loop(xp, xc, s.times, s.ref).block_until_ready())
    return run


def jax_vmap_loop(s):
    """The scan for one member (its state a (n, 1) column), ``jax.vmap`` over the members."""
    step = _jax_step(_jax_kernels(s))

    def one(xp, xc, times, ref):
        return jax.lax.scan(step, (xp[:, None], xc[:, None]), (times, ref.T))[1][:, 0]

    loop = jax.jit(jax.vmap(one, in_axes=(1, 1, None, None), out_axes=1))

    def run(B):
        xp, xc = initial(B)
        return np.asarray(loop(xp, xc, s.times, s.ref).block_until_ready())
    return run


# ---------------------------------------------------------------- what compiles as it is
def _cases(s):
    """(file:function, function, arguments) of the existing functions, on (1, 4) arrays unless scalar."""
    B, pp, pc, g = 4, s.pp, s.pc, s.pc[0]
    a, x, u = np.full((1, B), 0.01), np.zeros((2, B)), np.full((3, B), 0.01)
    xc, uc = np.zeros((9, B)), np.full((6, B), 1e-3)
    st = C.ControllerState(*xc.reshape(9, 1, B))
    big = np.full((1, P.IN_PLACE_MEMBERS), 0.01)
    dt = L if _rk4_takes_dt() else rk4_steps(L, N_SUB)          # a later _rk4 takes the step constants
    return [
        ("blocks/physics.py:unchecked_magnetic_force", PH.unchecked_magnetic_force, (a, 1.0, 1.0)),
        ("blocks/physics.py:drag_from_coefficients", PH.drag_from_coefficients, (a, pp.drag_per_mass)),
        ("blocks/physics.py:drag_from_coefficients (scalar)", PH.drag_from_coefficients, (0.01, pp.drag_per_mass)),
        ("blocks/plant.py:_held_acceleration", P._held_acceleration,
         (a, a, pp.constants.force_gain, pp.constants.weight, pp.inv_mass)),
        ("sampling.py:rk4_steps", rk4_steps, (L, N_SUB)),
        ("blocks/plant.py:_rk4 (B < 256)", P._rk4, (a, a, a, a, a, pp, dt, N_SUB)),
        ("blocks/plant.py:_rk4 (B >= 256, in place)", P._rk4, (big, big, big, big, big, pp, dt, N_SUB)),
        ("blocks/plant.py:rk4_hold_step", P.rk4_hold_step, (a, a, a, a, a, pp.constants, L, N_SUB)),
        ("blocks/plant.py:plant_kernel update", s.pk.update, (0.0, x, u, pp)),
        ("blocks/controller.py:tsm_term", C.tsm_term, (a, g)),
        ("blocks/controller.py:tsm_term (scalar)", C.tsm_term, (0.01, g)),
        ("blocks/controller.py:tdc_term", C.tdc_term, (a, a, a, a, g)),
        ("blocks/controller.py:sliding_variable", C.sliding_variable, (a, a, a, g)),
        ("blocks/controller.py:integral_update", C.integral_update, (a, a, a, a, g, L)),
        ("blocks/controller.py:previous_command", C.previous_command, (a, a, g)),
        ("blocks/controller.py:_command", C._command, (a, a, a, a, a, st, g)),
        ("blocks/controller.py:_rate", C._rate, (a, st, L, "difference", None, None)),
        ("blocks/controller.py:_acceleration_now", C._acceleration_now, (a, st, L, "difference", None, None)),
        ("blocks/controller.py:_delayed_acceleration", C._delayed_acceleration, (st, L, "difference")),
        ("blocks/controller.py:controller_kernel output", s.ck.output, (0.0, xc, uc, pc)),
        ("blocks/controller.py:controller_kernel update", s.ck.update, (0.0, xc, uc, pc)),
    ]


def _reason(exc):
    """The line of a compiler's message that says what it refused."""
    skip = ("Failed in", "During:", "File ", "<source elided>", "There are", "- Of which", "Overload", "^")
    lines = [m.strip() for m in str(exc).splitlines() if m.strip() and not m.strip().startswith(skip)]
    text = lines[0] if lines else type(exc).__name__
    return f"{type(exc).__name__}: {text}"[:110]


def _attempt(compile_and_call):
    try:
        compile_and_call()
        return "OK"
    except Exception as exc:             # a compiler's refusal, whatever its class
        return _reason(exc)


def _jax_call(f, args):
    # arrays become jit arguments (traced); numbers, strings, None and named tuples stay closed over
    at = [i for i, v in enumerate(args) if isinstance(v, np.ndarray)]

    def g(*arrays):
        full = list(args)
        for i, v in zip(at, arrays):
            full[i] = v
        return f(*full)
    return jax.jit(g)(*(args[i] for i in at))


def survey(s):
    """Rows (function, numba as is, numba with callees compiled, jax as is, jax with np -> jax.numpy)."""
    return [[name, *_survey_row(f, args)] for name, f, args in _cases(s)]


def _survey_row(f, args):
    plain = isinstance(f, types.FunctionType)
    row = []
    if numba is not None:
        row.append(_attempt(lambda: numba.njit(f)(*args)))
        row.append(_attempt(lambda: rebind(f, np, numba.njit, {})(*args)) if plain else row[-1])
    if jax is not None:
        row.append(_attempt(lambda: _jax_call(f, args)))
        row.append(_attempt(lambda: _jax_call(rebind(f, jnp, lambda h: h, {}), args)) if plain else row[-1])
    return row


# ---------------------------------------------------------------- measurement
def _timed(run, B, repeats):
    """(best wall s, its CPU s, the record) of ``repeats`` calls of ``run(B)``."""
    best = None
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        rec = run(B)
        w, c = time.perf_counter() - w0, time.process_time() - c0
        if best is None or w < best[0]:
            best = (w, c, rec)
    return best


def _variants(s):
    """Name -> (builder of run(B), whether its compilation depends on B: JAX specialises to shapes)."""
    out = {"numpy": (lambda: (lambda B: numpy_loop(s, B)), False)}
    if numba is not None:
        out["numba array"] = (lambda: numba_array_loop(s), False)
        out["numba members serial"] = (lambda: numba_member_loop(s, parallel=False), False)
        out["numba members prange"] = (lambda: numba_member_loop(s, parallel=True), False)
    if jax is not None:
        out["jax scan"] = (lambda: jax_scan_loop(s), True)
        out["jax vmap"] = (lambda: jax_vmap_loop(s), True)
    return out


def measure(s, members, repeats):
    """Rows (variant, B, wall, CPU, CPU ns per member-step, compile s or None, largest relative difference
    from numpy: max |x - x_numpy| / max |x_numpy| over every recorded position)."""
    n_t, rows, refs = s.ref.shape[1], [], {}
    for name, (build, per_shape) in _variants(s).items():
        w0 = time.perf_counter()
        run = build()
        for i, B in enumerate(members):
            first = None
            if name != "numpy" and (per_shape or i == 0):
                w1 = time.perf_counter()
                run(B)                                     # compiles (numba once, JAX per shape)
                first = time.perf_counter() - (w0 if i == 0 else w1)
            wall, cpu, rec = _timed(run, B, repeats)
            if name == "numpy":
                refs[B] = rec
            diff = float(np.max(np.abs(rec - refs[B])) / np.max(np.abs(refs[B])))
            compile_s = None if first is None else max(first - wall, 0.0)
            rows.append((name, B, wall, cpu, cpu / (B * n_t) * 1e9, compile_s, diff))
            print(f"  {name:<22} B = {B:<6} wall {g4(wall)} s", file=sys.stderr, flush=True)
    return rows


def _versions():
    parts = [machine_line(), f"load average {', '.join(g4(v) for v in os.getloadavg())} at start"]
    if numba is not None:
        parts.append(f"numba {numba.__version__}, {numba.get_num_threads()} threads (NUMBA_NUM_THREADS)")
    if jax is not None:
        parts.append(f"jax {jax.__version__}, devices {[str(d) for d in jax.devices()]}, float64 enabled")
    else:
        parts.append("jax: not importable, JAX variants skipped")
    return parts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, nargs="+", default=[1, 1000, 10000], help="B (default: %(default)s)")
    ap.add_argument("--steps", type=int, default=2500, help="steps of L = 2 ms (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=2, help="timed runs, best kept (default: %(default)s)")
    ap.add_argument("--survey", action="store_true", help="only the compile-as-is table")
    args = ap.parse_args(argv)
    import mrcontrol
    print("\n".join(_versions()))
    print(f"mrcontrol imported from {Path(mrcontrol.__file__).parent}")
    s = setup(args.steps)
    cols = ["function"] + (["numba.njit as is", "numba, callees njit too"] if numba is not None else []) \
        + (["jax.jit as is", "jax, np -> jax.numpy"] if jax is not None else [])
    print("\n| " + " | ".join(cols) + " |\n" + "|---" * len(cols) + "|")
    for row in survey(s):
        print("| " + " | ".join(row) + " |")
    if args.survey:
        return
    print(f"\n{args.steps} steps of L = {L * 1e3:g} ms, {N_SUB} RK4 sub-steps; best of {args.repeats}; "
          "compile = build + first call - best call (numba: once, at the first B; JAX: per B); CPU = "
          "time.process_time (all threads)")
    print("| variant | B | wall s | CPU s | CPU ns / member-step | compile s | max rel. diff vs numpy |")
    print("|---|---|---|---|---|---|---|")
    for name, B, wall, cpu, per, comp, diff in measure(s, args.members, args.repeats):
        print(f"| {name} | {B} | {g4(wall)} | {g4(cpu)} | {g4(per)} | "
              f"{'-' if comp is None else g4(comp)} | {g4(diff)} |")


if __name__ == "__main__":
    main()
