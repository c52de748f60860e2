"""The scenario: one frozen dataclass tree that mirrors the TOML sections one to one.

``Scenario()`` is the thesis's default run (Table 3-1 as read in docs/thesis-readings.md, Fig. 3-5b gains).
:func:`load_scenario` reads a TOML file, :func:`scenario_from_dict` a mapping of the same shape, and
:meth:`Scenario.updated` replaces values by dotted key (``{"controller.Gbar": 0.003}``). Unknown
sections and keys are rejected, so a typo never passes silently.
"""

import dataclasses
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _validate as _v
from .blocks.actuator import Actuator
from .blocks.controller import Controller
from .blocks.environment import Disturbance, FlowProfile, check_flow_sampling
from .blocks.filter_section import Filter
from .blocks.kernel import AXES
from .blocks.observer import observer_input_gain
from .blocks.physics import Bead, Blood
from .blocks.plant import DEFAULT_SUBSTEPS
from .blocks.sensor import Sensor
from .blocks.trajectory import Segment, Trajectory, check_position, trajectory_preset
from .errors import ParameterError, ScenarioFileError, UnknownKeyError
from .vessel import Vessel, centreline_distance, vessel_geometry

__all__ = ["AXES", "MAX_STEPS", "MAX_SUBSTEPS", "SECTIONS", "Simulation", "Scenario", "load_scenario",
           "scenario_from_dict"]

# The bounds of simulation.sample_time and the most periods and sub-steps of a run: their home is
# mrcontrol.limits.
from .limits import (  # noqa: E402
    MAX_POSITION,  # noqa: E402
    MAX_SAMPLE_TIME,
    MAX_STEPS,
    MAX_SUBSTEPS,
    MIN_SAMPLE_TIME,
)

#: The shortest filter time constant, in sample times: below it the low-pass passes the input through
#: and the filtered differentiator's (s - z)/T_c is lost to rounding.
MIN_TIME_CONSTANT_PERIODS = 1e-6


@dataclass(frozen=True)
class Simulation:
    """Run settings.

    Parameters
    ----------
    duration : float
        Run length, s: a whole number of periods, 1 to :data:`MAX_STEPS`. Default 5.
    sample_time : float
        Controller period L, s (1e-6 to 1). Default 0.002.
    seed : int
        Seed of the noise generator (0 to 2**63 - 1). Default 0.
    axes : tuple of str or None
        Modelled axes, a subset of x, y, z in that order. None (default) picks ``("z",)`` for a 1-D
        trajectory, ``("x", "z")`` for 2-D and ``("x", "y", "z")`` for 3-D.
    substeps : int
        RK4 sub-steps of the plant per period (1 to :data:`MAX_SUBSTEPS`). Default 3.
    """

    duration: float = 5.0
    sample_time: float = 0.002
    seed: int = 0
    axes: tuple[str, ...] | None = None
    substeps: int = DEFAULT_SUBSTEPS

    def __post_init__(self) -> None:
        L = _v.real("simulation.sample_time", self.sample_time, ge=MIN_SAMPLE_TIME, le=MAX_SAMPLE_TIME)
        d = _v.real("simulation.duration", self.duration, gt=0, le=MAX_STEPS * L)
        n = d / L
        if n < 1 - 1e-9 or abs(n - round(n)) > 1e-9 * max(1.0, n):
            raise ParameterError(
                f"simulation.duration = {d!r}: must be a whole number of sample times ({L!r} s); {n:.6g} "
                f"periods" + (", and at least one" if n < 1 else ""))
        object.__setattr__(self, "duration", d)
        object.__setattr__(self, "sample_time", L)
        _v.integer("simulation.seed", self.seed, ge=0, le=_v.MAX_SEED)
        _v.integer("simulation.substeps", self.substeps, ge=1, le=MAX_SUBSTEPS)
        if self.axes is not None:
            axes = self.axes
            if isinstance(axes, str) or not isinstance(axes, (list, tuple)) or not axes:
                raise ParameterError(f"simulation.axes = {axes!r}: must be a non-empty list of 'x', 'y', 'z'")
            for a in axes:
                _v.choice("simulation.axes", a, AXES)
            if len(set(axes)) != len(axes) or list(axes) != sorted(axes, key=AXES.index):
                fix = f" ({sorted(set(axes), key=AXES.index)!r})" if len(set(axes)) == len(axes) else ""
                raise ParameterError(
                    f"simulation.axes = {list(axes)!r}: must list distinct axes in the order x, y, z{fix}")
            object.__setattr__(self, "axes", tuple(axes))

    @property
    def n_steps(self) -> int:
        """Number of controller periods in the run."""
        return int(round(self.duration / self.sample_time))

    @property
    def times(self) -> np.ndarray:
        """Sample times 0, L, …, duration (s), shape (n_steps + 1,)."""
        return np.arange(self.n_steps + 1) * self.sample_time


