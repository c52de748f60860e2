"""The output folder under faults: whole or nothing, no stray folder, no temporary left (issue 21).

Every case of ``--out`` below either succeeds or is refused in one line with exit 2, and the files
afterwards are exactly the ones listed: nothing mixed from two runs, no ``.tmp-*`` left, no parent
folder made by a refused run, and a refusal that can be known before the work comes before it.
"""

import errno
import fcntl
import json
import os
import re

import pytest

import mrcontrol.single_run as simulation
from mrcontrol import _io
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError

OUTPUTS = ("metrics.json", "plot.png", "timeseries.csv")
SCENARIO = "[simulation]\nduration = 0.02\n"
BAD_SCENARIO = "[controller]\nGbarr = 1.0\n"


def tree(root):
    """Every entry under ``root``: ``dir/``, ``file``, ``link@target``, by path relative to ``root``."""
    entries = set()
    for entry in os.scandir(root):
        rel = os.path.relpath(entry.path, root)
        if entry.is_symlink():
            entries.add(f"{rel}@{os.readlink(entry.path)}")
        elif entry.is_dir():
            entries.add(rel + "/")
            entries |= {os.path.join(rel, e) for e in tree(entry.path)}
        else:
            entries.add(rel)
    return entries


def outs(folder):
    return {folder + "/"} | {f"{folder}/{name}" for name in OUTPUTS}


def _write(path, text="mine"):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as fh:
        fh.write(text)


def _deny(*paths):
    """A setup step: os.access says these folders cannot be written (tests run as root, too)."""
    def setup(tmp, monkeypatch):
        denied = {os.path.realpath(os.path.join(tmp, p)) for p in paths}
        for p in denied:
            os.makedirs(p, exist_ok=True)
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: os.path.realpath(p) not in denied
                            and real(p, mode, **kw))
    return setup


def _steps(*steps):
    def setup(tmp, monkeypatch):
        for step in steps:
            step(tmp, monkeypatch)
    return setup


def _file(rel, text="mine"):
    return lambda tmp, mp: _write(os.path.join(tmp, rel), text)


def _folder(rel):
    return lambda tmp, mp: os.makedirs(os.path.join(tmp, rel))


def _link(rel, target):
    return lambda tmp, mp: os.symlink(target, os.path.join(tmp, rel))


def _bad_scenario(tmp, mp):
    _write(os.path.join(tmp, "s.toml"), BAD_SCENARIO)


STALE = (".tmp-out-abc12345", "out/.tmp-out-zz99yy88", ".tmp-out-q1w2e3r4/x")   # what kill -9 left
NOT_OURS = (".tmp-outx-abcdefgh", ".tmp-out-ab", "out/.tmp-out-keep-me", ".tmp-out-abc12345.bak")

