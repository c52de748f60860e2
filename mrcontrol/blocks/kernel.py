"""One copy of each block's math: a :class:`Kernel`, and the adapter that makes it a python-control block.

A kernel holds a block's pure numpy ``output`` and ``update`` functions and the parameters they read.
The functions take ``(t, x, u, p)`` and work on 2-D arrays whose **last axis is the batch**: states
``(n_states, B)``, inputs ``(n_inputs, B)``, outputs ``(n_outputs, B)``. ``p`` is what the kernel's
``prepare`` made of its parameter values (by default the dict of them); its numbers broadcast against
those arrays.

Parameters are python-control's: a kernel declares them in ``params`` (dotted names such as
``"controller.Gbar"`` with their defaults), :func:`io_block` gives them to the ``NonlinearIOSystem`` it
makes, and ``control.interconnect`` collects them in ``loop.params``. A value passed as
``params={...}`` to ``control.input_output_response``, ``control.linearize`` or
``control.find_operating_point`` reaches ``prepare`` once per new dict, not once per step. The batched
runner (:mod:`mrcontrol.batch`) prepares each member's values and stacks them (:func:`stack_members`),
so the python-control path and the batched path call the very same functions.

A block of one's own needs nothing more: write ``output`` (and ``update`` for a block with state) on
``(n, B)`` arrays reading its parameters from ``p``, make a :class:`Kernel`, and wrap it with
:func:`io_block`. The block then runs in ``control.input_output_response`` and in
:func:`mrcontrol.batch_response` alike.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Number
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from ..errors import ParameterError

if TYPE_CHECKING:
    import control

__all__ = ["AXES", "Kernel", "io_block", "check_result", "vector_labels", "base_name", "subsystem_labels",
           "stack_members", "section_params", "section_from_params"]

_Section = TypeVar("_Section")


#: Axis names in model order: row i of a vector signal (``p[i]``) is axis ``AXES[i]`` of the modelled ones.
AXES = ("x", "y", "z")


def vector_labels(base: str, n: int) -> list[str]:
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


def base_name(label: str) -> str:
    """The base name of a signal's label: ``"p_d[1]"`` → ``"p_d"``; a scalar signal's label is its own.

    The one reading of python-control's ``name[i]`` labels (:func:`vector_labels` writes them).

    Parameters
    ----------
    label : str
        A signal, input, output or state label.

    Returns
    -------
    str

    Examples
    --------
    >>> base_name("p_d[1]"), base_name("w"), base_name("obs_P[0][1]")
    ('p_d', 'w', 'obs_P[0]')
    """
    head, bracket, index = label.rpartition("[")
    return head if bracket and index[:-1].isdigit() and index.endswith("]") else label


def subsystem_labels(system: str, base: str, n: int) -> list[str]:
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
    import control  # on first use: a scenario alone needs no python-control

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
        ``output(t, x, u, p) -> y`` with ``x`` of shape (n_states, B), ``u`` of shape (n_inputs, B);
        returns (n_outputs, B) or (n_outputs, 1) (broadcast to B). Anything else (another shape, a
        scalar, a 1-D array, complex numbers, None) is refused with a
        :class:`~mrcontrol.errors.ParameterError` naming the block, the function and both shapes
        (:func:`check_result`): by the batched runner at the first step, by :func:`io_block` at every call.
    update : callable or None
        ``update(t, x, u, p) -> x_next`` (or the derivative for ``dt=0``), same shapes; None for a
        static block.
    direct : tuple of str or None
        Base names of the inputs the output depends on directly (feedthrough); None means all.
    params : dict
        Parameter name → default value: the names python-control's ``params`` use for this block.
    prepare : callable or None
        ``prepare(values) -> p``: turns one member's values (a dict with every name of ``params``)
        into what ``output`` and ``update`` read, validating them. Its numbers are floats, or arrays
        whose last axis has length 1 (the member), so that members stack along it. None: ``p`` is the
        dict of values itself.
    timeline : callable or None
        For a source (no inputs, no states): ``timeline(times, p) -> y`` of shape (n_outputs, n_t), the
        outputs at every time at once for one member's ``p``, equal to ``output`` at each time to the
        last bit (``tests/blocks/test_timeline.py`` checks the package's). The batched runner uses it for
        a source every member shares, as a hand-written loop would tabulate the desired path.
    prepare_batch : callable or None
        ``prepare_batch(members) -> p``: the batch's ``p`` for a list of members' values (dicts as
        ``prepare`` takes) that are not all equal, equal to ``stack_members([prepare(v) for v in
        members])`` to the last bit (broadcast to the B members). For a kernel whose ``p`` is large per
        member (the noise source's table), so that the batch's ``p`` is built without every member's copy
        alive at once. None: the batched runner prepares each member and stacks them.

    Examples
    --------
    A gain block of one's own, ``y = k u``, with its gain a parameter:

    >>> k = Kernel(inputs=("u[0]",), outputs=("y[0]",), params={"gain.k": 2.0},
    ...            output=lambda t, x, u, p: p["gain.k"] * u)
    >>> k.output(0.0, None, np.array([[1.5]]), k.prepared()).tolist()
    [[3.0]]
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...] = ()
    output: Callable[..., Any] | None = None
    update: Callable[..., Any] | None = None
    direct: tuple[str, ...] | None = None
    params: dict[str, Any] = field(default_factory=dict)
    prepare: Callable[..., Any] | None = None
    timeline: Callable[..., Any] | None = None
    prepare_batch: Callable[..., Any] | None = None

    def __post_init__(self) -> None:
        # refuse a kernel that cannot run rather than fail inside a run (or run wrongly: a string of
        # labels would be read as its characters); sequences of labels become tuples
        for what in ("inputs", "outputs", "states"):
            object.__setattr__(self, what, _labels(getattr(self, what), what))
        if self.direct is not None:
            object.__setattr__(self, "direct", _labels(self.direct, "direct"))
        for what in ("output", "update", "prepare", "timeline", "prepare_batch"):
            value = getattr(self, what)
            if value is not None and not callable(value):
                raise ParameterError(f"Kernel({what}={value!r}): must be a function or None")
        if self.states and self.update is None:
            raise ParameterError(f"Kernel(states={self.states!r}, update=None): a block with states needs "
                                 "update(t, x, u, p) -> x_next; a static block has states=()")
        if not isinstance(self.params, Mapping) or not all(isinstance(k, str) for k in self.params):
            raise ParameterError(f"Kernel(params={self.params!r}): must be a dict of parameter name (str) → "
                                 "default value")
        object.__setattr__(self, "params", dict(self.params))

    def direct_inputs(self) -> list[int]:
        """Indices of the inputs with direct feedthrough to the outputs."""
        if self.direct is None:
            return list(range(len(self.inputs)))
        return [i for i, lab in enumerate(self.inputs) if base_name(lab) in self.direct]

    def prepared(self, values: Mapping[str, Any] | None = None) -> Any:
        """``p`` for one member: :attr:`prepare` of the defaults updated with ``values``.

        Parameters
        ----------
        values : mapping, optional
            Parameter name → value; names the kernel does not declare are ignored (python-control
            hands every block the whole loop's parameters).
        """
        merged = dict(self.params)
        if values:
            merged.update((k, values[k]) for k in self.params if k in values)
        if self.prepare is None:
            return merged
        p = self.prepare(merged)
        if p is None:
            raise ParameterError(f"Kernel.prepare ({getattr(self.prepare, '__qualname__', self.prepare)!r}, "
                                 f"outputs {', '.join(self.outputs) or 'none'}) returned None: it must return "
                                 "what output and update read as p (a missing return statement?)")
        return p


def _labels(value, what):
    """Signal labels as a tuple of str, or :class:`ParameterError` naming the Kernel field."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        example = "('u',), base names" if what == "direct" else "('u[0]',)"
        raise ParameterError(f"Kernel({what}={value!r}): must be a tuple of labels (str), e.g. {example}")
    labels = tuple(value)
    if not all(isinstance(lab, str) for lab in labels):
        raise ParameterError(f"Kernel({what}={labels!r}): every label must be a str, e.g. 'u[0]'")
    return labels


def check_result(y: object, block: str, function: str, rows: int, members: int) -> np.ndarray:
    """A kernel's ``output`` or ``update`` result as a float array of shape (rows, members) or (rows, 1).

    Parameters
    ----------
    y : object
        What the kernel function returned.
    block : str
        The block's name, for the message.
    function : {"output", "update"}
        Which function returned it.
    rows : int
        Its outputs (for ``output``) or states (for ``update``).
    members : int
        B, the batch's members (1 in python-control).

    Returns
    -------
    ndarray of float64

    Raises
    ------
    ParameterError
        For anything but real numbers (bools and ints are taken as floats) of a shape (rows, B) or
        (rows, 1), naming the block, the function, the shape expected and the shape returned.

    Examples
    --------
    >>> check_result([[1, 2]], "gain", "output", 1, 2).tolist()
    [[1.0, 2.0]]
    >>> check_result(np.zeros((2, 2)), "gain", "output", 1, 2)
    Traceback (most recent call last):
    ...
    mrcontrol.errors.ParameterError: block 'gain': output returned an array of shape (2, 2); expected (1, 2)...
    """
    rows_of = "output" if function == "output" else "state"
    try:
        a = np.asarray(y)
    except (ValueError, TypeError):              # ragged lists, say
        a = np.asarray(None)
    if y is None or a.dtype.kind not in "buif":
        kind = "None" if y is None else f"{type(y).__name__} of dtype {a.dtype}" if isinstance(y, np.ndarray) \
            else type(y).__name__
        raise ParameterError(f"block {block!r}: {function} returned {kind}; expected real numbers, an array of "
                             f"shape ({rows}, {members}): one row per {rows_of}, one column per member")
    if a.ndim != 2 or a.shape[0] != rows or a.shape[1] not in (members, 1):
        what = "a scalar" if a.ndim == 0 else f"an array of shape {a.shape}"
        want = f"({rows}, {members}) or ({rows}, 1)" if members != 1 else f"({rows}, 1)"
        raise ParameterError(f"block {block!r}: {function} returned {what}; expected {want}: one row per "
                             f"{rows_of}, one column per member (or one for all)")
    return a.astype(float, copy=False)


def _same(a, b):
    """Whether two parameter values are equal (numbers, strings, None, tuples or arrays)."""
    if a is b:
        return True
    if type(a) is float and type(b) is float:      # the common case, before the general tests
        return a == b
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.all(np.asarray(a) == np.asarray(b)))
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and bool(a == b)


