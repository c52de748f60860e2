"""The compiled engine: a plan's schedule and its kernels' own functions compiled by numba into one loop.

The numpy engine (:mod:`mrcontrol.engine`) calls each block's kernel once a step from Python. This
engine writes the same schedule as Python source, one function for the whole run, and compiles it with
numba together with the kernels' own ``output`` and ``update`` functions (``numba.njit`` of the very
closures the numpy engine calls: there is no second copy of any block's math). The arrays keep the
numpy engine's layout, (n, B) with the member last.

A kernel compiles when its functions use the part of numpy that numba supports and read their
parameters ``p`` as floats, arrays or named tuples of them; the functions it calls at module level are
made callable from compiled code by :func:`jitable` (a registry: nothing is imported until the compiled
engine is first used, so ``import mrcontrol`` does not import numba). A block that does not compile
makes the run fall back to the numpy engine: :func:`compile_plan` raises :class:`NotCompiled`, naming
the block and numba's reason. Shared sources (the desired path, say) and the loop's inputs are
tabulated by the numpy engine before the run, as it does for itself.

numba is an optional dependency: ``pip install 'mrcontrol[compiled]'``.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os
import pkgutil
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .compiled_cache import cached_njit, note_jitable, schedule_file
from .errors import MrcontrolError, ParameterError

__all__ = ["CompiledFallbackWarning", "NotCompiled", "jitable", "numba_version", "compile_plan", "run_compiled"]

#: Functions registered with :func:`jitable` (made callable from compiled code when numba is loaded).
_JITABLE: list[Callable[..., Any]] = []
#: Modules whose module-level functions compiled kernels may call (registered at the first compile).
_MODULES = ("mrcontrol.blocks", "mrcontrol.sampling")
_REGISTERED: set[int] = set()
#: Compiled functions by what they compile (a kernel closure's code and frozen values; a schedule's source).
_CACHE: dict[Any, Any] = {}


class NotCompiled(MrcontrolError):
    """A plan the compiled engine cannot compile: the message names the block and why."""


class CompiledFallbackWarning(UserWarning):
    """The compiled engine was asked for and the run fell back to numpy: the message names the block and why."""


def jitable(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Mark a module-level function of one's own that a compiled kernel calls.

    Python calls ``fn`` as it is; the compiled engine makes it callable from compiled code
    (``numba.extending.register_jitable``) when it first compiles. mrcontrol's own blocks need no mark.

    Parameters
    ----------
    fn : callable
        A function written in the numpy subset numba compiles.

    Returns
    -------
    callable
        ``fn`` itself.

    Examples
    --------
    >>> @jitable
    ... def gain(x, k):
    ...     return k * x
    >>> gain(2.0, 3.0)
    6.0
    """
    _JITABLE.append(fn)
    note_jitable(fn)
    return fn


def numba_version() -> str | None:
    """The installed numba's version, or None when it is not installed (the compiled engine is optional).

    Returns
    -------
    str or None
    """
    try:
        import numba
    except ImportError:
        return None
    return str(numba.__version__)


def _numba() -> Any:
    # numba, with every function compiled kernels may call registered; or refused naming the extra
    try:
        import numba
        from numba.extending import register_jitable
    except ImportError:
        raise ParameterError("engine='compiled' needs numba: pip install 'mrcontrol[compiled]'") from None
    for f in _JITABLE + _module_functions():
        if id(f) not in _REGISTERED:
            register_jitable(f)
            _REGISTERED.add(id(f))
    return numba


#: LLVM's optimisation level for the engine's compiles, unless the user sets ``NUMBA_OPT``: on the thesis
#: loop, level 1 compiles 2.7 times faster than numba's default 3 and runs as fast (docs/performance.md).
OPT_LEVEL = 1


@contextlib.contextmanager
def _opt_level(numba: Any) -> Any:
    # numba's pass builders read config.OPT at each compile: OPT_LEVEL for the engine's own compiles only
    if "NUMBA_OPT" in os.environ:
        yield
        return
    config = numba.core.config
    saved = config.OPT
    config.OPT = type(saved)(OPT_LEVEL)
    try:
        yield
    finally:
        config.OPT = saved


