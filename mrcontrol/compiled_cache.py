"""The compiled engine's disk cache: each kernel and schedule numba compiles, kept for the next process.

numba compiles a loop structure's kernels and schedule once per process (about 20 s for the thesis
loop); with this cache a later process loads them in a fraction of that. It is numba's own cache
(``cache=True``: the object code, keyed by the function's bytecode, its closure's values and the
argument types) with two changes:

* **Where:** ``$MRCONTROL_CACHE_DIR``, else ``$XDG_CACHE_HOME/mrcontrol/compiled`` (``~/.cache/...``).
  ``MRCONTROL_CACHE_DIR=""`` turns the cache off.
* **When an entry is stale:** numba's own cache looks only at the compiled function's file, so an edit of
  a function it calls in another file (a kernel's math in :mod:`mrcontrol.blocks.physics`, say) would go
  unseen. Here every entry is stamped with the size and modification time of every file of the
  installed mrcontrol, of the function's own file and of each :func:`~mrcontrol.compiled.jitable`
  function's file, and with numba's version: a change in any of them compiles anew.

* **Processes at once:** a sweep's workers may compile and save at the same time. numba numbers its data
  files from the index it read; here each entry's data file is named by its key's digest and written
  before the index, so an index entry never points at another entry's code.

A cache that cannot be read or written (a read-only home, a damaged or truncated file) is passed over:
the run compiles as if there were none. Entries are pickles, as numba's are: keep the directory private.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import marshal
import os
import pickle
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["CACHE_ENV", "cache_dir", "fingerprint", "cached_njit", "closure_bytes", "schedule_file", "note_jitable"]

#: The environment variable naming the cache's directory ("" turns the cache off).
CACHE_ENV = "MRCONTROL_CACHE_DIR"
#: Files whose stamps every entry carries, besides mrcontrol's own (the jitable functions' files).
_EXTRA_FILES: set[str] = set()
_CLASSES: dict[str, Any] = {}


def cache_dir() -> Path | None:
    """The directory of the compiled engine's disk cache, or None when it is turned off.

    Returns
    -------
    pathlib.Path or None
        ``$MRCONTROL_CACHE_DIR`` (None if set to ""), else ``$XDG_CACHE_HOME/mrcontrol/compiled``, with
        ``~/.cache`` for an unset ``XDG_CACHE_HOME``.

    Examples
    --------
    >>> import os
    >>> os.environ[CACHE_ENV] = ""
    >>> cache_dir() is None
    True
    >>> del os.environ[CACHE_ENV]
    """
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return Path(value) if value else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mrcontrol" / "compiled"


def _stamp(path: str) -> tuple[str, int, int]:
    try:
        st = os.stat(path)
    except OSError:
        return (path, -1, -1)
    return (path, st.st_mtime_ns, st.st_size)


def fingerprint(files: Sequence[str] = ()) -> str:
    """A digest of what a compiled entry depends on beyond its own bytecode and closure.

    Parameters
    ----------
    files : sequence of str
        More files to stamp (the compiled function's own).

    Returns
    -------
    str
        sha256 of the numba version and the path, size and modification time of every
        ``.py`` file of the installed mrcontrol, of ``files`` and of the jitable functions' files.
    """
    return _fingerprint(tuple(sorted(_EXTRA_FILES | set(files))))


@functools.lru_cache(maxsize=256)
def _fingerprint(files: tuple[str, ...]) -> str:
    # once per process and file set: the cache is read at compiles only, and a process compiles a
    # function once, so a file edited while it runs is seen by the next process
    root = Path(__file__).parent                 # the installed mrcontrol package
    stamps = [_stamp(p) for p in sorted(str(p) for p in root.rglob("*.py")) + list(files)]
    return hashlib.sha256(repr((_numba_version(), stamps)).encode()).hexdigest()


def _numba_version() -> str:
    try:
        import numba
    except ImportError:                          # the stamp of a machine without numba (nothing to cache)
        return "no numba"
    return str(numba.__version__)


def _classes() -> dict[str, Any]:
    # numba's cache classes, with mrcontrol's locator (made at the first use: numba is imported only then)
    if _CLASSES:
        return _CLASSES
    from numba.core.caching import CompileResultCacheImpl, FunctionCache, IndexDataCacheFile, _CacheLocator

    class Files(IndexDataCacheFile):
        def save(self, key: Any, data: Any) -> None:
            # numba numbers its data files 1, 2, ... from the index it read, and writes the index before the
            # data: two processes saving two keys at once could leave the index pointing one key at the
            # other's code. Here each key's data file is named by the key's own digest and written before
            # the index, so an index entry always points at its own key's code (a lost entry, when two
            # processes rewrite the index at once, only means compiling it again)
            name = f"{self._index_name[:-4]}.{hashlib.sha256(pickle.dumps(key)).hexdigest()[:24]}.nbc"
            self._save_data(name, data)
            overloads = self._load_index()
            overloads[key] = name
            self._save_index(overloads)

    class Locator(_CacheLocator):
        def __init__(self, py_func: Any, py_file: str) -> None:
            self._lineno = py_func.__code__.co_firstlineno
            self._py_file = py_file
            self._path = str(cache_dir())

        def get_cache_path(self) -> str:
            return self._path

        def get_source_stamp(self) -> str:
            return fingerprint([self._py_file])

        def get_disambiguator(self) -> str:
            return f"{self._lineno}-{hashlib.sha1(self._py_file.encode()).hexdigest()[:12]}"

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            return cls(py_func, py_file)

    class Impl(CompileResultCacheImpl):
        _locator_classes = [Locator]

    class Cache(FunctionCache):
        _impl_class = Impl

        def __init__(self, py_func: Any) -> None:
            super().__init__(py_func)
            self._cache_file = Files(cache_path=self._cache_path, filename_base=self._impl.filename_base,
                                     source_stamp=self._impl.locator.get_source_stamp())

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            try:
                return super().load_overload(sig, target_context)
            except Exception:                    # noqa: BLE001 - a damaged or unreadable entry: compile anew
                return None

        def save_overload(self, sig: Any, data: Any) -> None:
            try:
                super().save_overload(sig, data)
            except Exception:                    # noqa: BLE001 - an unwritable cache: the compile stands
                pass

    _CLASSES["cache"], _CLASSES["files"] = Cache, Files
    return _CLASSES


def cached_njit(numba: Any, f: Callable[..., Any]) -> Any:
    """``numba.njit(f)``, kept in the disk cache when there is one and ``f``'s closure can be keyed.

    Parameters
    ----------
    numba : module
    f : function

    Returns
    -------
    numba dispatcher
    """
    dispatcher = numba.njit(f)
    if cache_dir() is None or closure_bytes(f) is None:
        return dispatcher
    dispatcher._cache = _classes()["cache"](f)
    return dispatcher


def closure_bytes(f: Callable[..., Any]) -> bytes | None:
    """What numba keys a function's cache entry by: its bytecode and its closure's values, pickled.

    Parameters
    ----------
    f : function

    Returns
    -------
    bytes or None
        None when a captured value does not pickle (the function is then compiled, never cached).
    """
    from numba.core.serialize import dumps

    try:
        cells = tuple(c.cell_contents for c in (f.__closure__ or ()))
        return marshal.dumps(f.__code__) + dumps(cells)
    except Exception:                            # noqa: BLE001 - whatever pickling refuses
        return None


def schedule_file(source: str, kernels: Sequence[Callable[..., Any]]) -> str | None:
    """The file name a generated schedule is compiled under: its digest names it in the cache.

    The digest covers the schedule's source and every kernel it calls (their bytecode and closure), so
    two loops whose schedules read alike but whose kernels differ never share an entry. The source is
    written there too, so that numba's messages can show its lines.

    Parameters
    ----------
    source : str
    kernels : sequence of function

    Returns
    -------
    str or None
        None when there is no cache or a kernel's closure cannot be keyed.
    """
    where = cache_dir()
    parts = [closure_bytes(f) for f in kernels]
    if where is None or any(p is None for p in parts):
        return None
    digest = hashlib.sha256(source.encode() + b"".join(parts)).hexdigest()[:32]  # type: ignore[arg-type]
    path = where / f"schedule-{digest}.py"
    try:
        if not path.exists():
            where.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".tmp{os.getpid()}")
            tmp.write_text(source)
            os.replace(tmp, path)
    except OSError:
        return None
    return str(path)


def note_jitable(fn: Callable[..., Any]) -> None:
    """Stamp cache entries with the file of a :func:`~mrcontrol.compiled.jitable` function too.

    Parameters
    ----------
    fn : function
        A function compiled kernels call; a function without a file (a builtin) adds nothing.
    """
    try:
        _EXTRA_FILES.add(inspect.getfile(fn))
    except TypeError:
        pass
