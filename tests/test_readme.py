"""The README's Python example runs as written, and its Quickstart is the two commands."""

import re
from pathlib import Path

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")


def test_quickstart_is_the_two_commands():
    block = re.search(r"## Quickstart\s+```\n(.*?)```", README, re.S).group(1).strip().splitlines()
    assert block == ["pip install . && mrcontrol reproduce", "pip install '.[test]' && pytest"]


def test_python_example_runs(capsys):
    code = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)          # noqa: S102 - the README's own example
    assert len(namespace["table"]) == 30
    assert namespace["metrics"]["transient_peak_mm"] < 0.42
    assert "p[0]" in capsys.readouterr().out