class _Prepared:
    """``p`` for the params dict python-control passes: prepared again only when a value changed.

    python-control makes a new dict each time parameters are updated (``_update_params``) and passes
    the same one at every step of a run, so the common case costs one identity test.
    """

    def __init__(self, kernel):
        self.kernel, self.names = kernel, tuple(kernel.params)
        self.source, self.values, self.p = None, tuple(kernel.params.values()), kernel.prepared()

    def __call__(self, params):
        if params is self.source:
            return self.p
        values = tuple(params[n] if n in params else self.kernel.params[n] for n in self.names)
        if not _same(values, self.values):
            self.p = self.kernel.prepared(dict(zip(self.names, values)))
            self.values = values
        self.source = params
        return self.p


def io_block(kernel: Kernel, *, name: str, dt: float | None) -> control.NonlinearIOSystem:
    """Wrap a :class:`Kernel` as a ``control.NonlinearIOSystem``.

    Parameters
    ----------
    kernel : Kernel
        The block's math.
    name : str
        System name (the prefix of its signals in ``control.interconnect``).
    dt : float or None
        ``None`` for a static block, the controller period L for a discrete-time one, 0 for a
        continuous-time one.

    Returns
    -------
    control.NonlinearIOSystem
        Its ``params`` are the kernel's; the kernel is attached as ``sys.kernel``, for the batched runner.

    Examples
    --------
    >>> k = Kernel(inputs=("u[0]",), outputs=("y[0]",), params={"gain.k": 2.0},
    ...            output=lambda t, x, u, p: p["gain.k"] * u)
    >>> sys = io_block(k, name="gain", dt=None)
    >>> sys.params, sys.output(0.0, [], [1.5]).tolist(), sys.output(0.0, [], [1.5], {"gain.k": 3.0}).tolist()
    ({'gain.k': 2.0}, [3.0], [4.5])
    """
    if not isinstance(kernel, Kernel):
        raise ParameterError(f"io_block(kernel={type(kernel).__name__}): expected a mrcontrol.Kernel")
    if kernel.output is None:
        raise ParameterError(f"io_block: the kernel of {name!r} has output=None; give it output(t, x, u, p) -> y")
    prepared = _Prepared(kernel)

    n_out = len(kernel.outputs)

    n_x = len(kernel.states)
    one, update = (n_out, 1), (n_x, 1)

    def outfcn(t, x, u, params):
        # one column; t as a Python float, as the batched runner passes it (the same bits, and the
        # kernels' one-time-point paths)
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        u = np.asarray(u, dtype=float).reshape(-1, 1)
        p = prepared.p if params is prepared.source else prepared(params)     # the same dict: no call
        y = kernel.output(float(t), x, u, p)
        if type(y) is not np.ndarray or y.shape != one or y.dtype != np.float64:   # the one test a call
            y = check_result(y, name, "output", n_out, 1)
        return y[:, 0]                                   # a block may have no outputs: shape (0,)

    def updfcn(t, x, u, params):
        x = np.asarray(x, dtype=float).reshape(-1, 1)
        u = np.asarray(u, dtype=float).reshape(-1, 1)
        p = prepared.p if params is prepared.source else prepared(params)
        x = kernel.update(float(t), x, u, p)
        if type(x) is not np.ndarray or x.shape != update or x.dtype != np.float64:
            x = check_result(x, name, "update", n_x, 1)
        return x[:, 0]

    kwargs = dict(inputs=list(kernel.inputs), outputs=list(kernel.outputs), dt=dt, name=name,
                  params=dict(kernel.params))
    if kernel.states:
        kwargs["states"] = list(kernel.states)
    import control

    sys = control.NonlinearIOSystem(None if kernel.update is None else updfcn, outfcn, **kwargs)
    sys.kernel = kernel
    return sys