_DEFAULT_AXES = {1: ("z",), 2: ("x", "z"), 3: ("x", "y", "z")}


@dataclass(frozen=True)
class Scenario:
    """One run of the Fig. 3-1 loop; every section defaults to the thesis.

    Parameters
    ----------
    simulation : Simulation
    bead : Bead
    blood : Blood
    flow : FlowProfile
        The ``[blood] flow`` table.
    trajectory : Trajectory
    controller : Controller
    actuator : Actuator
    disturbance : Disturbance
    sensor : Sensor
    filter : Filter
    vessel : Vessel
    """

    simulation: Simulation = field(default_factory=Simulation)
    bead: Bead = field(default_factory=Bead)
    blood: Blood = field(default_factory=Blood)
    flow: FlowProfile = field(default_factory=FlowProfile)
    trajectory: Trajectory = field(default_factory=Trajectory)
    controller: Controller = field(default_factory=Controller)
    actuator: Actuator = field(default_factory=Actuator)
    disturbance: Disturbance = field(default_factory=Disturbance)
    sensor: Sensor = field(default_factory=Sensor)
    filter: Filter = field(default_factory=Filter)
    vessel: Vessel = field(default_factory=Vessel)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, f.type):
                raise ParameterError(f"Scenario.{f.name} = {value!r}: must be a {f.type.__name__}")
        self._check_axes()
        n = len(self.axes)
        for name in Controller.PER_AXIS:
            v = getattr(self.controller, name)
            if isinstance(v, tuple) and len(v) != n:
                raise ParameterError(f"controller.{name} = {list(v)}: must be one number or {n}, one per "
                                     f"axis {list(self.axes)}")
        low = self.simulation.sample_time * MIN_TIME_CONSTANT_PERIODS
        if self.filter.time_constant < low:
            raise ParameterError(f"filter.time_constant = {self.filter.time_constant!r}: must be >= {low:.4g} s "
                                 f"(simulation.sample_time x {MIN_TIME_CONSTANT_PERIODS:g}); a shorter one is no "
                                 "filter and loses the estimate to rounding")
        check_flow_sampling(self.flow, self.simulation.sample_time)
        if self.filter.placement == "observer":
            observer_input_gain(self.filter.input_gain, self.controller.Gbar)     # 1/Gbar must be finite
        self._check_vessel()

    def _check_axes(self):
        n = self.trajectory.n_axes
        if n not in _DEFAULT_AXES:
            raise ParameterError(f"trajectory.start = {list(self.trajectory.start)}: must have 1 to 3 values")
        axes = self.simulation.axes
        if axes is not None and len(axes) != n:
            hint = " or trajectory.preset = 'thesis-2d'" if len(axes) == 2 else ""
            raise ParameterError(
                f"simulation.axes = {list(axes)}: must have one axis per trajectory coordinate ({n}); for "
                f"{len(axes)} axes give trajectory.start and segments with {len(axes)} values{hint}")
        if n == 1 and self.axes != ("z",):
            raise ParameterError(
                f"simulation.axes = {list(self.axes)}: a 1-D model runs along a vertical vessel, on z, where "
                "gravity acts; for a horizontal or inclined vessel model two axes, e.g. ['x', 'z'], with "
                "[vessel] direction")
        if "z" not in self.axes:             # gravity, the disturbance (along z) and "up" would be dropped
            raise ParameterError(
                f"simulation.axes = {list(self.axes)}: leaves out z, along which gravity and the disturbance "
                "act; for a horizontal vessel model z too, e.g. ['x', 'z'] or ['y', 'z'], with [vessel] "
                "direction along x or y")

    def _check_vessel(self):
        _v.real("vessel.radius", self.vessel.radius, gt=0, le=MAX_POSITION)
        if self.vessel.point is not None:
            check_position("vessel.point", self.vessel.point)
        if self.bead.radius >= self.vessel.radius:
            raise ParameterError(f"bead.radius = {self.bead.radius!r}: must be smaller than vessel.radius "
                                 f"= {self.vessel.radius!r}")
        if self.n_axes == 1:
            if self.vessel.point is not None:
                raise ParameterError(f"vessel.point = {list(self.vessel.point)}: only for two or three axes; a "
                                     "1-D model runs along the centre line (leave vessel.point out)")
            return
        point, unit = self.geometry
        path = self.path_points
        d = centreline_distance(path.T, point, unit)
        room = self.wall_room
        if not d.max() <= room:
            i = int(np.argmax(d))
            what = "trajectory.start" if i == 0 else f"trajectory.segments[{i - 1}].to"
            raise ParameterError(
                f"{what} = {path[i].tolist()}: outside the vessel (the bead's centre would be "
                f"{d[i] * 1e3:.4g} mm from the centre line; at most {room * 1e3:.4g} mm fits); move the path "
                "or set [vessel] direction and point along it")

    @property
    def wall_room(self) -> float:
        """How far the bead's centre may be from the centre line, m: R - r (0.7 mm for the thesis)."""
        return self.vessel.radius - self.bead.radius

    @property
    def path_points(self) -> np.ndarray:
        """The trajectory's start and segment end points, m, shape (n_points, n_axes).

        The quintic segments are rest-to-rest, so the desired path is the straight lines between them.
        """
        return np.array([self.trajectory.start] + [s.to for s in self.trajectory.segments], dtype=float)

    @property
    def axes(self) -> tuple[str, ...]:
        """The modelled axes, e.g. ``("z",)``."""
        return self.simulation.axes or _DEFAULT_AXES[self.trajectory.n_axes]

    @property
    def n_axes(self) -> int:
        return len(self.axes)

    @property
    def up(self) -> np.ndarray:
        """The +z unit vector in the model's axes (zeros when z is not modelled), shape (n_axes,)."""
        return np.array([1.0 if a == "z" else 0.0 for a in self.axes])

    @property
    def geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """The vessel's centre-line point and unit direction (up the vessel) in the model's axes."""
        return vessel_geometry(self.vessel, self.axes, self.path_points)

    @property
    def flow_direction(self) -> np.ndarray:
        """Unit vector the blood flows along: down the vessel (-z for the default vertical vessel)."""
        return -self.geometry[1]

    def updated(self, changes: Mapping[str, Any]) -> "Scenario":
        """A copy with values replaced by dotted key, e.g. ``{"controller.Gbar": 0.003}``.

        The keys are those of the TOML file (``blood.flow.mean`` included); values are validated. A
        table value changes only the keys it names: ``{"controller": {"Gbar": 0.003}}`` is
        ``{"controller.Gbar": 0.003}``. The trajectory is either a ``trajectory.preset`` or
        ``trajectory.start`` and ``trajectory.segments``, not both.

        Raises
        ------
        UnknownKeyError
            For a key that is not in the scenario.
        ParameterError
            For a value out of range, or ``changes`` that is not a mapping of string keys.
        """
        changes = _flatten(changes)
        fast = self._replaced(changes)
        if fast is not None:
            return fast
        data = self.to_dict()
        traj = {k: v for k, v in changes.items() if k.startswith("trajectory.")}
        if "trajectory.preset" in traj and len(traj) > 1:
            raise ParameterError(f"{', '.join(sorted(traj))}: give either trajectory.preset or trajectory.start "
                                 "and trajectory.segments, not both")
        for key, value in changes.items():
            parts = key.split(".")
            if parts == ["trajectory", "preset"]:
                data["trajectory"] = {"preset": value}
                continue
            node = data
            for p in parts[:-1]:
                if p not in node or not isinstance(node[p], dict):
                    raise UnknownKeyError(f"unknown scenario key {key!r}")
                node = node[p]
            if parts[-1] not in node and not _known_optional(parts):
                raise UnknownKeyError(f"unknown scenario key {key!r}")
            node[parts[-1]] = value
        return scenario_from_dict(data)

    def value(self, key: str) -> Any:
        """The value of a dotted scenario key, as in the TOML file; None for an optional key left unset.

        Parameters
        ----------
        key : str
            A dotted key such as ``"controller.Gbar"`` or ``"blood.flow.mean"``.

        Raises
        ------
        UnknownKeyError
            For a key that is not in the scenario.

        Examples
        --------
        >>> Scenario().value("controller.Gbar"), Scenario().value("actuator.u_max")
        (0.001, None)
        """
        parts = key.split(".") if isinstance(key, str) else [None]
        node = self.to_dict()
        for part in parts:
            if not isinstance(node, dict) or part not in node:
                if _known_optional(parts):
                    return None
                raise UnknownKeyError(f"unknown scenario key {key!r}")
            node = node[part]
        return node

    def _replaced(self, changes):
        # The common case, ``section.field`` (and ``blood.flow.field``): replace the dataclasses directly,
        # which validates the same way as a round trip through to_dict() and is much faster. None means
        # "use the round trip" (trajectory keys).
        by_section = {}
        for key, value in changes.items():
            parts = key.split(".")
            if parts[:2] == ["blood", "flow"] and len(parts) == 3:
                section, name = "flow", parts[2]
            elif len(parts) == 2 and parts[0] in SECTIONS and parts[0] != "trajectory":
                section, name = parts
            else:
                return None
            cls = type(getattr(self, section))
            names = [f.name for f in dataclasses.fields(cls) if not (section == "flow" and f.name == "function")]
            if name not in names:
                raise UnknownKeyError(f"unknown scenario key {key!r}")
            if isinstance(value, list):
                value = [list(v) if isinstance(v, list) else v for v in value]
            by_section.setdefault(section, {})[name] = value
        return dataclasses.replace(self, **{sec: dataclasses.replace(getattr(self, sec), **kw)
                                            for sec, kw in by_section.items()})

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a TOML-shaped dict of plain values (a custom flow function is left out)."""
        def plain(obj):
            out = {}
            for f in dataclasses.fields(obj):
                v = getattr(obj, f.name)
                if f.name == "function":
                    continue
                if isinstance(v, tuple):
                    v = [plain(s) if dataclasses.is_dataclass(s) else s for s in v]
                out[f.name] = v
            return out

        data = {name: plain(getattr(self, name)) for name in SECTIONS}
        data["blood"]["flow"] = plain(self.flow)
        if self.simulation.axes is not None:
            data["simulation"]["axes"] = list(self.simulation.axes)
        for section, key in _OPTIONAL:
            if data[section][key] is None:
                del data[section][key]
        return data


#: Each TOML table of a scenario file → the dataclass of its section (the order of the file and of
#: :meth:`Scenario.to_dict`).
SECTIONS = {
    "simulation": Simulation,
    "bead": Bead,
    "blood": Blood,
    "trajectory": Trajectory,
    "controller": Controller,
    "actuator": Actuator,
    "disturbance": Disturbance,
    "sensor": Sensor,
    "filter": Filter,
    "vessel": Vessel,
}


def _flatten(changes, prefix=""):
    # {"controller": {"Gbar": 1}} -> {"controller.Gbar": 1}; a list (of segments, say) stays a value.
    if not isinstance(changes, Mapping):
        raise ParameterError(f"changes = {changes!r}: must be a dict of dotted scenario keys, e.g. "
                             "{'controller.Gbar': 0.003}")
    out = {}
    for key, value in changes.items():
        if not isinstance(key, str) or not key:
            raise ParameterError(f"scenario key {key!r}: must be a non-empty string such as 'controller.Gbar'")
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


#: Keys whose value may be None (unset): to_dict() leaves them out, and they are valid to set.
_OPTIONAL = (("actuator", "u_max"), ("filter", "measurement_variance"), ("filter", "initial_covariance"),
             ("filter", "input_gain"), ("vessel", "direction"), ("vessel", "point"))


def _known_optional(parts):
    # Keys that may be absent from to_dict() but are valid to set.
    return tuple(parts) in _OPTIONAL


def _fields(cls, exclude=()):
    return [f.name for f in dataclasses.fields(cls) if f.name not in exclude]


def _check_keys(section, table, allowed):
    # A table's keys; ``section`` None is the top level, whose keys are the sections.
    if not isinstance(table, dict):
        raise ParameterError(f"{'scenario' if section is None else f'[{section}]'} = {table!r}: must be a table")
    for key in table:
        if key not in allowed:
            what, kind = (f"section [{key}]", "sections") if section is None else (f"key {section}.{key!s}", "keys")
            raise UnknownKeyError(f"unknown {what}: allowed {kind} are {', '.join(allowed)}")


def _trajectory(table):
    _check_keys("trajectory", table, ["preset", "start", "segments"])
    if "preset" in table:
        if set(table) - {"preset"}:
            raise ParameterError("trajectory.preset: give either a preset or start and segments, not both")
        return trajectory_preset(table["preset"])
    start = table.get("start", [0.0])
    segments = table.get("segments")
    if segments is None:
        return Trajectory(start) if "start" not in table else Trajectory(start, ())
    if not isinstance(segments, list):
        raise ParameterError(f"trajectory.segments = {segments!r}: must be an array of tables")
    if not segments:
        raise ParameterError("trajectory.segments = []: must have at least one segment (leave the key out to "
                             "hold trajectory.start)")
    segs = []
    for i, s in enumerate(segments):
        _check_keys(f"trajectory.segments[{i}]", s, ["to", "duration"])
        if "to" not in s or "duration" not in s:
            raise ParameterError(f"trajectory.segments[{i}]: needs both 'to' and 'duration'")
        segs.append(Segment.at(i, s["to"], s["duration"]))
    return Trajectory(start, tuple(segs))


def scenario_from_dict(data: Mapping[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from a TOML-shaped mapping; every section and key is optional.

    Parameters
    ----------
    data : dict
        Section name → table, as a TOML file reads (``{"controller": {"Gbar": 0.003}}``).

    Examples
    --------
    >>> scenario_from_dict({"controller": {"Gbar": 0.003}}).controller.Gbar
    0.003

    Raises
    ------
    UnknownKeyError
        For an unknown section or key.
    ParameterError
        For a value out of range.
    """
    _check_keys(None, data, list(SECTIONS))
    kwargs = {}
    for section, cls in SECTIONS.items():
        table = data.get(section, {})
        if section == "trajectory":
            kwargs[section] = _trajectory(table)
            continue
        if section == "blood":
            _check_keys(section, table, _fields(Blood) + ["flow"])
            table = dict(table)
            flow = table.pop("flow", {})
            _check_keys("blood.flow", flow, _fields(FlowProfile, exclude=("function",)))
            kwargs["flow"] = FlowProfile(**flow)
        else:
            _check_keys(section, table, _fields(cls))
        kwargs[section] = cls(**table)
    return Scenario(**kwargs)


