"""The thesis's figures as package data: ``mrcontrol/data/thesis_results.json``.

One row per figure the thesis reports (its scenario changes, its reported values and the checks
``mrcontrol reproduce`` applies), each citing its figure; the readings of the thesis's typos are in
``docs/thesis-readings.md``. :mod:`mrcontrol.presets` reads its named gain sets from here, and
:mod:`mrcontrol.studies.reproduce` its figures.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

__all__ = ["thesis_figures"]


def thesis_figures() -> dict[str, Any]:
    """The reproduction table: a dict with ``source``, ``common`` and ``figures`` (a list of rows).

    Examples
    --------
    >>> rows = thesis_figures()["figures"]
    >>> rows[0]["id"], len(rows) > 30
    ('3-4a', True)
    """
    text = resources.files("mrcontrol").joinpath("data/thesis_results.json").read_text("utf-8")
    return json.loads(text)
