"""Which engine a run uses when it is not given ``engine=``: ``$MRCONTROL_ENGINE`` (mrcontrol.engine.
default_engine), which the studies' ``--engine`` sets for their own process and its workers, and the
line a study prints when it ran on the compiled engine."""

import sys

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import engine as eng
from mrcontrol.cli import main
from mrcontrol.compiled import numba_version
from mrcontrol.compiled_cache import CACHE_ENV, cache_dir
from mrcontrol.errors import ParameterError


@pytest.mark.parametrize(("value", "expected"), [
    (None, "numpy"),
    ("", "numpy"),
    ("numpy", "numpy"),
    ("compiled", "compiled"),
])
def test_the_default_engine_is_the_environments(monkeypatch, value, expected):
    if value is None:
        monkeypatch.delenv(eng.ENGINE_ENV, raising=False)
    else:
        monkeypatch.setenv(eng.ENGINE_ENV, value)
    assert eng.default_engine() == expected


@pytest.mark.parametrize("value", ["Compiled", "numba", "numpy ", "\udcff", "1e300"])
def test_another_value_of_the_variable_is_refused_naming_it(monkeypatch, value):
    monkeypatch.setenv(eng.ENGINE_ENV, value)
    with pytest.raises(ParameterError, match=r"^MRCONTROL_ENGINE = .*: must be one of 'numpy', 'compiled'"):
        eng.default_engine()


def test_simulate_follows_the_variable(monkeypatch):
    seen = []
    real = eng.run_plan

    def spy(*args, **kwargs):
        seen.append(args[8])                    # run_plan(plan_, x0, times, names, sel, groups, params, inputs, engine)
        return real(*args[:8], "numpy", *args[9:], **kwargs)

    monkeypatch.setattr(eng, "run_plan", spy)
    sc = mr.Scenario().updated({"simulation.duration": 0.02})
    monkeypatch.setenv(eng.ENGINE_ENV, "compiled")
    mr.simulate(sc)
    monkeypatch.setenv(eng.ENGINE_ENV, "numpy")
    mr.simulate(sc)
    assert seen == ["compiled", "numpy"]


@pytest.mark.slow
def test_batch_response_follows_the_variable(monkeypatch):
    pytest.importorskip("numba")
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from test_compiled import T, _lti_loop

    loop = _lti_loop()
    monkeypatch.setenv(eng.ENGINE_ENV, "compiled")
    fast = mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=np.ones((2, len(T))))
    monkeypatch.setenv(eng.ENGINE_ENV, "numpy")
    slow = mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=np.ones((2, len(T))))
    assert (fast.engine, slow.engine) == ("compiled", "numpy")
    np.testing.assert_allclose(fast.signals["y"], slow.signals["y"], rtol=1e-12)


