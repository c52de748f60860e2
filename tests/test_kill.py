"""Processes under faults: kill -9, Ctrl-C, SIGTERM, a dead worker, too many workers (issue 21).

Whatever kills a run, its output folder is absent (or as it was), none of its worker processes lives
on, the next run into the same place succeeds and leaves no ``.tmp-*``, and what is printed is one line,
never a worker's traceback. The subprocess tests run ``python -m mrcontrol`` in its own process group
and kill it mid-run; their worker pids are read from ``/proc/<pid>/task/*/children`` before the kill.
"""

import ctypes
import glob
import os
import signal
import subprocess
import sys
import time

import pytest

from mrcontrol import _pool
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError
from mrcontrol.limits import MAX_WORKERS

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc, uses prctl")

LONG_RUN = "[simulation]\nduration = 5.0\n"
SWEEP_RUN = "[simulation]\nduration = 20.0\n"   # about 2 s of work: the signals land mid-run
SHORT_RUN = "[simulation]\nduration = 0.02\n"
#: 500 members: two batches of 250, so two workers both have work
GRID = ["--grid", "controller.Gbar=0.0005:0.002:500"]
#: 250 members: one batch, so one of two workers waits for work
ONE_BATCH = ["--grid", "controller.Gbar=0.0005:0.002:250"]
INTERRUPTED = "mrcontrol: interrupted; no output written\n"
WORKER_DIED = ("mrcontrol: error: a worker process died before its work was done (killed, or out of "
               "memory?); no output written\n")


def children(pid):
    """The pids of the children of ``pid`` (every thread's)."""
    kids = set()
    for path in glob.glob(f"/proc/{pid}/task/*/children"):
        try:
            with open(path) as fh:
                kids |= {int(k) for k in fh.read().split()}
        except OSError:
            pass
    return kids


#: The children this process had when the running test started: multiprocessing's resource tracker, which
#: an earlier test on the same pytest-xdist worker started (dask's LocalCluster, say) and which lives as
#: long as the interpreter. The counts below leave them out.
_BEFORE: set = set()


@pytest.fixture(autouse=True)
def _children_before():
    global _BEFORE
    _BEFORE = children(os.getpid())
    yield


def own_children():
    """The children of this process that the running test started."""
    return children(os.getpid()) - _BEFORE


def alive(pid):
    """Whether ``pid`` runs (a zombie waiting to be reaped counts as dead)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in "ZX"
    except OSError:
        return False


def wait_for(condition, timeout):
    """Poll ``condition`` until it is true or ``timeout`` s pass; its last value."""
    end = time.monotonic() + timeout
    while not condition() and time.monotonic() < end:
        time.sleep(0.02)
    return condition()


def tree(root):
    return {os.path.relpath(os.path.join(d, n), root) for d, ds, fs in os.walk(root) for n in ds + fs}


def stages(root):
    return {p for p in tree(root) if ".tmp-" in p}


def _as_from_a_terminal():
    # Ctrl-C reaches the command as it does from a terminal: a shell's background job (a CI runner
    # started with '&', say) inherits SIGINT ignored, and Python then leaves it ignored
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(tmp_path, *args):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-m", "mrcontrol", *args], cwd=tmp_path, env=env,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_as_from_a_terminal)


def stop(proc):
    """Kill what is left of ``proc``'s process group (after a failed test) and reap ``proc``."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:
        pass
    proc.communicate()


def start_sweep(tmp_path, grid=GRID):
    """A ``sweep --workers 2`` started, and its two workers' pids once both exist."""
    (tmp_path / "s.toml").write_text(SWEEP_RUN)
    proc = start(tmp_path, "sweep", "s.toml", *grid, "--workers", "2", "--quiet", "--out", "out")
    assert wait_for(lambda: len(children(proc.pid)) >= 2 or proc.poll() is not None, 120), "no workers"
    workers = children(proc.pid)
    time.sleep(0.3)                          # mid-run: both workers have a batch
    assert proc.poll() is None, proc.communicate()
    return proc, workers