def load_scenario(path: str | bytes | os.PathLike[str] | os.PathLike[bytes]) -> Scenario:
    """Read a scenario TOML file (SI units) into a :class:`Scenario`.

    The file must be UTF-8 text (a leading UTF-8 byte-order mark is skipped) of at most
    :data:`~mrcontrol.limits.MAX_SCENARIO_BYTES` bytes; a pipe or a device such as ``/dev/stdin`` is
    read the same way, up to that limit.

    Parameters
    ----------
    path : str, bytes or path-like
        The TOML file's name; its sections and keys are those of :func:`scenario_from_dict`.

    Raises
    ------
    ParameterError
        If ``path`` is not a file name (a file descriptor, None, a bool, ...).
    ScenarioFileError
        If the file cannot be read, is too large, is not UTF-8 text or is not valid TOML.
    UnknownKeyError, ParameterError
        As :func:`scenario_from_dict`.
    """
    path, name = _scenario_path(path)
    text = _scenario_text(_read_scenario_bytes(path, name), name)
    _check_key_parts(text, name)
    try:
        data = tomllib.loads(text, parse_float=_toml_float)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioFileError(f"scenario file {name} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioFileError(f"scenario file {name}: values nested too deeply to read") from None
    except _FloatOverflow as exc:
        raise ScenarioFileError(f"scenario file {name}: the number {exc} is beyond the largest float "
                                f"(1.798e+308); write inf if infinity is meant") from None
    except ValueError as exc:            # an integer of more digits than Python converts
        raise ScenarioFileError(f"scenario file {name} is not valid TOML: {str(exc).split(';')[0]}") from None
    return scenario_from_dict(data)


#: A TOML text's strings and comments, each matched whole (an unclosed one to its line's or the text's end)
#: so that a scan of the rest never reads them as keys; and everything between them.
_TOML_LEXEMES = (r'"""(?:[^"\\]++|\\.|"(?!""))*+(?:"""|\\?\Z)'  r"|'''(?:[^']++|'(?!''))*+(?:'''|\Z)"
                 r'|"(?:[^"\\\n]++|\\.)*+"?'  r"|'[^'\n]*+'?"  r"|#[^\n]*+"  r"""|[^"'#]++""")


def _check_key_parts(text, name):
    """Refuse a dotted key or table name of more than MAX_KEY_PARTS parts before tomllib reads it (its
    time grows with the square of the parts: a 1 MB key would take hours). Strings count as one part."""
    import re

    from .limits import MAX_KEY_PARTS

    skeleton = "".join("s" if m[0][0] in "\"'" else "" if m[0][0] == "#" else m[0]
                       for m in re.finditer(_TOML_LEXEMES, text, re.S))
    n = MAX_KEY_PARTS
    long_key = re.search(rf"(?<![\w-])[\w-]++(?:[ \t]*+\.[ \t]*+[\w-]++){{{n}}}", skeleton)
    if long_key:
        raise ScenarioFileError(f"scenario file {name}: a dotted key or table name of more than {n} parts "
                                f"({long_key[0][:40]}...), the most read (mrcontrol.limits.MAX_KEY_PARTS)")


class _FloatOverflow(Exception):
    """A TOML float literal (the exception's text) that rounds to infinity."""


def _toml_float(text):
    # tomllib's parse_float: a finite literal such as 1e400 is refused, never turned into inf in silence.
    value = float(text)
    if value in (float("inf"), float("-inf")) and "inf" not in text:
        raise _FloatOverflow(text)
    return value


def _scenario_path(path):
    """``path`` as str or bytes and its name for messages; anything but a file name is refused."""
    import os
    import reprlib

    allowed = "must be a file name: a str, bytes or os.PathLike"
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise ParameterError(f"path = {reprlib.repr(path)}: {allowed} (got type {type(path).__name__})")
    try:
        path = os.fspath(path)
    except TypeError as exc:              # a __fspath__ that returns neither str nor bytes
        raise ParameterError(f"path = {reprlib.repr(path)}: {allowed} ({exc})") from None
    shown = os.fsdecode(path)
    name = repr("".join("\ufffd" if "\ud800" <= c <= "\udfff" else c for c in shown))
    if "\0" in shown:
        raise ScenarioFileError(f"scenario file name {name} contains a NUL byte; no file has such a name")
    return path, name


def _read_scenario_bytes(path, name):
    """The file's bytes, at most MAX_SCENARIO_BYTES of them (one more is read to tell a larger file)."""
    from .limits import MAX_SCENARIO_BYTES

    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENARIO_BYTES + 1)
    except OSError as exc:
        raise ScenarioFileError(f"cannot read scenario file {name}: {exc.strerror or exc}") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ScenarioFileError(f"scenario file {name} is larger than {MAX_SCENARIO_BYTES} bytes, the most "
                                "read (mrcontrol.limits.MAX_SCENARIO_BYTES); a complete scenario is about 6 kB")
    return raw