def _stack_leaf(values, where):
    if all(type(v) is float for v in values) or \
            all((isinstance(v, Number) and not isinstance(v, bool)) or (type(v) is np.ndarray and v.ndim == 0)
                for v in values) or \
            all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.asarray(values, dtype=float)         # numbers (and 0-d arrays, numbers too): shape (B,)
    if all(isinstance(v, (Number, np.ndarray)) for v in values):
        arrays = [np.asarray(v, dtype=float) for v in values]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
        if shape and shape[-1] == 1:
            return np.concatenate([a if a.shape == shape else np.broadcast_to(a, shape) for a in arrays], axis=-1)
        raise ParameterError(f"{where}: members differ in an array of shape {shape}; a prepared array must "
                             "end in an axis of length 1 (the member) to be batched")
    kinds = sorted({type(v).__name__ for v in values})
    raise ParameterError(f"{where}: members differ in a value of type {', '.join(kinds)}; prepare must turn "
                         "parameters that differ between members into numbers")


def stack_members(values: Sequence[Any], where: str = "parameters") -> Any:
    """Stack the prepared parameters of B members into one ``p`` for the batched runner.

    Values equal in every member stay as they are. Numbers (and 0-d arrays) become arrays of shape (B,);
    arrays whose last axis has length 1 are concatenated along it; tuples, named tuples and dicts are stacked
    field by field.

    Parameters
    ----------
    values : sequence
        One prepared ``p`` per member (:meth:`Kernel.prepared`).
    where : str
        What the values are, for error messages.

    Returns
    -------
    object
        The batch's ``p``.

    Raises
    ------
    ParameterError
        If members differ in a value that cannot be batched (a string, or an array without a
        trailing member axis).

    Examples
    --------
    >>> stack_members([{"k": 1.0, "n": 3}, {"k": 2.0, "n": 3}])
    {'k': array([1., 2.]), 'n': 3}
    >>> stack_members([np.ones((2, 1)), np.zeros((2, 1))]).shape
    (2, 2)
    """
    first = values[0]
    if all(_same(v, first) for v in values[1:]):
        return first
    if isinstance(first, tuple) and all(isinstance(v, tuple) and len(v) == len(first) for v in values):
        fields = [stack_members([v[i] for v in values], f"{where}[{i}]") for i in range(len(first))]
        return type(first)(*fields) if hasattr(first, "_fields") else tuple(fields)
    if isinstance(first, dict) and all(isinstance(v, dict) and v.keys() == first.keys() for v in values):
        return {k: stack_members([v[k] for v in values], f"{where}[{k!r}]") for k in first}
    return _stack_leaf(values, where)


