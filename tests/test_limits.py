"""Every size and count limit of mrcontrol.limits is enforced, at the limit and one past it, before any work."""

import ast
import math
import pathlib
import re

import pytest

import mrcontrol
import mrcontrol.batch
from mrcontrol import limits
from mrcontrol.blocks.environment import FlowProfile
from mrcontrol.blocks.trajectory import Segment
from mrcontrol.cli import main
from mrcontrol.errors import MrcontrolError, ParameterError
from mrcontrol.scenario import Scenario, scenario_from_dict
from mrcontrol.studies import analysis_report
from mrcontrol.studies import frontier as frontier_mod
from mrcontrol.studies import reproduce as reproduce_mod
from mrcontrol.studies import tune as tune_mod
from mrcontrol.studies._seeds import batch_members, seed_list
from mrcontrol.studies.analysis_report import analyze
from mrcontrol.studies.filter_comparison import compare_filters
from mrcontrol.studies.frontier import check_budget, frontier
from mrcontrol.studies.reproduce import reproduce
from mrcontrol.studies.tune import check_search, tune

PACKAGE = pathlib.Path(mrcontrol.__file__).parent


class _Work(Exception):
    """Raised where a study would start simulating: a refusal must come before it."""


@pytest.fixture(autouse=True)
def no_work(monkeypatch):
    def boom(*args, **kwargs):
        raise _Work("work started before the refusal")
    monkeypatch.setattr(mrcontrol.batch, "simulate_batch", boom)
    monkeypatch.setattr(tune_mod, "simulate_batch", boom)
    monkeypatch.setattr(analysis_report, "run_from_operating_point", boom)
    monkeypatch.setattr(analysis_report, "desired_dynamics", boom)
    monkeypatch.setattr(reproduce_mod, "simulate", boom)
    monkeypatch.setattr(frontier_mod, "evaluate_gains", boom)


BIG = 10**9