@functools.lru_cache(maxsize=1)
def _module_functions() -> list[Callable[..., Any]]:
    # every function defined at module level in the modules of _MODULES and their submodules (looked up
    # once per process)
    functions: list[Callable[..., Any]] = []
    for root in _MODULES:
        package = importlib.import_module(root)
        names = [root] + [f"{root}.{m.name}" for m in pkgutil.iter_modules(getattr(package, "__path__", []))]
        for name in names:
            module = importlib.import_module(name)
            functions += [f for f in vars(module).values()
                          if isinstance(f, types.FunctionType) and f.__module__ == name]
    return functions


def _full(y: np.ndarray, B: int) -> np.ndarray:
    # a kernel's result (n, B) or (n, 1) as a new (n, B) array (a state never shares memory with Y)
    out = np.empty((y.shape[0], B))
    for i in range(y.shape[0]):
        for m in range(B):
            out[i, m] = y[i, m] if y.shape[1] == B else y[i, 0]
    return out


def _put(Y: np.ndarray, start: int, y: np.ndarray) -> None:
    # rows start.. of the signal array from a result (n, B) or (n, 1)
    B = Y.shape[1]
    for i in range(y.shape[0]):
        for m in range(B):
            Y[start + i, m] = y[i, m] if y.shape[1] == B else y[i, 0]


def _helpers(numba: Any) -> dict[str, Any]:
    if "helpers" not in _CACHE:
        _CACHE["helpers"] = {"full": cached_njit(numba, _full), "put": cached_njit(numba, _put)}
    return _CACHE["helpers"]


def _frozen(value: Any) -> Any:
    # a hashable stand-in for a closure's captured value (numba freezes them at compile time)
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, types.FunctionType):
        return _function_key(value)
    if isinstance(value, (tuple, list)):
        return (type(value).__name__,) + tuple(_frozen(v) for v in value)
    try:
        hash(value)
    except TypeError:
        return ("id", id(value))
    return (type(value).__name__, value)


def _function_key(f: Any) -> Any:
    cells = tuple(_frozen(c.cell_contents) for c in (f.__closure__ or ()))
    return (f.__code__, cells, _frozen(f.__defaults__ or ()))


def _jitted(numba: Any, f: Callable[..., Any]) -> Any:
    key = ("kernel", _function_key(f))
    if key not in _CACHE:
        _CACHE[key] = cached_njit(numba, f)
    return _CACHE[key]


def _terms(row: np.ndarray) -> list[tuple[int, float]]:
    return [(int(c), float(row[c])) for c in np.nonzero(row)[0]]


def _sum(terms: Sequence[tuple[int, float]], source: Callable[[int], str]) -> str:
    # each term's gain times its source, summed left to right in column order (as FixedSum sums)
    parts = [source(c) if g == 1.0 else f"{source(c)} * {g!r}" for c, g in terms]
    return " + ".join(parts) if parts else None  # type: ignore[return-value]


def _gather(name: str, rows: np.ndarray, B: str) -> list[str]:
    """Source lines that put a block's inputs, the map ``rows`` (inputs × signal rows) applied to Y, in a
    new C-contiguous array ``name``, in one loop over the members: every kernel then sees the types it was
    first compiled for, and scalar loops compile in a fraction of the time numba takes for row assignments."""
    if not rows.shape[0]:
        return [f"{name} = EMPTY"]
    terms = [_terms(r) for r in rows]
    lines = [f"{name} = np.empty(({rows.shape[0]}, {B}))", f"for m in range({B}):"]
    for r, t in enumerate(terms):
        lines.append(f"    {name}[{r}, m] = {_sum(t, lambda c: f'Y[{c}, m]') or '0.0'}")
    return lines


def _record_lines(plan_: Any, sel: Sequence[int]) -> list[str]:
    # the recorded loop outputs of step k into R[k]: the output map's rows over [Y; subsystem inputs]
    om, cm, n_out = plan_.output_map[list(sel)], plan_.connect_map, plan_.n_outputs

    def source(c: int) -> str:
        if c < n_out:
            return f"Y[{c}, m]"
        return f"({_sum(_terms(cm[c - n_out]), lambda s: f'Y[{s}, m]') or '0.0'})"

    return ["for m in range(B):"] + [f"    R[k, {r}, m] = {_sum(_terms(row), source) or '0.0'}"
                                     for r, row in enumerate(om)]


