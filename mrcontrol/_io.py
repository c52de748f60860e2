"""Outputs written whole or not at all (private).

One file is written to a temporary file beside it, then renamed (:func:`atomic_path`). The files of one
command are staged in a temporary folder and moved in once all of them are written (:func:`output_dir`):
a new output folder is the staged folder renamed; into an existing one the staged files are merged all or
nothing. Files and folders get the modes that the process's umask gives, like any file that ``open``
creates.

Every temporary file or folder is named ``.tmp-<name>-<random>`` after what it becomes, and holds an
exclusive ``flock`` for the life of its run, so that a run killed with ``kill -9`` leaves something both
recognisable and unlocked: the next write of the same name removes it, and never one whose run goes on.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterator
from types import ModuleType
from typing import Any

from .errors import ParameterError

fcntl: ModuleType | None
try:
    import fcntl
except ImportError:                          # not POSIX: no locks, so stale temporaries are left alone
    fcntl = None

__all__ = []

#: The characters of tempfile's random part of a name (at least six of them follow the prefix).
_RANDOM = r"[a-z0-9_]{6,}"
#: Bytes of the target's name kept in a temporary name (a name may have 255 bytes at most).
_NAME_BYTES = 64


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _prefix(name):
    """``.tmp-<name>-``, with ``name`` cut to ``_NAME_BYTES`` bytes."""
    return f".tmp-{os.fsdecode(os.fsencode(name)[:_NAME_BYTES])}-"


def _lock(fd):
    """Take the exclusive lock of ``fd`` without waiting; False if another process holds it."""
    if fcntl is None:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            return False
        raise
    return True


def _same(fd, path):
    """Whether ``path`` (not followed if a link) is still the file open as ``fd``."""
    try:
        a, b = os.fstat(fd), os.lstat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _open_locked(path):
    """A descriptor of ``path`` holding its lock, or None if another run holds it or it went away."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    if _lock(fd) and _same(fd, path):
        return fd
    os.close(fd)
    return None


def clean_stale(directory: str, name: str, suffix: str = "") -> None:
    """Remove the temporaries ``.tmp-<name>-*<suffix>`` in ``directory`` that no running process locks.

    They are what a killed run left: a run holds the lock of each of its temporaries as long as it
    lives (its forked workers too), and the lock goes with the last process that held it.

    Parameters
    ----------
    directory : str
        The folder to clean (nothing happens if it cannot be listed).
    name : str
        The name the temporaries were made for (an output file's or folder's).
    suffix : str
        Their suffix.
    """
    if fcntl is None:
        return
    pattern = re.compile(re.escape(_prefix(name)) + _RANDOM + re.escape(suffix))
    try:
        entries = os.listdir(directory)
    except OSError:
        return
    for entry in entries:
        if not pattern.fullmatch(entry):
            continue
        path = os.path.join(directory, entry)
        fd = _open_locked(path)
        if fd is None:
            continue
        try:
            if stat.S_ISDIR(os.fstat(fd).st_mode):
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.remove(path)
        finally:
            os.close(fd)


