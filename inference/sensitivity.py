r"""Normalised sensitivities of the temperature profile, over a sweep of one parameter.

For a profile :math:`y_i = \sqrt{T(r_i)}/\Delta U` and a parameter :math:`p_k` the normalised
(logarithmic) sensitivity is

.. math::

    S_{ik} = \frac{\partial \ln y_i}{\partial \ln p_k} = \frac{p_k}{y_i}\,
    \frac{\partial y_i}{\partial p_k},

with the derivative from implicit differentiation of the steady cell
(:mod:`inference.forward`). It is the relative change of :math:`\sqrt{T}` per relative change
of the parameter (P1 Fig. 3 shows :math:`\delta y/y` for :math:`\delta R_{diss}/R_{diss} =
\pm 0.2`, i.e. about :math:`\pm 0.2\,S`). For a parameter whose value is 0, :math:`S = 0` by
this definition; for parameters that may be negative (``k1_1``, ``log_eps_m``) :math:`S` is
:math:`\partial\ln|y|/\partial\ln|p|`, still the response to a relative change.

A sweep evaluates :math:`S` over a list of values of one (traced) parameter, batched
(:func:`inference.forward.evaluate_batch`: ``vmap``, sharded chunks, warm-started
continuation for members whose cold solve fails). In 1D a member that still fails is solved
once more as ``gasgrain solve`` solves it (:func:`gasgrain.scenes.couette.solve_robust`:
direct, then Stokes continuation from the nearly dry cell); it is recovered if that
converges, and otherwise ``reasons`` holds the solver's outcome (its result code and how far
the continuation got). ``check_fd=True`` adds central finite
differences in :math:`\ln p` (relative step ``fd_step``, the perturbed solves batched too) and
the largest relative difference

.. math::

    \max_k \frac{\max_{i,j} |S^{AD}_{ijk} - S^{FD}_{ijk}|}{\max_{i,j} |S^{FD}_{ijk}|}

(normalised per parameter by its largest sensitivity, so sign changes of :math:`S` across the
gap do not divide by zero).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from . import forward
from .parameters import expand_names, get_values, jacobian_columns, set_values, stack_params


__all__ = ["SensitivityMap", "sweep_params", "sensitivity_map", "parse_sweep"]


@dataclasses.dataclass
class SensitivityMap:
    """Result of :func:`sensitivity_map`; arrays are numpy.

    ``S[j, i, k]`` = :math:`\\partial\\ln y_i/\\partial\\ln p_k` at sweep value ``j``;
    ``y[j, i]`` the profile; ``r_over_d[i]``; ``ok[j]`` converged (NaN rows where not);
    ``S_fd`` and
    ``fd_max_rel_diff`` with ``check_fd``; ``Y[j]``, ``z[j]`` the converged states (for the
    validity of each point, :func:`inference.forward.state_validity`), ``params`` the batched
    parameter sets, ``steps[j]`` the Newton steps and ``reasons[j]`` why point ``j`` failed
    (None where it converged).
    """

    names: tuple
    sweep_key: str | None
    sweep_values: np.ndarray
    r_over_d: np.ndarray
    y: np.ndarray
    S: np.ndarray
    ok: np.ndarray
    S_fd: np.ndarray | None = None
    fd_max_rel_diff: float | None = None
    Y: np.ndarray | None = None
    z: np.ndarray | None = None
    params: object = None
    steps: np.ndarray | None = None
    reasons: list | None = None


def _robust_retry(model, pb, ev, j, backend, wrt):
    """Point ``j`` of a 1D sweep whose batched solve and continuation failed, solved as
    ``gasgrain solve`` solves it (:func:`gasgrain.scenes.couette.solve_robust`: the direct
    solve, then Stokes continuation from the nearly dry cell). Returns ``(evaluation or None,
    reason or None)``: the warm evaluation at its state when it converges, else the solver's
    reason for the failure."""
    from gasgrain.scenes import couette
    from gasgrain.solver import RESULTS

    pj = jax.tree.map(lambda a: a[j], pb)
    if backend.robust is not forward.COUETTE.robust:  # another physics: its robust solve
        Y, z, ok = backend.robust(model, pj)
        if ok:
            evj = forward.evaluate(model, pj, Y, z, backend=backend, wrt=wrt)
            if bool(evj.ok):
                return evj, None
        return None, "the backend's robust solve did not converge"
    sol, path, info = couette.solve_robust(model, pj, with_info=True)
    if forward._converged(sol):
        evj = forward.evaluate(model, pj, sol.Y, sol.z, backend=backend, wrt=wrt)
        if bool(evj.ok):
            return evj, None
        return None, ("the solve converged but the profile or its Jacobian is not finite")
    why = RESULTS[sol.result] or "the solve did not converge"
    cont = info.get("continuation")
    if cont:
        reached = cont.get("converged") or []
        where = (f"Stokes continuation from St = {couette_start():g} reached St = "
                 f"{reached[-1]:.4g}" if reached else
                 f"Stokes continuation from St = {couette_start():g} found no converged state")
        if cont.get("failed_at") is not None:
            where += f" and failed at St = {float(cont['failed_at']):.4g}"
        return None, f"{why.rstrip('.')} ({where})"
    return None, (f"{why.rstrip('.')} (after {int(sol.steps)} Newton steps from the scene's "
                  "initial guess)")


def couette_start() -> float:
    """The Stokes number where the robust solve's continuation starts (the nearly dry cell)."""
    from gasgrain.scenes.couette.solve import STOKES_CONTINUATION_START

    return float(STOKES_CONTINUATION_START)


