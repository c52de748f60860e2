"""Outputs written whole or not at all (private).

One file is written to a temporary file beside it, then renamed (:func:`atomic_path`). The files of one
command are staged in a temporary folder beside the output folder and moved in once all of them are
written (:func:`output_dir`). Files and folders get the modes that the process's umask gives, like any
file that ``open`` creates.
"""

import contextlib
import json
import math
import os
import shutil
import tempfile

__all__ = []


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path, suffix=""):
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is removed."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=directory)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())          # mkstemp makes 0600; a plain open() would respect the umask
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _merge(stage, target):
    # Move the staged files into an existing folder, sub-folders merged; each move is a rename.
    for name in sorted(os.listdir(stage)):
        src, dst = os.path.join(stage, name), os.path.join(target, name)
        if os.path.isdir(src) and os.path.isdir(dst):
            _merge(src, dst)
        else:
            os.replace(src, dst)


@contextlib.contextmanager
def output_dir(path):
    """Stage the output folder ``path``: yield a new temporary folder beside it to write into.

    The folder is made first, so an output place that cannot be written is found before any work. On
    success the staged files appear in ``path`` at once: a new ``path`` is the staged folder renamed;
    into an existing one each file is renamed over its old version. On an error or an interrupt the
    stage is removed and ``path`` is left as it was.

    Raises
    ------
    OSError
        If ``path`` is not a folder, or its parent cannot be written.
    """
    path = os.path.abspath(os.fspath(path))
    parent = os.path.dirname(path)
    try:
        os.makedirs(parent, exist_ok=True)
    except FileExistsError:
        raise NotADirectoryError(20, "cannot make the output folder, a file is in the way", parent) from None
    if os.path.exists(path) and not os.path.isdir(path):
        raise NotADirectoryError(20, "not a folder", path)
    if os.path.isdir(path) and not os.access(path, os.W_OK | os.X_OK):
        raise PermissionError(13, "cannot write to the output folder", path)
    stage = tempfile.mkdtemp(prefix=f".tmp-{os.path.basename(path)}-", dir=parent)
    try:
        yield stage
        if os.path.isdir(path):
            _merge(stage, path)
        else:
            os.chmod(stage, 0o777 & ~_umask())
            os.rename(stage, path)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_text(path, text):
    """Write ``text`` to ``path`` whole or not at all."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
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


def to_json(obj):
    """JSON text of ``obj`` with numpy scalars made plain and NaN/inf written as null."""
    return json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n"


def write_json(path, obj):
    """Write ``obj`` as JSON to ``path`` whole or not at all."""
    return write_text(path, to_json(obj))


def pandas_module():
    """pandas, or an ImportError that names the extra that installs it (``mrcontrol[tables]``)."""
    try:
        import pandas
    except ImportError as exc:
        raise ImportError("to_pandas() needs pandas: pip install 'mrcontrol[tables]'") from exc
    return pandas
