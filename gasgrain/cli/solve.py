"""``gasgrain scenes`` and ``gasgrain solve``: list scenes, solve one, write its outputs.

``gasgrain solve SCENE [--set table.key=value ...] [--out DIR]`` loads a built-in scene or a
TOML file, applies the overrides, validates everything (a bad scene exits 2 and writes
nothing), then calls :func:`gasgrain.scenes.couette.solve_scene`. On success it writes

- ``profile.csv``: the columns ``r_over_d, nu, T_over_dU2, sqrtT_over_dU, us_over_dU[,
  ug_over_dU]`` in this order, the coordinate first (:data:`PROFILE_COLUMNS`), after ``# ``
  comment lines (the scene; in 2D that the profile is depth-averaged; for the planar cell
  that ``r_over_d`` is the distance from the inner bump plane) and a ``# units:`` line
  (lengths in d, speeds in ΔU, T in ΔU², ν dimensionless); ``%.10g``; readers skip the
  ``#`` lines (:func:`gasgrain.cli._common.write_csv`);
- ``summary.json``: the solver summary (convergence, balances, the validity block,
  warnings, geometry notes, timing) plus the full scene under ``"scene"``;
- ``profile.png`` (the profile, and under it the validity strips); and in 2D
  ``fields.npz`` and ``fields.png`` (the maps, with the validity outlines);
- ``state.npz``: the solver's unknowns (:mod:`gasgrain.scenes.couette.warmstart`), which
  ``--start-from DIR`` reads to start a later solve of the same grid and effects there (a
  state of another grid or unknowns exits 2 naming the scene key, before any compile).

The suggestions of ``failure.json`` (``suggestions``, and ``advice``: each as the arguments
to add) are tried before they are given (:mod:`gasgrain.scenes.couette.advice`; the kinds
in docs/failures.md).

A solve that does not converge writes only ``failure.json`` (the failure mode and its
diagnosis, residual history, dominant equation and location, the extremes of the last iterate
and of the last converged Stokes-continuation state, suggestions, and the summary) and exits
3; its one-line message is the diagnosis and the first suggestion. So does a solve that
converges to a state with the solid fraction at or beyond the packing limit of its g0
anywhere (the ``packing`` criterion of the validity block, :mod:`gasgrain.scenes.validity`):
a jammed layer has no collisional steady state, so the numbers are not a prediction;
``failure.json`` then holds the diagnosis and the validity block, and ``--allow-packing``
writes the solution anyway (exit 0, the violation in ``summary.json`` and on stderr); the
one-line message names ``--allow-packing``. Every other violated validity criterion prints
one ``gasgrain: warning:`` line on stderr (each distinct line once,
:class:`gasgrain.cli._run.WarningLog`) and is drawn on the plots. A property of the
geometry outside the theory (P1's annulus: gap / mean radius > 1/15) is not a violated
criterion: it prints once as ``gasgrain: note:`` and is kept under ``geometry_notes``.
Output files of an earlier run in the same folder that this run did not rewrite are
removed, so the folder always describes one run.

``gasgrain scenes`` lists the built-in scenes; those that reach the packing limit at their
defaults, so that ``gasgrain solve`` exits 3 on them unless ``--allow-packing``, are marked
with the reason (:data:`PACKING_SCENES`: a fact recorded here from solving them, not
computed at listing time; a test solves them to keep it true).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from ..scenes.spec import SceneError, builtin_scenes, load_scene, scene_keys, scene_to_dict, \
    scene_to_toml
from ._common import NotConvergedError, OutputStage, OutsideTheoryError, UserError, \
    default_out, remove_stale
from ._validity import packing_failure, packs


__all__ = ["add_parser", "run_scenes", "run_solve", "OUTPUT_FILES"]

OUTPUT_FILES = ("profile.csv", "summary.json", "profile.png", "fields.npz", "fields.png",
                "failure.json", "state.npz")
PROFILE_COLUMNS = ("r_over_d", "nu", "T_over_dU2", "sqrtT_over_dU", "us_over_dU")
#: Units of the profile columns (dimensionless cell units, docs/physics.md §1).
PROFILE_UNITS = {"r_over_d": "d", "nu": "-", "T_over_dU2": "dU^2", "sqrtT_over_dU": "dU",
                 "us_over_dU": "dU", "ug_over_dU": "dU"}

#: Built-in scenes that reach the packing limit at their defaults (``gasgrain solve`` exits 3
#: unless ``--allow-packing``) -> why. Recorded from solving them at their defaults;
#: tests/cli/test_first_hour_solve.py solves microgravity-cell-1d (and at nu_mean 0.3) and the
#: unmarked microgravity-cell-dilute at their defaults to keep it true.
PACKING_SCENES = {
    "microgravity-cell-1d": ("jammed at its defaults, nu 0.638 at the outer wall (packing "
                             "limit 0.64); --set flow.nu_mean=0.3 is not"),
    "microgravity-cell-gas": ("jammed at its defaults, nu 0.638 at the outer wall (packing "
                              "limit 0.64); --set flow.nu_mean=0.3 is not"),
}


def add_parser(subparsers) -> None:
    """Register the ``scenes`` and ``solve`` subcommands."""
    p = subparsers.add_parser(
        "scenes", help="list the built-in scenes",
        description="List the built-in scenes (one line each), show one as TOML, or list "
                    "every scene key with its default and allowed range.")
    p.add_argument("--show", metavar="SCENE",
                   help="print SCENE (a built-in name or a TOML file) as a full TOML document")
    p.add_argument("--keys", action="store_true",
                   help="list every key usable with --set, with its default and allowed range")
    p.set_defaults(func=run_scenes)

    q = subparsers.add_parser(
        "solve", help="solve the steady profile of a scene",
        description="Solve the steady radial profile of a Couette-cell scene and write "
                    "profile.csv, summary.json and profile.png (exit 2: bad scene, nothing "
                    "written; exit 3: not converged, or converged at the packing limit "
                    "without --allow-packing: failure.json only).")
    q.add_argument("scene", metavar="SCENE",
                   help="a built-in scene name (see `gasgrain scenes`) or a TOML file")
    q.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set material.e=0.9 or "
                        "--set flow.stokes=inf (repeatable; see `gasgrain scenes --keys`)")
    q.add_argument("--out", default=default_out("solve"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    q.add_argument("--check", action="store_true",
                   help="validate the scene, print it as TOML and exit: no solve, no files")
    q.add_argument("--allow-packing", action="store_true",
                   help="write the solution even where the solid fraction reaches the packing "
                        "limit (otherwise: exit 3, failure.json with the validity block)")
    q.add_argument("--start-from", metavar="DIR",
                   help="start Newton from the solution an earlier `gasgrain solve` wrote to "
                        "DIR (its state.npz; same grid and effects, other parameters may "
                        "differ); if Newton fails from there, the default start follows")
    q.set_defaults(func=run_solve)


def _load(source: str, overrides) -> object:
    try:
        scene = load_scene(source, overrides)
    except SceneError as exc:
        raise UserError(str(exc)) from None
    from ._run import record_scene

    record_scene(scene)
    return scene


def run_scenes(args) -> int:
    """Print the built-in scenes, one scene as TOML (``--show``), or the keys (``--keys``)."""
    if args.show:
        sys.stdout.write(scene_to_toml(_load(args.show, ())))
        return 0
    if args.keys:
        keys = scene_keys()
        width = max(map(len, keys))
        for key, text in keys.items():
            print(f"{key:<{width}}  {text}")
        return 0
    scenes = builtin_scenes()
    width = max(map(len, scenes))
    for name, description in scenes.items():
        mark = f" [needs --allow-packing: {PACKING_SCENES[name]}]" if name in PACKING_SCENES \
            else ""
        print(f"{name:<{width}}  {description}{mark}")
    return 0


def _load_solver():
    """The Couette solver, imported only when a solve runs (it pulls in JAX)."""
    try:
        from ..scenes.couette import solve_scene
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("gasgrain.scenes.couette"):
            raise UserError("the Couette solver (gasgrain.scenes.couette) is not available "
                            "in this installation") from None
        raise
    return solve_scene


def _start_state(args, scene):
    """The state of ``--start-from DIR`` checked against the scene's grid and unknowns
    (before anything is compiled: a mismatch exits 2 naming the scene key), or None."""
    if not getattr(args, "start_from", None):
        return None
    from ..scenes.couette.parameters import model_from_scene
    from ..scenes.couette.warmstart import load_state, state_mismatch

    try:
        state = load_state(args.start_from)
    except ValueError as exc:
        raise UserError(f"--start-from {args.start_from}: {exc}") from None
    why = state_mismatch(model_from_scene(scene), state)
    if why:
        raise UserError(f"--start-from {args.start_from}: {why}")
    return state


def _advice(args, scene, result, out: Path) -> list:
    """The tried suggestions of a failed or jammed solve
    (:func:`gasgrain.scenes.couette.advice.advise`); the base scene of ``start_from`` is the
    command's scene without its parameter overrides, its folder ``OUT-start``. A result
    of another solver (a test double) gets none: the trials run the Couette solver."""
    from ..scenes.couette.advice import advise
    from ..scenes.couette.parameters import PARAMETERS
    from ..scenes.couette.solve import CouetteResult

    if not isinstance(result, CouetteResult):
        return []

    keys = {p.scene_key for p in PARAMETERS}
    kept = [o for o in args.overrides if str(o).partition("=")[0].strip() not in keys]
    try:
        base = load_scene(args.scene, kept)
    except SceneError:
        base = None
    return advise(scene, result, base=base, start_dir=f"{out}-start")


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")


def _profile_columns(profile) -> list[tuple[str, np.ndarray]]:
    """The profile columns in their fixed order: :data:`PROFILE_COLUMNS`, then
    ``ug_over_dU``, then any other column in the solver's order."""
    missing = [c for c in PROFILE_COLUMNS if c not in profile]
    if missing:
        raise RuntimeError(f"solver profile lacks the columns {missing}")
    order = list(PROFILE_COLUMNS) + ["ug_over_dU"]
    names = [c for c in order if c in profile] + [c for c in profile if c not in order]
    columns = [(n, np.asarray(profile[n], dtype=float)) for n in names]
    if any(c.ndim != 1 or c.shape != columns[0][1].shape for _, c in columns):
        raise RuntimeError("solver profile columns must be 1D arrays of one length")
    return columns


