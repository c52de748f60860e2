"""The table a sweep returns: :class:`SweepTable`, one row per member, as CSV, JSON records or pandas.

Also the small helpers the sweep and its pictures share: a grid value made hashable, a key's value in a
scenario, the scenario check.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Hashable, Iterable, Iterator
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from .. import _io
from ..errors import ParameterError, UnknownKeyError
from ..metrics import METRIC_KEYS
from ..scenario import Scenario

if TYPE_CHECKING:
    import pandas

__all__ = ["SweepTable", "swept_keys", "hashable", "current_value", "check_scenario"]


class SweepTable:
    """A tidy table: ``rows`` is a list of dicts, all with the keys ``columns``."""

    def __init__(self, rows: Iterable[dict[str, Any]], columns: Iterable[str]) -> None:
        """A table of ``rows``, each a dict with the keys ``columns``.

        Parameters
        ----------
        rows : iterable of dict
            One dict per member: column name → value.
        columns : iterable of str
            The column names, in order.

        Examples
        --------
        >>> t = SweepTable([{"seed": 0, "rms_u": 0.5}, {"seed": 1, "rms_u": 0.25}], ["seed", "rms_u"])
        >>> len(t), t.column("rms_u").tolist()
        (2, [0.5, 0.25])
        """
        self.rows = list(rows)
        self.columns = list(columns)

    def __len__(self) -> int:
        return len(self.rows)

    @overload
    def __getitem__(self, i: int | np.integer) -> dict[str, Any]: ...

    @overload
    def __getitem__(self, i: slice) -> list[dict[str, Any]]: ...

    def __getitem__(self, i: int | np.integer | slice) -> dict[str, Any] | list[dict[str, Any]]:
        """Row ``i`` (a dict; negative counts from the end), or a list of rows for a slice."""
        if isinstance(i, slice):
            return self.rows[i]
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            hint = "; a column is table.column(name)" if isinstance(i, str) else ""
            raise ParameterError(f"SweepTable[{i!r}]: a row index must be an integer{hint}")
        if not -len(self.rows) <= i < len(self.rows):
            raise _RowIndexError(f"SweepTable[{i}]: out of range; the table has {len(self.rows)} row(s)"
                                 + (f", 0 to {len(self.rows) - 1}" if self.rows else ""))
        return self.rows[i]

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One column as a numpy array."""
        if name not in self.columns:
            raise UnknownKeyError(f"column {name!r}: not in the table; columns are {', '.join(self.columns)}")
        return np.array([r[name] for r in self.rows])

    def to_csv(self) -> str:
        """CSV text with a header row, one cell per column in every row.

        Floats keep every digit (``repr``), NaN is an empty cell, booleans are ``true``/``false``, and a
        per-axis value is its JSON list, ``"[100.0, 200.0]"``, quoted like any cell holding a comma or a
        quote (RFC 4180, as the ``csv`` module and pandas read it).

        Examples
        --------
        >>> print(SweepTable([{"controller.Kp": [100.0, 200.0], "rms_u": 0.5}], ["controller.Kp", "rms_u"]).to_csv())
        controller.Kp,rms_u
        "[100.0, 200.0]",0.5
        <BLANKLINE>
        """
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows([_csv_cell(r[c]) for c in self.columns] for r in self.rows)
        return buf.getvalue()

    def to_records(self) -> list[dict[str, Any]]:
        """The rows as plain dicts (JSON-ready)."""
        return [dict(r) for r in self.rows]

    def to_pandas(self) -> pandas.DataFrame:
        """A ``pandas.DataFrame`` of the table, one row per member (``pip install 'mrcontrol[tables]'``).

        Raises
        ------
        ImportError
            Without pandas, naming the extra that installs it.
        """
        return _io.pandas_module().DataFrame(self.rows, columns=self.columns)

    def __repr__(self) -> str:
        keys = [c for c in self.columns if c != "seed" and c not in METRIC_KEYS]
        return (f"<SweepTable {len(self.rows)} rows; grid {', '.join(keys) or '(none)'}; "
                f"{sum(c in METRIC_KEYS for c in self.columns)} metrics>")

    def _repr_html_(self) -> str | None:
        # Jupyter's rich display: pandas's table where pandas is installed, else the text repr.
        try:
            return self.to_pandas()._repr_html_()
        except ImportError:
            return None


class _RowIndexError(ParameterError, IndexError):
    """A row index past the table's end (an IndexError too, as Python's sequences raise)."""


def _csv_cell(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (list, tuple)):
        return json.dumps([_json_value(x) for x in v])
    return str(v)


def _json_value(v):
    # a list item as JSON takes it: NaN and inf as JSON has no number for them (null, "inf", "-inf")
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def current_value(key: str, scenario: Scenario) -> Any:
    """The key's value in the scenario (:meth:`~mrcontrol.scenario.Scenario.value`), or None.

    Parameters
    ----------
    key : str
        A dotted scenario key.
    scenario : Scenario
        The scenario to read.
    """
    try:
        return scenario.value(key)
    except UnknownKeyError:
        return None


def hashable(v: Any) -> Hashable:
    """A grid value as a dict key or set member: lists as tuples, an unhashable value as its repr.

    Parameters
    ----------
    v : object
        A grid value (a number, a string, a list of numbers, ...).

    Returns
    -------
    object

    Examples
    --------
    >>> hashable([0.001, [1, 2]])
    (0.001, (1, 2))
    """
    if isinstance(v, (list, tuple)):
        return tuple(hashable(x) for x in v)
    try:
        hash(v)
    except TypeError:
        return repr(v)
    return v


def check_scenario(scenario: object) -> None:
    """Refuse anything but a :class:`~mrcontrol.scenario.Scenario`, naming the fix.

    Parameters
    ----------
    scenario : object
        What a sweep was given as its scenario.

    Raises
    ------
    ParameterError
        If it is not a Scenario (a file name, say).
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a mrcontrol.Scenario; load a TOML file with "
                             "mrcontrol.load_scenario first")


def swept_keys(table: SweepTable) -> list[str]:
    """The grid's keys of a sweep table: every column but ``seed`` and the metrics, in the table's order.

    Parameters
    ----------
    table : SweepTable
        A sweep's table.

    Returns
    -------
    list of str
    """
    return [c for c in table.columns if c != "seed" and c not in METRIC_KEYS]
