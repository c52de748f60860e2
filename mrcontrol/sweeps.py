"""Parameter sweeps: the product of a grid of scenario values and noise seeds, run in batches.

``sweep(scenario, grid={"controller.Gbar": [...], "controller.Ktsm": [...]}, seeds=10)`` makes one member
per combination of grid values and seed, runs them with the batched runner in batches of
``batch_size`` members on any :class:`concurrent.futures.Executor` (a local process pool by default for
large sweeps; ``dask.distributed``'s ``Client.get_executor()`` works unchanged), and returns a tidy
table: one row per member with the swept values under their dotted keys, ``seed``, and every
``metrics.json`` key. A member with seed s has exactly the metrics of :func:`mrcontrol.simulate` on the
same scenario with ``simulation.seed = s``.
"""

import itertools
import math
import os
from concurrent.futures import Executor, ProcessPoolExecutor

import numpy as np
from tqdm.auto import tqdm

from . import _io
from .errors import ParameterError, UnknownKeyError
from .metrics import METRIC_KEYS
from .scenario import Scenario

__all__ = ["SweepTable", "parse_grid_spec", "sweep", "sweep_members", "run_members", "heatmap", "write_sweep"]

#: Members per batch; large enough to amortise Python's per-step overhead.
BATCH_SIZE = 250
#: Sweeps with more members than this run on a local process pool unless an executor is given.
POOL_THRESHOLD = 400


class SweepTable:
    """A tidy table: ``rows`` is a list of dicts, all with the keys ``columns``."""

    def __init__(self, rows, columns):
        self.rows = list(rows)
        self.columns = list(columns)

    def __len__(self):
        return len(self.rows)

    def __getitem__(self, i):
        return self.rows[i]

    def __iter__(self):
        return iter(self.rows)

    def column(self, name):
        """One column as a numpy array."""
        if name not in self.columns:
            raise UnknownKeyError(f"column {name!r}: not in the table; columns are {', '.join(self.columns)}")
        return np.array([r[name] for r in self.rows])

    def to_csv(self):
        """CSV text with a header row."""
        def cell(v):
            if isinstance(v, bool):
                return "true" if v else "false"
            if isinstance(v, float):
                return "" if math.isnan(v) else repr(v)
            return str(v)
        lines = [",".join(self.columns)]
        lines += [",".join(cell(r[c]) for c in self.columns) for r in self.rows]
        return "\n".join(lines) + "\n"

    def to_records(self):
        """The rows as plain dicts (JSON-ready)."""
        return [dict(r) for r in self.rows]

    def to_pandas(self):  # pragma: no cover - optional dependency
        """A ``pandas.DataFrame`` of the table (needs pandas)."""
        import pandas as pd
        return pd.DataFrame(self.rows, columns=self.columns)


def _number(key, text):
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"--grid {key}: {text!r} is not a number") from None


def parse_grid_spec(spec, scenario=None):
    """Parse ``key=start:stop:num`` (``num`` values, linearly spaced, ends included) or ``key=v1,v2,…``.

    The key must be a scenario key (checked against ``scenario``, default the thesis's). Returns
    ``(key, values)``.
    """
    if "=" not in spec:
        raise ParameterError(f"--grid {spec!r}: must be KEY=START:STOP:NUM or KEY=V1,V2,...")
    key, _, text = spec.partition("=")
    key = key.strip()
    _check_key(key, scenario or Scenario())
    text = text.strip()
    if not text:
        raise ParameterError(f"--grid {key}: empty range")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ParameterError(f"--grid {key}: {text!r} must be START:STOP:NUM")
        start, stop = _number(key, parts[0]), _number(key, parts[1])
        num = _number(key, parts[2])
        if num != int(num) or num < 1:
            raise ParameterError(f"--grid {key}: NUM = {parts[2]!r} must be a whole number >= 1 (empty range)")
        values = np.linspace(start, stop, int(num)).tolist()
    else:
        values = [_number(key, v) for v in text.split(",") if v.strip()]
    if not values:
        raise ParameterError(f"--grid {key}: empty range")
    return key, values


