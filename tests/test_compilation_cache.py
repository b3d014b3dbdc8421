"""The persistent compilation cache (:mod:`gasgrain.compilation`, README "Compilation cache").

A chain of ``gasgrain solve`` processes shares one temporary cache directory (a small 1D
cell, so each cold process costs a few seconds of compilation):

1. cold: compiles, says so once on stderr, writes cache entries;
2. another ``flow.stokes`` (a run-time value): compiles nothing new (no new entry) and says
   nothing extra -- which also proves that no parameter is baked into the programs;
3. another ``numerics.tol`` (a run-time value of the scene driver's solver): likewise;
4. another ``geometry.cells`` and 5. an effect switched off (model structure): new entries.

Besides JAX's cache entries, the scene driver stores its compiled executables
(:mod:`gasgrain.executables`, ``programs/`` in the cache directory): a warm run loads them and
neither traces nor compiles (``summary.json``'s ``timing.programs``).

Then the stored executables are deleted: 6. compiles them again (JAX's cache still holds
the programs), 7. loads and runs them.

Cost: seven subprocess solves, about 40 s on a loaded 2-core machine (two of them warm).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
from contextlib import redirect_stderr
from pathlib import Path

import pytest

from gasgrain import compilation


ROOT = Path(__file__).resolve().parents[1]
BASE = ("microgravity-cell-1d", "--set", "geometry.cells=10", "--set", "flow.nu_mean=0.05")
NOTE = "gasgrain: compiling"


def _entries(cache: Path) -> set[str]:
    return {p.name for p in cache.glob("*-cache")} if cache.is_dir() else set()


def _programs(cache: Path) -> set[str]:
    return {p.name for p in (cache / "programs").glob("*.xla")}


def _timing(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())["timing"]["programs"]


def _solve(cache: Path, out: Path, *sets: str, extra_env=None):
    env = dict(os.environ, GASGRAIN_CACHE_DIR=str(cache), MPLBACKEND="Agg")
    env.pop("GASGRAIN_NO_CACHE", None)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.update(extra_env or {})
    args = [sys.executable, "-m", "gasgrain", "solve", *BASE]
    for s in sets:
        args += ["--set", s]
    proc = subprocess.run([*args, "--out", str(out)], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stderr, _entries(cache), _programs(cache), _timing(out)


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cache")
    cache = tmp / "jax-cache"
    runs = {}
    for name, sets in (("cold", ("flow.stokes=50",)), ("stokes", ("flow.stokes=120",)),
                       ("tol", ("flow.stokes=50", "numerics.tol=1e-9")),
                       ("cells", ("flow.stokes=50", "geometry.cells=12")),
                       ("effect", ("flow.stokes=50", "effects.bump_friction=false"))):
        runs[name] = _solve(cache, tmp / name, *sets)
    # the stored executables lost while JAX's own cache still holds the programs: they are
    # compiled again (past JAX's cache, whose executables do not serialise whole), then load
    # and run in the next process
    shutil.rmtree(cache / "programs")
    runs["recompiled"] = _solve(cache, tmp / "recompiled", "flow.stokes=80")
    runs["reloaded"] = _solve(cache, tmp / "reloaded", "flow.stokes=90")
    return runs


def test_cold_run_compiles_announces_once_and_fills_the_cache(chain):
    err, entries, programs, timing = chain["cold"]
    assert err.count(NOTE) == 1, err
    assert "later runs reuse it" in err
    assert err.index(NOTE) < err.index("converged") if "converged" in err else True
    assert entries  # something was written
    assert programs and timing["compiled"] == timing["stored"] == len(programs) > 0
    assert timing["loaded"] == 0


@pytest.mark.parametrize("run", ["stokes", "tol"])
def test_new_run_time_value_is_a_cache_hit(chain, run):
    """flow.stokes and numerics.tol are run-time values: the second process compiles nothing
    new, and loads the driver's executables instead of tracing them."""
    err, entries, programs, timing = chain[run]
    assert entries == chain["cold"][1], f"{run} changed the compiled programs"
    assert programs == chain["cold"][2]
    assert timing["compiled"] == 0 and timing["loaded"] == len(programs), timing
    assert NOTE not in err, err


def test_lost_programs_are_rebuilt_and_then_load_and_run(chain):
    _, _, programs, timing = chain["recompiled"]
    assert timing["compiled"] == timing["stored"] > 0 and timing["loaded"] == 0
    _, _, programs2, timing2 = chain["reloaded"]
    assert programs2 == programs
    assert timing2["loaded"] == len(programs) and timing2["compiled"] == 0
    assert timing2["load_failed"] == 0


