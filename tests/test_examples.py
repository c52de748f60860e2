"""Every script in examples/ runs headless, writes its PNG, and custom_diagram.py matches simulate()."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples"
EXAMPLES = sorted(EXAMPLES_DIR.glob("*.py"))


def test_examples_found():
    # Guard against a vacuous pass if the directory moves or the glob breaks.
    assert len(EXAMPLES) >= 3, f"expected at least 3 examples in {EXAMPLES_DIR}, found {EXAMPLES}"


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(script, tmp_path):
    out = tmp_path / f"{script.stem}.png"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(script), "--out", str(out)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{script.name} failed:\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert out.is_file(), f"{script.name} did not write {out}"
    assert out.stat().st_size > 0, f"{script.name} wrote an empty {out}"

    if script.name == "custom_diagram.py":
        m = re.search(r"max \|p_custom - p_simulate\| = (\S+) m", proc.stdout)
        assert m, f"custom_diagram.py did not print the max difference:\n{proc.stdout}"
        assert float(m.group(1)) < 1e-12
