"""python-control's own blocks in the batched engine. :func:`lti_kernel` reads a ``control.StateSpace``
(a discrete system at the loop's period, a static gain, a ``control.summing_junction``) as a
:class:`~mrcontrol.blocks.kernel.Kernel`, so :func:`mrcontrol.batch_response` steps it for every member
at once, as matrix products over the member axis: ``x' = A x + B u``, ``y = C x + D u``.
:func:`nlsys_kernel` runs a ``control.NonlinearIOSystem``'s own functions: once a step for every member
when they broadcast over a trailing member axis (probed, or declared with :func:`vectorized`), else one
member at a time (:func:`member_by_member_reason` says why).

:func:`mrcontrol.engine.plan` takes it for any ``StateSpace`` subsystem that carries no kernel of its
own; a continuous one joins a discrete loop through :func:`mrcontrol.sampled` first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .blocks.kernel import Kernel, base_name
from .errors import ParameterError
from .members import short_repr

__all__ = ["lti_kernel", "nlsys_kernel", "vectorized", "member_by_member_reason", "runs_member_by_member"]


def lti_kernel(sys: Any) -> Kernel:
    """The kernel of a discrete-time or static ``control.StateSpace`` block.

    Parameters
    ----------
    sys : control.StateSpace
        The block: ``dt`` the loop's period, or ``None`` (static, no states).

    Returns
    -------
    Kernel
        Its ``output`` is ``C x + D u`` and its ``update`` ``A x + B u`` on (n, B) arrays; its ``direct``
        names the inputs with a non-zero column of ``D`` (the feedthrough the engine orders blocks by).

    Raises
    ------
    ParameterError
        For a continuous-time block, naming the fix (:func:`mrcontrol.sampled`).

    Examples
    --------
    >>> import control
    >>> k = lti_kernel(control.summing_junction(inputs=["r", "-y"], output="e"))
    >>> k.output(0.0, np.zeros((0, 2)), np.array([[1.0, 2.0], [0.25, 0.5]]), None).tolist()
    [[0.75, 1.5]]
    >>> k.direct
    ('r', 'y')
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    if n and sys.dt == 0:
        raise ParameterError(f"block {sys.name!r} is continuous-time (dt = 0): the batched runner steps a "
                             f"discrete loop; sample it first: mrcontrol.sampled({sys.name}, dt)")
    labels = list(sys.input_labels)
    direct = tuple(dict.fromkeys(base_name(labels[j]) for j in range(D.shape[1]) if np.any(D[:, j] != 0)))

    def output(t: float, x: np.ndarray, u: np.ndarray, p: Any) -> np.ndarray:
        y = D @ u
        return C @ x + y if n else y

    def update(t: float, x: np.ndarray, u: np.ndarray, p: Any) -> np.ndarray:
        return A @ x + B @ u

    return Kernel(inputs=tuple(labels), outputs=tuple(sys.output_labels), states=tuple(sys.state_labels),
                  output=output, update=update if n else None, direct=direct)


class _PerMember(tuple):
    """A block's parameter dicts: one shared by every member, or one per member (``prepare_batch``);
    ``checked`` notes which functions were checked against single-member calls in this run."""

    checked: set
    stacked: dict | None

    def at(self, m: int) -> dict:
        return self[0] if len(self) == 1 else self[m]

    def vector(self) -> dict:
        # the values for one call on every member: a value that varies as an array (B,), made once a run
        if len(self) == 1:
            return self[0]
        stacked = getattr(self, "stacked", None)
        if stacked is None:
            stacked = self.stacked = {k: (np.asarray([d[k] for d in self]) if any(d[k] is not v for d in self)
                                          else v) for k, v in self[0].items()}
        return stacked