def _source(plan_: Any, blocks: Sequence[tuple[Any, Any]], tables: Sequence[tuple[slice, np.ndarray]],
            sel: Sequence[int], states: bool) -> str:
    """The run as Python source: one function over the times, every block's output then every update."""
    cm = plan_.connect_map
    args = ["times", "Y", "R", "XS", "finite", "EMPTY"] + [f"x{j}" for j in range(len(blocks))] \
        + [f"p{j}" for j in range(len(blocks))] + [f"tab{i}" for i in range(len(tables))]
    body = ["B = Y.shape[1]", "n_t = times.shape[0]", "for k in range(n_t):", "    t = times[k]"]
    for i, (rows, _) in enumerate(tables):
        body.append(f"    put(Y, {rows.start}, tab{i}[k])")
    for j, (rec, _) in enumerate(blocks):
        if states and rec.state.stop > rec.state.start:
            body.append(f"    XS[{rec.state.start}:{rec.state.stop}, :, k] = x{j}")
        body += ["    " + line for line in _gather(f"u{j}", cm[rec.inp], "B")]
        body.append(f"    put(Y, {rec.out.start}, out{j}(t, x{j}, u{j}, p{j}))")
    body += ["    " + line for line in _record_lines(plan_, sel)]
    watch = np.nonzero(np.any(plan_.output_map[:, :plan_.n_outputs] != 0, axis=0))[0].tolist()
    if watch:
        body += ["    for m in range(B):", "        if finite[m] == n_t:",
                 f"            for r in {tuple(watch)!r}:", "                if not np.isfinite(Y[r, m]):",
                 "                    finite[m] = k", "                    break"]
    for j, (rec, _) in enumerate(blocks):
        if rec.kernel.update is not None:
            body += ["    " + line for line in _gather(f"u{j}", cm[rec.inp], "B")]
            body.append(f"    x{j} = full(upd{j}(t, x{j}, u{j}, p{j}), B)")
    return "def run(" + ", ".join(args) + "):\n" + "\n".join("    " + line for line in body) + "\n    return 0\n"


def _placeholder(p: Any) -> Any:
    # what a compiled kernel gets for p: its prepared parameters, or 0.0 for a kernel without any (numba
    # cannot type an empty dict)
    return 0.0 if isinstance(p, Mapping) and not p else p


def compile_plan(plan_: Any, blocks: Sequence[tuple[Any, Any]], tables: Sequence[tuple[slice, np.ndarray]],
                 sel: Sequence[int], states: bool = False) -> Callable[..., Any]:
    """The compiled run of ``plan_``'s blocks (from :func:`mrcontrol.engine.program`).

    Parameters
    ----------
    plan_ : mrcontrol.engine.Plan
    blocks : list of (block record, p)
        The blocks that run, in feedthrough order.
    tables : list of (rows, table)
        Rows written from tables at each time.
    sel : sequence of int
        The recorded loop outputs.
    states : bool
        Also record the states before each update.

    Returns
    -------
    callable
        ``run(times, Y, R, XS, finite, EMPTY, x0.., p0.., tab0..)``, compiled.

    Raises
    ------
    ParameterError
        Without numba.
    """
    numba = _numba()
    source = _source(plan_, blocks, tables, sel, states)
    # __name__: an importable module, which numba imports when it loads the schedule from the disk cache
    namespace: dict[str, Any] = {"__name__": __name__, "np": np, **_helpers(numba)}
    kernels = []
    for j, (rec, _) in enumerate(blocks):
        namespace[f"out{j}"] = _jitted(numba, rec.kernel.output)
        kernels.append(rec.kernel.output)
        if rec.kernel.update is not None:
            namespace[f"upd{j}"] = _jitted(numba, rec.kernel.update)
            kernels.append(rec.kernel.update)
    key = ("run", source, tuple(_function_key(f) for f in kernels))
    if key not in _CACHE:
        file = schedule_file(source, kernels)     # None: no disk cache, or a kernel it cannot key
        exec(compile(source, file or f"<mrcontrol compiled schedule of {len(blocks)} blocks>", "exec"), namespace)
        _CACHE[key] = cached_njit(numba, namespace["run"]) if file else numba.njit(namespace["run"])
    return _CACHE[key]