def section_params(section: str, obj: object, names: Sequence[str]) -> dict[str, Any]:
    """Parameters named by a scenario section: ``{"section.name": obj.name, …}``.

    Parameters
    ----------
    section : str
        The dotted section key (``"controller"``, ``"blood.flow"``, …).
    obj : object
        The section's dataclass.
    names : sequence of str
        Its fields that are parameters.

    Examples
    --------
    >>> from mrcontrol.blocks.actuator import Actuator
    >>> section_params("actuator", Actuator(u_max=0.07), ["u_max"])
    {'actuator.u_max': 0.07}
    """
    return {f"{section}.{n}": getattr(obj, n) for n in names}


def section_from_params(cls: type[_Section], section: str, values: Mapping[str, Any], names: Sequence[str],
                        **fixed: Any) -> _Section:
    """The section dataclass made from parameter values, which validates them.

    Parameters
    ----------
    cls : type
        The section's dataclass.
    section : str
        Its dotted key.
    values : mapping
        Parameter values by dotted name.
    names : sequence of str
        The fields to take from ``values``.
    **fixed
        Fields that are structure, not parameters.

    Examples
    --------
    >>> from mrcontrol.blocks.actuator import Actuator
    >>> section_from_params(Actuator, "actuator", {"actuator.u_max": 0.05}, ["u_max"], limit="norm")
    Actuator(u_max=0.05, limit='norm')
    """
    return cls(**{n: values[f"{section}.{n}"] for n in names}, **fixed)