# id, setup, cwd, --out, exit status, stderr (a regex), the files after (besides s.toml), kept, ran
CASES = [
    ("new", None, ".", "out", 0, None, outs("out"), {}, True),
    ("missing parents", None, ".", "a/b/out", 0, None, {"a/", "a/b/"} | outs("a/b/out"), {}, True),
    ("existing, merged", _steps(_file("out/notes.txt"), _file("out/metrics.json", "old")), ".", "out", 0,
     None, outs("out") | {"out/notes.txt"}, {"out/notes.txt": "mine"}, True),
    ("a folder where plot.png goes", _steps(_folder("out/plot.png"), _file("out/timeseries.csv", "old")),
     ".", "out", 2, r"an output file's name is taken by a folder: .*/out/plot\.png$",
     {"out/", "out/plot.png/", "out/timeseries.csv"}, {"out/timeseries.csv": "old"}, True),
    ("a full folder where metrics.json goes", _steps(_file("out/metrics.json/x"), _file("out/plot.png", "old")),
     ".", "out", 2, r"an output file's name is taken by a folder: .*/out/metrics\.json$",
     {"out/", "out/metrics.json/", "out/metrics.json/x", "out/plot.png"}, {"out/plot.png": "old"}, True),
    ("out is a file", _file("out"), ".", "out", 2, r"the output folder's name is taken by a file: out$",
     {"out"}, {"out": "mine"}, False),
    ("out is the scenario file", None, ".", "s.toml", 2, r"the output folder's name is taken by a file: s\.toml$",
     set(), {"s.toml": SCENARIO}, False),
    ("a dangling link, followed", _link("out", "target"), ".", "out", 0, None,
     {"out@target"} | outs("target"), {}, True),
    ("a dangling link into missing folders", _link("out", "a/b/target"), ".", "out", 0, None,
     {"out@a/b/target", "a/", "a/b/"} | outs("a/b/target"), {}, True),
    ("a link to a folder", _steps(_file("d/notes.txt"), _link("out", "d")), ".", "out", 0, None,
     {"out@d", "d/notes.txt"} | outs("d"), {"d/notes.txt": "mine"}, True),
    ("a link loop", _link("out", "out"), ".", "out", 2, r"Too many levels of symbolic links\): out$",
     {"out@out"}, {}, False),
    ("a link loop above", _link("loop", "loop"), ".", "loop/out", 2, r"symbolic links\): loop/out$",
     {"loop@loop"}, {}, False),
    ("a link to a file", _steps(_file("f"), _link("out", "f")), ".", "out", 2,
     r"the output folder's name is taken by a file: out$", {"f", "out@f"}, {"f": "mine"}, False),
    ("the parent is a file", _file("f"), ".", "f/out", 2, r"a file is in the way: .*/f$", {"f"}, {"f": "mine"},
     False),
    ("an ancestor is a file", _file("f"), ".", "f/a/b/out", 2, r"a file is in the way: .*/f$", {"f"}, {}, False),
    ("an empty path", None, ".", "", 2, r"an empty path names no folder", set(), {}, False),
    ("the current folder", None, ".", ".", 0, None, set(OUTPUTS), {}, True),
    ("the parent folder", _folder("w"), "w", "..", 0, None, {"w/"} | set(OUTPUTS), {}, True),
    ("a name that is not UTF-8", None, ".", os.fsdecode(b"out\xff"), 0, None,
     outs(os.fsdecode(b"out\xff")), {}, True),
    ("a read-only parent", _deny("ro"), ".", "ro/out", 2,
     r"cannot write to the folder that would hold the output folder: .*/ro$", {"ro/"}, {}, False),
    ("a read-only ancestor", _deny("ro"), ".", "ro/a/b/out", 2,
     r"cannot write to the folder that would hold the output folder: .*/ro$", {"ro/"}, {}, False),
    ("a read-only output folder", _deny("out"), ".", "out", 2, r"cannot write to the output folder: .*/out$",
     {"out/"}, {}, False),
    ("a refused scenario makes no folder", _bad_scenario, ".", "a/b/out", 2, r"unknown key controller\.Gbarr",
     set(), {}, False),
    ("stale stages cleaned, others kept", _steps(*(_file(p) for p in STALE + NOT_OURS)), ".", "out", 0, None,
     outs("out") | set(NOT_OURS), {p: "mine" for p in NOT_OURS}, True),
]


def _case(c):
    if hasattr(c, "marks"):               # a pytest.param already (a NamedTuple, too)
        return pytest.param(*c.values[1:], id=c.values[0], marks=c.marks)
    return pytest.param(*c[1:], id=c[0])


