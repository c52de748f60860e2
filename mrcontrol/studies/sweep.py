"""Parameter sweeps: the product of a grid of scenario values and noise seeds, run in batches.

``sweep(scenario, grid={"controller.Gbar": [...], "controller.Ktsm": [...]}, seeds=10)`` makes one member
per combination of grid values and seed, runs them with the batched runner in batches of
``batch_size`` members on any :class:`concurrent.futures.Executor` (a local process pool by default for
large sweeps; ``dask.distributed``'s ``Client.get_executor()`` works unchanged), and returns a tidy
table: one row per member with the swept values under their dotted keys, ``seed``, and every
``metrics.json`` key. A member with seed s has exactly the metrics of :func:`mrcontrol.simulate` on the
same scenario with ``simulation.seed = s``.
"""

import contextlib
import csv
import io
import itertools
import json
import math
import os
from collections.abc import Mapping
from concurrent.futures import Executor, as_completed

import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .. import _pool
from .. import _validate as _v
from .._format import num
from ..errors import ParameterError, UnknownKeyError
from ..metrics import METRIC_KEYS
from ..scenario import Scenario
from ._seeds import seed_list
from ._stats import percentiles

__all__ = ["SweepTable", "parse_grid_spec", "sweep", "sweep_members", "run_members", "heatmap", "write_sweep"]

#: Members per batch; large enough to amortise Python's per-step overhead.
BATCH_SIZE = 250
#: Sweeps with more members than this run on a local process pool unless an executor is given.
POOL_THRESHOLD = 400
# The most members of one sweep and bytes of the batches at once: their home is mrcontrol.limits.
from ..limits import MAX_BATCH_BYTES, MAX_MEMBERS  # noqa: E402
#: Peak bytes of one batch per axis, member and sample: the recorded signals p, p_d, u_sat, the noise
#: table and the metrics' temporaries (``tracemalloc`` measures about 10.5 float64 in ``simulate_batch``).
_BYTES_PER_SAMPLE = 11 * 8


class SweepTable:
    """A tidy table: ``rows`` is a list of dicts, all with the keys ``columns``."""

    def __init__(self, rows, columns):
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

    def __len__(self):
        return len(self.rows)

    def __getitem__(self, i):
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

    def __iter__(self):
        return iter(self.rows)

    def column(self, name):
        """One column as a numpy array."""
        if name not in self.columns:
            raise UnknownKeyError(f"column {name!r}: not in the table; columns are {', '.join(self.columns)}")
        return np.array([r[name] for r in self.rows])

    def to_csv(self):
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

    def to_records(self):
        """The rows as plain dicts (JSON-ready)."""
        return [dict(r) for r in self.rows]

    def to_pandas(self):
        """A ``pandas.DataFrame`` of the table, one row per member (``pip install 'mrcontrol[tables]'``).

        Raises
        ------
        ImportError
            Without pandas, naming the extra that installs it.
        """
        return _io.pandas_module().DataFrame(self.rows, columns=self.columns)

    def __repr__(self):
        keys = [c for c in self.columns if c != "seed" and c not in METRIC_KEYS]
        return (f"<SweepTable {len(self.rows)} rows; grid {', '.join(keys) or '(none)'}; "
                f"{sum(c in METRIC_KEYS for c in self.columns)} metrics>")

    def _repr_html_(self):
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


def _number(key, text):
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"--grid {key}: {text!r} is not a number") from None


def _value(key, text, integer):
    """One value of a ``--grid`` list: a float, or an int for an integer key (``3`` or ``3.0``)."""
    v = _number(key, text)
    if not integer:
        return v
    if not math.isfinite(v) or v != round(v):
        raise ParameterError(f"--grid {key}: {text!r} is not an integer; {key} takes integers")
    return int(v)


def _count(key, text):
    """NUM of ``START:STOP:NUM``: a whole number from 1 to ``MAX_MEMBERS``."""
    try:
        num = float(text)
    except ValueError:
        num = math.nan
    if not math.isfinite(num) or num != round(num) or num < 1:
        raise ParameterError(f"--grid {key}: NUM = {text!r} must be a whole number >= 1 (empty range)")
    if num > MAX_MEMBERS:
        raise ParameterError(f"--grid {key}: NUM = {text!r}: at most {MAX_MEMBERS} values")
    return int(num)