def _check_key(key, scenario):
    try:
        scenario.updated({key: _probe(key, scenario)})
    except UnknownKeyError:
        raise UnknownKeyError(f"--grid {key}: unknown scenario key") from None
    except ParameterError:
        pass            # the key exists; the probe value may just be out of range


def _probe(key, scenario):
    node = scenario.to_dict()
    for p in key.split("."):
        node = node.get(p) if isinstance(node, dict) else None
    return node if isinstance(node, (int, float)) and not isinstance(node, bool) else 1.0


def sweep_members(scenario, grid, seeds):
    """The member scenarios and their swept values: ``[(values dict, seed, Scenario), …]``.

    ``seeds`` is a count (seeds 0 … N-1) or a list of seeds.
    """
    if not isinstance(grid, dict):
        raise ParameterError(f"grid = {grid!r}: must map dotted scenario keys to lists of values")
    seeds = list(range(seeds)) if isinstance(seeds, int) and not isinstance(seeds, bool) else list(seeds)
    if not seeds:
        raise ParameterError("seeds: must be at least one seed")
    keys = list(grid)
    for k in keys:
        _check_key(k, scenario)
        if len(grid[k]) == 0:
            raise ParameterError(f"grid {k}: empty range")
    members = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        values = dict(zip(keys, combo))
        base = scenario.updated(values) if values else scenario
        for s in seeds:
            members.append((values, int(s), base.updated({"simulation.seed": int(s)})))
    return members


def run_members(scenarios):
    """Simulate a list of structurally equal scenarios in one batch; returns the metrics as lists."""
    from .batch import simulate_batch
    res = simulate_batch(scenarios)
    return {k: np.asarray(v).tolist() for k, v in res.metrics.items()}


def sweep(scenario=None, grid=None, seeds=1, executor=None, batch_size=BATCH_SIZE, progress=False):
    """Run the product of ``grid`` and ``seeds`` and return a :class:`SweepTable`.

    Parameters
    ----------
    scenario : Scenario, optional
        The base scenario (default the thesis's).
    grid : dict, optional
        Dotted scenario key → list of values, e.g. ``{"controller.Gbar": [0.0005, 0.001]}``.
    seeds : int or sequence of int
        Noise seeds per grid point (a count means 0 … N-1).
    executor : concurrent.futures.Executor, optional
        Where the batches run. Default: in this process for small sweeps, a local process pool (one
        worker per core) for more than ``POOL_THRESHOLD`` members.
    batch_size : int
        Members per batch.
    progress : bool
        Show a progress bar with the remaining time.
    """
    scenario = Scenario() if scenario is None else scenario
    grid = {} if grid is None else grid
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ParameterError(f"batch_size = {batch_size!r}: must be an integer >= 1")
    if executor is not None and not isinstance(executor, Executor) and not hasattr(executor, "submit"):
        raise ParameterError(f"executor = {executor!r}: must be a concurrent.futures.Executor")
    members = sweep_members(scenario, grid, seeds)
    # Batch members of equal structure together (a grid over a structural key splits batches).
    from .loop import _structure
    groups = {}
    for i, (_, _, sc) in enumerate(members):
        groups.setdefault(repr(_structure(sc)), []).append(i)
    chunks = [idx[j:j + batch_size] for idx in groups.values() for j in range(0, len(idx), batch_size)]
    own = None
    if executor is None and len(members) > POOL_THRESHOLD:
        own = executor = ProcessPoolExecutor(max_workers=min(os.cpu_count() or 1, len(chunks)))
    bar = tqdm(total=len(members), desc="sweep", unit="run", disable=not progress, leave=False)
    results = [None] * len(members)
    try:
        if executor is None:
            for chunk in chunks:
                _store(results, chunk, run_members([members[i][2] for i in chunk]))
                bar.update(len(chunk))
        else:
            futures = {executor.submit(run_members, [members[i][2] for i in chunk]): chunk for chunk in chunks}
            from concurrent.futures import as_completed
            for fut in as_completed(futures):
                chunk = futures[fut]
                _store(results, chunk, fut.result())
                bar.update(len(chunk))
    finally:
        bar.close()
        if own is not None:
            own.shutdown()
    keys = list(grid)
    rows = [{**values, "seed": seed, **results[i]} for i, (values, seed, _) in enumerate(members)]
    return SweepTable(rows, keys + ["seed"] + list(METRIC_KEYS))


