"""A continuous block as a discrete one: :func:`sampled` holds its inputs over each period.

python-control refuses to interconnect a continuous-time system (``dt = 0``) with a discrete-time one
("Systems have incompatible timebases"), so a continuous plant under a discrete controller, the most
common sampled-data loop, does not run as drawn. :func:`sampled` turns the continuous block into an
ordinary discrete-time python-control system at the controller's period, with its inputs held over
each period (a zero-order hold, as a DAC holds them):

- an LTI system (``StateSpace``, ``TransferFunction``) exactly, by ``control.c2d`` with ``method="zoh"``;
- a ``NonlinearIOSystem`` by fixed-step classical RK4 sub-steps over each period, its output function
  unchanged.

The result keeps the block's name, signal names and ``params``, so ``control.interconnect`` and
``control.input_output_response`` (and ``params=`` there) take the mixed loop as they take any other.
mrcontrol's own bead plant, :func:`~mrcontrol.blocks.plant.sampled_plant`, is the same hold with the same
RK4 (:func:`rk4_hold`) specialised to eq. 3-1.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from . import _validate as _v
from .errors import ParameterError
from .limits import MAX_SUBSTEPS

__all__ = ["SAMPLING_METHODS", "sampled", "rk4_hold", "rk4_steps"]

#: The methods :func:`sampled` offers: ``"zoh"`` (exact, LTI blocks) and ``"rk4"`` (nonlinear blocks).
SAMPLING_METHODS = ("zoh", "rk4")


@functools.lru_cache(maxsize=16)
def rk4_steps(dt: float, substeps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The step constants of :func:`rk4_hold`: h, h/2, h/6 and 2 for ``h = dt / substeps``, as read-only
    0-d arrays (faster operands than Python numbers, the same values).

    Parameters
    ----------
    dt : float
        The period, s.
    substeps : int
        RK4 steps per period.

    Returns
    -------
    tuple of four 0-d ndarray

    Examples
    --------
    >>> [float(c) for c in rk4_steps(0.5, 4)]
    [0.125, 0.0625, 0.020833333333333332, 2.0]
    """
    h = dt / substeps
    out = tuple(np.array(v) for v in (h, 0.5 * h, h / 6.0, 2.0))
    for a in out:
        a.setflags(write=False)
    return out  # type: ignore[return-value]


def rk4_hold(f: Any, t: float, x: np.ndarray, u: np.ndarray, dt: float, substeps: int) -> np.ndarray:
    """Integrate ``dx/dt = f(t, x, u)`` over one period ``dt`` with ``u`` held, by classical RK4.

    The one RK4 hold step of the package: :func:`sampled` runs it, and the bead plant's
    (:func:`~mrcontrol.blocks.plant.rk4_hold_step`) is this scheme specialised to eq. 3-1 (the same
    stages, sums and constants: the same bits, ``tests/blocks/test_plant_rk4.py``).

    Parameters
    ----------
    f : callable
        ``f(t, x, u) -> dx/dt``, arrays of the state's shape.
    t : float
        Time at the start of the period, s.
    x : ndarray
        State at the start of the period.
    u : ndarray
        The input, held over the period.
    dt : float
        The period, s.
    substeps : int
        RK4 steps per period.

    Returns
    -------
    ndarray
        The state at ``t + dt``: each step ``x + h/6 ((k1 + k4) + 2 (k2 + k3))``.

    Examples
    --------
    >>> x = rk4_hold(lambda t, x, u: -x + u, 0.0, np.array([0.0]), np.array([1.0]), 0.1, 10)
    >>> print(f"{float(x[0]):.10f}, exact {1 - np.exp(-0.1):.10f}")   # dx/dt = -x + 1 from 0, after 0.1 s
    0.0951625820, exact 0.0951625820
    """
    h, half, sixth, two = rk4_steps(dt, substeps)
    step = dt / substeps
    for i in range(substeps):
        s = t + i * step
        k1 = np.asarray(f(s, x, u), dtype=float)
        k2 = np.asarray(f(s + step / 2, x + half * k1, u), dtype=float)
        k3 = np.asarray(f(s + step / 2, x + half * k2, u), dtype=float)
        k4 = np.asarray(f(s + step, x + h * k3, u), dtype=float)
        x = x + sixth * ((k1 + k4) + two * (k2 + k3))
    return x


