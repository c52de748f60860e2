"""ruff and mypy pass on the tree, so CI fails on a finding (their settings: ``pyproject.toml``).

Both are marked slow: plain ``pytest`` leaves them out, ``MRCONTROL_SLOW=1 pytest`` (CI) runs them.
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _run(*args):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_ruff_finds_nothing():
    out = _run("ruff", "check", "--no-cache", "mrcontrol", "tests", "examples", "benchmarks", "docs")
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.slow
def test_mypy_finds_nothing():
    out = _run("mypy", "--no-incremental", "--cache-dir", "/dev/null")
    assert out.returncode == 0, out.stdout + out.stderr