@pytest.mark.parametrize("setup, cwd, out, status, message, after, kept, ran", [_case(c) for c in CASES])
def test_out_cases(tmp_path, monkeypatch, capsys, setup, cwd, out, status, message, after, kept, ran):
    tmp = str(tmp_path)
    _write(os.path.join(tmp, "s.toml"), SCENARIO)
    if setup is not None:
        setup(tmp, monkeypatch)
    runs = []
    real_simulate = simulation.simulate
    monkeypatch.setattr(simulation, "simulate", lambda *a, **k: runs.append(1) or real_simulate(*a, **k))
    monkeypatch.chdir(os.path.join(tmp, cwd))
    assert main(["simulate", os.path.join(tmp, "s.toml"), "--out", out]) == status
    err = capsys.readouterr().err
    if status == 0:
        assert err == ""
    else:
        assert err.startswith("mrcontrol: error: ") and err.count("\n") == 1, err
        assert re.search(message, err.rstrip("\n")), err
    assert tree(tmp) == after | {"s.toml"}           # nothing mixed, no .tmp-*, no stray folder
    for rel, text in kept.items():
        with open(os.path.join(tmp, rel)) as fh:
            assert fh.read() == text, rel
    assert bool(runs) == ran                        # a refusal known before the work comes before it
    if status == 0:
        metrics = os.path.join(os.path.realpath(os.path.join(tmp, cwd, out)), "metrics.json")
        with open(metrics) as fh:
            assert json.load(fh)["diverged"] is False


# ---------------------------------------------------------------------------------------------------
# The merge: every destination checked first, every rename undone if one fails
# ---------------------------------------------------------------------------------------------------

OLD = {"a.txt": "old a", "sub/b.txt": "old b", "keep.txt": "mine"}
NEW = {"a.txt": "new a", "c.txt": "new c", "newdir/d.txt": "new d", "sub/b.txt": "new b"}
RENAMES = 6        # a.txt aside and in, c.txt in, newdir in, sub/b.txt aside and in


def _contents(root):
    found = {}
    for rel in tree(root):
        if not rel.endswith("/") and "@" not in rel:
            with open(os.path.join(root, rel)) as fh:
                found[rel] = fh.read()
    return found


def _fill(root, files):
    for rel, text in files.items():
        _write(os.path.join(root, rel), text)


class _FailingRename:
    """os.rename that fails once, at its call number ``at``, with ``error``."""

    def __init__(self, at, error):
        self.at, self.error, self.calls, self.real = at, error, 0, os.rename

    def __call__(self, src, dst):
        self.calls += 1
        if self.calls == self.at + 1:
            raise self.error
        return self.real(src, dst)


@pytest.mark.parametrize("error", [OSError(errno.EIO, "disk gone"), KeyboardInterrupt()],
                         ids=["OSError", "KeyboardInterrupt"])
@pytest.mark.parametrize("at", range(RENAMES))
def test_a_failed_merge_puts_everything_back(tmp_path, monkeypatch, at, error):
    out = tmp_path / "out"
    _fill(out, OLD)
    before = tree(tmp_path)
    failing = _FailingRename(at, error)
    with pytest.raises(type(error)):
        with _io.output_dir(out) as stage:
            _fill(stage, NEW)
            monkeypatch.setattr(os, "rename", failing)
    monkeypatch.undo()
    assert failing.calls > at
    assert _contents(out) == OLD and tree(tmp_path) == before


def test_a_merge_without_faults(tmp_path, monkeypatch):
    out = tmp_path / "out"
    _fill(out, OLD)
    counting = _FailingRename(RENAMES, OSError("never"))
    with _io.output_dir(out) as stage:
        _fill(stage, NEW)
        monkeypatch.setattr(os, "rename", counting)
    assert counting.calls == RENAMES
    assert _contents(out) == {**OLD, **NEW}
    assert tree(tmp_path) == {"out/", "out/sub/", "out/newdir/"} | {f"out/{rel}" for rel in {**OLD, **NEW}}


