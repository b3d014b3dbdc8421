"""Shared checks of the hardening sweeps (tests/cli/test_hardening_*.py).

Each sweep runs the CLI on a bad (or hard) input and asserts the promise of the README:
the exit code, exactly one line on stderr naming the field or the cause, no traceback, no
files left anywhere under the test folder (staging and probe folders included), and no
non-finite number in any file a successful run wrote.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

from gasgrain.cli.main import main

ROOT = Path(__file__).resolve().parents[2]


def run_main(argv, cwd=None):
    """``main(argv)`` in-process: ``(exit code, stdout, stderr)``; --help's SystemExit too."""
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main([str(a) for a in argv])
            except SystemExit as exc:  # argparse --help
                rc = exc.code if isinstance(exc.code, int) else 0
    finally:
        os.chdir(old)
    return rc, out.getvalue(), err.getvalue()


def read_table(path):
    """A CSV the CLI wrote, its ``#`` comment lines skipped, as a numpy record array with
    named columns."""
    import numpy as np

    body = [line for line in Path(path).read_text().splitlines() if not line.startswith("#")]
    return np.genfromtxt(io.StringIO("\n".join(body)), delimiter=",", names=True)


def run_subprocess(argv, cwd, timeout=300):
    """The console entry point in a fresh interpreter: ``(exit code, stdout, stderr)``."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-m", "gasgrain", *map(str, argv)], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def snapshot(root) -> set[str]:
    """Every path under ``root`` (files and folders), relative."""
    root = Path(root)
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def assert_one_line(rc, err, code, *needles):
    """Exit ``code``, one stderr line starting ``gasgrain:`` that holds every needle."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == code, (rc, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("gasgrain: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def assert_nothing_left(root, before):
    """No new path under ``root``, in particular no staging or probe folder."""
    after = snapshot(root)
    assert after == before, sorted(after ^ before)
    leftovers = [p for p in Path(root).rglob(".gasgrain-*")]
    assert not leftovers, leftovers


def _numbers(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _numbers(v)
    elif isinstance(obj, float):
        yield obj


def assert_files_finite(folder):
    """No NaN/inf in any CSV or JSON under ``folder`` (``inf`` allowed in a stokes field)."""
    import numpy as np

    for path in Path(folder).rglob("*"):
        if path.suffix == ".json":
            def bad(token, path=path):
                raise AssertionError(f"{path}: {token}")
            doc = json.loads(path.read_text(), parse_constant=bad)
            assert all(math.isfinite(x) for x in _numbers(doc)), path
        elif path.suffix == ".csv":
            lines = [ln for ln in path.read_text().splitlines()
                     if ln.strip() and not ln.startswith("#")]
            header = lines[0].split(",")
            for ln in lines[1:]:
                for col, cell in zip(header, ln.split(",")):
                    if not cell.strip():
                        continue
                    try:
                        v = float(cell)
                    except ValueError:
                        continue
                    assert math.isfinite(v) or (col == "stokes" and v > 0), (path, col, ln)
        elif path.suffix == ".npz":
            with np.load(path) as z:
                for k in z.files:
                    assert np.all(np.isfinite(z[k])), (path, k)


def subcommand_paths():
    """Every leaf subcommand as an argv prefix (``["riser", "rdf"]``, ``["figure", "fig2"]``
    ...), walked from the real parser so a new subcommand is covered automatically."""
    import argparse

    from gasgrain.cli.main import build_parser

    def walk(parser, prefix):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        yield prefix
        for action in subs:
            for name, child in action.choices.items():
                yield from walk(child, prefix + [name])

    return list(walk(build_parser(), []))