def _profile_comments(scene) -> list[str]:
    lines = [f"gasgrain solve {scene.name}: steady profile at the cell centres"]
    if scene.geometry.dimensions == 2:
        lines.append("depth-averaged: each value is the average over the depth z of the 2D "
                     "cell (the (r, z) maps are in fields.npz)")
    if scene.geometry.kind == "planar":
        lines.append("planar cell: r_over_d is the distance from the inner bump plane")
    return lines


def _all_finite(result) -> bool:
    arrays = list(result.profile.values()) + list((result.fields or {}).values())
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


def _as_float(x) -> float | None:
    """``x`` as a finite Python float, or None (numbers may arrive as numpy/JAX scalars)."""
    try:
        value = float(x)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _failure_message(scene, summary, failure) -> str:
    """One line: the diagnosis (failure mode in words, steps, residuals) and the first
    suggestion; a report without a diagnosis falls back to the step count and residual."""
    message = failure.get("message")
    if message:
        text = f"{scene.name}: {message}"
    else:
        text = f"{scene.name}: Newton did not converge"
        if summary.get("newton_iterations") is not None:
            text += f" after {summary['newton_iterations']} iterations"
        residual = _as_float(summary.get("residual_norm"))
        if residual is not None:
            text += f" (residual {residual:.3g})"
    eq = failure.get("dominant_equation")
    loc = _as_float(failure.get("dominant_location_r_over_d"))
    if eq is not None and failure.get("mode") != "nonfinite":
        where = f" at r/d={loc:.4g}" if loc is not None else ""
        text += f"; dominant residual: {eq}{where}"
    tips = failure.get("suggestions") or []
    if tips:
        text += f"; try: {tips[0]}"
    return text


