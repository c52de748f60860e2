"""The compiled engine's disk cache (mrcontrol.compiled_cache): a later process loads what an earlier one
compiled and gets the same bits; a damaged, unwritable or turned-off cache only means compiling anew; and
an entry is stale when any file of mrcontrol, or the kernel's own, changes."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mrcontrol import compiled_cache as cc

#: One process: the LTI loop of tests/test_compiled.py run compiled; prints the engine, the run's bits
#: and the schedule's and kernels' disk-cache hits and misses.
SCRIPT = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {tests!r})
    import numpy as np
    import mrcontrol as mr
    from mrcontrol import compiled as C
    from test_compiled import T, _lti_loop
    loop = _lti_loop()
    U = np.random.default_rng(3).normal(size=(2, 4, len(T)))
    res = mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=U, engine="compiled")
    hits = misses = 0
    run_hits = run_misses = 0
    for key, v in C._CACHE.items():
        for d in (v.values() if isinstance(v, dict) else [v]):
            h, m = sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())
            hits, misses = hits + h, misses + m
            if isinstance(key, tuple) and key[0] == "run":
                run_hits, run_misses = run_hits + h, run_misses + m
    print(json.dumps({{"engine": res.engine, "y": res.signals["y"].tobytes().hex(),
                      "hits": hits, "misses": misses, "run_hits": run_hits, "run_misses": run_misses}}))
""")


def _run(cache):
    env = {**os.environ, cc.CACHE_ENV: str(cache)}
    script = SCRIPT.format(tests=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_later_process_loads_every_compiled_function_and_gets_the_same_bits(tmp_path):
    pytest.importorskip("numba")
    first, second = _run(tmp_path), _run(tmp_path)
    assert first["engine"] == second["engine"] == "compiled"
    assert first["hits"] == 0 and first["misses"] > 0
    assert second["misses"] == 0 and second["run_hits"] == 1      # nothing compiled: the schedule loaded
    assert second["y"] == first["y"]
    assert len(list(tmp_path.glob("schedule-*.py"))) == 1          # the schedule's source, for numba's messages
    # damaged entries (every object file and index cut short) are passed over: compiled anew, same bits
    for f in list(tmp_path.glob("*.nbc")) + list(tmp_path.glob("*.nbi")):
        f.write_bytes(f.read_bytes()[:7])
    third = _run(tmp_path)
    assert third["engine"] == "compiled" and third["y"] == first["y"] and third["hits"] == 0
    assert third["run_misses"] == 1


@pytest.mark.slow
def test_an_unwritable_cache_only_means_compiling(tmp_path):
    pytest.importorskip("numba")
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    res = _run(blocker / "cache")            # cannot be made: its parent is a file
    assert res["engine"] == "compiled" and res["hits"] == 0 and res["misses"] > 0


@pytest.mark.parametrize(("value", "expected"), [
    ("", None),
    ("relative/dir", Path("relative/dir")),
])
def test_the_cache_directory_comes_from_the_environment(monkeypatch, value, expected):
    monkeypatch.setenv(cc.CACHE_ENV, value)
    assert cc.cache_dir() == expected


def test_without_the_variable_the_cache_is_under_the_users_cache_home(monkeypatch, tmp_path):
    monkeypatch.delenv(cc.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cc.cache_dir() == tmp_path / "mrcontrol" / "compiled"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cc.cache_dir() == Path.home() / ".cache" / "mrcontrol" / "compiled"


def test_the_fingerprint_changes_with_a_files_size_or_time_and_with_mrcontrols_files(tmp_path):
    f = tmp_path / "kernel.py"
    f.write_text("x = 1\n")
    a = cc.fingerprint([str(f)])
    assert cc.fingerprint([str(f)]) == a != cc.fingerprint([])
    cc._fingerprint.cache_clear()
    f.write_text("x = 10\n")                                  # another size
    b = cc.fingerprint([str(f)])
    assert b != a
    cc._fingerprint.cache_clear()
    os.utime(f, ns=(1, 1))                                     # the same size, another time
    assert cc.fingerprint([str(f)]) != b
    cc._fingerprint.cache_clear()
    missing = cc.fingerprint([str(tmp_path / "gone.py")])     # a file that is not there still stamps
    assert missing != cc.fingerprint([])


class _Unpicklable:
    def __reduce__(self):
        raise TypeError("not picklable")


def _kernel(gain):
    def output(t, x, u, p):
        return gain * u
    return output


def test_a_schedule_that_reads_alike_but_calls_other_kernels_gets_another_entry(monkeypatch, tmp_path):
    pytest.importorskip("numba")
    monkeypatch.setenv(cc.CACHE_ENV, str(tmp_path))
    src = "def run(u):\n    return out0(0.0, None, u, None)\n"
    two, three = cc.schedule_file(src, [_kernel(2.0)]), cc.schedule_file(src, [_kernel(3.0)])
    assert two != three and cc.schedule_file(src, [_kernel(2.0)]) == two
    assert Path(two).read_text() == src
    unkeyable = _kernel(_Unpicklable())         # its closure cannot be keyed: compiled, never cached
    assert cc.closure_bytes(unkeyable) is None and cc.schedule_file(src, [unkeyable]) is None
    monkeypatch.setenv(cc.CACHE_ENV, "")
    assert cc.schedule_file(src, [_kernel(2.0)]) is None


def test_two_processes_saving_two_keys_at_once_never_point_one_at_the_others_code(tmp_path, monkeypatch):
    # process B read the index before process A wrote it, and writes it after: A's entry is lost (it only
    # compiles again), and B's entry points at B's code, never at A's
    pytest.importorskip("numba")
    files = cc._classes()["files"]
    a, b = (files(cache_path=str(tmp_path), filename_base="kernel-1.py311", source_stamp="stamp") for _ in "ab")
    monkeypatch.setattr(b, "_load_index", lambda: {})                 # B's stale read
    a.save("key A", "code of A")
    b.save("key B", "code of B")
    fresh = files(cache_path=str(tmp_path), filename_base="kernel-1.py311", source_stamp="stamp")
    assert fresh.load("key B") == "code of B" and fresh.load("key A") is None
    assert len(list(tmp_path.glob("kernel-1.py311.*.nbc"))) == 2       # one data file per key
    fresh.save("key A", "code of A")                                   # compiled again: both entries now
    assert (fresh.load("key A"), fresh.load("key B")) == ("code of A", "code of B")
    stale = files(cache_path=str(tmp_path), filename_base="kernel-1.py311", source_stamp="another")
    assert stale.load("key A") is None                                 # another stamp: nothing is fresh