# ---------------------------------------------------------------------------------------------------
# kill -9 of the command: nothing written, no worker left, the next run cleans up
# ---------------------------------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("existing", [False, True], ids=["new out", "existing out"])
def test_kill_9_of_simulate(tmp_path, existing):
    (tmp_path / "s.toml").write_text(LONG_RUN)
    if existing:
        (tmp_path / "out").mkdir()
        (tmp_path / "out" / "metrics.json").write_text("old")
    before = tree(tmp_path)
    proc = start(tmp_path, "simulate", "s.toml", "--out", "out")
    try:
        assert wait_for(lambda: stages(tmp_path) or proc.poll() is not None, 120), "no stage"
        time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        stop(proc)
    assert tree(tmp_path) - stages(tmp_path) == before            # out absent, or as it was
    assert (tmp_path / "out" / "metrics.json").read_text() == "old" if existing else True
    (tmp_path / "short.toml").write_text(SHORT_RUN)
    assert main(["simulate", str(tmp_path / "short.toml"), "--out", str(tmp_path / "out")]) == 0
    assert stages(tmp_path) == set()                              # the killed run's stage removed
    assert (tmp_path / "out" / "metrics.json").read_text() != "old"


@pytest.mark.slow
def test_kill_9_of_sweep_kills_its_workers(tmp_path):
    proc, workers = start_sweep(tmp_path)
    try:
        os.kill(proc.pid, signal.SIGKILL)                         # the parent alone, not its group
        proc.wait()
        assert wait_for(lambda: not any(alive(w) for w in workers), 10), "a worker outlived its parent"
    finally:
        stop(proc)
    assert not (tmp_path / "out").exists()
    assert main(["sweep", str(tmp_path / "s.toml"), "--grid", "controller.Gbar=0.001", "--quiet",
                 "--out", str(tmp_path / "out")]) == 0
    assert stages(tmp_path) == set() and (tmp_path / "out" / "sweep.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("grid, sig, whom, status, err", [
    (GRID, signal.SIGINT, "group", 130, INTERRUPTED),            # Ctrl-C
    (ONE_BATCH, signal.SIGINT, "group", 130, INTERRUPTED),       # Ctrl-C to a waiting worker too
    (GRID, signal.SIGTERM, "group", 130, INTERRUPTED),
    (GRID, signal.SIGTERM, "parent", 130, INTERRUPTED),
    (GRID, signal.SIGKILL, "worker", 2, WORKER_DIED),            # the OOM killer, say
], ids=["Ctrl-C", "Ctrl-C, a worker waiting", "SIGTERM to the group", "SIGTERM to the parent",
        "kill -9 of a worker"])
def test_a_signal_mid_sweep_gives_one_line(tmp_path, grid, sig, whom, status, err):
    proc, workers = start_sweep(tmp_path, grid)
    try:
        if whom == "group":
            os.killpg(proc.pid, sig)
        elif whom == "parent":
            os.kill(proc.pid, sig)
        else:
            os.kill(min(workers), sig)
        _, stderr = proc.communicate(timeout=60)
        assert (proc.returncode, stderr) == (status, err)        # one line, no worker's traceback
        assert wait_for(lambda: not any(alive(w) for w in workers), 10)
    finally:
        stop(proc)
    assert tree(tmp_path) == {"s.toml"}                          # no out, no stage


# ---------------------------------------------------------------------------------------------------
# The pool: its size, its workers' signals, their death with the parent
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("workers", [0, -1, MAX_WORKERS + 1, 10**5, True, 2.0, "2", None])
def test_a_worker_count_out_of_range_is_refused(workers):
    message = rf"workers = {workers!r}: must be a whole number from 1 to {MAX_WORKERS} \(mrcontrol.limits"
    with pytest.raises(ParameterError, match=message.replace("'", ".")):
        _pool.check_workers(workers)
    with pytest.raises(ParameterError, match="--workers = "):
        _pool.WorkerPool(workers, name="--workers")


@pytest.mark.parametrize("workers", [1, MAX_WORKERS])
def test_a_worker_count_in_range_is_kept(workers):
    assert _pool.check_workers(workers) == workers