def sampled(sys: Any, dt: float, substeps: int = 10, method: str | None = None, name: str | None = None) -> Any:
    """The continuous block ``sys`` as a discrete-time block of period ``dt``, its inputs held over each
    period.

    Parameters
    ----------
    sys : control.StateSpace, control.TransferFunction or control.NonlinearIOSystem
        A continuous-time block (``sys.dt == 0``). A static block (no states) is returned with
        ``dt=None``, which python-control connects to any timebase.
    dt : float
        The period, s (> 0): the discrete controller's ``dt``.
    substeps : int
        RK4 steps per period for a nonlinear block, 1 to :data:`~mrcontrol.limits.MAX_SUBSTEPS`
        (default 10). An LTI block is sampled exactly and takes none.
    method : {"zoh", "rk4"}, optional
        ``"zoh"`` for an LTI block (the default there; ``control.c2d``'s exact zero-order hold), ``"rk4"``
        for a nonlinear one (its default).
    name : str, optional
        The new block's name (default: the block's own, so the loop's signal names stay).

    Returns
    -------
    control.StateSpace, control.TransferFunction or control.NonlinearIOSystem
        A discrete-time block with ``dt``, the same inputs, outputs, states and ``params``.

    Raises
    ------
    ParameterError
        If ``sys`` is not a python-control system, is already discrete, ``dt`` is not a finite number
        > 0, ``substeps`` is out of range, or ``method`` does not fit the block.

    Examples
    --------
    >>> import control
    >>> plant = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], name="plant", inputs="u", outputs="y")
    >>> d = sampled(plant, 0.1)
    >>> d.dt, d.name, d.input_labels, round(float(d.A[0, 0]), 6)          # exp(-0.1)
    (0.1, 'plant', ['u'], 0.904837)
    """
    import control

    if not isinstance(sys, control.InputOutputSystem):
        raise ParameterError(f"sampled: sys = {_v.shown(sys)}: must be a python-control system (control.ss, "
                             "control.tf or control.nlsys)")
    block = repr(sys.name)
    if sys.dt is None or sys.dt is True or sys.dt != 0:
        raise ParameterError(f"sampled: block {block} has dt = {sys.dt!r}: it is not continuous-time (dt = 0); "
                             "connect a discrete or static block as it is")
    dt = _v.real("sampled: dt", dt, gt=0)
    if name is None:
        name = sys.name
    elif not isinstance(name, str) or not name:
        raise ParameterError(f"sampled: name = {_v.shown(name)}: must be a non-empty str (default: the block's own)")
    if isinstance(sys, (control.StateSpace, control.TransferFunction)):
        if method not in (None, "zoh"):
            raise ParameterError(f"sampled: method = {method!r}: block {block} is LTI, sampled exactly by "
                                 "'zoh' (control.c2d's zero-order hold)")
        return control.c2d(sys, dt, method="zoh", name=name)
    if method not in (None, "rk4"):
        raise ParameterError(f"sampled: method = {method!r}: block {block} is nonlinear; the method is 'rk4'")
    substeps = _v.integer("sampled: substeps", substeps, ge=1, le=MAX_SUBSTEPS)
    return _sampled_nonlinear(control, sys, dt, substeps, name)


def _sampled_nonlinear(control: Any, sys: Any, dt: float, substeps: int, name: str) -> Any:
    # the nlsys with its update replaced by one RK4-held period of its dynamics; its output unchanged.
    # Its own functions are called as python-control calls them (the values python-control's ``dynamics``
    # and ``output`` would pass), without flattening, so that functions that broadcast over a trailing
    # member axis still do (mrcontrol.control_blocks.nlsys_kernel)
    kwargs = dict(inputs=sys.input_labels, outputs=sys.output_labels, name=name, params=dict(sys.params))
    n_out = sys.noutputs

    def output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        if sys.outfcn is None:
            return x[:n_out]
        return sys.outfcn(t, x, u, {**sys.params, **params})

    if not sys.nstates:
        return control.NonlinearIOSystem(None, output, dt=None, **kwargs)

    def update(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        values = {**sys.params, **params}
        x = np.asarray(x, dtype=float)

        def f(s: float, xs: np.ndarray, us: np.ndarray) -> np.ndarray:
            return np.asarray(sys.updfcn(s, xs, us, values), dtype=float).reshape(xs.shape)
        return rk4_hold(f, t, x, np.asarray(u, dtype=float), dt, substeps)

    return control.NonlinearIOSystem(update, output, states=sys.state_labels, dt=dt, **kwargs)
