"""Helpers shared by the benchmark scripts: the reference loops imported by path, the machine line, 4 digits."""

import importlib.util
import os
import platform
import sys
from pathlib import Path

import control
import numpy as np

import mrcontrol as mr

__all__ = ["reference_loops", "machine_line", "g4"]


def reference_loops():
    """``benchmarks/reference_loops.py``, imported by path (this script may be run from anywhere)."""
    mod = sys.modules.get("reference_loops")
    if mod is None:
        path = Path(__file__).resolve().parent / "reference_loops.py"
        spec = importlib.util.spec_from_file_location("reference_loops", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["reference_loops"] = mod
        spec.loader.exec_module(mod)
    return mod


def machine_line():
    """mrcontrol, control, numpy and Python versions, processor / machine, CPU count."""
    return (f"mrcontrol {mr.__version__}, control {control.__version__}, numpy {np.__version__}, "
            f"Python {platform.python_version()}, processor {platform.processor() or '(not reported)'} / "
            f"{platform.machine()}, os.cpu_count() = {os.cpu_count()}")


def g4(x):
    """A number to 4 significant digits."""
    return f"{x:.4g}"