@pytest.mark.parametrize("argv, message", [
    (["analyze", "--seeds", str(BIG)], r"--seeds = 1000000000: must be >= 1 and <= 100000$"),
    (["analyze", "--seeds", "100001"], r"--seeds = 100001: must be >= 1 and <= 100000$"),
    (["analyze", "--seeds", str(10**30)], r"--seeds = an integer of about 31 digits: must be >= 1 and <= 100000$"),
    (["tune", "--maxiter", "-1"], r"--maxiter = -1: must be >= 0 and <= 1000$"),
    (["tune", "--maxiter", "1001"], r"--maxiter = 1001: must be >= 0 and <= 1000$"),
    (["tune", "--seeds", str(BIG)], r"--seeds = 1000000000: must be 1 to 100000 seeds \(mrcontrol.limits.MAX_SEEDS"),
    (["tune", "--validation-seeds", str(BIG)], r"--validation-seeds = 1000000000: must be 1 to 100000 seeds"),
    (["tune", "--tv-bound", "nan"], r"--tv-bound = nan: must be a finite number > 0"),
    (["tune", "--wall-margin", "inf"], r"--wall-margin = inf: must be a finite number >= 0"),
    (["tune", ""], r"cannot read scenario file ''"),
    (["compare-filters", "--seeds", str(BIG)], r"--seeds = 1000000000: must be 1 to 100000 seeds"),
    (["compare-filters", "--seeds", "100001"], r"--seeds = 100001: must be 1 to 100000 seeds"),
    (["compare-filters", ""], r"cannot read scenario file ''"),
    (["compare-filters", "--frontier", "--tuning-seeds", str(BIG)],
     r"--tuning-seeds = 1000000000: must be 1 to 100000"),
    (["compare-filters", "--frontier", "--held-out-seeds", str(BIG)], r"--held-out-seeds = 1000000000: must be 1 to"),
    (["compare-filters", "--frontier", "--held-out-seeds", "199"], r"--held-out-seeds = 199 seeds: at least 200"),
    (["compare-filters", "--frontier", "--budget", str(BIG)], r"--budget = 1000000000: must be an integer >= 1 and "
                                                               r"<= 10000 \(mrcontrol.limits.MAX_BUDGET"),
    (["compare-filters", "--frontier", "--budget", "0"], r"--budget = 0: must be an integer >= 1 and <= 10000"),
    (["compare-filters", "--seeds", "3", "--seeds", str(BIG)], r"--seeds: given more than once; give it once"),
    (["tune", "--maxiter", "1", "--maxiter", "2"], r"--maxiter: given more than once"),
    (["reproduce", "nope"], r"figure 'nope': unknown"),
    (["reproduce", ""], r"figure '': unknown"),
])
def test_the_command_line_refuses_in_one_line(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert main([*argv, "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("mrcontrol: error: "), err
    assert re.search(message, err[0].removesuffix(f" (see mrcontrol {argv[0]} --help)")), err[0]
    assert not out.exists()


@pytest.mark.parametrize("call, message", [
    (lambda: analyze(seeds=BIG, progress=False), r"seeds = 1000000000: must be >= 1 and <= 100000"),
    (lambda: analyze(flow_speeds=[0.01 * i for i in range(101)], progress=False), r"101 speeds; at most 100"),
    (lambda: analyze(placements=["none", "none"], progress=False), r"each placement at most once"),
    (lambda: tune(seeds=BIG, progress=False), r"seeds = 1000000000: must be 1 to 100000 seeds"),
    (lambda: tune(validation_seeds=range(BIG), progress=False), r"validation_seeds: 1000000000 seeds listed; at most"),
    (lambda: tune(maxiter=-1, progress=False), r"maxiter = -1: must be >= 0 and <= 1000"),
    (lambda: tune(popsize=0, progress=False), r"popsize = 0: must be >= 1 and <= 100"),
    (lambda: tune(seed=2**32, progress=False), r"seed = 4294967296: must be >= 0 and <= 4294967295"),
    (lambda: tune(progress="no"), r"progress = 'no': must be true or false"),
    (lambda: compare_filters(seeds=BIG, progress=False), r"seeds = 1000000000: must be 1 to 100000 seeds"),
    (lambda: frontier(tuning_seeds=BIG, progress=False), r"tuning_seeds = 1000000000: must be 1 to 100000"),
    (lambda: frontier(held_out_seeds=[2**63], progress=False), r"held_out_seeds\[0\] = 9223372036854775808: must "
                                                                r"be an integer >= 0 and <= 9223372036854775807"),
    (lambda: frontier(budget=BIG, progress=False), r"budget = 1000000000: must be an integer >= 1 and <= 10000"),
    (lambda: frontier(caps=iter(range(1, 102)), progress=False), r"caps: 101 caps; at most 100"),
    (lambda: frontier(seed=2**32 - 4, caps=(0.5, 0.6, 0.7, 0.8, 0.9), progress=False),
     r"seed = 4294967292: must be >= 0 and <= 4294967291"),
    (lambda: reproduce(["3-12b"], seeds=BIG, progress=False), r"seeds = 1000000000: must be >= 2 and <= 100000"),
    (lambda: reproduce(["3-12b"], seeds=100_000, progress=False), r"batch of 100000 seeds needs more than 4 GiB"),
    (lambda: seed_list(range(2**63 - 2, 2**63 + 1)), r"seeds\[2\] = 9223372036854775808: must be an integer >= 0"),
    (lambda: seed_list(2, start=2**63 - 1), r"seeds = 2: seeds 9223372036854775807 … 9223372036854775806 \+ N pass"),
])
def test_the_api_refuses_before_any_run(call, message):
    with pytest.raises(ParameterError, match=message):
        call()


# --- every limit of mrcontrol.limits, at the limit and one past it ----------------------------------------------

def _scenario(**simulation):
    slow = {"blood": {"flow": {"frequency": 0.1}}}     # under the Nyquist frequency of a 1 s period
    return lambda: scenario_from_dict({"simulation": simulation, **slow})


def _file(size):
    def load(tmp_path):
        f = tmp_path / "big.toml"
        f.write_bytes(b"#" * (size - 1) + b"\n")
        return mrcontrol.load_scenario(str(f))
    return load


def _pool(n):
    from mrcontrol import _pool
    return lambda: _pool.check_workers(n) if hasattr(_pool, "check_workers") else _pool._check(n)


def _key_parts(n):
    return lambda tmp_path: _file_text(tmp_path, "a" + ".a" * (n - 1) + " = 1\n")


def _file_text(tmp_path, text):
    f = tmp_path / "k.toml"
    f.write_text(text)
    return mrcontrol.load_scenario(str(f))


def _changed(key, value):
    return lambda: Scenario().updated({key: value})


def _segment(duration):
    return lambda: Segment(to=(0.0,), duration=duration)


def _up(x):
    return math.nextafter(x, math.inf)


def _down(x):
    return math.nextafter(x, 0.0)


L = limits
LIMITS = {   # name -> (a call at the limit, accepted; a call one past it, refused; the message's regex)
    "MAX_SEED": (lambda: seed_list([L.MAX_SEED]), lambda: seed_list([L.MAX_SEED + 1]), r"<= 9223372036854775807"),
    "MAX_SEEDS": (lambda: seed_list(L.MAX_SEEDS), lambda: seed_list(L.MAX_SEEDS + 1), r"1 to 100000 seeds"),
    "MAX_MEMBERS": (None, lambda: mrcontrol.sweep(Scenario(), seeds=L.MAX_MEMBERS + 1), r"at most 1000000"),
    "MAX_BATCH_BYTES": (lambda: batch_members(Scenario()) >= 1,
                        lambda: reproduce(["3-12b"], seeds=batch_members(reproduce_mod.figure_scenario("3-12b"),
                                                                         signals=1) + 1, progress=False),
                        r"needs more than 4 GiB"),
    "MAX_STEPS": (_scenario(sample_time=1.0, duration=1e6), _scenario(sample_time=1.0, duration=1e6 + 1),
                  r"simulation.duration = 1000001.0: must be > 0 and <= 1e\+06"),
    "MAX_SUBSTEPS": (_scenario(substeps=100), _scenario(substeps=101), r"simulation.substeps = 101: must be >= 1 "
                                                                       r"and <= 100"),
    "MIN_SAMPLE_TIME": (_scenario(sample_time=1e-6, duration=0.5), _scenario(sample_time=0.99e-6, duration=0.5),
                        r"must be >= 1e-06"),
    "MAX_SAMPLE_TIME": (_scenario(sample_time=1.0, duration=5.0), _scenario(sample_time=1.0000001, duration=5.0),
                        r"must be >= 1e-06 and <= 1"),
    "MAX_WORKERS": (_pool(L.MAX_WORKERS), _pool(L.MAX_WORKERS + 1), r"from 1 to 64"),
    "MAX_MAXITER": (lambda: check_search(L.MAX_MAXITER, 1, 0), lambda: check_search(L.MAX_MAXITER + 1, 1, 0),
                    r"maxiter = 1001: must be >= 0 and <= 1000"),
    "MAX_POPSIZE": (lambda: check_search(0, L.MAX_POPSIZE, 0), lambda: check_search(0, L.MAX_POPSIZE + 1, 0),
                    r"popsize = 101: must be >= 1 and <= 100"),
    "MAX_SEARCH_SEED": (lambda: check_search(0, 1, L.MAX_SEARCH_SEED), lambda: check_search(0, 1, 2**32),
                        r"seed = 4294967296: must be >= 0 and <= 4294967295"),
    "MAX_BUDGET": (lambda: check_budget(L.MAX_BUDGET), lambda: check_budget(L.MAX_BUDGET + 1), r"<= 10000"),
    "MAX_CAPS": (lambda: frontier_mod._check_caps(range(1, 101)), lambda: frontier_mod._check_caps(range(1, 102)),
                 r"101 caps; at most 100"),
    "MIN_HELD_OUT": (lambda: frontier_mod.frontier_seeds(20, L.MIN_HELD_OUT),
                     lambda: frontier_mod.frontier_seeds(20, L.MIN_HELD_OUT - 1), r"199 seeds: at least 200"),
    "MAX_FLOW_SPEEDS": (lambda: analysis_report._arguments(None, 1, [0.0] * 100, None, False),
                        lambda: analysis_report._arguments(None, 1, [0.0] * 101, None, False), r"at most 100"),
    "MAX_SCENARIO_BYTES": (_file(L.MAX_SCENARIO_BYTES), _file(L.MAX_SCENARIO_BYTES + 1), r"larger than 1048576 bytes"),
    "MAX_KEY_PARTS": (None, _key_parts(33), r"32"),
    "MAX_POSITION": (_changed("trajectory.start", [L.MAX_POSITION]),
                     _changed("trajectory.start", [_up(L.MAX_POSITION)]), r"start\[0\] = 1.0000000000000002: .*<= 1$"),
    "MIN_SEGMENT_DURATION": (_segment(L.MIN_SEGMENT_DURATION), _segment(_down(L.MIN_SEGMENT_DURATION)),
                             r"duration = 9.999999999999997e-07: must be >= 1e-06"),
    "MAX_SEGMENT_DURATION": (_segment(L.MAX_SEGMENT_DURATION), _segment(_up(L.MAX_SEGMENT_DURATION)),
                             r"duration = 1000000.0000000001: .*<= 1e\+06$"),
    "MIN_DENSITY": (_changed("bead.density", L.MIN_DENSITY), _changed("blood.density", _down(L.MIN_DENSITY)),
                    r"blood.density = 0.0009999999999999998: must be >= 0.001"),
    "MAX_DENSITY": (_changed("blood.density", L.MAX_DENSITY), _changed("bead.density", _up(L.MAX_DENSITY)),
                    r"bead.density = 100000.00000000001: .*<= 100000$"),
    "MIN_VISCOSITY": (_changed("blood.viscosity", L.MIN_VISCOSITY), _changed("blood.viscosity", _down(L.MIN_VISCOSITY)),
                      r"viscosity = 9.999999999999997e-07: must be >= 1e-06"),
    "MAX_VISCOSITY": (_changed("blood.viscosity", L.MAX_VISCOSITY), _changed("blood.viscosity", _up(L.MAX_VISCOSITY)),
                      r"viscosity = 1000000.0000000001: .*<= 1e\+06$"),
    "MAX_FLOW_FREQUENCY": (lambda: FlowProfile(frequency=L.MAX_FLOW_FREQUENCY),
                           lambda: FlowProfile(frequency=_up(L.MAX_FLOW_FREQUENCY)),
                           r"frequency = 500000.00000000006: .*<= 500000$"),
}


def test_every_limit_has_a_check():
    assert set(LIMITS) >= set(limits.__all__), sorted(set(limits.__all__) - set(LIMITS))


@pytest.mark.parametrize("name", limits.__all__)
def test_a_limit_is_enforced_at_the_limit_and_one_past(tmp_path, name):
    if name not in LIMITS:
        pytest.fail(f"{name}: no check in LIMITS")
    at, past, message = LIMITS[name]

    def call(f):
        return f(tmp_path) if f.__code__.co_argcount else f()
    if at is not None:
        assert call(at) is not False
    with pytest.raises(MrcontrolError, match=message):
        call(past)


ALLOWED = {   # MIN_/MAX_ names defined with a literal outside mrcontrol.limits: physical bounds, not sizes or counts
    ("blocks/physics.py", "MIN_BEAD_RADIUS"), ("scenario.py", "MIN_TIME_CONSTANT_PERIODS"),
}


def _literal_limits(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]
            if node.value is not None and any(isinstance(n, ast.Constant) for n in ast.walk(node.value)):
                yield from (n for n in names if n.startswith(("MAX_", "MIN_")))


def test_no_module_but_limits_defines_a_limit():
    found = {(str(p.relative_to(PACKAGE)), name) for p in PACKAGE.rglob("*.py") if p.name != "limits.py"
             for name in _literal_limits(p)}
    assert found <= ALLOWED, sorted(found - ALLOWED)


@pytest.mark.parametrize("module, name", [
    ("mrcontrol._validate", "MAX_SEED"), ("mrcontrol.scenario", "MAX_STEPS"), ("mrcontrol.scenario", "MAX_SUBSTEPS"),
    ("mrcontrol.scenario", "MIN_SAMPLE_TIME"), ("mrcontrol.scenario", "MAX_SAMPLE_TIME"),
    ("mrcontrol.studies.sweep", "MAX_MEMBERS"), ("mrcontrol.studies.sweep", "MAX_BATCH_BYTES"),
    ("mrcontrol.studies.frontier", "MIN_HELD_OUT"),
])
def test_the_old_names_still_import(module, name):
    import importlib
    assert getattr(importlib.import_module(module), name) is getattr(limits, name)