@pytest.mark.parametrize("run", ["cells", "effect"])
def test_new_model_structure_compiles_again(chain, run):
    err, entries, programs, timing = chain[run]
    before = chain["tol" if run == "cells" else "cells"]
    # the driver's programs are compiled past JAX's cache and kept under programs/: strictly
    # more of them (JAX's own entries, of the eager operations around them, need not grow)
    assert entries >= before[1]
    assert programs > before[2] and timing["compiled"] == timing["stored"] > 0
    assert err.count(NOTE) == 1, err


# ----------------------------------------------------------------------------- in-process
def test_unwritable_cache_dir_degrades_with_one_warning(tmp_path, monkeypatch):
    """A cache directory that cannot be created (a path under a regular file: unwritable even
    for root) gives one warning line and no cache; compiling still works."""
    import jax

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    before = jax.config.jax_compilation_cache_dir
    monkeypatch.delenv("GASGRAIN_NO_CACHE", raising=False)
    err = io.StringIO()
    with redirect_stderr(err):
        assert compilation.enable_cache(blocker / "cache") is None
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "a-file" in lines[0], lines
    assert jax.config.jax_compilation_cache_dir == before
    assert float(jax.jit(lambda x: 2 * x)(1.5)) == 3.0


def test_unwritable_cache_dir_cli_still_runs(tmp_path, monkeypatch, capsys):
    from gasgrain.cli.main import main

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("GASGRAIN_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.delenv("GASGRAIN_NO_CACHE", raising=False)
    assert main(["solve", "microgravity-cell-1d", "--check"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cache" in err[0] and "warning" in err[0], err


@pytest.mark.parametrize("value, off", [("1", True), ("yes", True), ("0", False), ("", False)])
def test_no_cache_environment_switch(monkeypatch, tmp_path, value, off):
    monkeypatch.setenv("GASGRAIN_NO_CACHE", value)
    assert compilation.cache_disabled_by_env() is off
    if off:
        assert compilation.enable_cache(tmp_path / "c") is None
        assert not (tmp_path / "c").exists()


def test_cache_dir_environment_and_default(monkeypatch, tmp_path):
    monkeypatch.setenv("GASGRAIN_CACHE_DIR", str(tmp_path / "x"))
    assert compilation.default_cache_dir() == tmp_path / "x"
    monkeypatch.delenv("GASGRAIN_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform.startswith("linux"):
        assert compilation.default_cache_dir() == tmp_path / "xdg" / "gasgrain" / "jax"


def test_no_cache_flag_is_accepted_before_and_after_the_subcommand(capsys):
    from gasgrain.cli.main import build_parser

    p = build_parser()
    assert p.parse_args(["--no-cache", "solve", "x"]).no_cache
    assert p.parse_args(["solve", "x", "--no-cache"]).no_cache
    assert not p.parse_args(["solve", "x"]).no_cache


# ------------------------------------------------------------------ compiler options by platform
def test_cpu_only_options_are_left_to_xla_on_other_platforms(monkeypatch):
    from gasgrain.solver._jit import options_for

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    level = "xla_backend_optimization_level"
    assert options_for("cpu") == compilation.COMPILER_OPTIONS and level in options_for("cpu")
    assert level not in options_for("gpu")
    assert options_for("gpu")["xla_cpu_use_fusion_emitters"] is False  # ignored there
    # a level the user put into XLA_FLAGS is not overridden by the compiler options
    monkeypatch.setenv("XLA_FLAGS", f"--{level}=0")
    assert level not in options_for("cpu")
    assert "xla_cpu_use_fusion_emitters" in options_for("cpu")


@pytest.mark.parametrize("cpu_only", [True, False])
def test_fast_xla_flags_set_the_cpu_level_only_where_jax_runs_on_the_cpu(monkeypatch, cpu_only):
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    monkeypatch.setattr(compilation, "_cpu_only", lambda: cpu_only)
    compilation.use_fast_xla_flags()
    flags = os.environ["XLA_FLAGS"]
    assert "--xla_cpu_use_fusion_emitters=false" in flags
    assert ("--xla_backend_optimization_level=1" in flags) is cpu_only


def test_jax_platforms_cpu_means_cpu_only(monkeypatch):
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    assert compilation._cpu_only()


def test_compilation_jit_is_built_at_first_use():
    """``compilation.jit`` at import time (inference's module-level programs) must not start
    the JAX backend: the command line sets XLA_FLAGS after its imports."""
    code = ("import inference.forward, inference.posterior\n"
            "from jax._src import xla_bridge as xb\n"
            "assert not xb.backends_are_initialized()\n"
            "from gasgrain import compilation\n"
            "f = compilation.jit(lambda x: 2 * x)\n"
            "assert float(f(3.0)) == 6.0 and f.lower(1.0).compile() is not None\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1], timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
