"""Loading benchmark scripts (``benchmarks/*.py``, not a package) from tests (helper module)."""

import importlib.util
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"


def load_benchmark(name):
    """Import ``benchmarks/<name>.py`` as module ``_bench_<name>`` (the folder goes on
    ``sys.path`` so the scripts' ``from _common import ...`` works)."""
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    if str(BENCH) not in sys.path:
        sys.path.insert(0, str(BENCH))
    sys.modules[spec.name] = mod  # dataclasses resolve string annotations through it
    spec.loader.exec_module(mod)
    return mod
