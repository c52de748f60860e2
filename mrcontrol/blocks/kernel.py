"""One copy of each block's math: a :class:`Kernel`, and the adapter that makes it a python-control block.

A kernel holds a block's pure numpy output and update functions. They take and return 2-D arrays whose
**last axis is the batch**: states ``(n_states, B)``, inputs ``(n_inputs, B)``, outputs
``(n_outputs, B)``; the kernel's parameters are floats or arrays that broadcast against it. The
python-control block made by :func:`io_block` calls the very same functions on a single column, and the
batched runner (:mod:`mrcontrol.batch`) calls them on all members at once, so the two paths cannot
drift apart.
"""

from dataclasses import dataclass

import control
import numpy as np

__all__ = ["Kernel", "io_block", "vector_labels", "subsystem_labels"]


def vector_labels(base, n):
    """``["base[0]", …, "base[n-1]"]``: python-control's names for a vector signal.

    Parameters
    ----------
    base : str
        The signal's base name (``"u"``, ``"p_d"``, …).
    n : int
        Its length (the number of axes).

    Returns
    -------
    list of str

    Examples
    --------
    >>> vector_labels("u", 2)
    ['u[0]', 'u[1]']
    """
    return [f"{base}[{i}]" for i in range(n)]


def subsystem_labels(system, base, n):
    """The labels ``control.interconnect`` gives a subsystem's vector state: ``system_base[i]``.

    python-control prefixes each subsystem's state labels with the subsystem's name and
    ``control.config.defaults["iosys.state_name_delim"]`` (``"_"``).

    Parameters
    ----------
    system : str
        The subsystem's name (``"ctrl"``, ``"plant"``, …).
    base : str
        The state's base name in the subsystem (``"us1"``, ``"p"``, …).
    n : int
        Its length (the number of axes).

    Returns
    -------
    list of str

    Examples
    --------
    >>> subsystem_labels("plant", "p", 2)
    ['plant_p[0]', 'plant_p[1]']
    """
    delim = control.config.defaults["iosys.state_name_delim"]
    return [f"{system}{delim}{lab}" for lab in vector_labels(base, n)]


@dataclass(frozen=True)
class Kernel:
    """The math of one block.

    Parameters
    ----------
    inputs, outputs, states : tuple of str
        Signal and state labels (``"u[0]"``, …).
    output : callable
        ``output(t, x, u) -> y`` with ``x`` of shape (n_states, B), ``u`` of shape (n_inputs, B);
        returns (n_outputs, B) or (n_outputs, 1) (broadcast to B).
    update : callable or None
        ``update(t, x, u) -> x_next``, same shapes; None for a static block.
    direct : tuple of str or None
        Base names of the inputs the output depends on directly (feedthrough); None means all.
    """

    inputs: tuple
    outputs: tuple
    states: tuple = ()
    output: object = None
    update: object = None
    direct: object = None

    def direct_inputs(self):
        """Indices of the inputs with direct feedthrough to the outputs."""
        if self.direct is None:
            return list(range(len(self.inputs)))
        return [i for i, lab in enumerate(self.inputs) if lab.split("[")[0] in self.direct]


def io_block(kernel, *, name, dt):
    """Wrap a :class:`Kernel` as a ``control.NonlinearIOSystem``.

    Parameters
    ----------
    kernel : Kernel
        The block's math.
    name : str
        System name (the prefix of its signals in ``control.interconnect``).
    dt : float or None
        ``None`` for a static block, the controller period L for a discrete-time one.

    Returns
    -------
    control.NonlinearIOSystem
        With the kernel attached as ``sys.kernel``, for the batched runner.

    Examples
    --------
    >>> k = Kernel(inputs=("u[0]",), outputs=("y[0]",), output=lambda t, x, u: 2.0 * u)
    >>> sys = io_block(k, name="gain", dt=None)
    >>> sys.output(0.0, [], [1.5]).tolist(), sys.kernel is k
    ([3.0], True)
    """
    def outfcn(t, x, u, params):
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        u = np.asarray(u, dtype=float).reshape(-1, 1)
        y = np.asarray(kernel.output(t, x, u), dtype=float)
        return y.reshape(len(kernel.outputs), -1)[:, 0]

    def updfcn(t, x, u, params):
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        u = np.asarray(u, dtype=float).reshape(-1, 1)
        return np.asarray(kernel.update(t, x, u), dtype=float)[:, 0]

    kwargs = dict(inputs=list(kernel.inputs), outputs=list(kernel.outputs), dt=dt, name=name)
    if kernel.states:
        kwargs["states"] = list(kernel.states)
    sys = control.NonlinearIOSystem(None if kernel.update is None else updfcn, outfcn, **kwargs)
    sys.kernel = kernel
    return sys
