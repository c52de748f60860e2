"""The batched runner's arguments: each member's parameter values, and the checks of initial states,
sample times, recorded signals and sizes that :mod:`mrcontrol.engine` and :mod:`mrcontrol.batch` share.

* :func:`check_params` refuses parameter names a loop does not have; :func:`member_params` reads the
  per-member values (a dict of lists, or a list of dicts) into one dict per member.
* :func:`check_initial`, :func:`check_times` and :func:`check_record` read the initial states, the sample
  times and the recorded signal names, or refuse them naming the argument.
* :func:`check_inputs` reads a loop's external inputs as ``control.input_output_response`` reads ``U``,
  shared by every member or one series per member.
* :func:`check_members` and :func:`check_bytes` hold a batch to :data:`~mrcontrol.limits.MAX_MEMBERS`
  and :data:`~mrcontrol.limits.MAX_BATCH_BYTES`.
"""

from __future__ import annotations

import difflib
import itertools
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ParameterError, UnknownKeyError
from .limits import MAX_BATCH_BYTES, MAX_MEMBERS, MAX_STEPS

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["check_params", "member_params", "check_members", "check_bytes", "check_initial", "check_times",
           "check_record", "check_inputs", "short_repr"]


def check_params(known: Iterable[str], params: Mapping[str, Any], where: str = "params") -> None:
    """Refuse parameter names a loop does not have (python-control would ignore them silently).

    Parameters
    ----------
    known : mapping or iterable of str
        The loop's parameter names (``loop.params``).
    params : mapping
        The names given.
    where : str
        The argument's name, for the message.

    Raises
    ------
    UnknownKeyError
        Naming the first unknown parameter, the closest known names and where the list is.

    Examples
    --------
    >>> check_params({"controller.Gbar": 0.001}, {"controller.Gbr": 0.002})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mrcontrol.errors.UnknownKeyError: params: unknown parameter 'controller.Gbr' (did you mean 'controller.Gbar'?)...
    """
    if isinstance(known, (str, bytes)) or not hasattr(known, "__iter__"):
        raise ParameterError(f"check_params(known={known!r}): must be the loop's parameter names (loop.params)")
    if not isinstance(params, Mapping):
        raise ParameterError(f"{where} = {params!r}: must be a dict of parameter name → value")
    known = list(known)
    names = set(known)
    for name in params:
        if name not in names:
            close = difflib.get_close_matches(str(name), known, n=2)
            hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
            raise UnknownKeyError(f"{where}: unknown parameter {name!r}{hint}; the loop's parameters are in "
                                  "loop.params")


def check_members(B: int, where: str) -> None:
    """Refuse a member count past :data:`~mrcontrol.limits.MAX_MEMBERS` (before anything per member is made).

    Parameters
    ----------
    B : int
        The number of members.
    where : str
        The argument that gives them, for the message.

    Raises
    ------
    ParameterError
        If ``B`` > ``MAX_MEMBERS``.
    """
    if B > MAX_MEMBERS:
        raise ParameterError(f"{where}: {B} members; at most {MAX_MEMBERS} in one batch "
                             "(mrcontrol.limits.MAX_MEMBERS): run them in batches")


def member_params(params: Mapping[str, Any] | Iterable[Mapping[str, Any]] | None, n_members: int,
                  known: Iterable[str]) -> tuple[list[Mapping[str, Any]] | None, int]:
    """One dict of parameter values per member.

    Parameters
    ----------
    params : dict or list of dict or None
        A dict (a list, tuple or 1-D array value gives one value per member, any other value is shared),
        or a list of dicts, one per member.
    n_members : int
        The initial states' columns (0: not fixed).
    known : mapping or iterable of str
        The loop's parameter names (:func:`check_params`).

    Returns
    -------
    (list of dict or None, int)
        The members' values (None for ``params`` None) and B, the number of members.

    Raises
    ------
    UnknownKeyError, ParameterError
        For an unknown name, an empty or mismatched per-member list, or too many members.
    """
    if params is None:
        return None, n_members or 1
    if isinstance(params, Mapping):
        check_params(known, params)
        per = {k: v for k, v in params.items()
               if isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim)}
        for k, v in per.items():
            if not len(v):
                raise ParameterError(f"params[{k!r}] = {v!r}: an empty per-member list; give one value per "
                                     "member, or a single value for all")
            check_members(len(v), f"params[{k!r}]")
        sizes = {len(v) for v in per.values()} | ({n_members} if n_members else set())
        if len(sizes) > 1:
            raise ParameterError(f"params: per-member lists of different lengths, {sorted(sizes)} (with the "
                                 "initial states' columns); give one value per member, or a single value")
        B = sizes.pop() if sizes else 1
        per = {k: list(v) for k, v in per.items()}
        return [{k: (per[k][i] if k in per else v) for k, v in params.items()} for i in range(B)], B
    if isinstance(params, (str, bytes)) or not hasattr(params, "__iter__"):
        raise ParameterError(f"params = {params!r}: must be a dict or a list of dicts, one per member")
    members = list(itertools.islice(params, MAX_MEMBERS + 1))     # a generator: no more than the limit read
    check_members(len(members), "params")
    for i, m in enumerate(members):
        if not isinstance(m, Mapping):
            raise ParameterError(f"params[{i}] = {m!r}: must be a dict of parameter values")
        check_params(known, m, f"params[{i}]")
    if not members:
        raise ParameterError("params: 0 members (an empty list); give one dict per member, or a dict")
    if n_members and len(members) != n_members:
        raise ParameterError(f"params: {len(members)} members, but the initial states have {n_members} columns")
    return members, len(members)


