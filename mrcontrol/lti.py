"""python-control's LTI blocks in the batched engine: :func:`lti_kernel` reads a ``control.StateSpace``
(a discrete system at the loop's period, a static gain, a ``control.summing_junction``) as a
:class:`~mrcontrol.blocks.kernel.Kernel`, so :func:`mrcontrol.batch_response` steps it for every member
at once, as matrix products over the member axis: ``x' = A x + B u``, ``y = C x + D u``.

:func:`mrcontrol.engine.plan` takes it for any ``StateSpace`` subsystem that carries no kernel of its
own; a continuous one joins a discrete loop through :func:`mrcontrol.sampled` first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .blocks.kernel import Kernel, base_name
from .errors import ParameterError

__all__ = ["lti_kernel"]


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