def _print_warnings(summary) -> None:
    """The geometry notes (``gasgrain: note:``) and the warnings (``gasgrain: warning:``, one
    per violated validity criterion) of a summary, each distinct line once."""
    from ._run import WarningLog

    log = WarningLog()
    for note in summary.get("geometry_notes") or []:
        log.note(note)
    log.extend(summary.get("warnings"))
    log.flush()


def run_solve(args) -> int:
    """Validate, solve, write the outputs (exit 0), or failure.json only (exit 3)."""
    from .. import enable_float64

    enable_float64()
    scene = _load(args.scene, args.overrides)
    out = Path(args.out)
    _check_out(out)
    start = _start_state(args, scene)
    if args.check:
        sys.stdout.write(scene_to_toml(scene))
        return 0
    solve_scene = _load_solver()
    try:
        result = solve_scene(scene, progress=True,
                             **({} if start is None else {"initial": start}))
    except SceneError as exc:
        raise UserError(str(exc)) from None
    except NotImplementedError as exc:
        raise UserError(f"{scene.name}: {exc}") from None

    summary = dict(result.summary)
    summary["scene"] = scene_to_dict(scene)
    if start is not None:
        summary["start_from"] = str(args.start_from)
        if (summary.get("initial_guess") or {}).get("start_failed"):
            print(f"gasgrain: warning: --start-from {args.start_from}: Newton did not converge "
                  "from its state; the default start followed", file=sys.stderr)
    converged = bool(result.converged)
    failure = dict(result.failure or {})
    if converged and not _all_finite(result):
        converged = False
        failure.setdefault("suggestions", []).append(
            "the solver reported convergence but the profile holds non-finite values: report "
            "this scene as a bug")
    validity = summary.get("validity")
    if validity and "geometry_notes" not in summary:
        summary["geometry_notes"] = list(validity.get("geometry_notes") or [])
    if converged and packs(validity) and not getattr(args, "allow_packing", False):
        failure, message = packing_failure(scene, validity, summary,
                                           advice=_advice(args, scene, result, out))
        with OutputStage(out) as st:
            st.write_json("failure.json", failure)
        remove_stale(out, OUTPUT_FILES, st.names)
        _print_warnings(summary)
        raise OutsideTheoryError(message + f"; wrote {out / 'failure.json'}",
                                 files={"failure.json": out / "failure.json"})
    if not converged:
        summary["converged"] = False
        if result.converged is False:
            advice = _advice(args, scene, result, out)
            failure.update(suggestions=[a.text for a in advice],
                           advice=[a.to_dict() for a in advice])
            if isinstance(failure.get("diagnosis"), dict):
                failure["diagnosis"] = {**failure["diagnosis"],
                                        "suggestions": failure["suggestions"]}
        with OutputStage(out) as st:
            st.write_json("failure.json", {**failure, "summary": summary})
        remove_stale(out, OUTPUT_FILES, st.names)
        raise NotConvergedError(
            _failure_message(scene, summary, failure) + f"; wrote {out / 'failure.json'}",
            files={"failure.json": out / "failure.json"})

    from . import plots

    from ._common import write_csv

    columns = _profile_columns(result.profile)
    planar = scene.geometry.kind == "planar"
    two_d = scene.geometry.dimensions == 2
    title = f"{scene.name}: St={scene.flow.stokes:g}, nu_mean={scene.flow.nu_mean:g}"
    with OutputStage(out) as st:
        write_csv(st, "profile.csv", columns,
                  units={n: PROFILE_UNITS[n] for n, _ in columns if n in PROFILE_UNITS},
                  comments=_profile_comments(scene))
        st.write_json("summary.json", summary)
        if getattr(result, "Y", None) is not None:
            from ..scenes.couette.parameters import model_from_scene
            from ..scenes.couette.warmstart import state_arrays

            np.savez(st.path("state.npz"),
                     **state_arrays(model_from_scene(scene), scene, result.Y, result.z))
        plots.plot_profile(result.profile, st.path("profile.png"), planes=scene.bump_planes,
                           title=title, validity=validity, planar=planar,
                           depth_averaged=two_d)
        if result.fields is not None:
            fields = {k: np.asarray(v) for k, v in result.fields.items()}
            np.savez(st.path("fields.npz"), **fields)
            plots.plot_fields(fields, st.path("fields.png"), title=title,
                              validity=getattr(result, "validity", None), planar=planar)
    remove_stale(out, OUTPUT_FILES, st.names)

    _print_warnings(summary)
    residual = _as_float(summary.get("residual_norm"))
    res = f", residual {residual:.2e}" if residual is not None else ""
    print(f"{scene.name}: converged in {summary.get('newton_iterations', '?')} Newton "
          f"iterations{res}; wrote {', '.join(st.names)} to {out}")
    return 0
