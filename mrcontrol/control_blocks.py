"""python-control's own blocks in the batched engine. :func:`lti_kernel` reads a ``control.StateSpace``
(a discrete system at the loop's period, a static gain, a ``control.summing_junction``) as a
:class:`~mrcontrol.blocks.kernel.Kernel`, so :func:`mrcontrol.batch_response` steps it for every member
at once, as matrix products over the member axis: ``x' = A x + B u``, ``y = C x + D u``.
:func:`nlsys_kernel` runs a ``control.NonlinearIOSystem``'s own functions one member at a time.

:func:`mrcontrol.engine.plan` takes it for any ``StateSpace`` subsystem that carries no kernel of its
own; a continuous one joins a discrete loop through :func:`mrcontrol.sampled` first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _validate as _v
from .blocks.kernel import Kernel, base_name
from .errors import ParameterError

__all__ = ["lti_kernel", "nlsys_kernel", "runs_member_by_member"]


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
    """A block's parameter dicts: one shared by every member, or one per member (``prepare_batch``)."""

    def at(self, m: int) -> dict:
        return self[0] if len(self) == 1 else self[m]


def _probe_direct(sys: Any) -> tuple[str, ...]:
    """The inputs whose value moves the output, probed at x = 0, u = 0 and at three fixed random points
    (python-control knows no feedthrough of an nlsys). The engine orders the blocks by it; pass
    ``direct=`` to :func:`nlsys_kernel` where an output reads an input only in some region of its space."""
    rng = np.random.default_rng(20261224)
    n, m = sys.nstates, sys.ninputs
    points = [(np.zeros(n), np.zeros(m))] + [(rng.normal(size=n), rng.normal(size=m)) for _ in range(3)]
    direct = []
    for j, label in enumerate(sys.input_labels):
        for x, u in points:
            moved = u.copy()
            moved[j] += 1.37
            y0 = np.asarray(sys.output(0.0, x, u, sys.params), dtype=float)
            y1 = np.asarray(sys.output(0.0, x, moved, sys.params), dtype=float)
            if not np.array_equal(y0, y1):
                direct.append(base_name(label))
                break
    return tuple(dict.fromkeys(direct))


def nlsys_kernel(sys: Any, direct: Any = None) -> Kernel:
    """The kernel of a discrete-time or static ``control.NonlinearIOSystem`` without one of its own: its
    ``updfcn`` and ``outfcn`` called one member at a time, with each member's ``params``.

    A member's run calls the same functions with the same values as ``control.input_output_response``;
    :attr:`~mrcontrol.batch.BatchResult.member_by_member` names such blocks.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The block: ``dt`` the loop's period, or ``None`` (static).
    direct : sequence of str, optional
        Base names of the inputs its output reads directly. Default: found by probing the output
        function with each input moved at x = 0 and x = 1.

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
    """
    if sys.dt == 0 and sys.dt is not None and sys.dt is not True and sys.nstates:
        raise ParameterError(f"block {sys.name!r} is continuous-time (dt = 0): the batched runner steps a "
                             f"discrete loop; sample it first: mrcontrol.sampled({sys.name}, dt)")
    direct = _probe_direct(sys) if direct is None else tuple(direct)

    def columns(f: Any, t: float, x: Any, u: np.ndarray, p: _PerMember, rows: int, what: str) -> np.ndarray:
        u = np.zeros((0, 1)) if u is None else np.asarray(u, dtype=float)      # a source: one column, shared
        B = u.shape[-1]
        x = np.zeros((0, B)) if x is None or np.size(x) == 0 else np.asarray(x, dtype=float)
        out = [_values(f(t, x[:, m], u[:, m], p.at(m)), rows, what) for m in range(B)]
        return np.stack(out, axis=1) if out else np.zeros((rows, 0))

    def _values(value: Any, rows: int, what: str) -> np.ndarray:
        # one member's result as a column of ``rows`` reals, or one line naming the block and the function
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            a = np.asarray(None)
        if a.dtype.kind != "f" or a.size != rows:
            raise ParameterError(f"block {sys.name!r}: its {what} function returned {_v.shown(value)}; expected "
                                 f"{rows} real number(s), one per {'output' if what == 'output' else 'state'}")
        return a.reshape(rows)

    def output(t: float, x: np.ndarray, u: np.ndarray, p: _PerMember) -> np.ndarray:
        return columns(sys.output, t, x, u, p, sys.noutputs, "output")

    def update(t: float, x: np.ndarray, u: np.ndarray, p: _PerMember) -> np.ndarray:
        return columns(sys.dynamics, t, x, u, p, sys.nstates, "update")

    return Kernel(inputs=tuple(sys.input_labels), outputs=tuple(sys.output_labels),
                  states=tuple(sys.state_labels), output=output, update=update if sys.nstates else None,
                  direct=direct, params=dict(sys.params), prepare=_shared_params, prepare_batch=_member_params)


def _shared_params(values: Any) -> _PerMember:
    return _PerMember((dict(values),))


def _member_params(members: Any) -> _PerMember:
    return _PerMember(tuple(dict(m) for m in members))


def runs_member_by_member(kernel: Kernel) -> bool:
    """Whether ``kernel`` is an :func:`nlsys_kernel`, which calls its block's functions one member at a time.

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
    True
    """
    return kernel.prepare_batch is _member_params