def _probe_points(sys: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    # x = 0, u = 0 and three fixed random points: where the probes of an nlsys look
    rng = np.random.default_rng(20261224)
    n, m = sys.nstates, sys.ninputs
    return [(np.zeros(n), np.zeros(m))] + [(rng.normal(size=n), rng.normal(size=m)) for _ in range(3)]


def _probe_direct(sys: Any) -> tuple[str, ...]:
    """The inputs whose value moves the output, probed at x = 0, u = 0 and at three fixed random points
    (python-control knows no feedthrough of an nlsys). The engine orders the blocks by it; pass
    ``direct=`` to :func:`nlsys_kernel` where an output reads an input only in some region of its space."""
    direct = []
    for j, label in enumerate(sys.input_labels):
        tried = 0
        for x, u in _probe_points(sys):
            moved = u.copy()
            moved[j] += 1.37
            try:
                with np.errstate(all="ignore"):
                    y0 = _reals(sys.output(0.0, x, u, sys.params))
                    y1 = _reals(sys.output(0.0, x, moved, sys.params))
            except Exception:                    # noqa: BLE001 - a point the function refuses: the next one
                continue
            tried += 1
            if not np.array_equal(y0, y1, equal_nan=y0.dtype.kind == "f" and y1.dtype.kind == "f"):
                direct.append(base_name(label))
                break
        else:
            if not tried:                        # no point answered: read it as direct, the safe side
                direct.append(base_name(label))
    return tuple(dict.fromkeys(direct))


class _Calls:
    """A user's nlsys functions as a kernel's ``output`` and ``update`` on (n, B) arrays: one call on every
    member when they broadcast over a trailing member axis (``reason`` None), else one call per member."""

    def __init__(self, sys: Any, vectorized: bool | None) -> None:
        self.sys, self.declared = sys, vectorized
        self.reason = "declared: vectorized=False" if vectorized is False else None
        if vectorized is None:
            self.reason = _broadcast_problem(sys, self)

    def function(self, what: str) -> Any:
        sys = self.sys
        if what == "update":
            return sys.updfcn
        return sys.outfcn if sys.outfcn is not None else (lambda t, x, u, p: x[:sys.noutputs])

    def rows(self, what: str) -> int:
        return self.sys.noutputs if what == "output" else self.sys.nstates

    def output(self, t: float, x: Any, u: Any, p: _PerMember) -> np.ndarray:
        return self.call("output", t, x, u, p)

    def update(self, t: float, x: Any, u: Any, p: _PerMember) -> np.ndarray:
        return self.call("update", t, x, u, p)

    def call(self, what: str, t: float, x: Any, u: Any, p: _PerMember) -> np.ndarray:
        u = np.zeros((0, 1)) if u is None else np.asarray(u, dtype=float)   # a source: no inputs
        B = max(u.shape[-1], len(p), 1 if x is None or np.ndim(x) < 2 else np.shape(x)[-1])
        x = np.zeros((0, B)) if x is None or np.size(x) == 0 else np.asarray(x, dtype=float)
        u = u if u.shape[-1] == B else np.broadcast_to(u, (u.shape[0], B))
        if what in p.checked:
            if self.reason is None:
                return self.vector(what, t, x, u, p, B)
            return self.members(what, t, x, u, p, range(B))
        p.checked.add(what)                          # this run's first call: checked against one per member
        y = self.first(what, t, x, u, p, B) if self.reason is None else self.members(what, t, x, u, p, range(B))
        bad = np.isnan(y) & np.all(np.isfinite(x), axis=0) & np.all(np.isfinite(u), axis=0)
        if bad.any():
            m = int(np.nonzero(bad.any(axis=0))[0][0])
            raise ParameterError(f"block {self.sys.name!r}: its {what} function returned NaN at t = {t:.4g} s "
                                 f"(member {m}) from a finite state and inputs; it must return real numbers")
        return y

    def members(self, what: str, t: float, x: np.ndarray, u: np.ndarray, p: _PerMember, which: Any) -> np.ndarray:
        f, rows = self.function(what), self.rows(what)
        try:
            out = [_column(self.sys, what, f(t, x[:, m], u[:, m], p.at(m)), rows) for m in which]
        except ParameterError:
            raise
        except Exception as exc:                 # noqa: BLE001 - the user's function: named, and chained
            raise _raised(self.sys, what, t, exc) from exc
        return np.stack(out, axis=1) if out else np.zeros((rows, 0))

    def vector(self, what: str, t: float, x: np.ndarray, u: np.ndarray, p: _PerMember, B: int) -> np.ndarray:
        try:
            y = _reals(self.function(what)(t, x, u, p.vector()))
        except Exception as exc:                 # noqa: BLE001 - the user's function: named, and chained
            raise _raised(self.sys, what, t, exc) from exc
        rows = self.rows(what)
        if y.dtype.kind != "f" or y.size not in (rows, rows * B):
            raise ParameterError(f"block {self.sys.name!r}: its {what} function returned {y.dtype.name} of shape "
                                 f"{y.shape} on {B} members at once at t = {t:.4g} s; expected real numbers of "
                                 f"shape ({rows}, {B}) (or declare mrcontrol.vectorized({self.sys.name}, False))")
        return y.reshape(rows, B) if y.size == rows * B else np.broadcast_to(y.reshape(rows, 1), (rows, B))

    def first(self, what: str, t: float, x: np.ndarray, u: np.ndarray, p: _PerMember, B: int) -> np.ndarray:
        which = range(B) if B <= 256 else np.unique(np.linspace(0, B - 1, 256).astype(int))
        single = self.members(what, t, x, u, p, which)
        problem = _disagreement(self, what, t, x, u, p, B, which, single)
        if problem is None:
            return self.vector(what, t, x, u, p, B)
        if self.declared:
            raise ParameterError(f"block {self.sys.name!r} was declared vectorized, but its {what} function "
                                 f"{problem}; declare mrcontrol.vectorized({self.sys.name}, False)")
        self.reason = f"its {what} function {problem}"
        return single if B <= 256 else self.members(what, t, x, u, p, range(B))


def _disagreement(calls: _Calls, what: str, t: float, x: np.ndarray, u: np.ndarray, p: _PerMember, B: int,
                  which: Any, single: np.ndarray) -> str | None:
    # why one call on every member is not the single-member calls (shape, error or values), or None
    try:
        with np.errstate(all="ignore"):
            y = _reals(calls.function(what)(t, x, u, p.vector()))
    except Exception as exc:                     # noqa: BLE001 - any failure means "does not broadcast"
        return f"raised {type(exc).__name__} on {B} members at once ({exc})"[:200]
    rows = calls.rows(what)
    if y.dtype.kind != "f":
        return f"returned no real numbers on {B} members at once"
    if y.size not in (rows, rows * B):
        return f"returned shape {y.shape} on {B} members at once; expected ({rows}, {B})"
    y = y.reshape(rows, B) if y.size == rows * B else np.broadcast_to(y.reshape(rows, 1), (rows, B))
    y = y[:, list(which)]
    scale = np.maximum(np.max(np.abs(np.nan_to_num(single)), axis=1, keepdims=True, initial=0.0), 1e-300)
    same = (np.abs(y - single) <= 1e-10 * scale) | (np.isnan(y) & np.isnan(single)) | (y == single)
    if not np.all(same):
        return f"gave other values on {B} members at once than one member at a time"
    return None


def _broadcast_problem(sys: Any, calls: _Calls) -> str | None:
    """Why ``sys``'s functions do not broadcast over a trailing member axis (probed at four points as four
    members, against single-member calls), or None when they do."""
    points = _probe_points(sys)
    x = np.stack([pt[0] for pt in points], axis=1)
    u = np.stack([pt[1] for pt in points], axis=1)
    p = _shared_params(sys.params)
    whats = ("output", "update") if sys.nstates else ("output",)
    for what in whats:
        try:
            with np.errstate(all="ignore"):
                single = calls.members(what, 0.0, x, u, p, range(x.shape[1]))
        except Exception as exc:                 # noqa: BLE001 - fails one member at a time: unknown
            return f"its {what} function failed one member at a time at the probe points ({exc})"[:200]
        problem = _disagreement(calls, what, 0.0, x, u, p, x.shape[1], range(x.shape[1]), single)
        if problem is not None:
            return f"its {what} function {problem}"
    return None


def _raised(sys: Any, what: str, t: float, exc: Exception) -> ParameterError:
    # a user's function raised: one line naming the block, the function and the time
    return ParameterError(f"block {sys.name!r}: its {what} function raised {type(exc).__name__} at t = {t:.4g} s: "
                          f"{exc}")


def _reals(value: Any) -> np.ndarray:
    # a result as a float array, or an array of None for anything but real numbers (complex, strings, ragged)
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        return np.asarray(None)
    return a.astype(float) if a.dtype.kind in "buif" else np.asarray(None)


def _column(sys: Any, what: str, value: Any, rows: int) -> np.ndarray:
    # one member's result as a column of ``rows`` reals, or one line naming the block and the function
    a = _reals(value)
    if a.dtype.kind != "f" or a.size != rows:
        raise ParameterError(f"block {sys.name!r}: its {what} function returned {short_repr(value)}; expected "
                             f"{rows} real number(s), one per {'output' if what == 'output' else 'state'}")
    return a.reshape(rows)


def nlsys_kernel(sys: Any, direct: Any = None, vectorized: bool | None = None) -> Kernel:
    """The kernel of a discrete-time or static ``control.NonlinearIOSystem`` without one of its own: its
    ``updfcn`` and ``outfcn``, with each member's ``params``.

    When the functions broadcast over a trailing member axis (``x`` of shape (n_states, B), ``u`` of shape
    (n_inputs, B), a parameter that varies an array of shape (B,)) they run once a step for every
    member; else one member at a time, calling the same functions with the same values as
    ``control.input_output_response``. Each run's first call of each function is checked against
    single-member calls. :attr:`~mrcontrol.batch.BatchResult.member_by_member` names the blocks that ran
    member by member, and why.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The block: ``dt`` the loop's period, or ``None`` (static).
    direct : sequence of str, optional
        Base names of the inputs its output reads directly. Default: found by probing the output
        function with each input moved at four fixed points.
    vectorized : bool, optional
        True: the functions broadcast (a first call that disagrees with single-member calls is refused);
        False: run member by member. Default: found by probing at four fixed points as four members, and
        confirmed at each run's first step (member by member if not).

    Returns
    -------
    Kernel

    Raises
    ------
    ParameterError
        For a continuous-time block, naming the fix (:func:`mrcontrol.sampled`).

    Examples
    --------
    >>> import control
    >>> gain = control.nlsys(None, lambda t, x, u, p: p["k"] * u, inputs="u", outputs="y", params={"k": 2.0})
    >>> k = nlsys_kernel(gain)
    >>> k.output(0.0, np.zeros((0, 2)), np.array([[1.0, 3.0]]), k.prepared()).tolist(), k.direct
    ([[2.0, 6.0]], ('u',))
    >>> print(member_by_member_reason(k))
    None
    """
    if sys.dt == 0 and sys.dt is not None and sys.dt is not True and sys.nstates:
        raise ParameterError(f"block {sys.name!r} is continuous-time (dt = 0): the batched runner steps a "
                             f"discrete loop; sample it first: mrcontrol.sampled({sys.name}, dt)")
    if vectorized not in (None, True, False):
        raise ParameterError(f"vectorized = {vectorized!r}: must be True, False or None (found by probing)")
    direct = _probe_direct(sys) if direct is None else tuple(direct)
    calls = _Calls(sys, vectorized)
    return Kernel(inputs=tuple(sys.input_labels), outputs=tuple(sys.output_labels),
                  states=tuple(sys.state_labels), output=calls.output,
                  update=calls.update if sys.nstates else None,
                  direct=direct, params=dict(sys.params), prepare=_shared_params, prepare_batch=_member_params)


def _shared_params(values: Any) -> _PerMember:
    p = _PerMember((dict(values),))
    p.checked = set()
    return p


def _member_params(members: Any) -> _PerMember:
    p = _PerMember(tuple(dict(m) for m in members))
    p.checked = set()
    return p


def vectorized(sys: Any, flag: bool = True) -> Any:
    """Declare whether a ``control.NonlinearIOSystem``'s functions broadcast over a trailing member axis.

    The batched runner then calls them once a step for every member (``flag`` True) or one member at a
    time (False), instead of probing. A declaration that is wrong is caught at a run's first step: the
    call on every member is checked against single-member calls, and refused naming the block.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        A discrete-time or static block (a continuous one goes through :func:`mrcontrol.sampled` first).
    flag : bool
        Whether the functions broadcast.

    Returns
    -------
    control.NonlinearIOSystem
        ``sys`` itself, carrying the kernel (``sys.kernel``) the runner steps.

    Examples
    --------
    >>> import control
    >>> sq = vectorized(control.nlsys(None, lambda t, x, u, p: u ** 2, inputs="u", outputs="y"))
    >>> sq.kernel.output(0.0, None, np.array([[1.0, 3.0]]), sq.kernel.prepared()).tolist()
    [[1.0, 9.0]]
    """
    if type(sys).__name__ != "NonlinearIOSystem" or not hasattr(sys, "updfcn"):
        raise ParameterError(f"vectorized({type(sys).__name__}): takes a control.NonlinearIOSystem")
    if flag not in (True, False):
        raise ParameterError(f"vectorized(flag={flag!r}): must be True or False")
    own = getattr(sys, "kernel", None)
    if own is not None and not isinstance(getattr(own.output, "__self__", None), _Calls):
        raise ParameterError(f"vectorized: block {sys.name!r} has its own mrcontrol kernel (io_block), which "
                             "runs every member at once already")
    sys.kernel = nlsys_kernel(sys, vectorized=bool(flag))
    return sys


def member_by_member_reason(kernel: Kernel) -> str | None:
    """Why ``kernel`` (an :func:`nlsys_kernel`) calls its block's functions one member at a time, or None.

    Parameters
    ----------
    kernel : Kernel
        A block's kernel.

    Returns
    -------
    str or None
        None for a kernel that runs every member at once (any kernel but a member-by-member nlsys).

    Examples
    --------
    >>> import control
    >>> k = nlsys_kernel(control.nlsys(None, lambda t, x, u, p: [float(u[0])], inputs=1, outputs=1))
    >>> member_by_member_reason(k)[:45]
    'its output function raised TypeError on 4 mem'
    """
    calls = getattr(kernel.output, "__self__", None)
    return calls.reason if isinstance(calls, _Calls) else None


def runs_member_by_member(kernel: Kernel) -> bool:
    """Whether ``kernel`` is an :func:`nlsys_kernel` that calls its block's functions one member at a time.

    Parameters
    ----------
    kernel : Kernel
        A block's kernel.

    Returns
    -------
    bool

    Examples
    --------
    >>> import control
    >>> runs_member_by_member(nlsys_kernel(control.nlsys(None, lambda t, x, u, p: u, inputs=1, outputs=1)))
    False
    >>> runs_member_by_member(nlsys_kernel(control.nlsys(None, lambda t, x, u, p: u, inputs=1, outputs=1),
    ...                                    vectorized=False))
    True
    """
    return member_by_member_reason(kernel) is not None