def _locked_temp(make, path):
    """Make a temporary with ``make()`` (returns its path) and lock it; retried if a cleaner took it."""
    for _ in range(100):
        tmp = make()
        fd = _open_locked(tmp)
        if fd is not None:
            return tmp, fd
    raise OSError(errno.EAGAIN, "cannot make a temporary file beside the output", path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is removed.

    The temporary is ``.tmp-<name>-<random><suffix>``, locked while this runs; ones of the same name that
    a killed run left are removed first (see :func:`clean_stale`).
    """
    path = os.fsdecode(os.fspath(path))
    directory, name = os.path.split(os.path.abspath(path))
    clean_stale(directory, name, suffix)

    def make():
        fd, tmp = tempfile.mkstemp(prefix=_prefix(name), suffix=suffix, dir=directory)
        os.close(fd)
        return tmp

    tmp, fd = _locked_temp(make, path)
    try:
        os.chmod(tmp, 0o666 & ~_umask())      # mkstemp makes 0600; a plain open() would respect the umask
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)
        os.close(fd)


# ---------------------------------------------------------------------------------------------------
# The output folder
# ---------------------------------------------------------------------------------------------------

def _target(path):
    """The output folder's real path (links followed), refused if it cannot be a folder."""
    path = os.fsdecode(os.fspath(path))
    if not path:
        raise ParameterError("output folder '': an empty path names no folder (use '.' for the current one)")
    real = os.path.realpath(path)
    try:
        info = os.stat(real)
    except (FileNotFoundError, NotADirectoryError):    # missing, or a file in the way (found by _home)
        return real
    except OSError as exc:                  # a loop of links, a name too long, …
        raise OSError(exc.errno, f"cannot use the output folder ({exc.strerror})", path) from None
    if not stat.S_ISDIR(info.st_mode):
        raise NotADirectoryError(errno.ENOTDIR, "the output folder's name is taken by a file", path)
    return real


def _home(target):
    """The existing folder to stage in: ``target`` itself if it exists, else its nearest existing ancestor.

    Raises
    ------
    OSError
        If a file is in the way, or the folder cannot be written.
    """
    home = target
    while not os.path.lexists(home):
        home = os.path.dirname(home)
    if not os.path.isdir(home):
        raise NotADirectoryError(errno.ENOTDIR, "cannot make the output folder, a file is in the way", home)
    if not os.access(home, os.W_OK | os.X_OK):
        what = "the output folder" if home == target else "the folder that would hold the output folder"
        raise PermissionError(errno.EACCES, f"cannot write to {what}", home)
    return home


def _plan(stage, target):
    """The renames ``(staged, destination)`` that merge ``stage`` into the folder ``target``.

    A staged folder whose destination is a folder is merged into it; anything else replaces its
    destination, which must then be of the same kind (a file, or missing).

    Raises
    ------
    OSError
        At the first destination of another kind, or in a folder that cannot be written; nothing moved.
    """
    if not os.access(target, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, "cannot write to the output folder", target)
    moves = []
    for name in sorted(os.listdir(stage)):
        src, dst = os.path.join(stage, name), os.path.join(target, name)
        staged_dir = os.path.isdir(src)
        if staged_dir and os.path.isdir(dst) and not os.path.islink(dst):
            moves += _plan(src, dst)
            continue
        if staged_dir and os.path.lexists(dst):
            raise NotADirectoryError(errno.ENOTDIR, "an output folder's name is taken by a file or link", dst)
        if not staged_dir and os.path.isdir(dst):
            raise IsADirectoryError(errno.EISDIR, "an output file's name is taken by a folder", dst)
        moves.append((src, dst))
    return moves


def _rename_all(moves, aside):
    """Do the renames ``moves``, each old destination first renamed into ``aside``; all or none.

    If one fails, the renames done are undone in reverse order (the old versions put back) and the
    error is raised.
    """
    done = []
    try:
        for i, (src, dst) in enumerate(moves):
            if os.path.lexists(dst):
                old = os.path.join(aside, str(i))
                os.rename(dst, old)
                done.append((dst, old))
            os.rename(src, dst)
            done.append((src, dst))
    except BaseException:
        for src, dst in reversed(done):
            with contextlib.suppress(OSError):
                os.rename(dst, src)
        raise


def _merge(stage, target):
    """Merge the staged outputs into the existing folder ``target``, all or nothing."""
    moves = _plan(stage, target)
    aside = tempfile.mkdtemp(prefix=".old-", dir=stage)  # made after the plan: not one of the outputs
    _rename_all(moves, aside)


def _make_folder(stage, target, home):
    """Rename ``stage`` to the new folder ``target``, making its missing parents; all or nothing."""
    made = []
    try:
        parent = os.path.dirname(target)
        missing = []
        while parent != home and not os.path.lexists(parent):
            missing.append(parent)
            parent = os.path.dirname(parent)
        for folder in reversed(missing):
            os.mkdir(folder)
            made.append(folder)
        os.chmod(stage, 0o777 & ~_umask())
        os.rename(stage, target)
    except BaseException:
        for folder in reversed(made):
            with contextlib.suppress(OSError):
                os.rmdir(folder)
        raise


@contextlib.contextmanager
def output_dir(path: str | os.PathLike[str]) -> Iterator[str]:
    """Stage the output folder ``path``: yield a new temporary folder to write into.

    ``path`` may be a link (it is followed) or missing, its missing parents too. Where the outputs will
    go is checked first, so a place that cannot be written is found before any work, but no folder is
    made until the outputs are ready. On success they appear in ``path`` at once: a new ``path`` is the
    staged folder renamed (its missing parents made then); into an existing one the staged files are
    merged all or nothing, each renamed over its old version, after every destination is checked. On
    an error or an interrupt the stage is removed and ``path`` is left as it was.

    The stage ``.tmp-<name>-<random>`` lies in ``path`` if it exists, else in its nearest existing
    ancestor, and holds a lock while the run lasts; stages that killed runs left there are removed.

    Raises
    ------
    OSError
        If ``path`` is not a folder, a file is in the way of making it, it or the folder that would hold
        it cannot be written, an output's name is taken by something of another kind (after the work;
        nothing moved), or a rename fails (everything put back).
    ParameterError
        If ``path`` is empty.
    """
    target = _target(path)
    home = _home(target)
    name = os.path.basename(target)
    clean_stale(home, name)
    if home == target:                      # and the stages of runs made when it did not exist yet
        clean_stale(os.path.dirname(target), name)
    stage, fd = _locked_temp(lambda: tempfile.mkdtemp(prefix=_prefix(name), dir=home), target)
    try:
        yield stage
        if os.path.isdir(target):
            _merge(stage, target)
        else:
            _make_folder(stage, target, home)
    finally:
        if _same(fd, stage):
            shutil.rmtree(stage, ignore_errors=True)
        os.close(fd)


def write_text(path: str | os.PathLike[str], text: str) -> str | os.PathLike[str]:
    """Write ``text`` to ``path`` whole or not at all."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
    return path


def write_bytes(path: str | os.PathLike[str], data: bytes, suffix: str = "") -> str | os.PathLike[str]:
    """Write ``data`` to ``path`` whole or not at all (``suffix``: the temporary file's, as the target's)."""
    with atomic_path(path, suffix=suffix) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return path


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(obj: Any) -> str:
    """JSON text of ``obj`` with numpy scalars made plain and NaN/inf written as null."""
    return json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike[str], obj: Any) -> str | os.PathLike[str]:
    """Write ``obj`` as JSON to ``path`` whole or not at all."""
    return write_text(path, to_json(obj))


def printable_name(name: str | bytes | os.PathLike[str]) -> str:
    """A file name as text: bytes that are not UTF-8 (kept by Python as surrogates) shown as U+FFFD.

    Parameters
    ----------
    name : str, bytes or path-like
        The name as the user gave it.

    Returns
    -------
    str

    Examples
    --------
    >>> printable_name(b"caf\\xe9.toml"), printable_name("caf\\udce9.toml")
    ('caf\ufffd.toml', 'caf\ufffd.toml')
    """
    return os.fsencode(name).decode("utf-8", errors="replace")


def pandas_module() -> ModuleType:
    """pandas, or an ImportError that names the extra that installs it (``mrcontrol[tables]``)."""
    try:
        import pandas
    except ImportError as exc:
        raise ImportError("to_pandas() needs pandas: pip install 'mrcontrol[tables]'") from exc
    return pandas