def _retry_failed(model, pb, ev, backend, wrt):
    """A 1D sweep's evaluation with each failed point retried by :func:`_robust_retry`: the
    rows it recovers replaced, and ``{j: reason}`` of the points that still fail."""
    reasons = {}
    rows = {}
    for j in np.flatnonzero(~np.asarray(ev.ok)):
        evj, why = _robust_retry(model, pb, ev, int(j), backend, wrt)
        if evj is None:
            reasons[int(j)] = why
        else:
            rows[int(j)] = evj
    if not rows:
        return ev, reasons

    def put(batch, *vals):
        batch = np.array(batch)
        for k, v in zip(rows, vals):
            batch[k] = v
        return batch

    fields = [jax.tree.map(put, getattr(ev, f), *[getattr(r, f) for r in rows.values()])
              for f in ("y", "jac", "Y", "z", "ok", "steps")]
    return forward.Evaluation(*fields), reasons


def _failure_reasons(model, ok, reasons) -> list:
    """Why each sweep point failed (None where it converged): the solver's reason from
    :func:`_retry_failed` (1D), or what was tried (2D)."""
    out = []
    for j, okj in enumerate(ok):
        if okj:
            out.append(None)
        elif j in reasons:
            out.append(reasons[j])
        else:
            out.append("the 2D continuation step from the previous sweep point and the cold "
                       "solve (1D profile as the guess, Stokes continuation) did not converge"
                       if model.nz else "the solve did not converge")
    return out


def parse_sweep(text: str):
    """``"KEY=START:STOP:N[:log]"`` -> ``(key, values, log)``; raises ``ValueError`` naming
    the bad part (N >= 1 integer, log needs START, STOP > 0)."""
    key, eq, rng = str(text).partition("=")
    parts = rng.split(":")
    if not eq or not key.strip() or len(parts) not in (3, 4):
        raise ValueError(f"--sweep {text!r} must look like KEY=START:STOP:N[:log]")
    from gasgrain.numbers import read_float

    try:
        start, stop = (read_float(p, allow_inf=False) for p in parts[:2])
    except ValueError as exc:
        raise ValueError(f"--sweep {text!r}: START and STOP must be finite numbers ({exc})") \
            from None
    try:
        n = int(parts[2])
    except ValueError:
        raise ValueError(f"--sweep {text!r}: N must be an integer") from None
    log = len(parts) == 4
    if log and parts[3] != "log":
        raise ValueError(f"--sweep {text!r}: the optional 4th field must be 'log'")
    if n < 1 or n > 100000:
        raise ValueError(f"--sweep {text!r}: N={n} must be in [1, 100000]")
    if not (np.isfinite(start) and np.isfinite(stop)):
        raise ValueError(f"--sweep {text!r}: START and STOP must be finite")
    if log and not (start > 0 and stop > 0):
        raise ValueError(f"--sweep {text!r}: a log sweep needs START > 0 and STOP > 0")
    values = np.geomspace(start, stop, n) if log else np.linspace(start, stop, n)
    return key.strip(), values, log