def _range(key, text, integer):
    """``START:STOP:NUM``: NUM values, linearly spaced, ends included (integers for an integer key)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ParameterError(f"--grid {key}: {text!r} must be START:STOP:NUM")
    start, stop, num = _number(key, parts[0]), _number(key, parts[1]), _count(key, parts[2])
    if num == 1 and start != stop:
        raise ParameterError(f"--grid {key}: NUM = 1 gives START only; STOP = {stop!r} would be ignored "
                             f"(give NUM >= 2, or {key}=V)")
    values = np.linspace(start, stop, num).tolist()
    if not integer:
        return values
    for v in values:
        if not math.isfinite(v) or abs(v - round(v)) > 1e-9 * max(1.0, abs(v)):
            raise ParameterError(f"--grid {key}={text} gives {v!r}, not an integer; {key} takes integers, "
                                 "so START and STOP must be whole and (STOP - START)/(NUM - 1) too")
    return [int(round(v)) for v in values]


def parse_grid_spec(spec, scenario=None):
    """Parse ``key=start:stop:num`` (``num`` values, linearly spaced, ends included) or ``key=v1,v2,…``.

    The key must be a scenario key (checked against ``scenario``, default the thesis's). Values are
    floats, or ints for an integer key (``simulation.seed``, ``simulation.substeps``). Returns
    ``(key, values)``.

    Parameters
    ----------
    spec : str
        ``KEY=START:STOP:NUM`` or ``KEY=V1,V2,...``.
    scenario : Scenario, optional
        The scenario the key is checked against (default the thesis's).

    Returns
    -------
    tuple
        ``(key, values)``.

    Examples
    --------
    >>> parse_grid_spec("controller.Gbar=0.0005:0.0015:3")
    ('controller.Gbar', [0.0005, 0.001, 0.0015])
    >>> parse_grid_spec("simulation.seed=1,2")            # an integer key takes integers
    ('simulation.seed', [1, 2])
    """
    if not isinstance(spec, str) or "=" not in spec:
        raise ParameterError(f"--grid {spec!r}: must be KEY=START:STOP:NUM or KEY=V1,V2,...")
    key, _, text = spec.partition("=")
    key, text = key.strip(), text.strip()
    if not key:
        raise ParameterError(f"--grid {spec!r}: the KEY before '=' is empty; must be KEY=START:STOP:NUM or KEY=V1,V2,...")
    scenario = Scenario() if scenario is None else scenario
    _check_key(key, scenario, "--grid")
    if not text:
        raise ParameterError(f"--grid {key}: empty range")
    integer = _is_integer_key(key, scenario)
    if ":" in text:
        return key, _range(key, text, integer)
    items = [v.strip() for v in text.split(",")]
    if "" in items:
        raise ParameterError(f"--grid {key}: an empty value in {text!r}; must be V1,V2,...")
    return key, [_value(key, v, integer) for v in items]


def _check_key(key, scenario, where):
    if isinstance(_current(key, scenario), dict):
        raise ParameterError(f"{where} {key}: a section, not a key; name a value in it, e.g. controller.Gbar")
    try:
        scenario.updated({key: _probe(key, scenario)})
    except UnknownKeyError:
        raise UnknownKeyError(f"{where} {key}: unknown scenario key") from None
    except ParameterError:
        pass            # the key exists; the probe value may just be out of range


def _current(key, scenario):
    """The key's value in the scenario (:meth:`~mrcontrol.scenario.Scenario.value`), or None."""
    try:
        return scenario.value(key)
    except UnknownKeyError:
        return None


def _probe(key, scenario):
    node = _current(key, scenario)
    return node if isinstance(node, (int, float)) and not isinstance(node, bool) else 1.0


def _is_integer_key(key, scenario):
    node = _current(key, scenario)
    return isinstance(node, int) and not isinstance(node, bool)


def _length(values):
    if isinstance(values, range):   # exact, also past sys.maxsize where len() overflows
        return max(0, -((values.start - values.stop) // values.step))
    return len(values)


def _frozen(v):
    if isinstance(v, (list, tuple)):
        return tuple(_frozen(x) for x in v)
    try:
        hash(v)
    except TypeError:
        return repr(v)
    return v


def _duplicate(values):
    """The first value that appears twice in ``values``, as a 1-tuple, or None."""
    seen = set()
    for v in values:
        f = _frozen(v)
        if f in seen:
            return (v,)
        seen.add(f)
    return None


def _check_scenario(scenario):
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a mrcontrol.Scenario; load a TOML file with "
                             "mrcontrol.load_scenario first")


def _grid(scenario, grid):
    """The grid's keys and their value lists, checked (not yet applied to the scenario)."""
    if not isinstance(grid, Mapping):
        raise ParameterError(f"grid = {grid!r}: must be a dict of dotted scenario key -> list of values, "
                             "e.g. {'controller.Gbar': [0.0005, 0.001]}")
    keys, lists = [], []
    for key, values in grid.items():
        if not isinstance(key, str):
            raise ParameterError(f"grid key {key!r}: must be a dotted scenario key (a str), e.g. 'controller.Gbar'")
        _check_key(key, scenario, "grid")
        if isinstance(values, np.ndarray):
            values = values.tolist()
        if not isinstance(values, (list, tuple, range)) or not values:
            raise ParameterError(f"grid {key} = {values!r}: must be a non-empty list of values, e.g. "
                                 f"{{{key!r}: [v1, v2]}}")
        if _length(values) > MAX_MEMBERS:
            raise ParameterError(f"grid {key}: {_length(values)} values; at most {MAX_MEMBERS} per sweep")
        values = list(values)
        dup = _duplicate(values)
        if dup is not None:
            raise ParameterError(f"grid {key}: the value {dup[0]!r} appears more than once; give each value once")
        keys.append(key)
        lists.append(values)
    return keys, lists


def _seeds(seeds, grid):
    """The seeds as a range or list of ints, or ``(None,)``: each member keeps its scenario's seed."""
    if seeds is None:
        return (None,)
    if "simulation.seed" in grid:
        raise ParameterError(f"seeds = {seeds!r} and grid simulation.seed both set the seed; give only one "
                             "(without seeds, each member runs its grid seed)")
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds > MAX_MEMBERS:
        return range(seeds)                   # too many members: _check_count says so, with the count
    return seed_list(seeds, most=None)        # a sweep's seeds are bounded by MAX_MEMBERS (_check_count)


def _check_count(lists, seeds):
    n = math.prod(len(v) for v in lists) * _length(seeds)
    if n > MAX_MEMBERS:
        sizes = " × ".join(str(len(v)) for v in lists)
        grid = f"{sizes} grid values × " if lists else ""
        n_seeds = f"{_length(seeds)} seed(s)" if seeds != (None,) else "1 seed"
        raise ParameterError(f"sweep: {grid}{n_seeds} = {n} members; at most {MAX_MEMBERS} per sweep "
                             "(split it, or give fewer values or seeds)")


def sweep_members(scenario, grid, seeds=None):
    """The member scenarios and their swept values: ``[(values dict, seed, Scenario), …]``.

    ``seeds`` is a count N (seeds 0 … N-1), a list of distinct seeds, or None: each member keeps the seed
    of its scenario (the base scenario's, or its value of a grid over ``simulation.seed``). Every argument
    is checked, and the member count bounded by ``MAX_MEMBERS``, before any member is made.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    grid : dict
        Dotted scenario key → list of distinct values.
    seeds : int or sequence of int, optional
        A count N (seeds 0 … N-1), a list of distinct seeds, or None.

    Returns
    -------
    list of tuple
    """
    _check_scenario(scenario)
    keys, lists = _grid(scenario, grid)
    seeds = _seeds(seeds, grid)
    _check_count(lists, seeds)
    members = []
    for combo in itertools.product(*lists):
        values = dict(zip(keys, combo))
        base = scenario.updated(values) if values else scenario
        for s in seeds:
            sc = base if s is None else base.updated({"simulation.seed": s})
            members.append((values, sc.simulation.seed, sc))
    _check_read(keys, members)
    return members


#: The filter settings each placement reads; with no member's placement among them, a grid over the
#: setting would run the same loop for every value.
_FILTER_READERS = {
    "filter.time_constant": ("feedback", "command", "velocity", "acceleration"),
    "filter.measurement_variance": ("kalman", "observer"), "filter.process_noise": ("kalman", "observer"),
    "filter.initial_covariance": ("kalman", "observer"), "filter.input_gain": ("observer",),
    "filter.prior": ("observer",),
}


def _check_read(keys, members):
    """Refuse a grid key that no member's loop reads (a filter setting without that filter)."""
    placements = {sc.filter.placement for _, _, sc in members}
    for key in keys:
        readers = _FILTER_READERS.get(key)
        if readers is not None and not placements & set(readers):
            raise ParameterError(f"grid {key}: no member's loop reads it (filter.placement = "
                                 f"{', '.join(sorted(placements))}); it is read with filter.placement = "
                                 f"{' or '.join(readers)}: set one, or sweep it too")


def run_members(scenarios):
    """Simulate a list of structurally equal scenarios in one batch; returns the metrics as lists.

    Parameters
    ----------
    scenarios : sequence of Scenario
        Structurally equal scenarios, run as one batch.

    Returns
    -------
    dict
        Metric → list, one value per scenario.
    """
    from ..batch import simulate_batch
    res = simulate_batch(scenarios)
    return {k: np.asarray(v).tolist() for k, v in res.metrics.items()}


def _check_options(executor, batch_size, progress):
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ParameterError(f"batch_size = {batch_size!r}: must be an integer >= 1")
    if executor is not None and not isinstance(executor, Executor):
        raise ParameterError(f"executor = {executor!r}: must be a concurrent.futures.Executor instance, e.g. "
                             "ProcessPoolExecutor(2) or a dask Client's client.get_executor()")
    _v.boolean("progress", progress)


def _chunks(members, batch_size):
    """Batches of member indices; members of equal structure together (a structural key splits them)."""
    from ..batch import _structure
    groups = {}
    for i, (_, _, sc) in enumerate(members):
        groups.setdefault(repr(_structure(sc)), []).append(i)
    return [idx[j:j + batch_size] for idx in groups.values() for j in range(0, len(idx), batch_size)]


def _check_memory(members, chunks, batch_size, at_once):
    """Refuse batches whose arrays (``_BYTES_PER_SAMPLE`` per axis, member and sample) pass MAX_BATCH_BYTES."""
    def size(chunk):
        sim = members[chunk[0]][2]
        return len(sim.axes) * len(chunk) * (sim.simulation.n_steps + 1)
    chunk = max(chunks, key=size)
    need = _BYTES_PER_SAMPLE * size(chunk) * at_once
    if need > MAX_BATCH_BYTES:
        sc = members[chunk[0]][2]
        running = f"{at_once} batches at once, each" if at_once > 1 else "a batch"
        raise ParameterError(
            f"sweep: {running} of {len(chunk)} members × {sc.simulation.n_steps + 1} samples × {len(sc.axes)} "
            f"axis(es) needs about {need / 2**30:.3g} GiB (limit {MAX_BATCH_BYTES / 2**30:g} GiB); lower "
            f"batch_size ({batch_size}) or simulation.duration ({sc.simulation.duration:g} s)")


def _run(members, chunks, executor, bar):
    results = [None] * len(members)
    if executor is None:
        for chunk in chunks:
            _store(results, chunk, run_members([members[i][2] for i in chunk]))
            bar.update(len(chunk))
        return results
    futures = {}
    for chunk in chunks:
        try:
            futures[executor.submit(run_members, [members[i][2] for i in chunk])] = chunk
        except RuntimeError as exc:          # shut down, or a broken pool
            for f in futures:
                f.cancel()
            raise ParameterError(f"executor = {executor!r}: cannot take work ({exc})") from None
    for fut in as_completed(futures):
        chunk = futures[fut]
        _store(results, chunk, fut.result())
        bar.update(len(chunk))
    return results


def sweep(scenario=None, grid=None, seeds=None, executor=None, batch_size=BATCH_SIZE, progress=False):
    """Run the product of ``grid`` and ``seeds`` and return a :class:`SweepTable`.

    Parameters
    ----------
    scenario : Scenario, optional
        The base scenario (default the thesis's).
    grid : dict, optional
        Dotted scenario key → non-empty list of distinct values, e.g. ``{"controller.Gbar": [0.0005,
        0.001]}``. Default: no key swept.
    seeds : int or sequence of int, optional
        Noise seeds per grid point: a count N means 0 … N-1, a list its distinct seeds >= 0. Default: the
        scenario's own ``simulation.seed`` (or, with a grid over ``simulation.seed``, each grid seed).
    executor : concurrent.futures.Executor, optional
        Where the batches run. Default: in this process for small sweeps, a local process pool (one
        worker per core) for more than ``POOL_THRESHOLD`` members.
    batch_size : int
        Members per batch.
    progress : bool
        Show a progress bar with the remaining time.

    At most ``MAX_MEMBERS`` members, and batches of at most ``MAX_BATCH_BYTES`` (estimated) at once; a
    bigger sweep is refused before anything runs.
    """
    scenario = Scenario() if scenario is None else scenario
    grid = {} if grid is None else grid
    _check_options(executor, batch_size, progress)
    members = sweep_members(scenario, grid, seeds)
    chunks = _chunks(members, batch_size)
    pool = executor is None and len(members) > POOL_THRESHOLD
    workers = _pool.default_workers(len(chunks)) if pool else 1
    _check_memory(members, chunks, batch_size, workers)
    bar = tqdm(total=len(members), desc="sweep", unit="run", disable=not progress, leave=False)
    try:      # a local pool's workers die with this process; an error or an interrupt kills them
        with _pool.WorkerPool(workers) if pool else contextlib.nullcontext(executor) as ex:
            results = _run(members, chunks, ex, bar)
    finally:
        bar.close()
    keys = list(grid)
    rows = [{**values, "seed": seed, **results[i]} for i, (values, seed, _) in enumerate(members)]
    return SweepTable(rows, keys + ["seed"] + list(METRIC_KEYS))


def _store(results, chunk, metrics):
    for j, i in enumerate(chunk):
        results[i] = {k: (bool(v[j]) if isinstance(v[j], bool) else float(v[j])) for k, v in metrics.items()}


#: Units of the metrics, for the colour bar (a fraction or a flag has none).
_METRIC_UNITS = {"error_min_mm": "mm", "error_max_mm": "mm", "transient_peak_mm": "mm", "hold_min_mm": "mm",
                 "hold_max_mm": "mm", "peak_abs_error_mm": "mm", "max_abs_u": "T/m", "rms_u": "T/m",
                 "u_total_variation": "T/m", "min_wall_clearance_mm": "mm"}
#: Units of the scenario keys most often swept, for the axis labels (SI, as the scenario file).
_KEY_UNITS = {"controller.Gbar": "(T/m)/(m/s²)", "controller.Kd": "1/s", "controller.Kp": "1/s²",
              "bead.radius": "m", "bead.density": "kg/m³", "bead.magnetization": "A/m", "blood.viscosity": "Pa s",
              "blood.density": "kg/m³", "blood.flow.mean": "m/s", "blood.flow.amplitude": "m/s",
              "blood.flow.frequency": "Hz", "actuator.u_max": "T/m", "sensor.amplitude": "m",
              "filter.time_constant": "s", "simulation.duration": "s", "simulation.sample_time": "s",
              "disturbance.force": "N", "disturbance.start": "s", "vessel.radius": "m"}


def heatmap(table, x, y, metric="peak_abs_error_mm", mark=None, title=None, ax=None,
            mark_label="scenario's own point"):
    """A heat map of the median of ``metric`` over seeds on the grid ``x`` × ``y``.

    Cells where any seed diverged are hatched and marked ``D``; cells with wall contact in any seed are
    outlined and marked ``W``. A key whose values are numbers is a numeric axis; any other (a string
    such as ``sensor.noise``, a per-axis list) is categorical, one labelled column or row per value in
    the grid's order. ``mark`` = (x value, y value) draws a star labelled ``mark_label``; a point off
    the grid is named in the legend instead. A cell whose median is infinite is grey and labelled inf.

    Parameters
    ----------
    table : SweepTable
        A sweep over (at least) the keys ``x`` and ``y``.
    x, y : str
        Two different swept keys, on the axes.
    metric : str
        The metric coloured (its median over seeds), one of :data:`~mrcontrol.metrics.METRIC_KEYS`.
    mark : tuple, optional
        ``(x value, y value)`` marked with a star.
    title : str, optional
        The title (default names the metric and the marks).
    ax : matplotlib Axes, optional
        The Axes to draw into (default: a new figure).
    mark_label : str
        The legend's name of the mark.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        For a table that is not a SweepTable, a key not swept in it, ``x == y``, an unknown metric, or a
        ``mark`` that is not a pair.
    """
    import matplotlib.pyplot as plt

    from ..plotting import _axes, _literal
    _check_heatmap(table, x, y, metric, mark)
    xs, ys, Z, div, wall = _cells(table, x, y, metric)
    (xe, xpos, xticks), (ye, ypos, yticks) = _axis(xs), _axis(ys)
    fig, (ax,) = _axes(ax, 1, (8, 6))
    shown = np.where(div, np.nan, Z)
    cmap = plt.get_cmap("viridis").with_extremes(over="C3", under="C0", bad="0.85")
    im = ax.pcolormesh(xe, ye, shown, shading="flat", cmap=cmap, norm=_norm(shown))
    unit = _METRIC_UNITS.get(metric)
    fig.colorbar(im, ax=ax, label=f"median {metric}" + (f" ({unit})" if unit else "") + " over seeds")
    for i, vy in enumerate(ypos):
        for j, vx in enumerate(xpos):
            if div[i, j]:
                ax.text(vx, vy, "D", ha="center", va="center", fontsize=7, color="C3")
            elif np.isinf(Z[i, j]):
                ax.text(vx, vy, num(Z[i, j]), ha="center", va="center", fontsize=7, color="k")
            elif wall[i, j]:
                ax.text(vx, vy, "W", ha="center", va="center", fontsize=7, color=_text_colour(im, Z[i, j]))
    for axis, pos, ticks in ((ax.xaxis, xpos, xticks), (ax.yaxis, ypos, yticks)):
        if ticks is not None:
            axis.set_ticks(range(len(ticks)), [_literal(t) for t in ticks])
        elif len(pos) <= 12:                  # a few values: a tick at each
            axis.set_ticks(pos, [num(v) for v in pos])
    if xticks is not None and max(len(t) for t in xticks) * len(xticks) > 60:
        ax.tick_params(axis="x", labelrotation=30)
    if mark is not None:
        _mark(ax, mark, (xs, ys), (xticks, yticks), (x, y), _literal(mark_label))
    ax.set(xlabel=_label(x), ylabel=_label(y),
           title=_literal(title) if title else f"{metric}: D a seed diverged, W a seed touched the wall")
    return fig


def _check_heatmap(table, x, y, metric, mark):
    if not isinstance(table, SweepTable):
        raise ParameterError(f"table = {table!r}: must be a SweepTable (what mrcontrol.sweep returns)")
    keys = [c for c in table.columns if c != "seed" and c not in METRIC_KEYS]
    for name, key in (("x", x), ("y", y)):
        if key not in keys:
            raise ParameterError(f"heatmap {name} = {key!r}: not a swept key of the table; its keys are "
                                 f"{', '.join(keys) or '(none)'}")
    if x == y:
        raise ParameterError(f"heatmap x = y = {x!r}: give two different swept keys")
    if metric not in METRIC_KEYS or metric not in table.columns:
        raise ParameterError(f"heatmap metric = {metric!r}: must be one of {', '.join(METRIC_KEYS)}")
    if not len(table):
        raise ParameterError("heatmap: the table has no rows")
    if mark is not None and (isinstance(mark, (str, bytes)) or not hasattr(mark, "__len__") or len(mark) != 2):
        raise ParameterError(f"heatmap mark = {mark!r}: must be a pair (x value, y value)")


def _numeric(values):
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
               and math.isfinite(v) for v in values)


def _axis(values):
    """Cell edges, cell centres and tick labels (None: the values themselves) of one heat-map axis: at
    the values for evenly spaced numbers, else one equal cell per value (a string, a per-axis list, or
    numbers unevenly spaced, whose narrow cells would vanish beside a wide one)."""
    if _numeric(values):
        v = np.asarray(values, dtype=float)
        if v.size < 3 or np.allclose(np.diff(v), v[1] - v[0], rtol=1e-6, atol=0):
            return _edges(values), v.tolist(), None
    n = len(values)
    return np.arange(n + 1) - 0.5, list(range(n)), [v if isinstance(v, str) else num(v) for v in values]


def _text_colour(im, value):
    # black on the bright end of the colour map, white on the dark end
    r, g, b, _ = im.cmap(im.norm(value)) if np.isfinite(value) else (0.85, 0.85, 0.85, 1)
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


def _norm(shown):
    # The colour scale of the finite cells (an infinite one is drawn grey and labelled inf), on a
    # log scale when they are all positive and span more than 20x: it keeps the good cells apart.
    from matplotlib.colors import LogNorm, Normalize
    finite = shown[np.isfinite(shown)]
    if not finite.size:
        return None
    lo, hi = float(finite.min()), float(finite.max())
    return LogNorm(lo, hi) if lo > 0 and hi / lo > 20 else Normalize(lo, hi)


def _label(key):
    unit = _KEY_UNITS.get(key)
    if not unit:
        return key
    return f"{key} [{unit}]" if "(" in unit else f"{key} ({unit})"


def _mark(ax, mark, values, ticks, keys, label):
    """The star at ``mark``: at its value on a numeric axis, at its category on a categorical one."""
    at = []
    for v, vals, tick in zip(mark, values, ticks):
        if tick is None:                    # numeric: on the grid when within its cells' edges
            edges = _edges(vals)
            at.append(float(v) if _numeric([v]) and edges[0] <= v <= edges[-1] else None)
        else:
            frozen = [_frozen(c) for c in vals]
            at.append(frozen.index(_frozen(v)) if _frozen(v) in frozen else None)
    if None in at:
        from ..plotting import _literal
        where = ", ".join(f"{k} = {_literal(v) if isinstance(v, str) else num(v)}"
                          for k, v in zip(keys, mark))
        ax.plot([], [], marker="*", ls="", ms=12, color="C1", mec="k", label=f"{label}, not on the grid:\n{where}")
    else:
        ax.plot([at[0]], [at[1]], marker="*", ls="", ms=16, color="C1", mec="k", label=label)
    ax.legend(loc="upper right", fontsize=8)


def _cells(table, x, y, metric):
    """The grid values of ``x`` and ``y`` (sorted numbers, or categories in the grid's order) and, per
    cell, the median of ``metric`` and whether any seed diverged or touched the wall."""
    def values(key):
        seen = {}
        for r in table:
            seen.setdefault(_frozen(r[key]), r[key])
        vals = list(seen.values())
        return sorted(vals) if _numeric(vals) else vals

    xs, ys = values(x), values(y)
    xi = {_frozen(v): j for j, v in enumerate(xs)}
    yi = {_frozen(v): i for i, v in enumerate(ys)}
    Z = np.full((len(ys), len(xs)), np.nan)
    div = np.zeros_like(Z, bool)
    wall = np.zeros_like(Z, bool)
    cells = {}
    for r in table:
        cells.setdefault((yi[_frozen(r[y])], xi[_frozen(r[x])]), []).append(r)
    for (i, j), rows in cells.items():
        vals = np.array([r[metric] for r in rows], dtype=float)
        known = vals[~np.isnan(vals)]       # percentiles' median is of finite values; an infinite stays
        Z[i, j] = percentiles(vals, (50,), empty=float(np.median(known)) if known.size else math.nan)[0]
        div[i, j] = any(r["diverged"] for r in rows)
        wall[i, j] = any(r["wall_contact"] for r in rows)
    return xs, ys, Z, div, wall


def _edges(v):
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        half = 0.5 if v[0] == 0 else 0.05 * abs(v[0])
        return np.array([v[0] - half, v[0] + half])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def write_sweep(table, out, metric="peak_abs_error_mm", mark=None):
    """Write ``sweep.csv``, ``sweep.json`` and, for a grid of two keys, ``heatmap.png`` into ``out``.

    Parameters
    ----------
    table : SweepTable
        The sweep to write.
    out : path-like
        The directory to write into (made if missing).
    metric : str
        The metric of the heat map.
    mark : tuple of float, optional
        A point the heat map marks (see :func:`heatmap`).
    """
    from ..plotting import save_figure
    os.makedirs(out, exist_ok=True)
    keys = [c for c in table.columns if c not in ("seed",) and c not in METRIC_KEYS]
    fig = heatmap(table, keys[0], keys[1], metric, mark) if len(keys) == 2 else None
    _io.write_text(os.path.join(out, "sweep.csv"), table.to_csv())
    _io.write_json(os.path.join(out, "sweep.json"), {"columns": table.columns, "rows": table.to_records()})
    if fig is not None:
        save_figure(fig, os.path.join(out, "heatmap.png"))
