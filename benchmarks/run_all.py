"""Run every benchmark script in ``benchmarks/`` (``make bench`` calls this).

Each script runs in its own process, one after the other (timings must not compete for the
CPU), with the default XLA flags (the test suite's ``--xla_backend_optimization_level=0`` is
removed from ``XLA_FLAGS``: it slows the compiled code). A script is any ``benchmarks/*.py``
except this file and the private helpers (``_*.py``).

``--quick`` runs each script at tiny sizes and writes nothing into ``benchmarks/results``:
scripts that know ``--quick`` get ``--quick --no-write``; the older scripts without it get
small sizes from :data:`QUICK_ARGS` and an ``--out`` in a temporary folder; a script with
neither is skipped (and reported).

    .venv/bin/python benchmarks/run_all.py [--quick] [--only NAME ...] [--list]

Exit status 1 if any script fails.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent

# quick arguments of the scripts that have no --quick flag; "{out}" is a temporary file
QUICK_ARGS = {
    "shear_sweep.py": ["--n", "20", "--repeats", "1", "--out", "{out}"],
    "solver_linear_algebra.py": ["--sizes", "64", "128", "--repeats", "1", "--out", "{out}"],
}


def discover(folder: Path = HERE) -> list[Path]:
    """The benchmark scripts of ``folder``, sorted by name."""
    return sorted(p for p in folder.glob("*.py")
                  if not p.name.startswith("_") and p.name != Path(__file__).name)


def _has_flag(script: Path, flag: str) -> bool:
    return re.search(r"[\"']" + re.escape(flag) + r"[\"']", script.read_text()) is not None


def command(script: Path, quick: bool, tmp: Path) -> list[str] | None:
    """The command line of one script, or None when it cannot run in quick mode."""
    cmd = [sys.executable, str(script)]
    if not quick:
        return cmd
    if _has_flag(script, "--quick"):
        return cmd + ["--quick"] + (["--no-write"] if _has_flag(script, "--no-write") else [])
    if script.name in QUICK_ARGS:
        out = str(tmp / (script.stem + ".md"))
        return cmd + [a.replace("{out}", out) for a in QUICK_ARGS[script.name]]
    return None


def bench_env() -> dict[str, str]:
    """``os.environ`` without the test suite's XLA optimisation level flag."""
    env = dict(os.environ)
    flags = re.sub(r"--xla_backend_optimization_level=\S+", "", env.get("XLA_FLAGS", "")).strip()
    if flags:
        env["XLA_FLAGS"] = flags
    else:
        env.pop("XLA_FLAGS", None)
    return env


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="tiny sizes; write nothing into benchmarks/results")
    ap.add_argument("--only", nargs="+", default=None, metavar="NAME",
                    help="run only these scripts (file names, with or without .py)")
    ap.add_argument("--list", action="store_true", help="print the commands and exit")
    a = ap.parse_args(argv)
    scripts = discover()
    if a.only:
        want = {n if n.endswith(".py") else n + ".py" for n in a.only}
        unknown = want - {s.name for s in scripts}
        if unknown:
            ap.error(f"no such benchmark: {', '.join(sorted(unknown))}")
        scripts = [s for s in scripts if s.name in want]
    status = []
    with tempfile.TemporaryDirectory() as tmp:
        for script in scripts:
            cmd = command(script, a.quick, Path(tmp))
            if cmd is None:
                status.append((script.name, "skipped (no quick mode)", 0.0))
                print(f"== {script.name}: skipped, no quick mode", flush=True)
                continue
            print(f"== {script.name}: {' '.join(cmd[1:])}", flush=True)
            if a.list:
                continue
            t0 = time.perf_counter()
            rc = subprocess.run(cmd, cwd=HERE.parent, env=bench_env()).returncode
            dt = time.perf_counter() - t0
            status.append((script.name, "ok" if rc == 0 else f"FAILED (exit {rc})", dt))
    if a.list:
        return 0
    print("\n== summary")
    for name, st, dt in status:
        print(f"{name:32s} {st:28s} {dt:8.1f} s")
    return int(any(st.startswith("FAILED") for _, st, _ in status))


if __name__ == "__main__":
    sys.exit(main())
