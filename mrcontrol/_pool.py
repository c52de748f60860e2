"""Worker processes that die with their parent and leave the signals to it (private).

:class:`WorkerPool` is the :class:`~concurrent.futures.ProcessPoolExecutor` of every pool mrcontrol
starts itself (``sweep --workers N`` and :func:`~mrcontrol.studies.sweep.sweep`'s local pool):

- its size is checked against :data:`mrcontrol.limits.MAX_WORKERS`, and it starts no more processes
  than it has jobs;
- each worker dies when its parent does, even by ``kill -9``: on Linux the kernel sends it ``SIGKILL``
  (``prctl(PR_SET_PDEATHSIG)``), and everywhere a thread of the worker watches its parent's pid;
- workers ignore Ctrl-C (``SIGINT``) and die quietly of ``SIGTERM``: the parent handles both, and on
  any error or interrupt leaving its ``with`` block it cancels what is pending and kills its workers,
  so one line is printed, never a worker's traceback.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from typing import ParamSpec, TypeVar

from .errors import ParameterError
from .limits import MAX_WORKERS

__all__ = []

_P = ParamSpec("_P")
_T = TypeVar("_T")

#: prctl's option that sets the signal a process gets when its parent dies (linux/prctl.h).
_PR_SET_PDEATHSIG = 1
#: Seconds between two looks of a worker's watch thread at its parent's pid.
_WATCH_INTERVAL = 0.2
#: The signals a worker leaves to its parent.
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def check_workers(workers: int, name: str = "workers") -> int:
    """``workers`` if it is a whole number from 1 to ``MAX_WORKERS``, else a ParameterError naming ``name``.

    Examples
    --------
    >>> check_workers(2)
    2
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ParameterError(f"{name} = {workers!r}: must be a whole number from 1 to {MAX_WORKERS} "
                             "(mrcontrol.limits.MAX_WORKERS)")
    return workers


def default_workers(jobs: int) -> int:
    """One worker per core, at most ``MAX_WORKERS`` and at most ``jobs`` (at least 1).

    Examples
    --------
    >>> default_workers(1)
    1
    """
    return max(1, min(os.cpu_count() or 1, MAX_WORKERS, jobs))


def _set_parent_death_signal():
    """Ask Linux to send this process SIGKILL when its parent dies; True if it took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent):
    """Exit at once when the parent ``parent`` is gone (this process then has another parent)."""
    while os.getppid() == parent:
        time.sleep(_WATCH_INTERVAL)
    os._exit(1)


def _start_worker(parent):
    """Initializer of each worker: leave the signals to the parent, die with it.

    ``parent`` is the pid of the process the worker was forked from, or None (another start method:
    the process that started this one is then taken as the parent).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)   # not the parent's handler, inherited by the fork
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)   # held by the parent while it forked
    parent = os.getppid() if parent is None else parent
    _set_parent_death_signal()
    if os.getppid() != parent:              # the parent died before the kernel was asked to tell us
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), name="mrcontrol-watch-parent", daemon=True).start()


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT and SIGTERM while this block forks; deliver them after it.

    The signals are blocked in this thread (a worker forked now inherits that until it ignores them)
    and, in the main thread, their handlers replaced by one that only takes note (another thread may
    receive them, and Python would raise the interrupt in the fork's own handlers, where it is lost);
    a signal noted is raised again once the handlers are back.
    """
    noted = []
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        handlers = {s: signal.signal(s, lambda signum, frame: noted.append(signum)) for s in _SIGNALS}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS) if hasattr(signal, "pthread_sigmask") else None
    try:
        yield
    finally:
        if old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        for s, handler in handlers.items():
            signal.signal(s, handler)
        for s in dict.fromkeys(noted):
            signal.raise_signal(s)


class WorkerPool(ProcessPoolExecutor):
    """A process pool whose workers die with their parent and never print an interrupt.

    Parameters
    ----------
    workers : int
        Worker processes asked for, 1 to ``MAX_WORKERS``.
    jobs : int, optional
        How many jobs will be submitted, if known: no more than this many processes are started.
    name : str
        The option or argument ``workers`` came from, named in the error.

    Raises
    ------
    ParameterError
        If ``workers`` is not a whole number from 1 to ``MAX_WORKERS``.

    Use it as a context manager: leaving the block normally waits for the work; leaving it by an error
    or an interrupt cancels what is pending and kills the workers at once.
    """

    def __init__(self, workers: int, jobs: int | None = None, name: str = "workers") -> None:
        workers = check_workers(workers, name)
        if jobs is not None:
            workers = max(1, min(workers, jobs))
        forked = multiprocessing.get_start_method() == "fork"
        super().__init__(max_workers=workers, initializer=_start_worker,
                         initargs=(os.getpid() if forked else None,))

    def submit(self, fn: Callable[_P, _T], /, *args: _P.args, **kwargs: _P.kwargs) -> Future[_T]:
        with _signals_held():               # the first submit forks the workers
            return super().submit(fn, *args, **kwargs)

    def kill(self) -> None:
        """Cancel the pending jobs, kill the workers and wait for them to be gone."""
        processes = list((getattr(self, "_processes", None) or {}).values())
        for p in processes:
            with contextlib.suppress(OSError, ValueError):
                p.kill()
        self.shutdown(wait=True, cancel_futures=True)
        for p in processes:
            with contextlib.suppress(OSError, ValueError, AssertionError):
                p.join()

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.shutdown(wait=True)
        else:
            self.kill()
        return False


@contextlib.contextmanager
def executor(workers: int | None, jobs: int | None = None, name: str = "workers") -> Iterator[Executor | None]:
    """The executor of a count of workers: None for None, a thread for 1, a :class:`WorkerPool` above.

    One worker runs in this process (a thread: no pool of one process per core is started). On an
    error or an interrupt what is pending is cancelled (a thread's running job cannot be stopped).

    Parameters
    ----------
    workers : int or None
        Worker processes asked for (None: let the caller choose).
    jobs : int, optional
        How many jobs will be submitted, if known (see :class:`WorkerPool`).
    name : str
        The option or argument ``workers`` came from, named in the error.
    """
    pool: Executor
    if workers is None:
        yield None
        return
    if check_workers(workers, name) > 1:
        with WorkerPool(workers, jobs, name) as pool:
            yield pool
        return
    pool = ThreadPoolExecutor(1)
    try:
        yield pool
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
