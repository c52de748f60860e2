"""Scenarios as TOML text: :func:`scenario_toml` writes one that :func:`~mrcontrol.load_scenario` reads back.

With ``comments=True`` every key is preceded by its description, taken from the numpydoc ``Parameters``
section of its section's dataclass (the one home of each key's meaning, unit and range), and a key whose
default is "absent" is written commented out, so the text lists the whole schema. ``mrcontrol defaults``
prints :func:`default_scenario_toml`.
"""

from __future__ import annotations

import inspect
import json
import math
import re
import reprlib
import textwrap
from collections.abc import Mapping
from typing import Any

from .blocks.environment import FlowProfile
from .blocks.trajectory import TRAJECTORY_PRESETS, Segment
from .errors import ParameterError
from .scenario import SECTIONS, Scenario

__all__ = ["scenario_toml", "default_scenario_toml", "key_descriptions"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")
_WIDTH = 100


def _toml_key(k, where=""):
    """A key, bare if it can be, else quoted; a key that is not a string is refused (TOML keys are text)."""
    if not isinstance(k, str):
        raise ParameterError(f"key {k!r}{' in ' + where if where else ''}: a TOML key must be a str "
                             f"(got type {type(k).__name__})")
    return k if _BARE_KEY.match(k) else _toml_string(k, f"key {k!r}{' in ' + where if where else ''}")


def _toml_string(s, what):
    """A TOML basic string: JSON's escapes (all valid TOML escapes), and DEL escaped too, which JSON leaves
    raw and TOML forbids; a lone surrogate, which no TOML (nor UTF-8) text can hold, is refused."""
    bad = next((c for c in s if "\ud800" <= c <= "\udfff"), None)
    if bad is not None:
        raise ParameterError(f"{what}: holds the lone surrogate U+{ord(bad):04X}, which TOML cannot "
                             "write (a str of valid Unicode text is needed)")
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(v, key):
    """One TOML value: bool, int, float (``repr``, full precision), string or (nested) array."""
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict)):
        v = v.item()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        if not -2**63 <= v < 2**63:
            raise ParameterError(f"{key} = {v}: beyond TOML's 64-bit integers (-2**63 to 2**63 - 1)")
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return _toml_string(v, f"{key} = {v!r}")
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, key) for x in v) + "]"
    raise ParameterError(f"{key} = {v!r}: cannot be written as TOML (a {type(v).__name__})")


def _is_table_array(v):
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def key_descriptions() -> dict[str, str]:
    """Dotted scenario key → its description, from the section dataclasses' numpydoc ``Parameters``.

    Returns
    -------
    dict
        ``{"controller.Gbar": "float: TDC gain Ḡ, …", …}``, one entry per documented field.

    Examples
    --------
    >>> key_descriptions()["bead.radius"].split(":")[0]
    'float'
    """
    classes = {**SECTIONS, "blood.flow": FlowProfile, "trajectory.segments": Segment}
    out = {}
    for section, cls in classes.items():
        for names, kind, text in _parameters(inspect.getdoc(cls) or ""):
            for name in names.split(", "):
                if kind.startswith("callable"):
                    continue                      # a Python function has no TOML form
                out[f"{section}.{name}"] = f"{kind}: {text}" if kind else text
    out["trajectory.preset"] = (f"{{{', '.join(map(json.dumps, TRAJECTORY_PRESETS))}}}: a named trajectory, "
                                "instead of start and segments")
    return out


def _parameters(doc):
    # (name, type, one-paragraph description) of each entry of a numpydoc "Parameters" section.
    m = re.search(r"^Parameters\n-+\n(.*?)(?=^\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    if not m:
        return []
    entries = re.findall(r"^(\w+(?:, \w+)*) : ([^\n]*)\n((?:(?:    [^\n]*)?\n)*)", m.group(1) + "\n", re.M)
    return [(names, kind.strip(), _plain(" ".join(body.split()))) for names, kind, body in entries]


def _plain(text):
    # reST as a TOML reader reads it: a limit's name as its value (:data:`~a.MAX_X` -> 1e6), a range the
    # text then gives twice once, a module by its dotted name, other roles by their last part, ``x`` -> x.
    text = re.sub(r":data:`~?(?:[\w.]+\.)?([A-Z][A-Z0-9_]*)`", lambda m: _limit(m.group(1)), text)
    text = re.sub(r"\(([^,()]+) to ([^,()]+), ([^,()]+) to ([^,()]+)\)", _once, text)
    text = re.sub(r", :func:`[^`]+`", "", text)     # the Python function that checks it: no TOML reader's
    text = re.sub(r":mod:`~?([\w.]+)`", r"\1", text)
    text = re.sub(r":\w+:`~?(?:[\w.]+\.)?([^`]+)`", r"\1", text)
    return text.replace("``", "")


def _limit(name):
    # the value of the limit ``name`` (mrcontrol.limits, or the bead's radius floor), as 1e6 or 0.5
    from . import limits
    from .blocks import physics

    value = getattr(limits, name, getattr(physics, name, None))
    if not isinstance(value, (int, float)):
        return name
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + m.group(1).replace("+", "") + m.group(2), f"{value:.4g}")


