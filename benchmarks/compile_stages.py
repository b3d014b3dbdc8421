"""Benchmark: size and compile time of the traced programs, stage by stage, before and after.

For the 1D cell (``microgravity-cell-1d``, 64 cells) and the 2D cell (``microgravity-cell``
at 24 x 8) it traces, lowers and compiles each stage of a steady solve on its own:

- ``residual``: ``fn(Y, z, params)``;
- ``jacobian``: the bordered block-tridiagonal assembly (``value_and_structured_jacobian``);
- ``factor``: its factorisation (``factor_bordered``);
- ``newton``: the whole Newton solve the scene driver compiles (``run(params, Y0, z0, dt0)``);
- ``implicit``: the reverse-mode implicit derivative at a known root (``implicit_root``, VJP);
- ``solve+grad``: ``jax.value_and_grad`` of a loss through ``steady_state`` (Newton + implicit
  gradient in one program: what a fit compiles);
- ``gmres`` (2D): one right-preconditioned GMRES solve with the JVP operator.

Reported per stage: jaxpr equations (all nested jaxprs counted), trace, lower and XLA compile
seconds, with the compiler options users get (each side's own
``gasgrain.compilation.COMPILER_OPTIONS``, none where it has none; no ``XLA_FLAGS``),
persistent cache off.
"Before" is a checkout of the code before the change, "after" this tree, in ONE run on one
machine, interleaved (``--repeats`` rounds, best of each): the machine is shared, so only the
ratios mean something.

    .venv/bin/python benchmarks/compile_stages.py --before /path/to/old/checkout [--repeats 3]

Writes ``benchmarks/results/compile_stages.md``. ``--worker`` is the per-process part.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
STAGES_1D = ("residual", "jacobian", "factor", "newton", "implicit", "solve+grad")
STAGES_2D = ("residual", "jacobian", "factor", "gmres", "newton", "implicit", "solve+grad")


# ----------------------------------------------------------------------------- worker
def _count_eqns(jaxpr) -> int:
    """Equations of a jaxpr and of every jaxpr nested in its parameters."""
    from jax.extend import core as jcore

    n = 0
    for eqn in jaxpr.eqns:
        n += 1
        for v in eqn.params.values():
            for sub in (v if isinstance(v, (tuple, list)) else (v,)):
                if isinstance(sub, jcore.ClosedJaxpr):
                    n += _count_eqns(sub.jaxpr)
                elif isinstance(sub, jcore.Jaxpr):
                    n += _count_eqns(sub)
    return n


def _measure(fun, *args):
    import jax

    try:  # the compiler options of the code under test, if it has any
        from gasgrain.compilation import COMPILER_OPTIONS as options
    except ImportError:
        options = None
    jitted = jax.jit(fun, compiler_options=options or None)
    t0 = time.perf_counter()
    traced = jitted.trace(*args)
    t1 = time.perf_counter()
    if os.environ.get("COMPILE_STAGES_TRACE_ONLY"):
        return dict(eqns=_count_eqns(traced.jaxpr.jaxpr), trace=t1 - t0, lower=0.0,
                    compile=0.0, total=t1 - t0)
    lowered = traced.lower()
    t2 = time.perf_counter()
    if os.environ.get("COMPILE_STAGES_NO_COMPILE"):
        return dict(eqns=_count_eqns(traced.jaxpr.jaxpr), trace=t1 - t0, lower=t2 - t1,
                    compile=0.0, total=t2 - t0)
    lowered.compile()
    t3 = time.perf_counter()
    return dict(eqns=_count_eqns(traced.jaxpr.jaxpr), trace=t1 - t0, lower=t2 - t1,
                compile=t3 - t2, total=t3 - t0)


def _stages(dim: int, only=None):
    import jax
    import jax.numpy as jnp

    import gasgrain  # noqa: F401  (float64)
    from gasgrain import solver as S
    from gasgrain.scenes.spec import load_scene

    try:  # one Couette package (gasgrain.scenes.couette.solve drives 1D and 2D)
        from gasgrain.scenes.couette import solve as drv
        from gasgrain.scenes.couette import model_from_scene, params_from_scene

        gasgrain.enable_float64()
        make_residual, initial_guess = drv.make_residual, drv.initial_guess
        two_d = dim == 2
    except ImportError:  # the older layout: couette.py / couette2d.py
        two_d = None
    name = "microgravity-cell-1d" if dim == 1 else "microgravity-cell"
    sets = ["geometry.cells=64"] if dim == 1 else ["geometry.cells=24", "geometry.cells_z=8"]
    scene = load_scene(name, sets)
    if two_d is not None:
        model, params = model_from_scene(scene), params_from_scene(scene)
        pattern = model.jacobian_pattern() if two_d else None
    elif dim == 1:
        from gasgrain.scenes import couette as drv
        from gasgrain.scenes.couette_model import model_from_scene, params_from_scene
        from gasgrain.scenes.couette_residual import initial_guess, make_residual

        model, params = model_from_scene(scene), params_from_scene(scene)
        pattern = None
    else:
        from gasgrain.scenes import couette2d as drv
        from gasgrain.scenes.couette2d_model import model2d_from_scene, params2d_from_scene
        from gasgrain.scenes.couette2d_residual import initial_guess, make_residual

        model, params = model2d_from_scene(scene), params2d_from_scene(scene)
        pattern = model.jacobian_pattern()
    fn = make_residual(model)
    Y0, z0 = jax.jit(lambda p: initial_guess(model, p))(params)
    kw = drv._solver_kwargs(model)
    _, run, _ = drv._compiled(model)
    # a converged root (for the implicit stage); a root is not needed for timing, any point is
    sol = run(params, Y0, z0, jnp.asarray(drv.PTC_DT0))
    Y, z = sol.Y, sol.z
    (F_loc, F_glob), jac = jax.jit(
        lambda Y_, z_, p: S.value_and_structured_jacobian(fn, Y_, z_, p, pattern))(Y, z, params)

    def loss_root(p):
        Yr, zr = S.implicit_root(fn, Y, z, p, pattern)
        return jnp.sum(Yr**2) + jnp.sum(zr**2)

    def solve_and_grad(p):
        def loss(q):
            (Ys, zs), _ = S.steady_state(fn, Y0, z0, q, **kw)
            return jnp.sum(Ys**2) + jnp.sum(zs**2)

        return jax.value_and_grad(loss)(p)

    def gmres_stage(Y_, z_, p):
        lu = S.factor_bordered(S.value_and_structured_jacobian(fn, Y_, z_, p, pattern)[1])
        n, m = Y_.shape
        _, lin = jax.linearize(lambda a, b: fn(a, b, p), Y_, z_)

        def split(v):
            return v[: n * m].reshape(n, m), v[n * m:]

        def mv(v):
            a, b = lin(*split(v))
            return jnp.concatenate([a.ravel(), b])

        rhs = jnp.concatenate([F_loc.ravel(), F_glob])
        from gasgrain.solver.gmres import gmres

        return gmres(mv, rhs, lambda v: jnp.concatenate(
            [t.ravel() for t in lu.solve(*split(v))]), rtol=1e-6, restart=20,
            max_restarts=4).x

    todo = dict(
        residual=(fn, Y, z, params),
        jacobian=(lambda Y_, z_, p: S.value_and_structured_jacobian(fn, Y_, z_, p, pattern),
                  Y, z, params),
        factor=(S.factor_bordered, jac),
        gmres=(gmres_stage, Y, z, params),
        newton=(run, params, Y0, z0, jnp.asarray(drv.PTC_DT0)),
        implicit=(jax.grad(loss_root), params),
        **{"solve+grad": (solve_and_grad, params)},
    )
    names = STAGES_1D if dim == 1 else STAGES_2D
    out = {}
    for name in names:
        if only and name not in only:
            continue
        fun, *args = todo[name]
        jax.clear_caches()
        out[name] = _measure(fun, *args)
    return out


def worker(dim: int) -> None:
    os.environ.pop("XLA_FLAGS", None)
    import jax

    jax.config.update("jax_compilation_cache_dir", None)
    jax.config.update("jax_enable_compilation_cache", False)
    only = os.environ.get("COMPILE_STAGES_ONLY")
    print("RESULT " + json.dumps(_stages(dim, only.split(",") if only else None)), flush=True)


# ----------------------------------------------------------------------------- driver
def _run_worker(src: Path, dim: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), GASGRAIN_NO_CACHE="1", MPLBACKEND="Agg")
    env.pop("XLA_FLAGS", None)
    proc = subprocess.run([sys.executable, str(HERE / "compile_stages.py"), "--worker", str(dim)],
                          env=env, capture_output=True, text=True, timeout=3600, cwd=str(src))
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"worker failed ({src}, {dim}D):\n{proc.stderr[-3000:]}")


def _best(runs: list[dict]) -> dict:
    out = {}
    for stage in runs[0]:
        out[stage] = {k: min(r[stage][k] for r in runs) for k in runs[0][stage]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, required=False, default=None,
                    help="checkout of the code before the change (its root folder)")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--dims", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker is not None:
        worker(a.worker)
        return
    sys.path.insert(0, str(HERE))
    from _common import RESULTS_DIR, machine_info, machine_markdown, write_text_atomic

    import jax

    jax.config.update("jax_enable_x64", True)  # the workers run in float64 (gasgrain's default)
    info = machine_info()
    srcs = {"after": ROOT} if a.before is None else {"before": a.before.resolve(), "after": ROOT}
    runs = {(tag, d): [] for tag in srcs for d in a.dims}
    for rep in range(a.repeats):
        for d in a.dims:
            for tag, src in srcs.items():
                print(f"[{rep + 1}/{a.repeats}] {tag} {d}D ...", file=sys.stderr, flush=True)
                runs[(tag, d)].append(_run_worker(src, d))
    best = {key: _best(v) for key, v in runs.items()}
    load_end = os.getloadavg()
    lines = ["# Compile time and program size per stage (issue 14)", ""]
    lines += machine_markdown(info)
    lines += [f"- load average at the end: {tuple(round(x, 2) for x in load_end)}",
              f"- best of {a.repeats} interleaved rounds; each side with its own "
              "`COMPILER_OPTIONS` (none before they existed), no XLA_FLAGS; "
              "persistent cache off",
              "- the machine is shared with other jobs: absolute seconds are noise, compare "
              "the before/after ratios of the same run", ""]
    for d in a.dims:
        stages = [s for s in (STAGES_1D if d == 1 else STAGES_2D) if s in best[("after", d)]]
        title = "1D cell, 64 cells" if d == 1 else "2D cell, 24 x 8"
        lines += [f"## {title}", ""]
        if "before" in srcs:
            hdr = ("stage", "eqns before", "eqns after", "trace+lower s before",
                   "trace+lower s after", "compile s before", "compile s after",
                   "total before / after")
            lines += ["| " + " | ".join(hdr) + " |", "| :--- " + "| ---: " * 7 + "|"]
            for s in stages:
                b, f = best[("before", d)][s], best[("after", d)][s]
                lines.append(
                    f"| {s} | {b['eqns']} | {f['eqns']} | {b['trace'] + b['lower']:.2f} | "
                    f"{f['trace'] + f['lower']:.2f} | {b['compile']:.2f} | {f['compile']:.2f} | "
                    f"{b['total'] / f['total']:.1f}x |")
        else:
            lines += ["| stage | eqns | trace s | lower s | compile s |",
                      "| :--- | ---: | ---: | ---: | ---: |"]
            for s in stages:
                f = best[("after", d)][s]
                lines.append(f"| {s} | {f['eqns']} | {f['trace']:.2f} | {f['lower']:.2f} | "
                             f"{f['compile']:.2f} |")
        lines.append("")
    lines += ["Raw (all rounds):", "", "```", json.dumps(
        {f"{t} {d}D": v for (t, d), v in runs.items()}, indent=None)[:20000], "```", ""]
    text = "\n".join(lines)
    print(text)
    if not a.no_write:
        write_text_atomic(RESULTS_DIR / "compile_stages.md", text)


if __name__ == "__main__":
    main()
