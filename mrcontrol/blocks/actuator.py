"""The gradient coil's limit: saturation math and block (eq. 2-31).

Real gradient coils limit each channel, so the default limits each axis to ±u_max. The ``norm`` option
scales the whole command vector down to length u_max instead, keeping its direction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels

if TYPE_CHECKING:
    import control

__all__ = ["Actuator", "saturate", "saturation_kernel", "saturation_block"]

LIMITS = ("per-axis", "norm")
#: The actuator's fields that are parameters (``actuator.u_max``); the limit mode is structure.
_PARAMS = ("u_max",)


@dataclass(frozen=True)
class Actuator:
    """Actuator limit.

    Parameters
    ----------
    u_max : float or None
        Field-gradient limit, T/m (> 0). None (default) means no limit. The thesis's is 0.07.
    limit : {"per-axis", "norm"}
        Limit each axis (default) or the vector's Euclidean norm.
    """

    u_max: float | None = None
    limit: str = "per-axis"

    def __post_init__(self) -> None:
        if self.u_max is not None:
            object.__setattr__(self, "u_max", _v.real("actuator.u_max", self.u_max, gt=0))
        _v.choice("actuator.limit", self.limit, LIMITS)

    @property
    def limit_value(self) -> float:
        """The limit as a number: u_max in T/m, ``inf`` for no limit (what :func:`saturate` takes).

        Examples
        --------
        >>> Actuator(u_max=0.07).limit_value, Actuator().limit_value
        (0.07, inf)
        """
        return np.inf if self.u_max is None else self.u_max


def saturate(u: Any, u_max: Any, norm: bool = False) -> np.ndarray:
    """Saturated command u* = sat_{u_max}(u) (eq. 2-31), T/m.

    Parameters
    ----------
    u : array_like, shape (n_axes, *batch)
        Command, T/m, finite, or NaN where it blew up (NaN stays NaN; under ``norm`` the whole vector
        turns NaN). A number is one axis.
    u_max : float or array_like, shape batch
        Limit, T/m (> 0); ``inf`` for none. An array has one limit per member (``u``'s trailing axes).
    norm : bool
        Scale the vector to norm ``u_max`` instead of clipping each axis.

    Returns
    -------
    ndarray, shape of ``u``
        u*, T/m.

    Raises
    ------
    ParameterError
        If ``u`` is not real numbers (finite or NaN), ``u_max`` is not > 0 (NaN included) or does not broadcast
        against ``u``'s members, or ``norm`` is not a bool.

    Examples
    --------
    >>> saturate([[0.1], [-0.02]], 0.07).tolist()
    [[0.07], [-0.02]]
    >>> [round(x, 12) for x in saturate([0.3, 0.4], 0.05, norm=True).tolist()]
    [0.03, 0.04]
    """
    u = _v.real_array("saturate: u", u, allow_nan=True)    # a command that blew up stays NaN
    u_max = _v.real_array("saturate: u_max", u_max, gt=0, allow_inf=True)
    if not isinstance(norm, (bool, np.bool_)):
        raise ParameterError(f"saturate: norm = {_v.shown(norm)}: must be True or False")
    batch = u.shape[1:]
    try:
        fits = np.broadcast_shapes(u_max.shape, batch) == batch
    except ValueError:
        fits = False
    if not fits:
        members = f" or of shape {batch}, one limit per member" if batch else ""
        raise ParameterError(f"saturate: u_max has shape {u_max.shape}: must be a number{members} "
                             f"(u has shape {u.shape})")
    if not norm:
        return _saturate(u, u_max, False)
    if u.ndim == 0:                                      # one axis: its norm is its size
        return _saturate(u[None], u_max, True)[0]
    size = np.abs(u)
    if np.any(size > _SQUARES_OVERFLOW) or np.any((size < 1 / _SQUARES_OVERFLOW) & (size > 0)):
        return _saturate_scaled_norm(u, u_max)
    return _saturate(u, u_max, True)


#: Above this size (or below its inverse, but not 0) the norm mode scales each member before it squares:
#: the plain squares would come near over- or underflow (2**1024, 2**-1022) and lose the norm.
_SQUARES_OVERFLOW = 2.0**500


def _saturate(u, u_max, norm):
    # eq. 2-31, unchecked: the kernel's per-step path
    u = np.asarray(u, dtype=float)
    if norm:
        with np.errstate(divide="ignore", invalid="ignore"):
            return _scale_to_norm(u, u_max)
    return _clip(u, u_max)


def _scale_to_norm(u, u_max):
    # eq. 2-31 on the norm, for a float array (the norm kernel's path, in numba's subset too). A NaN size
    # (one axis NaN) fails ``size <= u_max`` and scales every axis by NaN: the vector has no length, so
    # no axis may pass unlimited.
    # (a zero size takes 1.0; dividing by at least 1e-300 keeps it from warning, and changes no value taken)
    size = np.sqrt(np.sum(u * u, axis=0))
    scale = np.where(size <= u_max, 1.0, u_max / np.maximum(size, 1e-300))
    return u * scale


def _clip(u, u_max):
    # np.clip's values, without its wrapper's cost
    return np.minimum(np.maximum(u, -u_max), u_max)


def _saturate_scaled_norm(u, u_max):
    # The norm mode for commands whose squares over- or underflow: each member is divided by its
    # largest |u_i| first, so that its norm is computed in [1, sqrt(n_axes)].
    peak = np.max(np.abs(u), axis=0)
    peak = np.where(peak > 0, peak, 1.0)
    w = u / peak
    r = np.sqrt(np.sum(w * w, axis=0))
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return np.where(peak * r <= u_max, u, w * (u_max / r))


def saturation_kernel(actuator: Actuator, n_axes: int) -> Kernel:
    """Kernel of :func:`saturation_block`; its parameter is ``actuator.u_max``.

    Parameters
    ----------
    actuator : Actuator
        The limit (the parameter's default) and whether it is per axis or on the norm (structure).
    n_axes : int
        Number of modelled axes.

    Returns
    -------
    Kernel
        ``p`` is the limit in T/m, ``inf`` for none (:attr:`Actuator.limit_value`).

    Examples
    --------
    >>> k = saturation_kernel(Actuator(u_max=0.07), 1)
    >>> k.params, k.output(0.0, None, np.array([[0.1]])).tolist()
    ({'actuator.u_max': 0.07}, [[0.07]])
    """
    norm, mode = actuator.limit == "norm", actuator.limit

    def prepare(values):
        return section_from_params(Actuator, "actuator", values, _PARAMS, limit=mode).limit_value

    def output(t, x, u, p=actuator.limit_value):
        return _scale_to_norm(u, p)                    # _saturate's norm values (the engine's u is floats)

    def clip_output(t, x, u, p=actuator.limit_value):
        return _clip(u, p)                             # _saturate's per-axis values, in numba's subset too

    return Kernel(inputs=tuple(vector_labels("u", n_axes)), outputs=tuple(vector_labels("u_sat", n_axes)),
                  output=output if norm else clip_output, params=section_params("actuator", actuator, _PARAMS),
                  prepare=prepare)


def saturation_block(actuator: Actuator, n_axes: int, *, name: str = "sat") -> control.NonlinearIOSystem:
    """Saturation block: static (``dt=None``), inputs ``u[i]``, outputs ``u_sat[i]`` (T/m).

    Equations: eq. 2-31.

    Parameters
    ----------
    actuator : Actuator
        The limit (:attr:`Actuator.limit_value`) and whether it is per axis or on the norm.
    n_axes : int
        Number of modelled axes.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem

    Examples
    --------
    >>> sat = saturation_block(Actuator(u_max=0.07), 1)
    >>> sat.input_labels, sat.output_labels, sat.output(0.0, [], [-0.1]).tolist()
    (['u[0]'], ['u_sat[0]'], [-0.07])
    """
    return io_block(saturation_kernel(actuator, n_axes), name=name, dt=None)