def _warm(numba: Any, blocks: Sequence[tuple[Any, Any]], xs: Sequence[np.ndarray], ps: Sequence[Any], t0: float,
          B: int) -> None:
    # compile each kernel on the run's own types, so that a block numba refuses is named with its reason
    for (rec, _), x, p in zip(blocks, xs, ps):
        u = np.zeros((rec.inp.stop - rec.inp.start, B))
        for what in ("output", "update"):
            f = getattr(rec.kernel, what)
            if f is None:
                continue
            if not isinstance(f, types.FunctionType):
                raise NotCompiled(f"block {rec.name!r}: its {what} is a {type(f).__name__}, not a function numba "
                                  "compiles (a python-control nlsys's own functions run in Python)")
            try:
                with np.errstate(all="ignore"):
                    _jitted(numba, f)(t0, x, u, p)
            except Exception as exc:             # noqa: BLE001 - numba's typing errors, and what it cannot lower
                raise NotCompiled(f"block {rec.name!r}: its {what} does not compile ({_cause(exc)})") from None


#: What the deepest line of a numba error says when it names the cause.
_CAUSES = ("Untyped global name", "Use of unsupported", "Cannot determine Numba type", "non-precise type",
           "Unknown attribute", "Invalid use of", "Cannot unify", "Rejected as the implementation raised")


def _cause(exc: Exception) -> str:
    # the one line of a numba error that names the cause (its deepest such line), cut to 160 characters
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    named = [i for i, line in enumerate(lines) if line.startswith(_CAUSES)]
    if not named:
        return next((line for line in lines if not line.startswith("Failed in")), type(exc).__name__)[:160]
    i = named[-1]
    reason = lines[i] if not lines[i].endswith(":") or i + 1 == len(lines) else f"{lines[i]} {lines[i + 1]}"
    return reason[:160]


def run_compiled(plan_: Any, blocks: Sequence[tuple[Any, Any]], tables: Sequence[tuple[slice, np.ndarray]],
                 x0: np.ndarray, times: np.ndarray, sel: Sequence[int], groups: Sequence[int],
                 states: bool = False) -> tuple[list[np.ndarray], np.ndarray, np.ndarray | None]:
    """Run ``plan_`` compiled: the recorded loop outputs, each member's finite prefix, and the states.

    Parameters
    ----------
    plan_ : mrcontrol.engine.Plan
    blocks, tables
        What :func:`mrcontrol.engine.program` returns for the run: the blocks that run with their
        prepared parameters, and the tabulated rows.
    x0 : ndarray, shape (n_states, B)
    times : ndarray, shape (n_t,)
    sel : sequence of int
        The loop outputs recorded, in order.
    groups : sequence of int
        The row counts of the recorded signals, in the order of ``sel``.
    states : bool
        Also return the states (n_states, B, n_t) at each time, before its update.

    Returns
    -------
    (list of ndarray, ndarray, ndarray or None)
        Each recorded signal (rows, B, n_t); per member, the samples before its first non-finite loop
        output; the states or None.

    Raises
    ------
    NotCompiled
        Naming a block numba does not compile (the caller falls back to the numpy engine).
    ParameterError
        Without numba.
    """
    numba = _numba()
    B, n_t = x0.shape[1], len(times)
    xs = [np.ascontiguousarray(x0[rec.state]) for rec, _ in blocks]
    ps = [_placeholder(p) for _, p in blocks]
    with _opt_level(numba):
        _warm(numba, blocks, xs, ps, float(times[0]), B)
        run = compile_plan(plan_, blocks, tables, sel, states)
    Y = np.zeros((plan_.n_outputs, B))
    R = np.empty((n_t, len(sel), B))
    XS = np.empty((plan_.n_states, B, n_t) if states else (0, 1, 1))
    finite = np.full(B, n_t, dtype=np.int64)
    tabs = [np.ascontiguousarray(np.asarray(table, dtype=float)) for _, table in tables]
    with np.errstate(all="ignore"), _opt_level(numba):
        run(np.asarray(times, dtype=float), Y, R, XS, finite, np.zeros((0, B)), *xs, *ps, *tabs)
    edges = np.concatenate([[0], np.cumsum(groups)]).astype(int)
    signals = [R[:, a:b, :].transpose(1, 2, 0) for a, b in zip(edges[:-1], edges[1:])]
    return signals, finite, XS if states else None
