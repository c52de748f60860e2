"""Apply each named mutation (issue 11's nine, two of the parameter mechanism, and issue 21's realistic
one-line bugs) to a copy of the package and run the unit tests that must catch it.

Each mutation is one textual patch of one source file; the script copies ``mrcontrol/``, ``tests/`` and
``pyproject.toml`` into a temporary folder, applies the patch there (the working tree is never touched),
and runs only the unit tests of the mutated module (the batched runner's tests for the batch rows, which
include the blocks' ``prepare`` of each member's parameter values). A mutation is *killed* when those
tests fail. Each set of tests is first run once on the unmutated copy: a set that fails there would
"kill" every mutation, so the script reports it and does not count its mutations. The script prints one
row per mutation and exits 1 if any survives, if a baseline fails, or if a patch no longer applies (the
code moved: update the patch, don't drop it).

Run from the repository root::

    python benchmarks/named_mutations.py            # all of them, about 15 minutes on 2 cores
    python benchmarks/named_mutations.py --only tsm
    python benchmarks/named_mutations.py --only bead --no-baseline
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BATCH_TESTS = ("tests/test_batch.py", "tests/test_batch_members.py", "tests/test_batch_diagrams.py")
DERIVED = "tests/test_derived_params.py::test_every_parameter_per_member_equals_the_rebuilt_loop"
DERIVED_IO = "tests/test_derived_params.py::test_every_parameter_through_python_control_equals_the_rebuilt_loop"
FILTER_MEMBERS = "tests/blocks/test_filters_members.py"
CROSSOVERS = "tests/studies/test_margin_crossovers.py::test_frequency_margins_choose_the_documented_crossover"
SMALLEST = ("tests/studies/test_margin_crossovers.py::"
            "test_the_smallest_over_breaks_reports_each_margin_with_its_own_break_and_crossover")
BOUNDARIES = "tests/test_validation_boundaries.py"

#: name → (what it breaks, file, original text, mutated text, the tests that must catch it)
MUTATIONS = {
    # The parameter mechanism: each batch member's values are prepared by the block's own ``prepare``
    # (blocks/*.py), memoised per distinct values (batch._prepared) and stacked (kernel.stack_members).
    "kalman-q": ("every member gets member 0's Kalman Q (the prepare ignores filter.process_noise)",
                 "mrcontrol/blocks/kalman.py",
                 "        _, Q, R = kalman_settings(values, dt, sensor)\n        return Q, R",
                 "        _, _, R = kalman_settings(values, dt, sensor)\n"
                 "        return kalman_noise(dt, q)[:, :, None], R",
                 BATCH_TESTS),
    "flow-mean": ("every member gets member 0's flow mean (the prepare ignores blood.flow.mean)",
                  "mrcontrol/blocks/environment.py",
                  "return f.mean, f.amplitude, f.frequency", "return profile.mean, f.amplitude, f.frequency",
                  BATCH_TESTS),
    "bead": ("every member gets member 0's bead (the plant's prepare ignores bead.*)",
             "mrcontrol/blocks/plant.py",
             'plant_constants(section_from_params(Bead, "bead", values, BEAD_PARAMS),',
             "plant_constants(bead,", BATCH_TESTS),
    "stack-first": ("stacking numbers keeps member 0's value for every member", "mrcontrol/blocks/kernel.py",
                    "return np.asarray(values, dtype=float)",
                    "return np.asarray(values[:1] * len(values), dtype=float)", BATCH_TESTS),
    "memo-key": ("members that agree in a block's first parameter share one prepared value",
                 "mrcontrol/batch.py",
                 "key = values if hash(values) is not None else None",
                 "key = values[:1] if hash(values) is not None else None", BATCH_TESTS),
    "gains": ("connection gains other than 1 dropped", "mrcontrol/batch.py",
              "return lambda Z: Z[src] * gain", "return lambda Z: Z[src]", BATCH_TESTS),
    "sum": ("an input summed from several sources reads only the first", "mrcontrol/batch.py",
            "        return matrix.__matmul__", "        return lambda Z: Z[np.argmax(matrix != 0, axis=1)]",
            BATCH_TESTS),
    "output-map": ("the general output-map path zeroed", "mrcontrol/batch.py",
                   "Y = self.matrix @ np.concatenate([Y] + [read(Y) for read in self.inputs])",
                   "Y = 0.0 * (self.matrix @ np.concatenate([Y] + [read(Y) for read in self.inputs]))",
                   BATCH_TESTS),
    "tsm": ("the TSM term as |x|^(1-gamma)", "mrcontrol/blocks/controller.py",
            "np.abs(x) ** g.gamma", "np.abs(x) ** (1.0 - g.gamma)",
            ("tests/blocks/test_controller.py", "tests/blocks/test_controller_hand.py")),
    "lowpass-dc": ("a low-pass filter with DC gain 0.99", "mrcontrol/blocks/lowpass.py",
                   "return p * u + (1.0 - p) * x", "return 0.99 * p * u + (1.0 - p) * x",
                   ("tests/blocks/test_filters.py",)),
    "saturated-2pc": ("samples within 2 % of the limit counted as saturated", "mrcontrol/metrics.py",
                      "np.any(np.abs(u_sat) >= lim * (1 - 1e-12), axis=0)",
                      "np.any(np.abs(u_sat) >= lim * 0.98, axis=0)", ("tests/test_metrics.py",)),
    # Issue 21: realistic one-line bugs of the kinds the suite missed. A value another block derives from
    # a key, read from the build-time scenario instead of the member's parameters:
    "observer-gbar-built": ("the observer's b̄ from the build-time Ḡ, not the member's controller.Gbar",
                            "mrcontrol/blocks/observer.py",
                            'observer_input_gain(f.input_gain, values.get("controller.Gbar", Gbar))',
                            "observer_input_gain(f.input_gain, Gbar)",
                            (FILTER_MEMBERS, DERIVED)),
    "kalman-r-sensor": ("the Kalman R from the build-time sensor, not the member's sensor.*",
                        "mrcontrol/blocks/kalman.py",
                        's = sensor and section_from_params(Sensor, "sensor", values, SENSOR_PARAMS)\n'
                        "    return filt, kalman_noise",
                        "s = sensor\n    return filt, kalman_noise", (FILTER_MEMBERS, DERIVED)),
    "observer-r-sensor": ("the observer's R from the build-time sensor, not the member's sensor.*",
                          "mrcontrol/blocks/observer.py",
                          "kalman_settings(values, dt, sensor, (",
                          'kalman_settings({**values, **section_params("sensor", sensor, SENSOR_PARAMS)} '
                          'if sensor else values, dt, sensor, (',
                          (FILTER_MEMBERS, DERIVED)),
    "ctrl-tc-built": ("the filtered differentiator's T_c from the build-time filter.time_constant",
                      "mrcontrol/blocks/controller.py",
                      'return control_gains(c), _time_constant(mode, values.get("filter.time_constant"))',
                      "return control_gains(c), tc", (DERIVED,)),
    "sat-umax-built": ("the actuator's limit from the build-time actuator.u_max", "mrcontrol/blocks/actuator.py",
                       'return section_from_params(Actuator, "actuator", values, _PARAMS, limit=mode).limit_value',
                       "return actuator.limit_value", (DERIVED,)),
    # a derived value cached across params dicts: python-control's adapter re-prepares a block only when
    # its first parameter changes
    "prepared-first": ("a block re-prepared only when its first parameter changes (python-control engine)",
                       "mrcontrol/blocks/kernel.py",
                       "values = tuple(params[n] if n in params else self.kernel.params[n] for n in self.names)",
                       "values = tuple(params[n] if n in params else self.kernel.params[n] for n in self.names[:1])"
                       " + self.values[1:]", (DERIVED_IO,)),
    "r-gaussian-third": ("the Gaussian sensor's R taken as σ²/3, the uniform formula", "mrcontrol/blocks/filters.py",
                         "        r = sensor.amplitude**2\n", "        r = sensor.amplitude**2 / 3.0\n",
                         (FILTER_MEMBERS,)),
    # which crossover a margin is chosen from
    "margin-pm-first": ("the phase margin at the first gain crossover, not the smallest in magnitude",
                        "mrcontrol/studies/linear/margins.py",
                        "pm = min(pms, key=lambda p: abs(p[0]), default=(None, None))",
                        "pm = pms[0] if pms else (None, None)", (CROSSOVERS,)),
    "margin-gm-first": ("the gain margin at the first phase crossover with k > 1, not the smallest",
                        "mrcontrol/studies/linear/margins.py",
                        "up = min((g for g in gms if g[0] > 1.0), default=(None, None))",
                        "up = next((g for g in gms if g[0] > 1.0), (None, None))", (CROSSOVERS,)),
    "margin-grm-min": ("the gain-reduction margin the smallest k < 1, not the largest",
                       "mrcontrol/studies/linear/margins.py",
                       "down = max((g for g in gms if g[0] < 1.0), default=(None, None))",
                       "down = min((g for g in gms if g[0] < 1.0), default=(None, None))", (CROSSOVERS,)),
    "smallest-wg": ("'smallest' gives the phase crossover of the break with the smallest phase margin",
                    "mrcontrol/studies/linear/margins.py",
                    '"phase_crossover_rad_s": records[g]["phase_crossover_rad_s"] if g else None',
                    '"phase_crossover_rad_s": records[p]["phase_crossover_rad_s"] if p else None', (SMALLEST,)),
    # an axis index off by one in a path of two or more axes (the same in 1-D)
    "margin-axis-shift": ("the per-axis break directions shifted by one axis (x broken along z)",
                          "mrcontrol/studies/linear/margins.py",
                          "axes = {a: np.eye(n)[i] for i, a in enumerate(scenario.axes)}",
                          "axes = {a: np.eye(n)[i - 1] for i, a in enumerate(scenario.axes)}",
                          ("tests/studies/test_linear_analysis_multiaxis.py::"
                           "test_gain_margin_is_where_the_loop_with_that_command_scaled_goes_unstable",)),
    # a value exactly at a limit (the messages unchanged)
    "tc-floor-le": ("filter.time_constant exactly at its floor (sample_time x 1e-6) refused", "mrcontrol/scenario.py",
                    "if self.filter.time_constant < low:", "if self.filter.time_constant <= low:", (BOUNDARIES,)),
    "real-le-strict": ("every <= bound refuses the limit itself", "mrcontrol/_validate.py",
                       "(le is not None and not value <= le)", "(le is not None and not value < le)", (BOUNDARIES,)),
    "integer-le-strict": ("an integer at its upper limit (MAX_SUBSTEPS, the largest seed) refused",
                          "mrcontrol/_validate.py",
                          "(le is not None and value > le)", "(le is not None and value >= le)", (BOUNDARIES,)),
    "drag-scale-gt": ("blood.drag_scale = 0 (documented >= 0) refused", "mrcontrol/blocks/physics.py",
                      '_v.real("blood.drag_scale", self.drag_scale, ge=0)',
                      '_v.real("blood.drag_scale", self.drag_scale, gt=0)', (BOUNDARIES,)),
    "lowpass-tc-ge": ("filter.time_constant = 0 accepted through params by the low-pass (documented > 0)",
                      "mrcontrol/blocks/filters.py",
                      'values["filter.time_constant"], gt=0)', 'values["filter.time_constant"], ge=0)', (BOUNDARIES,)),
    "flow-frequency-gt": ("blood.flow.frequency = 0 (a steady flow, documented 0 to ...) refused",
                          "mrcontrol/blocks/environment.py",
                          '_v.real("blood.flow.frequency", self.frequency, ge=0,',
                          '_v.real("blood.flow.frequency", self.frequency, gt=0,', (BOUNDARIES,)),
}


def _copy(dest):
    for part in ("mrcontrol", "tests"):
        shutil.copytree(ROOT / part, dest / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")


def _patch(dest, path, old, new):
    file = dest / path
    text = file.read_text(encoding="utf-8")
    if text.count(old) != 1:
        return False
    file.write_text(text.replace(old, new), encoding="utf-8")
    return True


def _run_tests(dest, tests):
    env = {**os.environ, "PYTHONPATH": str(dest), "MPLBACKEND": "Agg"}
    # -x with xdist exits 2
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-n", "0", *tests]
    proc = subprocess.run(cmd, cwd=dest, env=env, capture_output=True, text=True)
    last = (proc.stdout.strip().splitlines() or [""])[-1]
    return proc.returncode, last


def _check_copy_is_imported(dest):
    env = {**os.environ, "PYTHONPATH": str(dest)}
    out = subprocess.run([sys.executable, "-c", "import mrcontrol; print(mrcontrol.__file__)"], cwd=dest,
                         env=env, capture_output=True, text=True).stdout.strip()
    if not Path(out).resolve().is_relative_to(dest.resolve()):
        sys.exit(f"the copy is not what Python imports (got {out}); uninstall the editable install?")


def _trial(tests, patch=None):
    """Copy the package, apply ``patch`` = (path, old, new) if given, run ``tests``: (verdict, last line)."""
    with tempfile.TemporaryDirectory() as tmp:
        dest = Path(tmp)
        _copy(dest)
        _check_copy_is_imported(dest)
        if patch and not _patch(dest, *patch):
            return "NO PATCH", f"{patch[1]!r} not found exactly once in {patch[0]}"
        rc, last = _run_tests(dest, tests)
    if patch is None:
        return ("passes" if rc == 0 else f"FAILS {rc}"), last
    return ("killed" if rc == 1 else ("SURVIVED" if rc == 0 else f"ERROR {rc}")), last


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(MUTATIONS), help="run only these mutations")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run of each test set")
    args = ap.parse_args(argv)
    names = args.only or list(MUTATIONS)
    failed = 0
    print(f"{'mutation':<15} {'verdict':<9} {'time':>6}  tests run, and their last line")
    broken = set()
    if not args.no_baseline:
        for tests in dict.fromkeys(MUTATIONS[n][4] for n in names):
            t0 = time.perf_counter()
            verdict, last = _trial(tests)
            print(f"{'(unmutated)':<15} {verdict:<9} {time.perf_counter() - t0:5.1f}s  {' '.join(tests)}: {last}")
            if verdict != "passes":
                broken.add(tests)
    for name in names:
        what, path, old, new, tests = MUTATIONS[name]
        t0 = time.perf_counter()
        if tests in broken:
            verdict, last = "NO BASE", "these tests fail unmutated: the verdict would mean nothing"
        else:
            verdict, last = _trial(tests, (path, old, new))
        failed += verdict != "killed"
        print(f"{name:<15} {verdict:<9} {time.perf_counter() - t0:5.1f}s  {' '.join(tests)}: {last}")
        print(f"{'':<15} {what}")
    print(f"{len(names) - failed} of {len(names)} named mutations killed by their module's unit tests")
    return 1 if failed or broken else 0


if __name__ == "__main__":
    sys.exit(main())