def test_too_many_workers_refused_before_any_work(tmp_path, capsys, monkeypatch):
    import mrcontrol.studies.sweep as sweeps
    monkeypatch.setattr(sweeps, "sweep", lambda *a, **k: pytest.fail("the sweep ran"))
    (tmp_path / "s.toml").write_text(SHORT_RUN)
    assert main(["sweep", str(tmp_path / "s.toml"), "--grid", "controller.Gbar=0.001", "--workers", "100000",
                 "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == (f"mrcontrol: error: --workers = 100000: must be a whole number from 1 to "
                                       f"{MAX_WORKERS} (mrcontrol.limits.MAX_WORKERS)\n")
    assert tree(tmp_path) == {"s.toml"} and own_children() == set()


@pytest.mark.parametrize("workers, jobs, started", [(8, 1, 1), (3, 2, 2), (2, None, 2), (2, 5, 2)])
def test_no_more_processes_than_jobs(workers, jobs, started):
    with _pool.WorkerPool(workers, jobs) as pool:
        assert pool.submit(abs, -3).result() == 3
        assert len(own_children()) == started
    assert own_children() == set()


def test_the_cli_starts_no_more_processes_than_members(tmp_path, monkeypatch):
    sizes = []
    real = _pool.WorkerPool.__init__
    monkeypatch.setattr(_pool.WorkerPool, "__init__",
                        lambda self, *a, **k: (real(self, *a, **k), sizes.append(self._max_workers))[0])
    (tmp_path / "s.toml").write_text(SHORT_RUN)
    assert main(["sweep", str(tmp_path / "s.toml"), "--grid", "controller.Gbar=0.001,0.002", "--seeds", "2",
                 "--workers", str(MAX_WORKERS), "--quiet", "--out", str(tmp_path / "out")]) == 0
    assert sizes == [4]


def _worker_state():
    """In a worker: its SIGINT and SIGTERM dispositions and its parent-death signal."""
    pdeathsig = ctypes.c_int(0)
    ctypes.CDLL(None).prctl(2, ctypes.byref(pdeathsig), 0, 0, 0)  # PR_GET_PDEATHSIG
    return signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), pdeathsig.value


def test_workers_leave_the_signals_to_their_parent():
    old = signal.signal(signal.SIGTERM, lambda *a: None)     # a parent's handler, which a fork inherits
    try:
        with _pool.WorkerPool(2) as pool:
            state = pool.submit(_worker_state).result()
    finally:
        signal.signal(signal.SIGTERM, old)
    assert state == (signal.SIG_IGN, signal.SIG_DFL, signal.SIGKILL)


def test_an_interrupt_kills_the_workers_at_once():
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with _pool.WorkerPool(2) as pool:
            futures = [pool.submit(time.sleep, 60) for _ in range(4)]
            assert wait_for(lambda: len(own_children()) == 2, 30)
            workers = own_children()
            raise KeyboardInterrupt
    assert time.monotonic() - t0 < 30 and not any(alive(w) for w in workers)
    assert all(f.done() for f in futures) and own_children() == set()


def _orphan(prctl):
    """Fork a grandchild that starts as a worker then outlives its parent; its pid (via a pipe)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                              # the parent to be: fork the worker, then die at once
        try:
            if os.fork() == 0:
                try:
                    if not prctl:
                        _pool._set_parent_death_signal = lambda: False
                    _pool._start_worker(os.getppid())
                    os.write(w, str(os.getpid()).encode())
                    os.close(w)
                    time.sleep(60)
                finally:
                    os._exit(0)
            time.sleep(0.5)
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r) as fh:
        worker = int(fh.read() or 0)
    os.waitpid(pid, 0)
    return worker


@pytest.mark.parametrize("prctl", [True, False], ids=["PR_SET_PDEATHSIG", "the watch thread"])
def test_a_worker_dies_with_its_parent(prctl):
    worker = _orphan(prctl)
    assert worker and wait_for(lambda: not alive(worker), 5)


def test_a_worker_whose_parent_died_before_it_started_exits():
    pid = os.fork()
    if pid == 0:
        try:
            _pool._start_worker(os.getppid() + 10**6)     # not its parent: the parent died, say
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 1


def test_the_sweeps_own_pool_is_a_worker_pool(monkeypatch):
    import mrcontrol as mr
    import mrcontrol.studies.sweep as sweeps
    sizes = []
    real = _pool.WorkerPool.__init__
    monkeypatch.setattr(_pool.WorkerPool, "__init__",
                        lambda self, *a, **k: (real(self, *a, **k), sizes.append(self._max_workers))[0])
    monkeypatch.setattr(sweeps, "POOL_THRESHOLD", 0)           # every sweep starts its own pool
    table = mr.sweep(mr.Scenario().updated({"simulation.duration": 0.02}), {"controller.Gbar": [1e-3, 2e-3]})
    assert len(table) == 2 and sizes == [1]                    # one batch: one process
    assert own_children() == set()


@pytest.mark.parametrize("cores, jobs, expected", [(1000, 10**4, MAX_WORKERS), (4, 10**4, 4), (4, 3, 3),
                                                   (None, 5, 1), (8, 0, 1)])
def test_the_default_worker_count(monkeypatch, cores, jobs, expected):
    monkeypatch.setattr(os, "cpu_count", lambda: cores)
    assert _pool.default_workers(jobs) == expected
