"""Diagnostics of a failed Couette solve, 1D or 2D (where a converged state leaves the
theory is :mod:`gasgrain.scenes.validity`, wired in :func:`.solve.solve_scene`).

- :func:`failure_report` -- the failure mode and what fits it (from
  :func:`gasgrain.scenes.diagnosis.diagnose`), the dominant equation and where it sits, the
  extremes of the last iterate and of the last converged continuation state (the
  ``failure.json`` of ``gasgrain solve``).
"""

from __future__ import annotations

import numpy as np

from ... import solver as _solver
from ..diagnosis import diagnose
from .terms import wall_speeds


__all__ = ["failure_report", "state_summary"]


def state_summary(model, state) -> dict:
    """Extremes of nu and T/dU² (with r/d) of one iterate's interior cells; non-finite values
    are counted, never written (``failure.json`` holds finite numbers only)."""
    r = np.asarray(model.grid.centres)[1:-1]
    I = (slice(1, -1), slice(1, -1)) if model.nz else slice(1, -1)  # noqa: E741
    out = {}
    for name, key in (("nu", "nu"), ("T_over_dU2", "T")):
        a = np.asarray(getattr(state, key), dtype=float)[I]
        ok = np.isfinite(a)
        entry = dict(nonfinite_cells=int((~ok).sum()))
        if ok.any():
            b = np.where(ok, a, np.nan)
            kmin, kmax = np.nanargmin(b), np.nanargmax(b)
            imin = np.unravel_index(kmin, b.shape)[0]
            imax = np.unravel_index(kmax, b.shape)[0]
            entry.update(min=float(b.ravel()[kmin]), min_at_r_over_d=float(r[imin]),
                         max=float(b.ravel()[kmax]), max_at_r_over_d=float(r[imax]))
        out[name] = entry
    return out


def _interior(model, state):
    I = (slice(1, -1), slice(1, -1)) if model.nz else slice(1, -1)  # noqa: E741
    r = np.asarray(model.grid.centres)[1:-1]
    nu, T = np.asarray(state.nu)[I], np.asarray(state.T)[I]
    if model.nz:
        r = np.broadcast_to(r[:, None], nu.shape)
    return nu, T, r