def check_bytes(B: int, n_t: int, rows: int) -> None:
    """Refuse a run whose arrays would pass :data:`~mrcontrol.limits.MAX_BATCH_BYTES`.

    Parameters
    ----------
    B : int
        Members.
    n_t : int
        Samples.
    rows : int
        Recorded rows (signal rows, and states when they are kept).

    Raises
    ------
    ParameterError
        If 8 × B × n_t × rows bytes pass the limit.
    """
    need = 8 * B * n_t * max(rows, 1)
    if need > MAX_BATCH_BYTES:
        raise ParameterError(f"batch of {B} members × {n_t} samples × {rows} recorded rows: needs about "
                             f"{need / 2**30:.4g} GiB (limit {MAX_BATCH_BYTES / 2**30:.4g} GiB, "
                             "mrcontrol.limits.MAX_BATCH_BYTES); run fewer members at once, record fewer "
                             "signals or a shorter time")


def _real_array(value, what):
    # value as a float array, or refused naming ``what`` (strings, complex numbers, objects)
    try:
        a = np.asarray(value)
    except (ValueError, TypeError):                   # a ragged list, say
        a = np.asarray(None)
    if a.dtype.kind not in "buif":
        raise ParameterError(f"{what} = {short_repr(value)}: must be an array of real numbers")
    return a.astype(float, copy=False)


def short_repr(value: object) -> str:
    """``repr(value)``, cut to 60 characters (ending "...") for a message.

    Parameters
    ----------
    value : object
        Any value.

    Examples
    --------
    >>> short_repr(list(range(30)))
    '[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16...'
    """
    text = repr(value)
    text = " ".join(text.split()) if "\n" in text else text       # an array's repr: one line
    return text if len(text) <= 60 else text[:57] + "..."


def check_times(plan_: Any, timepts: ArrayLike, discrete: bool = True) -> np.ndarray:
    """The sample times as a float array, or refused.

    Parameters
    ----------
    plan_ : mrcontrol.engine.Plan
        The loop's plan (its ``dt``).
    timepts : array_like, shape (n_t,)
        Sample times, s: finite, at least one, at most ``MAX_STEPS + 1``.
    discrete : bool
        Also require a discrete-time loop and times spaced by its ``dt`` (False: the caller's times as
        they are, for :func:`~mrcontrol.engine.run_kernels`).

    Raises
    ------
    ParameterError
        Naming ``timepts`` or ``loop.dt``.
    """
    t = _real_array(timepts, "timepts")
    dt = plan_.dt
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise ParameterError(f"timepts: must be a non-empty 1-D array of finite times, got shape {t.shape}")
    if t.size > MAX_STEPS + 1:
        raise ParameterError(f"timepts: {t.size} samples; at most {MAX_STEPS + 1} (mrcontrol.limits.MAX_STEPS "
                             "periods)")
    if not discrete:                          # run_kernels: the caller's times, as they are
        return t
    if dt in (None, 0) or dt is True:
        fix = ("give the blocks their period (dt=True leaves it unspecified)" if dt is True else
               "give a block with states the period" if dt is None else
               "sample a continuous block with mrcontrol.sampled(block, dt) (the bead plant: "
               "mrcontrol.sampled_plant)")
        raise ParameterError(f"loop.dt = {dt!r}: the batched runner steps discrete-time loops (dt = the "
                             f"controller period); {fix}")
    if t.size > 1 and not np.allclose(np.diff(t), dt, rtol=1e-9, atol=0):
        raise ParameterError(f"timepts: must be spaced by the loop's period dt = {dt!r} s")
    return t


def check_initial(initial_state: ArrayLike, plan_: Any, ndims: tuple[int, ...], finite: bool = True) -> np.ndarray:
    """The initial states as a float array, or refused.

    Parameters
    ----------
    initial_state : array_like, shape (n_states,) or (n_states, B)
        Initial states, at least one member.
    plan_ : mrcontrol.engine.Plan
        The loop's plan (its ``n_states``).
    ndims : tuple of int
        The dimensions allowed: (1,), (2,) or (1, 2).
    finite : bool
        Also require finite values. :func:`~mrcontrol.engine.run_kernels`, the plumbing, steps an
        infinite state as python-control would; the entry points refuse one.

    Raises
    ------
    ParameterError
        For another shape, no members, too many, or (``finite``) a non-finite value.
    """
    x0, n = _real_array(initial_state, "initial_state"), plan_.n_states
    if x0.ndim not in ndims or x0.shape[0] != n:
        shapes = " or ".join(f"({n},)" if d == 1 else f"({n}, B)" for d in ndims)
        raise ParameterError(f"initial_state of shape {x0.shape}: must be {shapes}, the loop's states")
    if x0.ndim == 2 and not x0.shape[1]:
        raise ParameterError(f"initial_state of shape {x0.shape}: no members; give at least one column")
    if x0.ndim == 2:
        check_members(x0.shape[1], "initial_state")
    if finite and not np.all(np.isfinite(x0)):
        raise ParameterError(f"initial_state: must be finite, got {short_repr(x0.tolist())}")
    return x0