def test_a_study_on_the_numpy_engine_prints_as_before_and_restores_the_variable(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(eng.ENGINE_ENV, raising=False)
    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.05\n')
    assert main(["sweep", str(f), "--grid", "controller.Kd=10,20", "--out", str(tmp_path / "o"), "--quiet",
                 "--engine", "numpy", "--workers", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 and lines[0].startswith("2 runs (0 diverged) -> ")
    assert eng.ENGINE_ENV not in __import__("os").environ


def test_a_bad_variable_or_a_missing_numba_is_refused_in_one_line_before_any_run(tmp_path, capsys, monkeypatch):
    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.05\n')
    args = ["sweep", str(f), "--grid", "controller.Kd=10,20", "--out", str(tmp_path / "o"), "--quiet"]
    monkeypatch.setenv(eng.ENGINE_ENV, "fast")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err == "mrcontrol: error: MRCONTROL_ENGINE = 'fast': must be one of 'numpy', 'compiled' (or unset: numpy)\n"
    monkeypatch.setitem(sys.modules, "numba", None)            # import numba raises ImportError
    assert main(args + ["--engine", "compiled"]) == 2
    assert capsys.readouterr().err == ("mrcontrol: error: the compiled engine needs numba: "
                                       "pip install 'mrcontrol[compiled]'\n")
    assert not (tmp_path / "o").exists()
    assert __import__("os").environ[eng.ENGINE_ENV] == "fast"   # the variable as it was


@pytest.mark.slow
def test_a_sweep_on_the_compiled_engine_gives_the_numpy_sweeps_numbers(tmp_path, capsys, monkeypatch):
    pytest.importorskip("numba")
    monkeypatch.delenv(eng.ENGINE_ENV, raising=False)
    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.3\n[sensor]\nnoise = "uniform"\n')
    tables = {}
    for engine in ("numpy", "compiled"):
        out = tmp_path / engine
        assert main(["sweep", str(f), "--grid", "controller.Gbar=0.0002,0.0004", "--seeds", "2", "--out",
                     str(out), "--quiet", "--engine", engine, "--workers", "1"]) == 0
        lines = capsys.readouterr().out.splitlines()
        said = [line for line in lines if line.startswith("engine: ")]
        assert said == ([] if engine == "numpy" else
                        [f"engine: compiled (numba {numba_version()}, disk cache {cache_dir()})"])
        tables[engine] = np.genfromtxt(out / "sweep.csv", delimiter=",", names=True)
    a, b = tables["numpy"], tables["compiled"]
    assert a.dtype.names == b.dtype.names and len(a) == 4
    for name in a.dtype.names:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-10, atol=1e-15, err_msg=name)


@pytest.mark.slow
def test_two_workers_compiling_two_structures_at_once_into_one_cache_give_the_numpy_sweep(tmp_path):
    # two RK4 sub-step counts: two structures, two chunks, one per worker, each compiling closures of the
    # same kernel code with other constants into the same empty cache at the same time; then once more,
    # loading from that cache
    pytest.importorskip("numba")
    import os
    import subprocess

    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.2\n[sensor]\nnoise = "uniform"\n')
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k != eng.ENGINE_ENV}
    env[CACHE_ENV] = str(cache)
    tables = []
    for engine in ("numpy", "compiled", "compiled"):
        out = tmp_path / f"out{len(tables)}"
        cmd = [sys.executable, "-m", "mrcontrol", "sweep", str(f), "--grid", "simulation.substeps=3,4",
               "--grid", "controller.Gbar=0.0002,0.0004", "--out", str(out), "--quiet", "--engine", engine,
               "--workers", "2"]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
        assert ("engine: compiled" in done.stdout) == (engine == "compiled")
        tables.append(np.genfromtxt(out / "sweep.csv", delimiter=",", names=True))
    for t in tables[1:]:
        for name in tables[0].dtype.names:
            np.testing.assert_allclose(t[name], tables[0][name], rtol=1e-10, atol=1e-15, err_msg=name)
    updates = list(cache.glob("plant.plant_kernel.locals.update-*.nbc"))
    assert len(updates) >= 2                   # one entry per sub-step count, neither pointing at the other's


def _refusing(*args, **kwargs):
    from mrcontrol.compiled import NotCompiled
    raise NotCompiled("block 'ctrl': its output does not compile (a reason)")


def test_simulate_prints_the_fallback_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(eng, "run_compiled", _refusing)
    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.02\n')
    assert main(["simulate", str(f), "--out", str(tmp_path / "o"), "--engine", "compiled"]) == 0
    assert capsys.readouterr().err == ("mrcontrol: ran numpy (the compiled engine fell back: block 'ctrl': its "
                                       "output does not compile (a reason))\n")


def test_a_study_names_each_fallback_once_on_its_engine_line(tmp_path, capsys, monkeypatch):
    import mrcontrol.compiled as compiled
    monkeypatch.setattr(eng, "run_compiled", _refusing)
    monkeypatch.setattr(compiled, "numba_version", lambda: "0.0")
    monkeypatch.delenv(eng.ENGINE_ENV, raising=False)
    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.05\n')
    assert main(["sweep", str(f), "--grid", "controller.Kd=10,20,30", "--out", str(tmp_path / "o"), "--quiet",
                 "--engine", "compiled", "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines()[-1] == (
        f"engine: compiled (numba 0.0, disk cache {cache_dir()}); mrcontrol: ran numpy (the compiled engine fell "
        "back: block 'ctrl': its output does not compile (a reason))")
    assert captured.err == ""
