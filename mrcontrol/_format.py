"""Numbers as the reports print them: 4 significant digits (private).

One home for the rule "print numbers rounded to the digits that mean something": every command line,
markdown report and plot label formats its numbers here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = []


def num(value: Any, unit: str = "", keep_zeros: bool = False) -> str:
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


def percent(fraction: float) -> str:
    """A fraction as a percentage to 4 significant digits: ``percent(0.026)`` is ``'2.6 %'``."""
    return num(100 * fraction, " %")


def parse_number(text: str) -> float:
    """A printed number back as a float; the typographic minus (U+2212) reads as ``-``.

    Examples
    --------
    >>> parse_number("−0.33"), parse_number("1.768e-4")
    (-0.33, 0.0001768)
    """
    return float(text.replace("−", "-"))


def significant_digits(text: str) -> int:
    """How many significant digits a printed number shows (an integer's trailing zeros do not count).

    Examples
    --------
    >>> significant_digits("0.003570"), significant_digits("370"), significant_digits("−1.2e-3")
    (4, 2, 2)
    """
    mantissa = text.replace("−", "").lstrip("+-").split("e")[0]
    digits = mantissa.replace(".", "").lstrip("0")
    return max(len(digits if "." in mantissa else digits.rstrip("0")), 1)


def as_printed(value: float, text: str) -> float:
    """``value`` rounded to the significant digits that ``text`` shows: what ``text`` should read.

    Examples
    --------
    >>> as_printed(0.0035749, "0.00358"), as_printed(374.0, "370")
    (0.00357, 370.0)
    """
    return float(f"{value:.{significant_digits(text)}g}")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """A Markdown table, as every report writes one: a header row, ``|---|`` and a row per entry.

    A ``|`` inside a cell (a file name, say) is escaped, so it cannot split the cell.

    Parameters
    ----------
    header : sequence of str
        The column titles.
    rows : iterable of sequence
        The cells of each row, as many as ``header``; each is printed with ``str``.

    Returns
    -------
    list of str
        The table's lines.

    Raises
    ------
    ValueError
        For a row whose cell count is not the header's.

    Examples
    --------
    >>> print("\\n".join(markdown_table(["a", "|x|"], [[1, "p|q"]])))
    | a | \\|x\\| |
    |---|---|
    | 1 | p\\|q |
    """
    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    out = [line(header), "|" + "---|" * len(header)]
    for row in rows:
        row = list(row)
        if len(row) != len(header):
            raise ValueError(f"markdown_table: a row of {len(row)} cells under {len(header)} columns")
        out.append(line(row))
    return out
