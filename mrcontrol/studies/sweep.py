"""Parameter sweeps: the product of a grid of scenario values and noise seeds, run in batches.

``sweep(scenario, grid={"controller.Gbar": [...], "controller.Ktsm": [...]}, seeds=10)`` makes one member
per combination of grid values and seed, runs them with the batched runner in batches of
``batch_size`` members on any :class:`concurrent.futures.Executor` (a local process pool by default for
large sweeps; ``dask.distributed``'s ``Client.get_executor()`` works unchanged), and returns a tidy
table: one row per member with the swept values under their dotted keys, ``seed``, and every
``metrics.json`` key. A member with seed s has exactly the metrics of :func:`mrcontrol.simulate` on the
same scenario with ``simulation.seed = s``.

Its pictures follow the grid: :func:`lineplot` for one key (the median over seeds against the key, with
the seeds' band and the metric's limit), :func:`heatmap` for two, :func:`heatmap_grid` for three or more
(a heat map over the first two keys per value of the others); :func:`write_sweep` draws the one that
fits and returns its name with a line saying why.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor, as_completed
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from .. import _io, _pool
from .. import _validate as _v
from ..errors import ParameterError, UnknownKeyError
from ..metrics import METRIC_KEYS, metric_name
from ..scenario import Scenario
from ._seeds import BYTES_PER_SAMPLE, seed_list
from .sweep_figures import PANELS, heatmap, heatmap_grid, lineplot
from .sweep_table import SweepTable, check_scenario, current_value, hashable, swept_keys

__all__ = ["SweepTable", "parse_grid_spec", "sweep", "sweep_members", "run_members", "heatmap", "heatmap_grid",
           "lineplot", "write_sweep"]

#: Members per batch; large enough to amortise Python's per-step overhead.
BATCH_SIZE = 250
#: Sweeps with more members than this run on a local process pool unless an executor is given.
POOL_THRESHOLD = 400
# The most members of one sweep and bytes of the batches at once: their home is mrcontrol.limits.
from ..limits import MAX_BATCH_BYTES, MAX_MEMBERS  # noqa: E402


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


def parse_grid_spec(spec: str, scenario: Scenario | None = None) -> tuple[str, list[Any]]:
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
        raise ParameterError(f"--grid {spec!r}: the KEY before '=' is empty; "
                             "must be KEY=START:STOP:NUM or KEY=V1,V2,...")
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
    if isinstance(current_value(key, scenario), dict):
        raise ParameterError(f"{where} {key}: a section, not a key; name a value in it, e.g. controller.Gbar")
    try:
        scenario.updated({key: _probe(key, scenario)})
    except UnknownKeyError:
        raise UnknownKeyError(f"{where} {key}: unknown scenario key") from None
    except ParameterError:
        pass            # the key exists; the probe value may just be out of range




def _probe(key, scenario):
    node = current_value(key, scenario)
    return node if isinstance(node, (int, float)) and not isinstance(node, bool) else 1.0


def _is_integer_key(key, scenario):
    node = current_value(key, scenario)
    return isinstance(node, int) and not isinstance(node, bool)


def _length(values):
    if isinstance(values, range):   # exact, also past sys.maxsize where len() overflows
        return max(0, -((values.start - values.stop) // values.step))
    return len(values)




def _duplicate(values):
    """The first value that appears twice in ``values``, as a 1-tuple, or None."""
    seen = set()
    for v in values:
        f = hashable(v)
        if f in seen:
            return (v,)
        seen.add(f)
    return None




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


def sweep_members(scenario: Scenario, grid: Mapping[str, Any],
                  seeds: Any = None) -> list[tuple[dict[str, Any], int, Scenario]]:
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
    check_scenario(scenario)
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


def run_members(scenarios: Sequence[Scenario]) -> dict[str, list[Any]]:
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
    from ..batch import structure_key
    groups = {}
    for i, (_, _, sc) in enumerate(members):
        groups.setdefault(repr(structure_key(sc)), []).append(i)
    return [idx[j:j + batch_size] for idx in groups.values() for j in range(0, len(idx), batch_size)]


def _check_memory(members, chunks, batch_size, at_once):
    """Refuse batches whose arrays (``BYTES_PER_SAMPLE`` per axis, member and sample) pass MAX_BATCH_BYTES."""
    def size(chunk):
        sim = members[chunk[0]][2]
        return len(sim.axes) * len(chunk) * (sim.simulation.n_steps + 1)
    chunk = max(chunks, key=size)
    need = BYTES_PER_SAMPLE * size(chunk) * at_once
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


def sweep(scenario: Scenario | None = None, grid: Mapping[str, Any] | None = None,
          seeds: int | Sequence[int] | None = None, executor: Executor | None = None, batch_size: int = BATCH_SIZE,
          progress: bool = False) -> SweepTable:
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


_PICTURES = {1: "lineplot.png", 2: "heatmap.png", 3: "heatmaps.png"}


def write_sweep(table: SweepTable, out: str | os.PathLike[str], metric: str = "peak_abs_error_mm",
                mark: Sequence[Any] | None = None, scenario: Scenario | None = None) -> dict[str, Any]:
    """Write ``sweep.csv``, ``sweep.json`` and the sweep's picture into ``out``; say which picture.

    The picture follows the grid: one key, ``lineplot.png`` (:func:`lineplot`, the metric against the
    key); two, ``heatmap.png`` (:func:`heatmap`); three or more, ``heatmaps.png`` (:func:`heatmap_grid`,
    a heat map over the first two keys per value of the others, at most :data:`PANELS`). A sweep
    over seeds alone draws none.

    Parameters
    ----------
    table : SweepTable
        The sweep to write.
    out : path-like
        The directory to write into (made if missing).
    metric : str
        The metric drawn.
    mark : tuple, optional
        The point the picture marks: one value per swept key, in the table's order. Default: the
        ``scenario``'s own values of the swept keys (none without a scenario).
    scenario : Scenario, optional
        The sweep's base scenario: its point is marked, its limits drawn (default: no mark, the
        thesis's limits).

    Returns
    -------
    dict
        ``files``: the names written in ``out``; ``figure``: the picture's name in ``out``, or None;
        ``message``: one line saying which picture was drawn and why (the CLI prints it with the path).
    """
    from ..plotting import save_figure
    os.makedirs(out, exist_ok=True)
    keys = swept_keys(table)
    if mark is None and scenario is not None:
        check_scenario(scenario)
        mark = tuple(scenario.value(k) for k in keys)
    if mark is not None and (isinstance(mark, (str, bytes)) or not hasattr(mark, "__len__") or len(mark) != len(keys)):
        raise ParameterError(f"write_sweep mark = {mark!r}: must hold one value per swept key ({', '.join(keys)})")
    fig, message = _picture(table, keys, metric, mark, scenario)
    _io.write_text(os.path.join(out, "sweep.csv"), table.to_csv())
    _io.write_json(os.path.join(out, "sweep.json"), {"columns": table.columns, "rows": table.to_records()})
    files, name = ["sweep.csv", "sweep.json"], None
    if fig is not None:
        name = _PICTURES[min(len(keys), 3)]
        save_figure(fig, os.path.join(out, name))
        files.append(name)
    return {"files": files, "figure": name, "message": message}


def _picture(table, keys, metric, mark, scenario):
    """The figure of a sweep over ``keys`` and the line that says what it is (no keys: no figure)."""
    what = metric_name(metric)
    if not keys:
        return None, "no grid key, so no picture (the seeds' metrics are in sweep.csv)"
    if len(keys) == 1:
        fig = lineplot(table, keys[0], metric, None if mark is None else mark[0], scenario)
        return fig, f"one grid key: line plot of the median {what} against {keys[0]}"
    if len(keys) == 2:
        return heatmap(table, keys[0], keys[1], metric, mark), (f"two grid keys: heat map of the median {what} "
                                                                f"over {keys[0]} × {keys[1]}")
    panels = len({tuple(hashable(r[k]) for k in keys[2:]) for r in table})
    shown = f"the first {PANELS} of {panels}; sweep.csv has every point" if panels > PANELS else f"{panels}"
    fig = heatmap_grid(table, keys[0], keys[1], metric, None if mark is None else dict(zip(keys, mark)))
    return fig, (f"{len(keys)} grid keys: heat maps of the median {what} over {keys[0]} × {keys[1]}, one "
                 f"panel per value of {', '.join(keys[2:])} ({shown} panels)")
