"""The blood flow and the disturbance force: parameters, pure functions and source blocks.

Both sources are functions of time, so they are static blocks (``dt=None``) that connect to the sampled
loop; the plant holds their value over each controller period.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from ..limits import MAX_FLOW_FREQUENCY
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = [
    "FlowProfile",
    "Disturbance",
    "flow_speed",
    "check_flow_sampling",
    "disturbance_force",
    "flow_kernel",
    "disturbance_kernel",
    "flow_source",
    "disturbance_source",
]

_TIME_EPS = 1e-12
#: The flow profile's fields that are parameters (``blood.flow.mean``, …); a custom function is structure.
FLOW_PARAMS = ("mean", "amplitude", "frequency")
#: The disturbance's fields that are parameters (``disturbance.force``, ``disturbance.start``).
DISTURBANCE_PARAMS = ("force", "start")


@dataclass(frozen=True)
class FlowProfile:
    """Blood-flow speed along the flow direction, ``mean + amplitude · sin(2π · frequency · t)``.

    The default is the thesis's ``0.045 + 0.055 sin(2πt)`` m/s (Table 3-1 read with reading 1), peak
    100 mm/s. A constant flow has ``amplitude = 0``. A user-supplied profile is any callable
    ``function(t) -> speed`` (m/s); it replaces the sine.

    Parameters
    ----------
    mean : float
        Mean speed, m/s. Default 0.045.
    amplitude : float
        Sine amplitude, m/s (>= 0). Default 0.055.
    frequency : float
        Sine frequency, Hz (0 to :data:`~mrcontrol.limits.MAX_FLOW_FREQUENCY`; a scenario's sine with an
        amplitude must stay below its Nyquist frequency 1 / (2 L), :func:`check_flow_sampling`). Default 1.
    function : callable or None
        ``function(t)`` gives the speed in m/s at time t in s. Default None (the sine).
    """

    mean: float = 0.045
    amplitude: float = 0.055
    frequency: float = 1.0
    function: Callable[..., Any] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _v.real("blood.flow.mean", self.mean))
        object.__setattr__(self, "amplitude", _v.real("blood.flow.amplitude", self.amplitude, ge=0))
        object.__setattr__(self, "frequency", _v.real("blood.flow.frequency", self.frequency, ge=0,
                                                      le=MAX_FLOW_FREQUENCY))
        if self.function is not None and not callable(self.function):
            raise ParameterError(f"blood.flow.function = {self.function!r}: must be callable or None")

    def __call__(self, t: float | np.ndarray) -> float | np.ndarray:
        """Flow speed at ``t`` (m/s)."""
        if self.function is not None:
            return np.asarray(self.function(t), dtype=float)
        return flow_speed(t, self.mean, self.amplitude, self.frequency)


@dataclass(frozen=True)
class Disturbance:
    """A step force on the bead along z (Fig. 3-7b, reading 10).

    Parameters
    ----------
    force : float
        Step value, N along +z (negative pushes down). Default 0 (no disturbance). The thesis's is
        -2.5e-6 N.
    start : float
        Step time, s (>= 0). Default 1.
    """

    force: float = 0.0
    start: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", _v.real("disturbance.force", self.force))
        object.__setattr__(self, "start", _v.real("disturbance.start", self.start, ge=0))


def flow_speed(t: float | np.ndarray, mean: float | np.ndarray, amplitude: float | np.ndarray,
               frequency: float | np.ndarray) -> float | np.ndarray:
    """Blood-flow speed ``mean + amplitude sin(2π frequency t)`` (Table 3-1, reading 1).

    Parameters
    ----------
    t : float or array_like
        Time, s.
    mean : float or array_like, shape batch
        Mean speed, m/s.
    amplitude : float or array_like, shape batch
        Sine amplitude, m/s.
    frequency : float or array_like, shape batch
        Sine frequency, Hz.

    Returns
    -------
    float or ndarray
        The speed, m/s; broadcasts over batched parameters.

    Examples
    --------
    >>> round(float(flow_speed(0.25, 0.045, 0.055, 1.0)), 12)
    0.1
    """
    return mean + amplitude * np.sin(2.0 * np.pi * frequency * t)


def check_flow_sampling(profile: FlowProfile, dt: float) -> None:
    """Refuse a flow sine at or above the Nyquist frequency ``1 / (2 dt)`` of the controller period.

    The plant holds the flow over each period, so a faster sine would alias silently to another, slower
    flow (at exactly ``1 / (2 dt)`` its samples ``sin(π k)`` are all 0). A sine without amplitude is a
    constant flow whatever its frequency.

    Parameters
    ----------
    profile : FlowProfile
        The flow (a custom ``function`` is the user's own and is not checked).
    dt : float
        The controller period L, s.

    Raises
    ------
    ParameterError
        Naming ``blood.flow.frequency``, its value and the limit.

    Examples
    --------
    >>> check_flow_sampling(FlowProfile(frequency=249.0), 0.002)
    >>> check_flow_sampling(FlowProfile(frequency=250.0), 0.002)
    Traceback (most recent call last):
    ...
    mrcontrol.errors.ParameterError: blood.flow.frequency = 250.0: must be < 250 Hz, the Nyquist frequency ...
    """
    nyquist = 0.5 / dt
    if profile.function is None and profile.amplitude > 0 and not profile.frequency < nyquist:
        raise ParameterError(
            f"blood.flow.frequency = {profile.frequency!r}: must be < {nyquist:.4g} Hz, the Nyquist frequency "
            f"1/(2 simulation.sample_time) of the {dt:.4g} s period; the plant holds the flow over each period, "
            "so a faster sine aliases to another flow")


def disturbance_force(t: float | np.ndarray, force: float | np.ndarray,
                      start: float | np.ndarray) -> float | np.ndarray:
    """The disturbance step ``force · [t >= start]`` (reading 10).

    Parameters
    ----------
    t : float or array_like
        Time, s; a sample within 1e-12 s of ``start`` counts as after it.
    force : float or array_like, shape batch
        Step value, N along +z.
    start : float or array_like, shape batch
        Step time, s.

    Returns
    -------
    ndarray
        The force, N; broadcasts over batched parameters.

    Examples
    --------
    >>> disturbance_force(np.array([0.5, 1.0]), -2.5e-6, 1.0).tolist()
    [0.0, -2.5e-06]
    """
    # one time, one member (isinstance rather than type(): a compiled kernel's floats take this path too)
    if isinstance(t, float) and isinstance(force, float) and isinstance(start, float):
        return force if t >= start - _TIME_EPS else 0.0
    return np.where(t >= np.asarray(start) - _TIME_EPS, force, 0.0)


def _unit(direction, name):
    d = np.asarray(direction, dtype=float)
    norm = np.linalg.norm(d)
    if d.ndim != 1 or not np.isfinite(norm) or norm == 0:
        raise ParameterError(f"{name} = {list(np.atleast_1d(d))}: must be a non-zero vector")
    return d / norm


def flow_kernel(profile: FlowProfile | Callable[..., Any], direction: ArrayLike, dt: float | None = None) -> Kernel:
    """Kernel of :func:`flow_source`; its parameters are ``blood.flow.mean``, ``amplitude``, ``frequency``.

    Parameters
    ----------
    profile : FlowProfile or callable
        The sine profile (its three numbers are the parameters), or a profile with a ``function`` or
        any callable ``profile(t)`` in m/s (no parameters: the function is structure).
    direction : array_like, shape (n_axes,)
        Direction the blood flows in (normalised here).
    dt : float, optional
        The controller period L, s, at which the plant samples the flow: with it, a sine frequency (the
        default's or a run's ``params``) at or above 1 / (2 L) is refused (:func:`check_flow_sampling`).

    Returns
    -------
    Kernel
        ``p`` is ``(mean, amplitude, frequency)`` for the sine, else None.

    Examples
    --------
    >>> k = flow_kernel(FlowProfile(), [0.0, -2.0])
    >>> k.outputs, k.output(0.0, None, None).tolist()
    (('v_f[0]', 'v_f[1]'), [[0.0], [-0.045]])
    >>> k.output(0.0, None, None, (0.03, 0.0, 1.0)).tolist()
    [[0.0], [-0.03]]
    """
    unit = _unit(direction, "flow direction")[:, None]
    outputs = tuple(vector_labels("v_f", unit.size))
    if not isinstance(profile, FlowProfile) or profile.function is not None:
        def function_output(t, x, u, p=None):
            return unit * np.atleast_1d(profile(t))[None, :]

        return Kernel(inputs=(), outputs=outputs, output=function_output)

    def prepare(values):
        f = section_from_params(FlowProfile, "blood.flow", values, FLOW_PARAMS)
        if dt is not None:
            check_flow_sampling(f, dt)
        return f.mean, f.amplitude, f.frequency

    prepare(section_params("blood.flow", profile, FLOW_PARAMS))

    def output(t, x, u, p=(profile.mean, profile.amplitude, profile.frequency)):
        # a number, or one per member: (n, 1) times (B,) broadcasts to (n, B), the products of speed[None, :]
        return unit * flow_speed(t, p[0], p[1], p[2])

    def timeline(times, p):
        return unit * flow_speed(np.asarray(times, dtype=float), *p)[None, :]

    return Kernel(inputs=(), outputs=outputs, output=output, timeline=timeline,
                  params=section_params("blood.flow", profile, FLOW_PARAMS), prepare=prepare)


def disturbance_kernel(disturbance: Disturbance, up: ArrayLike) -> Kernel:
    """Kernel of :func:`disturbance_source`; its parameters are ``disturbance.force`` and ``start``.

    Parameters
    ----------
    disturbance : Disturbance
        The step (the parameters' defaults).
    up : array_like, shape (n_axes,)
        The +z unit vector in the model's axes.

    Returns
    -------
    Kernel
        ``p`` is ``(force, start)``.

    Examples
    --------
    >>> k = disturbance_kernel(Disturbance(force=-2.5e-6), [1.0])
    >>> k.output(2.0, None, None).tolist(), k.output(2.0, None, None, (1e-6, 3.0)).tolist()
    ([[-2.5e-06]], [[0.0]])
    """
    up = np.asarray(up, dtype=float)[:, None]

    def prepare(values):
        d = section_from_params(Disturbance, "disturbance", values, DISTURBANCE_PARAMS)
        return d.force, d.start

    def output(t, x, u, p=(disturbance.force, disturbance.start)):
        # a number, or one per member: (n, 1) times (B,) broadcasts to (n, B), the products of d[None, :]
        return up * disturbance_force(t, p[0], p[1])

    def timeline(times, p):
        return up * disturbance_force(np.asarray(times, dtype=float), *p)[None, :]

    return Kernel(inputs=(), outputs=tuple(vector_labels("d", up.size)), output=output, timeline=timeline,
                  params=section_params("disturbance", disturbance, DISTURBANCE_PARAMS), prepare=prepare)


def flow_source(profile: FlowProfile | Callable[..., Any], direction: ArrayLike, *, dt: float | None = None,
                name: str = "flow") -> control.NonlinearIOSystem:
    """Blood-flow source block: ``v_f = speed(t) · direction``.

    Parameters
    ----------
    profile : FlowProfile
        The speed profile (any callable ``profile(t)`` in m/s).
    direction : array_like, shape (n_axes,)
        Direction the blood flows in (normalised here); the thesis's is down, -z.
    dt : float, optional
        The controller period L, s: a sine at or above 1 / (2 L) is refused (:func:`flow_kernel`).
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Static (``dt=None``); outputs ``v_f[i]`` per axis, m/s.

    Examples
    --------
    >>> blk = flow_source(FlowProfile(), [-1.0])
    >>> blk.output_labels, round(float(blk.output(0.25, [], [])[0]), 12)
    (['v_f[0]'], -0.1)
    """
    return io_block(flow_kernel(profile, direction, dt), name=name, dt=None)


def disturbance_source(disturbance: Disturbance, up: ArrayLike, *, name: str = "dist") -> control.NonlinearIOSystem:
    """Disturbance source block: ``d = force · [t >= start] · up``.

    Parameters
    ----------
    disturbance : Disturbance
        The step.
    up : array_like, shape (n_axes,)
        The +z unit vector in the model's axes (all zeros when z is not modelled).
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Static (``dt=None``); outputs ``d[i]`` per axis, N.

    Examples
    --------
    >>> blk = disturbance_source(Disturbance(force=-2.5e-6), [1.0])
    >>> blk.output(0.0, [], []).tolist(), blk.output(1.0, [], []).tolist()
    ([0.0], [-2.5e-06])
    """
    return io_block(disturbance_kernel(disturbance, up), name=name, dt=None)
