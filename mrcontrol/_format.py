"""Numbers as the reports print them: 4 significant digits (private).

One home for the rule "print numbers rounded to the digits that mean something": every command line,
markdown report and plot label formats its numbers here.
"""

import math

__all__ = []


def num(value, unit="", keep_zeros=False):
    """``value`` to 4 significant digits, with ``unit`` appended.

    A per-axis list prints as ``[a, b]``; None and NaN print as "none" (no value), ±inf as "inf" and
    "-inf", a bool as ``True``/``False``. ``keep_zeros`` keeps trailing zeros (``1.000``, ``22.20``), for
    columns of a table.

    Examples
    --------
    >>> num(0.0035714), num(3.0, keep_zeros=True), num([0.001, 0.0005]), num(None), num(81.72, "°")
    ('0.003571', '3.000', '[0.001, 0.0005]', 'none', '81.72°')
    """
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(num(v, keep_zeros=keep_zeros) for v in value) + "]" + unit
    if value is None or isinstance(value, bool):
        return "none" if value is None else str(value)
    value = float(value)
    if math.isnan(value):
        return "none"
    if math.isinf(value):
        return ("inf" if value > 0 else "-inf") + unit
    text = format(value, "#.4g").rstrip(".") if keep_zeros else format(value, ".4g")
    return text + unit


def percent(fraction):
    """A fraction as a percentage to 4 significant digits: ``percent(0.026)`` is ``'2.6 %'``."""
    return num(100 * fraction, " %")