def _store(results, chunk, metrics):
    for j, i in enumerate(chunk):
        results[i] = {k: (bool(v[j]) if isinstance(v[j], bool) else float(v[j])) for k, v in metrics.items()}


def heatmap(table, x, y, metric="peak_abs_error_mm", mark=None, title=None):
    """A heat map of the median of ``metric`` over seeds on the grid ``x`` × ``y``.

    Cells where any seed diverged are hatched and marked ``D``; cells with wall contact in any seed are
    outlined and marked ``W``. ``mark`` = (x value, y value) draws a star (e.g. the thesis's gains).
    """
    import matplotlib.pyplot as plt
    xs = sorted(set(table.column(x).tolist()))
    ys = sorted(set(table.column(y).tolist()))
    Z = np.full((len(ys), len(xs)), np.nan)
    div = np.zeros_like(Z, bool)
    wall = np.zeros_like(Z, bool)
    cells = {}
    for r in table:
        cells.setdefault((r[x], r[y]), []).append(r)
    for (vx, vy), rows in cells.items():
        i, j = ys.index(vy), xs.index(vx)
        vals = np.array([r[metric] for r in rows], dtype=float)
        Z[i, j] = np.nanmedian(vals) if np.isfinite(vals).any() else np.nan
        div[i, j] = any(r["diverged"] for r in rows)
        wall[i, j] = any(r["wall_contact"] for r in rows)
    fig, ax = plt.subplots(figsize=(8, 6), constrained_layout=True)
    shown = np.where(div, np.nan, Z)
    finite = shown[np.isfinite(shown) & (shown > 0)]
    norm = None
    if finite.size and finite.max() / finite.min() > 20:         # a log scale keeps the good cells apart
        from matplotlib.colors import LogNorm
        norm = LogNorm(finite.min(), finite.max())
    im = ax.pcolormesh(_edges(xs), _edges(ys), shown, shading="flat", cmap="viridis", norm=norm)
    fig.colorbar(im, ax=ax, label=f"median {metric}")
    for i, vy in enumerate(ys):
        for j, vx in enumerate(xs):
            if div[i, j]:
                ax.text(vx, vy, "D", ha="center", va="center", fontsize=7, color="C3")
            elif wall[i, j]:
                ax.text(vx, vy, "W", ha="center", va="center", fontsize=7, color="w")
    if mark is not None:
        ax.plot([mark[0]], [mark[1]], marker="*", ms=16, color="C1", mec="k", label="thesis's gains")
        ax.legend(loc="upper right", fontsize=8)
    ax.set(xlabel=x, ylabel=y, title=title or f"{metric}: D diverged, W wall contact")
    return fig


def _edges(v):
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5]) if v[0] == 0 else np.array([v[0] * 0.95, v[0] * 1.05])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def write_sweep(table, out, metric="peak_abs_error_mm", mark=None):
    """Write ``sweep.csv``, ``sweep.json`` and, for a grid of two keys, ``heatmap.png`` into ``out``."""
    from .plotting import save_figure
    os.makedirs(out, exist_ok=True)
    keys = [c for c in table.columns if c not in ("seed",) and c not in METRIC_KEYS]
    fig = heatmap(table, keys[0], keys[1], metric, mark) if len(keys) == 2 else None
    _io.write_text(os.path.join(out, "sweep.csv"), table.to_csv())
    _io.write_json(os.path.join(out, "sweep.json"), {"columns": table.columns, "rows": table.to_records()})
    if fig is not None:
        save_figure(fig, os.path.join(out, "heatmap.png"))
