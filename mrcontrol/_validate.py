"""Small validation helpers shared by the parameter dataclasses (private)."""

from __future__ import annotations

import math
from collections.abc import Collection
from numbers import Integral, Real
from typing import Any

import numpy as np

from .errors import ParameterError
from .limits import MAX_SEED  # noqa: F401  (its home is mrcontrol.limits; kept importable here)

__all__ = []


def real(name: str, value: Any, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
         le: float | None = None, allow_inf: bool = False) -> float:
    """Return ``value`` as a float, or raise :class:`ParameterError` naming ``name``.

    ``gt``/``ge``/``lt``/``le`` bound the value; the message states the allowed range.
    """
    if type(value) is not float:                   # the common case skips the abstract-class test
        if isinstance(value, bool) or not isinstance(value, Real):
            raise ParameterError(f"{name} = {shown(value)}: must be a real number")
        try:
            value = float(value)
        except OverflowError:                      # an int past the largest float, e.g. a TOML 10**400
            raise ParameterError(f"{name} = {shown(value)}: must be "
                                 f"{_allowed(gt, ge, lt, le) or 'finite (at most 1.798e+308)'}") from None
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ParameterError(f"{name} = {value!r}: must be finite")
    if ((gt is not None and not value > gt) or (ge is not None and not value >= ge)
            or (lt is not None and not value < lt) or (le is not None and not value <= le)):
        raise ParameterError(f"{name} = {value!r}: must be {_allowed(gt, ge, lt, le)}")
    return value


def _allowed(gt, ge, lt, le):
    lo = f"> {gt:g}" if gt is not None else (f">= {ge:g}" if ge is not None else None)
    hi = f"< {lt:g}" if lt is not None else (f"<= {le:g}" if le is not None else None)
    return " and ".join(s for s in (lo, hi) if s)


def shown(value: object) -> str:
    """``repr(value)`` for a message; an int of more than 20 digits as its size (``repr`` of one past
    4300 digits raises, and a 400-digit number is no help)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20:
        digits = int(abs(value).bit_length() * math.log10(2)) + 1
        return f"{'a negative' if value < 0 else 'an'} integer of about {digits} digits"
    try:
        text = repr(value)
    except ValueError:                             # a list holding an int past 4300 digits
        return f"a {type(value).__name__} holding an integer too long to print"
    return " ".join(text.split()) if "\n" in text else text       # an array's repr: one line


def real_or_vector(name: str, value: Any, **bounds: Any) -> Any:
    """A float, or (for per-axis values) a tuple of floats, each checked like :func:`real`."""
    if type(value) is float:                       # the common case
        return real(name, value, **bounds)
    if isinstance(value, (list, tuple)):
        if not value:
            raise ParameterError(f"{name} = []: must be a number or a non-empty list, one per axis")
        return tuple(real(f"{name}[{i}]", v, **bounds) for i, v in enumerate(value))
    return real(name, value, **bounds)


def integer(name: str, value: Any, *, ge: int | None = None, le: int | None = None) -> int:
    """Return ``value`` as an int (no bools, no floats), or raise :class:`ParameterError`.

    ``ge``/``le`` bound the value; the message states the allowed range.
    """
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ParameterError(f"{name} = {shown(value)}: must be an integer")
    if (ge is not None and value < ge) or (le is not None and value > le):
        allowed = " and ".join(s for s in (ge is not None and f">= {ge}", le is not None and f"<= {le}") if s)
        raise ParameterError(f"{name} = {shown(value)}: must be {allowed}")
    return int(value)


def boolean(name: str, value: Any) -> bool:
    """Return ``value`` if it is a bool, or raise :class:`ParameterError`."""
    if not isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r}: must be true or false")
    return value


def choice(name: str, value: Any, allowed: Collection[str]) -> str:
    """Return ``value`` if it is one of ``allowed``, or raise :class:`ParameterError`."""
    if not isinstance(value, str) or value not in allowed:
        opts = " | ".join(repr(a) for a in allowed)
        raise ParameterError(f"{name} = {value!r}: must be one of {opts}")
    return value


def vector(name: str, value: Any, *, length: int | None = None) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats, or raise :class:`ParameterError`."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ParameterError(f"{name} = {value!r}: must be a list of numbers")
    out = tuple(real(f"{name}[{i}]", v) for i, v in enumerate(value))
    if length is not None and len(out) != length:
        raise ParameterError(f"{name} = {list(value)!r}: must have {length} element(s), one per axis")
    if not out:
        raise ParameterError(f"{name} = []: must not be empty")
    return out


def real_array(name: str, value: Any, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
               le: float | None = None, allow_inf: bool = False, allow_nan: bool = False) -> np.ndarray:
    """``value`` as a float ndarray (a number as a 0-d array), each element checked like :func:`real`.

    Refused with a :class:`ParameterError` naming ``name`` (and the index of the first bad element):
    anything that is not a number or a rectangular array of real numbers (bools, strings, bytes, None,
    complex numbers, objects, ragged lists, integers past the largest float), NaN, ±inf unless
    ``allow_inf``, and values outside ``gt``/``ge``/``lt``/``le``. With ``allow_nan`` a NaN passes (a
    command that blew up is data, not a mistake).
    """
    try:
        a = np.asarray(value)
    except (ValueError, TypeError, OverflowError):          # a ragged list
        raise ParameterError(f"{name} = {_short(value)}: must be a real number or a rectangular array of "
                             "them") from None
    if a.dtype.kind == "O":                                 # Python ints past int64, or not numbers at all
        a = _object_reals(name, a)
    elif a.dtype.kind not in "iuf":
        raise ParameterError(f"{name} = {_short(value)}: must be a real number or a rectangular array of them")
    with np.errstate(over="ignore", invalid="ignore"):      # a long double past the largest float is inf
        a = a.astype(float, copy=False)
        nan = np.isnan(a)
        ok = ~np.isinf(a) | allow_inf
        ok &= ~nan | allow_nan
        for bound, holds in ((gt, np.greater), (ge, np.greater_equal), (lt, np.less), (le, np.less_equal)):
            if bound is not None:
                ok &= holds(a, bound) | (nan & allow_nan)
    if not ok.all():
        index = tuple(int(i) for i in np.argwhere(~ok)[0])
        x = float(a[index])
        allowed = "finite" if math.isnan(x) or (math.isinf(x) and not allow_inf) else _allowed(gt, ge, lt, le)
        raise ParameterError(f"{_indexed(name, index)} = {x!r}: must be {allowed}")
    return a


def _object_reals(name, a):
    # An object array's elements as floats: each must be a real number (not a bool) within the floats
    out = np.empty(a.shape)
    for index in np.ndindex(a.shape):
        x = a[index]
        if isinstance(x, bool) or not isinstance(x, Real):
            raise ParameterError(f"{_indexed(name, index)} = {_short(x)}: must be a real number")
        try:
            out[index] = float(x)
        except OverflowError:
            raise ParameterError(
                f"{_indexed(name, index)} = {shown(x)}: must be finite (at most 1.798e+308)") from None
    return out


def _indexed(name, index):
    return f"{name}[{', '.join(map(str, index))}]" if index else name


def _short(value, width=60):
    # shown(value), cut to width characters: a message stays one short line
    text = shown(value).replace("\n", " ")
    return text if len(text) <= width else text[:width - 3] + "..."