def check_record(record: Iterable[str], empty: bool = True) -> list[str]:
    """The signal base names to record as a list, or refused (a single string would be split into its
    characters).

    Parameters
    ----------
    record : sequence of str
        Loop output base names, e.g. ``["p", "u_sat"]``.
    empty : bool
        Whether no name at all is allowed (simulate_batch always records what its metrics read).

    Raises
    ------
    ParameterError
        For a string, a non-sequence, a non-string name, or (``empty`` False) no name.
    """
    if isinstance(record, str):
        raise ParameterError(f"record = {record!r}: must be a list of signal names, e.g. [{record!r}]")
    if isinstance(record, (bytes, Mapping)) or not hasattr(record, "__iter__"):
        raise ParameterError(f"record = {record!r}: must be a list of signal names, e.g. ['p']")
    record = list(record)
    for r in record:
        if not isinstance(r, str):
            raise ParameterError(f"record = {record!r}: must be a list of signal names (strings)")
    if not record and not empty:
        raise ParameterError("record = []: names no signal, so nothing would be recorded; name the loop "
                             "outputs to keep, or leave record out for all of them")
    return record



def _input_rows(inputs, n_t):
    # python-control's reading of a list of inputs: each element a number or a 1-D array of another
    # length (held at every time), or a series over the times; stacked
    rows = []
    for i, u in enumerate(inputs):
        u = _real_array(u, f"inputs[{i}]")
        if u.ndim == 0 or (u.ndim == 1 and u.shape[0] != n_t):
            u = np.outer(u, np.ones(n_t))
        elif not (u.ndim in (1, 2) and u.shape[-1] == n_t):
            raise ParameterError(f"inputs[{i}] of shape {u.shape}: must be a number, a constant vector or "
                                 f"a series over the {n_t} times")
        rows.append(u.reshape(-1, n_t))
    return np.vstack(rows) if rows else np.zeros((0, n_t))


def check_inputs(inputs: ArrayLike, labels: Sequence[str], n_t: int) -> np.ndarray:
    """A loop's external inputs as an array (n_inputs, B, n_t): B = 1 when every member shares them.

    Parameters
    ----------
    inputs : array_like
        As ``control.input_output_response`` takes ``U``: a number (every input, every time), a list of
        per-input numbers or series, an array (n_inputs, n_t) (or (n_t,) for one input); or, one
        series per member, an array (n_inputs, B, n_t).
    labels : sequence of str
        The loop's input labels.
    n_t : int
        Samples.

    Returns
    -------
    ndarray, shape (n_inputs, B, n_t)

    Raises
    ------
    ParameterError
        For another shape, a value that is not a finite real number, or too many members; the message
        names the shapes allowed and the loop's inputs.

    Examples
    --------
    >>> check_inputs(1.5, ["r"], 3).tolist()
    [[[1.5, 1.5, 1.5]]]
    >>> check_inputs(np.zeros((2, 4, 3)), ["r", "d"], 3).shape
    (2, 4, 3)
    """
    n_u = len(labels)
    if isinstance(inputs, (list, tuple)) and len(inputs) != n_t:
        u = _input_rows(inputs, n_t)
    else:
        u = _real_array(inputs, "inputs")
    names = ", ".join(labels) if n_u else "none"
    shapes = f"a number, ({n_u}, {n_t})" + (f", ({n_t},)" if n_u == 1 else "") + f" or ({n_u}, B, {n_t})"
    if not n_u and np.any(u):
        raise ParameterError(f"inputs = {short_repr(inputs)}: the loop has no external inputs; leave inputs "
                             "out, or open the loop with control.interconnect(..., inplist=...)")
    if u.ndim == 0:
        u = np.full((n_u, 1, n_t), float(u))
    elif n_u == 1 and u.shape == (n_t,):
        u = u.reshape(1, 1, n_t)
    elif u.shape == (n_u, n_t):
        u = u[:, None, :]
    elif not (u.ndim == 3 and u.shape[0] == n_u and u.shape[2] == n_t and u.shape[1]):
        raise ParameterError(f"inputs of shape {u.shape}: the loop's {n_u} input(s) ({names}) over {n_t} "
                             f"times take {shapes} (B members)")
    if u.shape[1] > 1:
        check_members(u.shape[1], "inputs")
    if not np.all(np.isfinite(u)):
        raise ParameterError(f"inputs: must be finite, got {short_repr(u.tolist())}")
    return u
