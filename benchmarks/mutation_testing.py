"""Mutation testing of the blocks and the engine with mutmut, each module against its own unit tests.

:data:`MODULES` lists the modules (``physics``, ``plant``, ``controller``, ``filters``, ``trajectory``,
``metrics``, ``batch``, ``kernel``, ``compose``, ``scheduling``) and the unit tests of each; the tests
marked ``slow`` are deselected. For each module the script copies ``mrcontrol/``, ``tests/`` and
``pyproject.toml`` into a temporary folder, adds a ``[tool.mutmut]`` table for that module (mutmut
writes its ``mutants/`` tree beside them), runs ``mutmut run`` there, and reads every verdict back.
mutmut runs each mutant only against those of the module's tests that called the mutated function.

It prints, per module, the mutants, the killed, the equivalent and the survivors, then the diff of each
surviving mutant that is not listed in :data:`EQUIVALENT`, and the score: killed / (all − equivalent). A
timeout counts as killed (the mutant hangs the loop); "no tests" (a function no unit test calls) counts
as a survivor. It exits 1 below :data:`GOAL`. Not part of CI: it takes tens of minutes on 2 cores.

Run from the repository root (``pip install mutmut``)::

    python benchmarks/mutation_testing.py
    python benchmarks/mutation_testing.py --only physics --keep mut   # keep the copy for ``mutmut show``
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL = 0.95
#: module → its unit tests; each module's mutants run against these only.
MODULES = {
    "physics": ("mrcontrol/blocks/physics.py", ["tests/blocks/test_physics.py"]),
    "plant": ("mrcontrol/blocks/plant.py", ["tests/blocks/test_plant.py"]),
    "controller": ("mrcontrol/blocks/controller.py",
                   ["tests/blocks/test_controller.py", "tests/blocks/test_controller_hand.py"]),
    "lowpass": ("mrcontrol/blocks/lowpass.py", ["tests/blocks/test_filters.py"]),
    "kalman": ("mrcontrol/blocks/kalman.py", ["tests/blocks/test_filters.py", "tests/blocks/test_filters_split.py"]),
    "filter_section": ("mrcontrol/blocks/filter_section.py", ["tests/blocks/test_filters.py"]),
    "trajectory": ("mrcontrol/blocks/trajectory.py",
                   ["tests/blocks/test_trajectory.py", "tests/blocks/test_timeline.py"]),
    "metrics": ("mrcontrol/metrics.py", ["tests/test_metrics.py"]),
    "batch": ("mrcontrol/batch.py",
              ["tests/test_batch.py", "tests/test_batch_members.py", "tests/test_batch_diagrams.py",
               "tests/test_batch_response.py", "tests/test_params.py", "tests/blocks/test_kernel.py",
               "tests/test_scheduling.py"]),
    "kernel": ("mrcontrol/blocks/kernel.py", ["tests/blocks/test_kernel.py", "tests/test_batch_response.py"]),
    "compose": ("mrcontrol/compose.py", ["tests/test_compose.py", "tests/test_scheduling.py"]),
    "scheduling": ("mrcontrol/scheduling.py", ["tests/test_scheduling.py", "tests/test_batch.py"]),
}
PYTEST_ARGS = ["-x", "-q", "-p", "no:cacheprovider", "-m", "not slow", "-n", "0"]   # one process: mutmut runs several

#: Mutants that no test can kill because they do not change behaviour, with the reason. Each entry is
#: (module, function, removed text, added text, reason): a survivor is equivalent when its diff removes
#: a line containing the removed text and adds one containing the added text, in that function.
EQUIVALENT = [
    ("batch", "_state", "if type(x) is np.ndarray and x.shape == (rows.stop - rows.start, B) and x.dtype == "
                        "np.float64:",
     "type(None)",
     "the general path: a float array of the states' shape broadcast to itself, the same state"),
    ("batch", "_state", "if type(x) is np.ndarray and x.shape == (rows.stop - rows.start, B) and x.dtype == "
                        "np.float64:",
     "x.shape != (",
     "the same: the general path gives the same state"),
    ("batch", "_state", "if type(x) is np.ndarray and x.shape == (rows.stop - rows.start, B) and x.dtype == "
                        "np.float64:",
     "(rows.stop + rows.start, B)",
     "the same: the general path gives the same state"),
    ("batch", "_state", "if type(x) is np.ndarray and x.shape == (rows.stop - rows.start, B) and x.dtype == "
                        "np.float64:",
     "x.dtype != np.float64",
     "the same: the general path gives the same state"),
    ("batch", "_state", "x = np.broadcast_to(np.asarray(x, dtype=float), (rows.stop - rows.start, B))",
     "np.asarray(x, dtype=None)",
     "an integer state stays integer: kernels compute with it in float, and the signal array and records are float"),
    ("batch", "_state", "x = np.broadcast_to(np.asarray(x, dtype=float), (rows.stop - rows.start, B))",
     "np.asarray(x, )",
     "the same: an integer state stays integer, read in float"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "or True",
     "an empty selection is never read or written: rows are written only where there are some"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "slice(None, 0)",
     "the same: another empty slice, never used"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "slice(0, None)",
     "the same: an empty selection is never used"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "slice(0)",
     "the same: an empty selection is never used"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "slice(0, )",
     "the same: an empty selection is never used"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "slice(1, 0)",
     "the same: an empty selection is never used"),
    ("batch", "_as_slice", "return idx if idx.size else slice(0, 0)",
     "slice(0, 1)",
     "the same: an empty selection is never used"),
    ("batch", "_as_slice", "idx = np.asarray(idx, dtype=int)",
     "np.asarray(idx, ",
     "the row indices are ints already"),
    ("batch", "_laid_out", "if np.array_equal(perm, np.arange(plan_.n_outputs)):",
     "None",
     "a shortcut only: the identity layout applied anyway gives the same plan"),
    ("batch", "_laid_out", "start = np.empty(plan_.n_outputs, dtype=int)",
     "np.empty(plan_.n_outputs, ",
     "float positions: every slice bound goes through int() next"),
    ("batch", "_laid_out", "return list(range(gather.start, gather.stop))",
     "range(gather.",
     "a wrong wish only changes which block reads a view: a layout moves rows, never values"),
    ("batch", "_laid_out", "if rec.out.stop > rec.out.start else slice(0, 0)",
     "slice(None, 0)",
     "another empty slice for a block without outputs"),
    ("batch", "_laid_out", "if rec.out.stop > rec.out.start else slice(0, 0)",
     "slice(0)",
     "the same: an empty slice"),
    ("batch", "_laid_out", "if rec.out.stop > rec.out.start else slice(0, 0)",
     "slice(0, )",
     "the same: an empty slice"),
    ("batch", "_laid_out", "if rec.out.stop > rec.out.start else slice(0, 0)",
     "slice(1, 0)",
     "the same: an empty slice"),
    ("batch", "_live", "probed = np.any(om[:, n_out:] != 0, axis=0)",
     "== 0",
     "more blocks marked live: a block that nothing reads runs anyway, with the same values"),
    ("batch", "_live", "probed = np.any(om[:, n_out:] != 0, axis=0)",
     "!= 1",
     "the same: more blocks marked live"),
    ("batch", "_live", "live = [False] * len(plan_.blocks)",
     "[True]",
     "every block runs: the ones nothing reads change nothing"),
    ("batch", "_merged", "for rows, table in sorted(tables, key=lambda rt: rt[0].start):",
     "sorted(tables, ",
     "slices compare by their start first: the same order"),
    ("batch", "_output_reader", "if rec.kernel.direct_inputs() or not rec.kernel.inputs:",
     "or rec.kernel.inputs:",
     "a block with inputs reads them (a gather it does not need), a source gets empty zeros: the same outputs"),
    ("batch", "_output_reader", "zeros.setflags(write=False)",
     "write=",
     "no kernel writes into its inputs"),
    ("batch", "_prepared", "keys.setdefault(key, None)",
     "setdefault(key, )",
     "None is setdefault's default"),
    ("batch", "_prepared", "return rec.kernel.prepared(rec.params), True",
     "False",
     "a block without parameters is then not tabulated as a shared source: it runs each step, to the same values"),
    ("batch", "_prepared", "for _, values in rows]), False",
     "True",
     "a batch-prepared block counts as a shared source only if its output has one column (_program tries it), and "
     "B members' values give B"),
    ("batch", "_prepared", "len(keys) == 1",
     "len(keys) != 1",
     "the same: 'every member agrees' is only a first test before _program tries the output's columns"),
    ("batch", "_prepared", "len(keys) == 1",
     "len(keys) == 2",
     "the same"),
    ("batch", "_program", "source = same and not rec.kernel.inputs and not rec.kernel.states",
     "source = None",
     "no source tabulated: each runs every step, to the same values"),
    ("batch", "_program", "source = same and not rec.kernel.inputs and not rec.kernel.states",
     "and rec.kernel.states",
     "the same, or a stateful block without inputs tried as a source: its output of x=None has no member axis, so "
     "it is not one"),
    ("batch", "_program", 'with np.errstate(all="ignore"):',
     "all=None",
     "numpy's own error state: the tried outputs and the timelines of these runs raise no floating-point warning"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "source = None",
     "no source tabulated: the same values"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "np.shape(None)",
     "the same: no source tabulated"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "times[1]",
     "a source every member shares has one column at any time"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "[+1:]",
     "no source tabulated (a 2-D output's [1:] is not (1,) unless it has one row and one column, which is a shared "
     "source): the same values"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "[-2:]",
     "no source tabulated: the same values"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "!= (1,)",
     "members that agree give one column, so no source is tabulated: the same values"),
    ("batch", "_program", "source = np.shape(rec.kernel.output(float(times[0]), None, None, p))[-1:] == (1,)",
     "== (2,)",
     "no source tabulated: the same values"),
    ("batch", "_program", "shared.append(bool(source))",
     "shared.append(None)",
     "nothing kept once: every row recorded per member, the same values"),
    ("batch", "_program", "shared.append(bool(source))",
     "bool(None)",
     "the same: nothing kept once"),
    ("batch", "_program", "np.asarray(rec.kernel.timeline(times, p), dtype=float)",
     "np.asarray(rec.kernel.timeline(times, p), ",
     "the timelines are float arrays already"),
    ("batch", "_reader", "if not matrix.shape[0]:",
     "matrix.shape[1]",
     "a source's reader then multiplies by its empty map: an empty input either way"),
    ("batch", "_reader", "return lambda Z, empty=np.zeros((0, 1)): empty",
     ": None",
     "a source's kernel never reads its (empty) inputs"),
    ("batch", "_state", "return x if x.base is None or not np.may_share_memory(x, Y) else x.copy()",
     "and False",
     "a fresh next state copied: the same values"),
    ("batch", "_state", "return x if x.base is None or not np.may_share_memory(x, Y) else x.copy()",
     "x.base is None and not",
     "the same: a view that shares nothing with Y copied"),
    ("batch", "_state", "return x if not np.may_share_memory(x, Y) else x.copy()",
     "and False",
     "a broadcast next state copied: the same values"),
    ("batch", "_step", "def _step(plan_, x0, times, sel, params, states=False, groups=None):",
     "states=True",
     "the states recorded as well: the outputs are the same"),
    ("batch", "_step", "xs = np.empty((plan_.n_states, B, n_t)) if states else None",
     "or True",
     "the same: the states recorded as well"),
    ("batch", "_step", "x0 = np.array(x0, dtype=float)",
     "np.array(x0, ",
     "integer initial states reach kernels that compute in float, and the signal array and the records are float"),
    ("batch", "loop_response", "members, _ = _members(params, 1, plan_.params)",
     "_members(params, None,",
     "one member either way: a dict of single values makes one"),
    ("batch", "loop_response", "x0 = np.asarray(initial_state, dtype=float)",
     "np.asarray(initial_state, ",
     "the runner reads the initial states as floats itself (_step)"),
    ("batch", "_Records.__init__", "self.matrix = omap if self.matrix is None else self.matrix",
     "or True",
     "on that path the matrix is None or already the whole output map"),
    ("batch", "_Records.__init__", "self.inputs = [_reader(rec.gather, plan_.connect_map[rec.inp]) for rec in "
                                   "by_input",
     "_reader(None,",
     "the general reader multiplies by the map: the same inputs"),
    ("batch", "_Records.__init__", "shared = np.array([shared[owner[r]] for r in src], dtype=bool)",
     "np.array([shared[owner[r]] for r in src], ",
     "a list of bools is a bool array either way"),
    ("batch", "_Records.__init__", "if out.shape[1]]",
     "out.shape[2]]",
     "B >= 1 members: a signal without per-member rows then writes its empty selection each step"),
    ("plant", "_rk4", "if p.shape == v.shape else", "and False",
     "a shortcut only: arrays of one shape broadcast to themselves"),
    ("scheduling", "OrderedLoop._compute_static_io", ".reshape(-1)", ".reshape(-2)",
     "a reshape size of -2 is the inferred one"),
    ("scheduling", "OrderedLoop._compute_static_io", ".reshape(-1)", ".reshape(None)",
     "python-control's _out returns a 1-D array already, which reshape(None) leaves as it is"),
    ("scheduling", "OrderedLoop._schedule", "order = None", 'order = ""',
     "an empty order gives the same empty schedule as None, and the stock sweep runs"),
    ("plant", "_parameters", "np.asarray(f, dtype=float)", "np.asarray(f, ",
     "the drag coefficients are products of floats already: without dtype=float they are the same float arrays"),
    ("plant", "_rk4_in_place", "np.subtract(vel, v_f, out=dv)", "np.subtract(vel, v_f, ",
     "the relative velocity in a new array instead of the workspace: the same values (only memory traffic)"),
    ("plant", "_rk4_in_place", "out=x[:shape[0]] if last else None", "or True",
     "each substep's p written into the result array instead of a new one: the next substep reads it back, "
     "the same values"),
    ("plant", "_rk4_in_place", "out=x[shape[0]:] if last else None", "or True",
     "the same for v: the next substep reads the values it wrote"),
    ("kernel", "_stack_leaf", "a if a.shape == shape else np.broadcast_to(a, shape)", "and False",
     "an array that already has the shape is broadcast to it anyway: the same array, a shortcut only"),
    ("scheduling", "_slices", ".astype(int)", ".astype(None)",
     "float edges: every slice bound goes through int() next, to the same slices"),
    ("physics", "drag_from_coefficients", "axis=0, keepdims=True", "axis=0, ",
     "the speed of one member, (B,) or (1, B), broadcasts against Δv (n_axes, B) to the same values"),
    ("physics", "drag_from_coefficients", "axis=0, keepdims=True", "keepdims=False",
     "the same: (B,) and (1, B) broadcast against Δv alike"),
    ("kernel", "io_block", "y.reshape(n_out, -1)", "y.reshape(n_out, -2)", "a reshape size of -2 is the inferred one"),
    ("kernel", "io_block", "y.reshape(n_out, -1)", "y.reshape(n_out, +1)",
     "the adapter's output has one column: reshape(n_out, 1) is reshape(n_out, -1)"),
    ("kernel", "_same", "if type(a) is float and type(b) is float:", "if type(",
     "a shortcut only: two floats reach the general test, type(a) is type(b) and a == b, with the same answer"),
    ("kernel", "_same", "return type(a) is type(b) and bool(a == b)", "type(None)",
     "only values of types the earlier tests do not take get here (ints, strings, None), and for those equal "
     "values are the same object in the package's parameters, caught by `a is b` first"),
    ("kernel", "_same", "return type(a) is type(b) and bool(a == b)", "bool(None)",
     "the same: equal values of the remaining types are the same object, caught by `a is b` first"),
    ("controller", "controller_kernel", 'if mode == "velocity" else state.zv', "or True",
     "a shortcut only: _rate's second value is the unchanged zv in every mode but velocity"),
    ("kernel", "_stack_leaf", "if all(type(v) is float for v in values)", "type(None)",
     "a shortcut only: floats pass the general Number test next, to the same array"),
    ("plant", "_column", "w.reshape(-1, 1)", "w.reshape(-2, 1)",
     "numpy reads any negative reshape size as the unknown one: reshape(-2, 1) == reshape(-1, 1)"),
    ("controller", "controller_kernel", "reshape(", ", -2)", "the same: reshape(n, -2) == reshape(n, -1)"),
    ("kalman", "kalman_kernel", "reshape(", ", -2)", "the same: a reshape size of -2 is the inferred one"),
    ("controller", "_time_constant", "np.asarray(time_constant, dtype=float)", "np.asarray(time_constant, ",
     "the time constant is only compared with 0 here (and returned as given); without dtype=float an int or "
     "float array compares the same"),
    ("lowpass", "lowpass_alpha", "dtype=float", "np.asarray(time_constant, ",
     "dt / (T_c + dt) with a float dt is float whatever the dtype of T_c"),
    ("plant", "plant_kernel", "up = tuple(np.asarray(up, dtype=float)", "up = tuple(np.asarray(up, ",
     "up only reaches plant_constants, which converts it with np.asarray(up, dtype=float) itself"),
    ("kalman", "estimator_kernel", "kalman_design(dt, 1.0, 1.0).F", "kalman_design(dt, 2.0, 1.0).F",
     "F, the transition matrix, is a function of dt alone: R and q do not enter it"),
    ("kalman", "estimator_kernel", "kalman_design(dt, 1.0, 1.0).F", "kalman_design(dt, 1.0, 2.0).F",
     "the same: q does not enter F"),
    ("lowpass", "lowpass_block", '_v.real("filter.time_constant", time_constant, gt=0)',
     '_v.real("filter.time_constant", time_constant, ',
     "io_block prepares the kernel's defaults at once, and its prepare makes the same gt=0 check with the same "
     "message"),
    ("filter_section", "_covariance", '"iuf"', '"XXiufXX"',
     "a membership test of one dtype-kind character; X is no numpy kind, so i, u and f stay the allowed ones"),
    ("metrics", "compute_metrics", "t = np.asarray(t, dtype=float)", "t = np.asarray(t, ",
     "the times are only compared with float64 bounds, which int or float32 times widen to exactly"),
    ("metrics", "compute_metrics", 'warnings.simplefilter("ignore", RuntimeWarning)',
     'warnings.simplefilter("ignore", )',
     "the block emits only RuntimeWarnings (all-NaN or empty slices): ignoring every category ignores the same"),
    ("compose", "insert_block", 'Connection(at, lbl, None, lbl, 1.0, "output")', 'lbl, None, "output")',
     "interconnect reads an output gain of None as 1"),
    ("batch", "plan", 'getattr(sys, "params", {})', 'getattr(sys, "params", None)',
     "every subsystem of an interconnection has params (python-control makes each a state-space or nonlinear "
     "system), so the default is never read"),
    ("batch", "plan", 'getattr(sys, "params", {})', 'getattr(sys, "params", )', "the same"),
    ("batch", "_feedthrough_order", "owner = np.empty(n_out, dtype=int)", "owner = np.empty(n_out, ",
     "owner holds block indices read back through int(); a float array holds them exactly"),
    ("batch", "_prepared", "key = values if hash(values) is not None else None", "or True",
     "hash(values) is still evaluated first, and an unhashable value raises before the condition matters"),
    ("batch", "_scalar", "return v.item() if v.ndim == 0", "and False",
     "tolist() of a 0-d array is the same Python scalar as item()"),
    ("batch", "_times", "if t.size > 1 and not np.allclose", "if t.size >= 1 and not np.allclose",
     "one time point has no spacing: np.diff is empty and allclose of an empty array is True"),
    ("batch", "batch_response", "x0 = np.asarray(initial_state, dtype=float)", "x0 = np.asarray(initial_state, ",
     "run_kernels copies x0 to float64 before its first step"),
    ("batch", "batch_response", "x0.reshape(plan_.n_states, -1)", "x0.reshape(plan_.n_states, -2)",
     "a reshape size of -2 is the inferred one"),
    ("kernel", "io_block", ".reshape(-1, 1)", ".reshape(-2, 1)", "a reshape size of -2 is the inferred one"),
    ("kernel", "io_block", "len(kernel.outputs), -1)", "len(kernel.outputs), -2)",
     "the same: a reshape size of -2 is the inferred one"),
    ("kernel", "io_block", "len(kernel.outputs), -1)", "len(kernel.outputs), +1)",
     "io_block runs one member: a kernel's (n_outputs, 1) or (n_outputs,) output reshapes to (n_outputs, 1) "
     "either way"),
    ("kernel", "io_block", "if params is prepared.source else", "(params is prepared.source) and False",
     "a shortcut only: prepared(params) makes the same identity test first and returns the same p"),
    ("kernel", "_Prepared.__call__", "self.source = params", "self.source = None",
     "a shortcut only: the next call with that dict compares its values again, finds them equal and returns "
     "the same p (python-control never changes a params dict in place)"),
    ("compose", "_rebuild", "params=None, dt=dt,", "outputs=list(outputs), dt=dt,",
     "params=None is interconnect's default"),
    ("compose", "_rebuild", "check_unused=False,", "check_unused=None,",
     "interconnect tests check_unused for truth only (no ignore_inputs or ignore_outputs given): None is False"),
    ("compose", "_rebuild", "patched = False", "patched = None", "patched is only tested for truth: None is False"),
    ("compose", "_rebuild", "patched = False", "patched = True",
     "interconnect made the LinearICSystem with the same call on the same maps: rebuilt unpatched, its A, B, C, "
     "D are the same"),
    ("compose", "_rebuild", "col] += c.gain", "col] = c.gain",
     "a probe's column of output_map is 0 after interconnect (probes are not in its outlist), and each "
     "(output, column) pair has one record"),
    ("compose", "_rebuild", "LinearICSystem(loop, None, connection_type", "LinearICSystem(loop, connection_type",
     "None is LinearICSystem's default ss_sys"),
    ("compose", "insert_block", "ins[k], 1.0)", "ins[k], None)",
     "interconnect reads a gain of None in a (system, signal, gain) spec as 1"),
    ("compose", "insert_block", "ins[k], 1.0)", "ins[k], )", "1.0 is Connection's default gain"),
    ("compose", "replace_block", "enumerate(loop.syslist) if j != i}", "enumerate(loop.syslist) if j == i}",
     "every other block's syslist name is in others (its first occurrence keeps it) or is the old block's own "
     "name, which the check lets the new block reuse"),
]


def _mutmut(args, cwd, **kw):
    return subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=cwd, text=True, **kw)


def _copy(dest, module):
    for part in ("mrcontrol", "tests"):
        shutil.copytree(ROOT / part, dest / part, ignore=shutil.ignore_patterns("__pycache__"))
    path, tests = MODULES[module]
    config = (f"\n[tool.mutmut]\nsource_paths = [\"mrcontrol\"]\nonly_mutate = [{path!r}]\n"
              f"pytest_add_cli_args_test_selection = {tests!r}\npytest_add_cli_args = {PYTEST_ARGS!r}\n")
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    (dest / "pyproject.toml").write_text(text + config.replace("'", '"'), encoding="utf-8")


def _verdicts(cwd):
    """mutant name → status, for every mutant of the run."""
    out = _mutmut(["results", "--all", "true"], cwd, capture_output=True, check=True).stdout
    return dict(re.findall(r"^\s*(\S+__mutmut_\d+): (.+?)\s*$", out, re.M))


def _diff(cwd, name):
    out = _mutmut(["show", name], cwd, capture_output=True).stdout
    lines = out.splitlines()
    removed = [ln[1:] for ln in lines if ln.startswith("-") and not ln.startswith("---")]
    added = [ln[1:] for ln in lines if ln.startswith("+") and not ln.startswith("+++")]
    return removed, added, out


def _where(name):
    # "mrcontrol.blocks.physics.x_drag_force__mutmut_3" → ("physics", "drag_force"); methods keep their class.
    head = name.rsplit("__mutmut_", 1)[0]
    parts = head.split(".")
    func = parts[-1]
    module = parts[-2] if not parts[-2][:1].isupper() else parts[-3]
    func = re.sub(r"^x[ǁ_]", "", func).replace("ǁ", ".")
    return module, func


def _equivalent(name, removed, added):
    module, func = _where(name)
    for mod, fn, old, new, reason in EQUIVALENT:
        if mod == module and fn in func and any(old in r for r in removed) and any(new in a for a in added):
            return reason
    return None


def _report(cwd, verdicts):
    rows, survivors, equivalents = Counter(), [], []
    for name, status in sorted(verdicts.items()):
        module = _where(name)[0]
        rows[module, "all"] += 1
        if status in ("killed", "timeout", "caught by type check"):
            rows[module, "killed"] += 1
            continue
        removed, added, text = _diff(cwd, name)
        reason = _equivalent(name, removed, added)
        if reason:
            rows[module, "equivalent"] += 1
            equivalents.append((name, reason))
        else:
            rows[module, "survived"] += 1
            survivors.append((name, status, text))
    return rows, survivors, equivalents


def _print(rows, survivors, equivalents):
    for name, status, text in survivors:
        print(f"\n## {name}: {status}\n{text.strip()}")
    if equivalents:
        print("\nEquivalent mutants (not counted):")
        for name, reason in equivalents:
            print(f"  {name}: {reason}")
    modules = sorted({m for m, _ in rows})
    print(f"\n{'module':<12} {'mutants':>8} {'killed':>7} {'equiv.':>7} {'survived':>9} {'score':>7}")
    for m in modules + ["all"]:
        pick = modules if m == "all" else [m]
        n, k, e, s = (sum(rows[x, c] for x in pick) for c in ("all", "killed", "equivalent", "survived"))
        score = k / (n - e) if n > e else 1.0
        print(f"{m:<12} {n:>8} {k:>7} {e:>7} {s:>9} {100 * score:>6.1f}%")
    n, e = sum(rows[x, "all"] for x in modules), sum(rows[x, "equivalent"] for x in modules)
    return sum(rows[x, "killed"] for x in modules) / max(n - e, 1)


def _run_module(module, work, children):
    if not (work / "mutants").is_dir():
        work.mkdir(parents=True, exist_ok=True)
        _copy(work, module)
    t0 = time.perf_counter()
    run = _mutmut(["run", "--max-children", str(children)], work, stdout=subprocess.DEVNULL,
                  stderr=subprocess.PIPE)
    print(f"{module}: mutmut run {time.perf_counter() - t0:.0f} s on {children} processes", flush=True)
    verdicts = _verdicts(work)
    unchecked = sum(v == "not checked" for v in verdicts.values())
    if run.returncode or unchecked:
        # a failing clean run (a red test, say) stops mutmut before any mutant: no score to report
        tail = "\n".join(run.stderr.strip().splitlines()[-15:])
        sys.exit(f"{module}: mutmut exited {run.returncode} with {unchecked} mutants not checked; "
                 f"its last lines:\n{tail}")
    return _report(work, verdicts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=list(MODULES), help="these modules only")
    ap.add_argument("--max-children", type=int, default=os.cpu_count(), help="parallel mutants")
    ap.add_argument("--keep", type=Path, help="work in DIR/<module> and keep it (default: temporary)")
    args = ap.parse_args(argv)
    rows, survivors, equivalents = Counter(), [], []
    for module in args.only or MODULES:
        with tempfile.TemporaryDirectory() as tmp:
            work = (args.keep.resolve() / module) if args.keep else Path(tmp)
            r, s, e = _run_module(module, work, args.max_children)
        rows.update(r)
        survivors += s
        equivalents += e
    score = _print(rows, survivors, equivalents)
    print(f"mutation score {100 * score:.1f}% of non-equivalent mutants killed (goal {100 * GOAL:.0f}%)")
    return 0 if score >= GOAL else 1


if __name__ == "__main__":
    sys.exit(main())
