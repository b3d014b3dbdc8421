"""Execute the notebooks (without jupyter) and check they are committed with outputs stripped.

Each notebook runs in its own subprocess: its code cells are exec()-ed in order in one
namespace, from the repository root, under a timeout. The subprocesses share a JAX persistent
compilation cache (a session temporary folder), so notebooks built on the same small model
compile it once.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gasgrain.compilation import COMPILER_OPTIONS


ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("0[1-9]_*.ipynb"))
TIMEOUT_S = 240
_LEVEL = "xla_backend_optimization_level"

_RUNNER = r"""
import json, sys
nb = json.load(open(sys.argv[1], encoding="utf-8"))
ns = {"__name__": "__main__"}
for k, cell in enumerate(nb["cells"]):
    if cell["cell_type"] != "code":
        continue
    src = "".join(cell["source"])
    try:
        exec(compile(src, f"{sys.argv[1]}[cell {k}]", "exec"), ns)
    except Exception:
        print(f"error in code cell {k}:\n{src}", file=sys.stderr)
        raise
"""


@pytest.fixture(scope="session")
def jax_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("jax-cache")


def test_notebooks_exist():
    assert {"01", "02", "03", "04", "05", "06"} <= {p.name[:2] for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_stripped(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            assert cell.get("outputs", []) == [] and cell.get("execution_count") is None


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, jax_cache):
    env = dict(os.environ)
    env.update(MPLBACKEND="Agg", JAX_COMPILATION_CACHE_DIR=str(jax_cache),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="1")
    # level 0 (fast compilation) unless the user chose one: the level conftest put into
    # XLA_FLAGS (the command line's) is not a choice
    ours = f"--{_LEVEL}={COMPILER_OPTIONS[_LEVEL]}"
    flags = env.get("XLA_FLAGS", "").replace(ours, "")
    if f"--{_LEVEL}" not in flags:
        env["XLA_FLAGS"] = f"{flags} --{_LEVEL}=0".strip()
    proc = subprocess.run([sys.executable, "-c", _RUNNER, str(path)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-4000:]
