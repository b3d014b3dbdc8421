"""Advice that works for a failed or jammed Couette solve: each suggestion is tried first.

:func:`advise` turns a :class:`~.solve.CouetteResult` that did not converge, or converged at
the packing limit, into :class:`gasgrain.scenes.diagnosis.Advice` items (``--set`` items and
options of ``gasgrain solve``) by :func:`gasgrain.scenes.diagnosis.search_advice`: each
candidate is solved here (:func:`~.solve.solve_scene` of the scene with the items applied,
cold as the command line runs it, or from a neighbour's state as ``--start-from`` does) and
given only if it converges below the packing limit. ``gasgrain solve`` calls it on its
failure paths and writes the advice to ``failure.json``; Python callers may call it on any
result.

Cost: each trial is one solve of the scene (1D: well under a second once compiled); a
trial that changes the compiled structure (``material.g0``, ``effects.gas_momentum``,
``numerics.max_steps``) compiles another solver, so those are tried only where
``structural`` (the 1D cell by default). The 2D cell gets at most 3 trials by default.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["advise", "neighbour_items"]


def _value(scene, key):
    table, name = key.split(".")
    return getattr(getattr(scene, table), name)


def _fmt(x) -> str:
    x = float(x)
    return "inf" if x == math.inf else ("-inf" if x == -math.inf else repr(x))


def neighbour_items(scene, base) -> tuple[tuple[str, ...], ...]:
    """``--set`` item lists that take ``scene`` toward ``base`` in the parameters that differ
    (numbers a solve takes at run time, :data:`.parameters.PARAMETERS`; ``gas.k1`` aside):
    ``base``'s values, then the point halfway (geometric mean for St): the neighbours a warm
    start may come from. Empty when no parameter differs or the grids differ."""
    from .parameters import PARAMETERS

    if base is None or base.geometry != scene.geometry or base.effects != scene.effects:
        return ()
    full, half = [], []
    for p in PARAMETERS:
        key = p.scene_key
        if key == "gas.k1":
            continue
        a, b = float(_value(scene, key)), float(_value(base, key))
        if a == b or not math.isfinite(b):
            continue
        full.append(f"{key}={_fmt(b)}")
        if key == "flow.stokes" and a > 0 and b > 0 and math.isfinite(a):
            m = math.sqrt(a * b)
        elif math.isfinite(a):
            m = 0.5 * (a + b)
        else:
            m = b
        half.append(f"{key}={_fmt(float(f'{m:.6g}'))}")
    if not full:
        return ()
    return (tuple(full), tuple(half)) if half != full else (tuple(full),)


def advise(scene, result, *, base=None, start_dir: str = "start", structural=None,
           max_trials=None) -> list:
    """The advice for ``result`` (a :class:`~.solve.CouetteResult` of ``scene``) that
    did not converge or converged at the packing limit; ``[]`` for a valid solution.

    ``base``: a scene of the same grid and effects to warm-start from (the built-in scene
    without the parameter overrides), for ``start_from``; ``start_dir``: the folder its run
    is to write; ``structural``: whether trials may compile another solver (default: in
    1D); ``max_trials``: the most trial solves (default 16 in 1D, 3 in 2D).
    """
    from ..diagnosis import AdviceCase, Trial, search_advice
    from ..spec import SceneError, apply_overrides
    from .parameters import model_from_scene
    from .solve import solve_scene

    validity = getattr(result, "validity", None)
    packing = bool(result.converged and validity is not None and validity.packing_reached())
    if result.converged and not packing:
        return []
    one_d = int(scene.geometry.dimensions) == 1
    structural = one_d if structural is None else bool(structural)
    max_trials = (16 if one_d else 3) if max_trials is None else int(max_trials)
    failure = result.failure or {}
    cont = failure.get("stokes_continuation") or {}
    reached, failed = cont.get("converged") or [], cont.get("failed_at")
    fold = reached[-1] if (reached and failed and failed / reached[-1] > 0.9) else None
    model = model_from_scene(scene)
    case = AdviceCase(
        mode="packing" if packing else str(failure.get("mode", "nonfinite")),
        stokes=float(scene.flow.stokes), nu_mean=float(scene.flow.nu_mean),
        g0=str(scene.material.g0), dry=bool(model.effects.dry),
        gas_momentum=bool(model.effects.gas_momentum), packing_limit=float(model.kt.packing),
        fold_stokes=fold,
        suggestions=tuple(s for s in failure.get("suggestions") or []
                          if s.startswith("--set numerics.max_steps=")),
        neighbours=neighbour_items(scene, base), start_dir=str(start_dir),
        structural=structural, max_trials=max_trials)

    def trial(items, start):
        try:
            sc = apply_overrides(scene, items)
            r = solve_scene(sc, initial=start)
        except (SceneError, ValueError):
            return Trial(ok=False)
        started = (r.summary.get("initial_guess") or {}).get("start_failed") is None
        if not r.converged or (start is not None and not started):
            # from a neighbour, only a solve that converged from it counts
            return Trial(ok=False, steps=int(r.summary.get("newton_iterations", 0)))
        nu = (r.fields or r.profile)["nu"]
        return Trial(ok=True, packing=bool(r.validity.packing_reached()),
                     nu_max=float(np.max(nu)), steps=int(r.summary["newton_iterations"]),
                     state=(r.Y, r.z))

    return search_advice(case, trial)