def _once(m):
    # "(1e-3 to 1e5, 0.001 to 1e+05)": the same range twice, given once
    try:
        same = float(m.group(1)) == float(m.group(3)) and float(m.group(2)) == float(m.group(4))
    except ValueError:
        same = False
    return f"({m.group(3)} to {m.group(4)})" if same else m.group(0)


def _comment(text):
    return textwrap.wrap(text, _WIDTH - 2, initial_indent="# ", subsequent_indent="#   ", break_on_hyphens=False,
                         break_long_words=False)


def _toml_table(path, table, header, lines, notes):
    if header:
        lines += ["", header]
    prefix = ".".join(path)
    for k in table:
        _toml_key(k, f"[{prefix}]" if prefix else "the top level")
    for k, v in table.items():
        if isinstance(v, dict) or _is_table_array(v):
            continue
        key = f"{prefix}.{k}"
        if notes is not None and key in notes:
            lines += _comment(notes[key])
        if v is None:
            if notes is not None:
                lines.append(f"# {_toml_key(k)} = (absent: the default)")
        else:
            lines.append(f"{_toml_key(k)} = {_toml_value(v, key)}")
    for section, _, k in (key.rpartition(".") for key in notes or ()):
        if section == prefix and k not in table:          # documented, absent by default: shown commented
            lines += _comment(notes[f"{prefix}.{k}"]) + [f"# {_toml_key(k)} = (absent: the default)"]
    for k, v in table.items():
        sub = path + [k]
        name = ".".join(_toml_key(p) for p in sub)
        if isinstance(v, dict):
            _toml_table(sub, v, f"[{name}]", lines, notes)
        elif _is_table_array(v):
            for i, item in enumerate(v):
                if notes is not None and i == 0 and f"{prefix}.{k}" in notes:
                    lines += [""] + _comment(notes[f"{prefix}.{k}"])
                _toml_table(sub, item, f"[[{name}]]", lines, notes if i == 0 else None)


def scenario_toml(scenario: Scenario | Mapping[str, Any], header: str = "mrcontrol scenario (SI units)",
                  comments: bool = False) -> str:
    """A scenario (or its :meth:`~mrcontrol.Scenario.to_dict`) as TOML text that :func:`load_scenario` reads back.

    Every section is written; None values are left out (they mean "the default"), floats use ``repr`` so
    they round-trip exactly, and arrays of tables (``trajectory.segments``) use ``[[...]]``.

    Parameters
    ----------
    scenario : Scenario or dict
        A scenario or its :meth:`~mrcontrol.Scenario.to_dict`.
    header : str
        First comment line(s); each line gets a ``# ``.
    comments : bool
        Precede each key by its description (:func:`key_descriptions`) and list the keys left at an
        absent default as comments. Default False.

    Returns
    -------
    str

    Examples
    --------
    >>> print(scenario_toml(Scenario()).splitlines()[2:4])
    ['[simulation]', 'duration = 5.0']
    """
    data = scenario.to_dict() if isinstance(scenario, Scenario) else scenario
    if not isinstance(data, Mapping):
        raise ParameterError(f"scenario = {reprlib.repr(scenario)}: must be a Scenario or a dict of its "
                             f"sections (got type {type(scenario).__name__})")
    lines = [f"# {line}" if line else "#" for line in _header_lines(header)]
    try:
        _toml_table([], data, None, lines, key_descriptions() if comments else None)
    except RecursionError:
        raise ParameterError("scenario: values nested too deeply to write as TOML") from None
    return "\n".join(lines).strip("\n") + "\n"


def _header_lines(header):
    """The header's lines (split at LF, CR LF or CR), each one that a TOML comment can hold."""
    if not isinstance(header, str):
        raise ParameterError(f"header = {reprlib.repr(header)}: must be a str (got type {type(header).__name__})")
    lines = re.split(r"\r\n|\r|\n", header) if header else []
    if len(lines) > 1 and not lines[-1]:            # a final line break ends the last line, as splitlines
        lines.pop()
    for line in lines:
        bad = next((c for c in line if (c < " " and c != "\t") or c == "\x7f" or "\ud800" <= c <= "\udfff"), None)
        if bad is not None:
            raise ParameterError(f"header = {reprlib.repr(header)}: holds {bad!r} (U+{ord(bad):04X}), which a TOML "
                                 "comment cannot hold")
    return lines


def default_scenario_toml() -> str:
    """The complete default scenario, ``Scenario()``, as commented TOML (``mrcontrol defaults``).

    Returns
    -------
    str
        Text that :func:`~mrcontrol.load_scenario` reads back to ``Scenario()`` exactly.
    """
    return scenario_toml(Scenario(), comments=True, header=(
        "The complete default scenario of mrcontrol: the thesis's Fig. 3-5b run (Table 3-1, SI units).\n"
        "Every key is optional; a file names only what it changes. Keys shown commented out default to\n"
        "being absent."))
