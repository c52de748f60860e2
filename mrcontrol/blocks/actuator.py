"""The gradient coil's limit: saturation math and block (eq. 2-31).

Real gradient coils limit each channel, so the default limits each axis to ±u_max. The ``norm`` option
scales the whole command vector down to length u_max instead, keeping its direction.
"""

from dataclasses import dataclass

import numpy as np

from .. import _validate as _v
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels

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

    u_max: object = None
    limit: str = "per-axis"

    def __post_init__(self):
        if self.u_max is not None:
            object.__setattr__(self, "u_max", _v.real("actuator.u_max", self.u_max, gt=0))
        _v.choice("actuator.limit", self.limit, LIMITS)

    @property
    def limit_value(self):
        """The limit as a number: u_max in T/m, ``inf`` for no limit (what :func:`saturate` takes).

        Examples
        --------
        >>> Actuator(u_max=0.07).limit_value, Actuator().limit_value
        (0.07, inf)
        """
        return np.inf if self.u_max is None else self.u_max


def saturate(u, u_max, norm=False):
    """Saturated command u* = sat_{u_max}(u) (eq. 2-31), T/m.

    Parameters
    ----------
    u : array_like, shape (n_axes, *batch)
        Command, T/m.
    u_max : float or array_like, shape batch
        Limit, T/m; ``inf`` for none.
    norm : bool
        Scale the vector to norm ``u_max`` instead of clipping each axis.

    Returns
    -------
    ndarray, shape of ``u``
        u*, T/m.

    Examples
    --------
    >>> saturate([[0.1], [-0.02]], 0.07).tolist()
    [[0.07], [-0.02]]
    >>> [round(x, 12) for x in saturate([0.3, 0.4], 0.05, norm=True).tolist()]
    [0.03, 0.04]
    """
    u = np.asarray(u, dtype=float)
    if norm:
        size = np.sqrt(np.sum(u * u, axis=0))
        with np.errstate(divide="ignore", invalid="ignore"):
            # A NaN size (one axis NaN) fails ``size <= u_max`` and scales every axis by NaN: the
            # vector has no length, so no axis may pass unlimited.
            scale = np.where(size <= u_max, 1.0, u_max / size)
            return u * scale
    return np.minimum(np.maximum(u, -u_max), u_max)      # np.clip's values, without its wrapper's cost


def saturation_kernel(actuator, n_axes):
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
        return saturate(u, p, norm)

    return Kernel(inputs=tuple(vector_labels("u", n_axes)), outputs=tuple(vector_labels("u_sat", n_axes)),
                  output=output, params=section_params("actuator", actuator, _PARAMS), prepare=prepare)


def saturation_block(actuator, n_axes, *, name="sat"):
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
