"""The first-order low-pass filter ``yfilt``/``ufilt`` (eq. 2-36) and the filtered differentiator (eq. 3-18).

**Low-pass filter.** A first-order filter ``T_c ẏ = u - y`` discretised by backward Euler at the period
L: ``y_k = α u_k + (1 - α) y_{k-1}`` with ``α = L / (T_c + L)``. This is eq. 2-36 with the printed τ
read as the ratio L / T_c (reading 13): ``τ/(1+τ) = α``. Its DC gain is 1 and its step response is
``1 - (1 - α)^{k+1}``, whose time constant ``L / ln(1 + L/T_c)`` is T_c + L/2 to first order. It sits on
the measured position (``feedback``, location 1 of Fig. 3-13) or on the command (``command``,
location 2, where the TDC's previous command is the filtered one; eq. 2-37).

**Filtered differentiator.** :func:`filtered_derivative` is the same low-pass in the form
``s / (T_c s + 1)`` of eq. 3-18 (reading 22); the controller calls it for its ``velocity`` and
``acceleration`` estimates (reading 23). :data:`~mrcontrol.placements.PLACEMENT_ESTIMATES` says, for
each placement, which estimation mode the controller runs.

T_c is ``filter.time_constant`` (:class:`~mrcontrol.blocks.filter_section.Filter`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .. import _validate as _v
from .kernel import Kernel, io_block, vector_labels

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = ["filtered_derivative", "lowpass_alpha", "lowpass_kernel", "lowpass_block"]


def filtered_derivative(s: float | np.ndarray, z: float | np.ndarray, time_constant: float | np.ndarray,
                        dt: float) -> tuple[float | np.ndarray, float | np.ndarray]:
    """One step of the filtered differentiator of eq. 3-18, discretised by backward Euler (reading 22).

    ``z_k = α s_k + (1 - α) z_{k-1}`` with ``α = L / (T_c + L)`` is the low-pass state and
    ``(s_k - z_k) / T_c`` the derivative estimate, i.e. ``s / (T_c s + 1)``; as T_c → 0 it becomes the
    backward difference ``(s_k - s_{k-1}) / L``.

    Parameters
    ----------
    s : float or array_like, shape (n_axes, *batch)
        The signal at k (m for a position, m/s for a velocity).
    z : float or array_like, shape (n_axes, *batch)
        The filter state z_{k-1}, in the unit of ``s``.
    time_constant : float or array_like, shape batch
        T_c, s (> 0).
    dt : float
        Period L, s.

    Returns
    -------
    derivative, z : ndarray
        The derivative estimate (unit of ``s`` per second) and the new state z_k.

    Examples
    --------
    >>> d, z = filtered_derivative(1.0, 0.5, 0.008, 0.002)
    >>> round(float(d), 9), round(float(z), 12)
    (50.0, 0.6)
    """
    alpha = dt / (time_constant + dt)
    z = alpha * s + (1.0 - alpha) * z
    return (s - z) / time_constant, z


def lowpass_alpha(time_constant: ArrayLike, dt: float) -> np.ndarray:
    """Backward-Euler gain ``α = L / (T_c + L)`` (the τ/(1+τ) of eq. 2-36, reading 13).

    Parameters
    ----------
    time_constant : float or array_like, shape batch
        T_c, s.
    dt : float
        Period L, s.

    Returns
    -------
    ndarray
        α, dimensionless.

    Examples
    --------
    >>> round(float(lowpass_alpha(0.008, 0.002)), 12)
    0.2
    """
    return dt / (np.asarray(time_constant, dtype=float) + dt)


def lowpass_kernel(time_constant: float, n_axes: int, dt: float, signal: str = "y") -> Kernel:
    """Kernel of :func:`lowpass_block`; its parameter is ``filter.time_constant``.

    Parameters
    ----------
    time_constant : float
        T_c, s (> 0): the parameter's default.
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    signal : str
        Base name of the filtered signal.

    Returns
    -------
    Kernel
        ``p`` is the gain α of :func:`lowpass_alpha`.

    Examples
    --------
    >>> k = lowpass_kernel(0.008, 1, 0.002, signal="u")
    >>> k.states, round(float(k.output(0.0, np.zeros((1, 1)), np.ones((1, 1)))[0, 0]), 12)
    (('u_f[0]',), 0.2)
    """
    def prepare(values):
        return lowpass_alpha(_v.real("filter.time_constant", values["filter.time_constant"], gt=0), dt)

    def output(t, x, u, p=lowpass_alpha(time_constant, dt)):
        return p * u + (1.0 - p) * x

    # The state is the previous output, so the update is the output itself.
    out = tuple(vector_labels(f"{signal}_f", n_axes))
    return Kernel(inputs=tuple(vector_labels(signal, n_axes)), outputs=out, states=out,
                  output=output, update=output, params={"filter.time_constant": time_constant},
                  prepare=prepare)


def lowpass_block(time_constant: float, n_axes: int, dt: float, *, signal: str = "y",
                  name: str = "lpf") -> control.NonlinearIOSystem:
    """First-order low-pass filter block (backward Euler, eq. 2-36 with reading 13).

    Parameters
    ----------
    time_constant : float
        T_c, s (> 0).
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    signal : str
        Base name of the filtered signal: inputs ``{signal}[i]``, outputs ``{signal}_f[i]``.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem

    Notes
    -----
    States
        ``{signal}_f[i]``: the previous output.
    Inputs / Outputs
        ``{signal}[i]`` → ``{signal}_f[i] = α {signal} + (1 - α) {signal}_f,prev``, α = L / (T_c + L).
    Equations
        eq. 2-36 (reading 13); direct feedthrough.

    Examples
    --------
    >>> blk = lowpass_block(0.008, 1, 0.002)
    >>> blk.output_labels, round(float(blk.output(0.0, [0.0], [1.0])[0]), 12)
    (['y_f[0]'], 0.2)
    """
    _v.real("filter.time_constant", time_constant, gt=0)
    return io_block(lowpass_kernel(time_constant, n_axes, dt, signal), name=name, dt=dt)