def failure_report(model, params, sol, fn, state, continuation=None) -> dict:
    """The diagnosis of a failed solve (the ``failure.json`` of ``gasgrain solve``).

    ``fn`` is the scaled residual, ``state`` the :class:`~.terms.CellState` at the solver's
    last accepted (finite) iterate, ``continuation`` the record of the Stokes continuation of
    :func:`~.solve.solve_robust` (``converged``: the Stokes numbers reached, ``failed_at``,
    ``last_state``: the state at the last converged one), if it ran. The failure mode, its
    message and the suggestions come from :func:`gasgrain.scenes.diagnosis.diagnose`; the
    physical reading (a jam) is drawn only from a finite iterate inside the domain.
    """
    F_loc, F_glob = fn(sol.Y, sol.z, params)
    F = np.abs(np.asarray(F_loc))
    F = np.where(np.isfinite(F), F, np.inf)
    i, k = np.unravel_index(int(np.argmax(F)), F.shape)
    result = _solver.RESULTS[sol.result] or "successful"
    nu, T, r = _interior(model, state)
    diag = diagnose(result, steps=int(sol.steps), max_steps=int(model.max_steps),
                    residual_history=np.asarray(sol.residual_history), nu=nu, T=T, r=r,
                    packing=float(model.kt.packing), tol=float(model.tol))
    suggestions = list(diag.suggestions)
    notes = list(diag.notes)
    rep = dict(mode=diag.mode, message=diag.message)
    if continuation:
        reached = continuation.get("converged") or []
        failed = continuation.get("failed_at")
        if reached:
            txt = (f"Stokes continuation from St = {reached[0]:g} converged down to St = "
                   f"{reached[-1]:g}" + (f" and failed at St = {failed:g}" if failed else ""))
            last = continuation.get("last_state")
            if last is not None:
                rep["last_converged"] = dict(stokes=float(reached[-1]),
                                             **state_summary(model, last))
                lnu, lT, _ = _interior(model, last)
                txt += (f" (there nu_max = {float(np.max(lnu)):.3f}, T_min/dU² = "
                        f"{float(np.min(lT)):.3g})")
        else:
            txt = "Stokes continuation failed at its first step" + (
                f" (St = {failed:g})" if failed else "")
        notes.insert(0, txt)
        rep["stokes_continuation"] = dict(converged=[float(x) for x in reached],
                                          failed_at=None if failed is None else float(failed))
        # the generic "continue from a converged neighbour" was tried in St: say what is left
        suggestions = [s for s in suggestions if not s.startswith("continue from a converged")]
        if reached and failed and failed / reached[-1] > 0.9:
            # a step of a few per cent fails from a converged state: the branch turns back
            # (a fold: T_min falls and nu_max rises ever faster as St approaches it)
            suggestions.insert(0, f"no steady state on the branch continued from the dry "
                                  f"cell below St ~ {reached[-1]:.3g} (continuation steps of "
                                  f"{100 * (1 - failed / reached[-1]):.0f}% fail from a "
                                  "converged state: a turning point); use flow.stokes >= "
                                  f"{reached[-1]:.3g}" + (
                                      "" if model.effects.gas_momentum else
                                      " or turn effects.gas_momentum on (the gas then "
                                      "carries part of the shear)"))
        elif reached:
            suggestions.insert(1 if diag.jammed else 0,
                               f"the cell solves at St = {reached[-1]:g}: approach the target "
                               "from there in other keys (flow.nu_mean, material.e) or use "
                               "the converged profile as a guess (gasgrain.scenes.couette."
                               "solve_couette with Y0, z0)")
    u_in, u_out = (float(u) for u in wall_speeds(params))
    mean = 0.5 * abs(u_in + u_out)
    if model.grid.kind == "annulus" and mean > 10.0:
        # nearly co-rotating walls: a rigid rotation of mean speed >> dU loads the grains
        # centripetally (u²/r) far beyond what shear heating (T ~ dU²) can hold
        # a finding, not a change the command line could try for the user: a note
        notes.append(f"the walls' mean speed is {mean:.3g} dU (inner_speed "
                     f"{float(params.inner_speed):g}, outer_speed "
                     f"{float(params.outer_speed):g}): the centripetal load of the rigid "
                     "rotation, not the shear, sets this state")
    rep.update(residual_history=diag.residual_history,
               dominant_location_r_over_d=float(model.grid.centres[i]))
    if model.nz:
        nz2 = model.nz + 2
        if k == F.shape[1] - 1:
            eq, j = "radial balance", None
        else:
            eq, j = model.equations[k // nz2], int(k % nz2)
        rep.update(
            dominant_equation=eq, dominant_cell=[int(i), j],
            dominant_location_z_over_d=None if j is None else float(model.z_centres[j]),
            dominant_is_wall=bool(i in (0, model.nr + 1) or j in (0, nz2 - 1)),
        )
    else:
        rep.update(dominant_equation=model.equations[k], dominant_cell=int(i),
                   dominant_is_wall=bool(i in (0, model.grid.n + 1)))
    glob = np.abs(np.asarray(F_glob))
    rep.update(
        global_constraint_residual=float(glob.max()) if np.all(np.isfinite(glob)) else None,
        result=result,
        last_iterate=dict(judged=diag.mode != "nonfinite" and not any(
            "not judged" in n or "no physical reading" in n for n in diag.notes),
            **state_summary(model, state)),
        suggestions=suggestions,
        notes=notes,
        diagnosis=dict(diag.to_dict(), suggestions=suggestions, notes=notes),
    )
    return rep
