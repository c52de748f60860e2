"""The tracking error ``err``: the summing junction ``e = p_d - p`` of Fig. 3-1.

A static block (``dt=None``) with no parameters: it reads the desired position ``p_d`` from ``traj``
and the bead's position ``p`` from ``plant``, and gives the loop its output ``e`` (m).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._validate import integer
from .kernel import Kernel, io_block, vector_labels

if TYPE_CHECKING:
    import control

__all__ = ["error_block", "error_kernel"]


def error_kernel(n_axes: int) -> Kernel:
    """Kernel of :func:`error_block`: inputs ``p_d[i]``, ``p[i]`` (m), outputs ``e[i] = p_d[i] - p[i]`` (m).

    Parameters
    ----------
    n_axes : int
        Number of modelled axes (>= 1).

    Examples
    --------
    >>> import numpy as np
    >>> k = error_kernel(1)
    >>> k.inputs, k.outputs, k.output(0.0, [], np.array([0.01, 0.0025])).tolist()
    (('p_d[0]', 'p[0]'), ('e[0]',), [0.0075])
    """
    n_axes = integer("n_axes", n_axes, ge=1)

    def output(t, x, u, p=None):
        return u[:n_axes] - u[n_axes:]

    return Kernel(inputs=tuple(vector_labels("p_d", n_axes) + vector_labels("p", n_axes)),
                  outputs=tuple(vector_labels("e", n_axes)), output=output)


def error_block(n_axes: int, *, name: str = "err") -> control.NonlinearIOSystem:
    """Summing junction ``e = p_d - p``: static, inputs ``p_d[i]``, ``p[i]``; outputs ``e[i]`` (m).

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    name : str
        System name.

    Examples
    --------
    >>> err = error_block(2)
    >>> err.input_labels, err.output(0.0, [], [0.01, 0.01, 0.0, 0.0025]).tolist()
    (['p_d[0]', 'p_d[1]', 'p[0]', 'p[1]'], [0.01, 0.0075])
    """
    return io_block(error_kernel(n_axes), name=name, dt=None)