def sweep_params(params, key: str | None, values):
    """Batched ``CouetteParams``: ``params`` with scalar parameter ``key`` set to each value
    (one member with the unchanged ``params`` when ``key`` is None)."""
    if key is None:
        return stack_params([params])
    return stack_params([set_values(params, (key,), jnp.asarray([float(v)])) for v in values])


def _elasticities(ev, params_batch, names):
    dy = np.asarray(jacobian_columns(ev.jac, names))  # (b, n, p)
    p = np.asarray(get_values(params_batch, names))  # (b, p)
    return p[:, None, :] * dy / ev.y[:, :, None]


def sensitivity_map(model, params, names, sweep_key: str | None = None, sweep_values=None, *,
                    check_fd: bool = False, fd_step: float = 1e-4, chunk: int = 8,
                    progress: bool = True, backend=forward.COUETTE) -> SensitivityMap:
    """Normalised sensitivities :math:`\\partial\\ln y/\\partial\\ln p` over a sweep.

    Parameters
    ----------
    model, params : CouetteModel, CouetteParams
        The cell (static structure) and the base point.
    names : sequence of str
        Parameters (``k1`` expands to its four coefficients; see :mod:`inference.parameters`).
    sweep_key : str or None
        A scalar parameter name to sweep (traced: no recompilation), or None for one point.
    sweep_values : array_like
        Values of ``sweep_key``.
    check_fd : bool
        Also compute central finite differences (relative step ``fd_step``) and
        ``fd_max_rel_diff`` (module docstring).
    """
    names = expand_names(names)
    values = np.asarray([np.nan] if sweep_key is None else sweep_values, dtype=float)
    pb = sweep_params(params, sweep_key, values)
    kw = dict(chunk=chunk, progress=progress, backend=backend,
              wrt=forward.jacobian_choice(model, names))
    ev = forward.evaluate_batch(model, pb, **kw)
    reasons = {}
    if not model.nz and not np.all(ev.ok):
        ev, reasons = _retry_failed(model, pb, ev, backend, kw["wrt"])
    r = np.asarray(backend.observables(model, params, ev.Y[0], ev.z[0])["r_over_d"])
    S = _elasticities(ev, pb, names)
    S = np.where(ev.ok[:, None, None], S, np.nan)  # failed solves are NaN, never garbage
    out = SensitivityMap(names, sweep_key, values, r, np.where(ev.ok[:, None], ev.y, np.nan),
                         S, ev.ok, Y=ev.Y, z=ev.z, params=pb, steps=np.asarray(ev.steps),
                         reasons=_failure_reasons(model, ev.ok, reasons))
    if not check_fd:
        return out
    b, p = S.shape[0], len(names)
    base = np.array(get_values(pb, names))
    members = []
    for j in range(b):
        pj = jax.tree.map(lambda a, j=j: a[j], pb)
        for k in range(p):
            for sgn in (1.0, -1.0):
                v = base[j].copy()
                v[k] = v[k] * (1.0 + sgn * fd_step)
                members.append(set_values(pj, names, jnp.asarray(v)))
    evp = forward.evaluate_batch(model, stack_params(members), **kw)
    yp = evp.y.reshape(b, p, 2, -1)
    denom = np.log1p(fd_step) - np.log1p(-fd_step)
    S_fd = np.moveaxis((np.log(yp[:, :, 0]) - np.log(yp[:, :, 1])) / denom, 1, 2)  # (b, n, p)
    zero = base == 0.0
    S_fd = np.where(zero[:, None, :], 0.0, S_fd)
    good = ev.ok & evp.ok.reshape(b, -1).all(axis=1)
    diffs = []
    for k in range(p):
        ref = np.max(np.abs(S_fd[good, :, k])) if good.any() else 0.0
        err = np.max(np.abs(S[good, :, k] - S_fd[good, :, k])) if good.any() else np.inf
        diffs.append(err / ref if ref > 0 else err)
    out.S_fd = S_fd
    out.fd_max_rel_diff = float(max(diffs))
    return out