def _scenario_text(raw, name):
    """The bytes of a scenario file as text: UTF-8, a leading byte-order mark skipped; else one clear error."""
    wide = _wide_encoding(raw)
    if wide:
        raise ScenarioFileError(f"scenario file {name} looks like {wide} text; save it as UTF-8")
    nul = raw.find(b"\0")
    if nul >= 0:
        raise ScenarioFileError(f"scenario file {name} is not text: a NUL byte at offset {nul}")
    skip = 3 if raw.startswith(b"\xef\xbb\xbf") else 0
    try:
        return raw[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        at = skip + exc.start
        line = raw.count(b"\n", 0, at) + 1
        raise ScenarioFileError(f"scenario file {name} is not UTF-8 text: byte 0x{raw[at]:02x} at offset {at} "
                                f"(line {line}); save it as UTF-8") from None


def _wide_encoding(raw):
    """"UTF-16" or "UTF-32" if the bytes start with that encoding's byte-order mark or look like it
    (ASCII text with a NUL beside each character), else None."""
    if raw.startswith((b"\xff\xfe\0\0", b"\0\0\xfe\xff")):
        return "UTF-32"
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        return "UTF-16"
    head = raw[:64]
    even, odd = head[0::2].count(0), head[1::2].count(0)
    if len(head) >= 2 and min(even, odd) == 0 and 2 * max(even, odd) > len(head) // 2:
        return "UTF-16"
    return None