@pytest.mark.parametrize("make_old, staged, error, message", [
    (lambda out: os.makedirs(out / "z.txt"), {"a.txt": "new", "z.txt": "new"}, IsADirectoryError,
     "an output file's name is taken by a folder"),
    (lambda out: _write(str(out / "z"), "mine"), {"a.txt": "new", "z/x": "new"}, NotADirectoryError,
     "an output folder's name is taken by a file or link"),
    (lambda out: os.symlink("elsewhere", out / "z"), {"a.txt": "new", "z/x": "new"}, NotADirectoryError,
     "an output folder's name is taken by a file or link"),
])
def test_every_destination_is_checked_before_a_move(tmp_path, make_old, staged, error, message):
    out = tmp_path / "out"
    _fill(out, {"a.txt": "old"})
    make_old(out)
    before = tree(tmp_path)
    with pytest.raises(error, match=message) as info:
        with _io.output_dir(out) as stage:
            _fill(stage, staged)
    assert info.value.filename == os.path.join(str(out), "z" if "z/x" in staged else "z.txt")
    assert tree(tmp_path) == before and _contents(out).get("a.txt") == "old"


def test_a_failed_rename_of_a_new_folder_leaves_no_parent(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "rename", _FailingRename(0, OSError(errno.EIO, "disk gone")))
    with pytest.raises(OSError, match="disk gone"):
        with _io.output_dir(tmp_path / "a" / "b" / "out") as stage:
            _fill(stage, NEW)
    assert tree(tmp_path) == set()


def test_the_empty_path_is_refused():
    with pytest.raises(ParameterError, match=r"output folder '': an empty path names no folder"):
        with _io.output_dir(""):
            pass


# ---------------------------------------------------------------------------------------------------
# Stale temporaries: a killed run's are removed by the next run, a live run's never
# ---------------------------------------------------------------------------------------------------

def _hold_lock(path):
    fd = os.open(path, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return fd


def test_a_live_stage_is_locked_and_kept(tmp_path):
    out = tmp_path / "out"
    with _io.output_dir(out) as stage:
        assert os.path.basename(stage).startswith(".tmp-out-")
        fd = os.open(stage, os.O_RDONLY)
        with pytest.raises(BlockingIOError):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.close(fd)
        _io.clean_stale(str(tmp_path), "out")            # what another run into the same place does
        assert os.path.isdir(stage)
        _write(os.path.join(stage, "x"), "new")
    assert tree(tmp_path) == {"out/", "out/x"}


def test_a_stage_another_process_holds_is_kept_until_released(tmp_path):
    held = tmp_path / ".tmp-out-abcdefgh"
    held.mkdir()
    fd = _hold_lock(held)
    try:
        with _io.output_dir(tmp_path / "out") as stage:
            _write(os.path.join(stage, "x"), "new")
        assert held.is_dir()
    finally:
        os.close(fd)
    with _io.output_dir(tmp_path / "out") as stage:
        _write(os.path.join(stage, "x"), "newer")
    assert tree(tmp_path) == {"out/", "out/x"}


def test_atomic_path_removes_stale_temporaries_only(tmp_path):
    stale, held = tmp_path / ".tmp-plot.png-abcdefgh.png", tmp_path / ".tmp-plot.png-zyxwvuts.png"
    others = [".tmp-plot.png-abcdefgh.pdf", ".tmp-other.png-abcdefgh.png", "plot.png.bak"]
    for p in [stale, held] + [tmp_path / o for o in others]:
        _write(str(p))
    fd = _hold_lock(held)
    try:
        with _io.atomic_path(tmp_path / "plot.png", suffix=".png") as tmp:
            name = os.path.basename(tmp)
            assert re.fullmatch(r"\.tmp-plot\.png-[a-z0-9_]{6,}\.png", name)
            lock = os.open(tmp, os.O_RDONLY)
            with pytest.raises(BlockingIOError):
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.close(lock)
            _write(tmp, "png")
    finally:
        os.close(fd)
    assert tree(tmp_path) == {"plot.png", held.name, *others}


def test_a_long_name_gets_a_short_temporary(tmp_path):
    name = "é" * 125                                   # 250 bytes: with the prefix, past 255
    with _io.output_dir(tmp_path / name) as stage:
        assert len(os.fsencode(os.path.basename(stage))) < 100
        _write(os.path.join(stage, "x"), "new")
    assert tree(tmp_path) == {name + "/", name + "/x"}
