"""``gasgrain sensitivity``, ``gasgrain fit`` and ``gasgrain synth``: inverse problems.

- ``gasgrain sensitivity SCENE --param NAME [--param ...] [--sweep KEY=START:STOP:N[:log]]
  [--check-fd]`` writes ``sensitivity.csv`` (one row per sweep value and radius: the sweep
  value, ``r_over_d``, ``sqrtT_over_dU`` and ``dlnsqrtT_dln_<name>`` per parameter, after
  comment and units lines), ``sensitivity.png`` (heat maps over r and the swept value; failed
  rows grey and hatched, rows at the packing limit outlined and hatched) and ``summary.json``
  (``params``, ``sweep``, ``converged``, ``failed`` with the reason of each failed point,
  ``validity`` per point, ``at_packing_limit``, ``violated``, ``geometry_notes``; with
  ``--check-fd`` ``fd_max_rel_diff``).
- ``gasgrain fit SCENE MEASURED.csv --param NAME [...]`` fits by weighted least squares
  (:mod:`inference.fit`) and writes ``fit.json`` (``params.<name>.value``/``stderr``,
  ``correlation``, ``chi2_per_dof``, ``iterations``, ``converged``, ``validity`` of the fitted
  state, ``initial_state``; with ``--profile NAME`` a profile-likelihood interval),
  ``fit.csv`` and ``fit.png`` (data, fit, residuals).
  MEASURED.csv: columns ``r_over_d, sqrtT_over_dU, sigma`` (:mod:`inference.measured`).
- ``gasgrain synth SCENE --noise REL --seed S --out DIR`` writes a simulated measurement
  ``DIR/measured.csv`` in that format (labelled ``# SIMULATED DATA``) and
  ``DIR/measured.json`` with the truth and the validity block of the sampled state.

Parameter names are those of the cell's parameter table
(:data:`gasgrain.scenes.couette.parameters.PARAMETERS`: ``rdiss_scale``, ``k1`` or
``k1_0..k1_3``, ``e``, ``e_w``, ``stokes``, ..., and in 2D the side-wall ``e_sw``, ``mu_sw``,
``beta0_sw``, ``side_speed``) or scene keys such as ``flow.stokes``.

Every input is validated after the scene is loaded (:func:`load_cell_scene`) and before the
model is built (:func:`cell_model`) or anything compiled: exit 2, one line, nothing written.
Every state a command uses is judged by the validity block of ``gasgrain solve``
(:func:`inference.forward.state_validity`): ``synth`` (the sampled state) and ``fit`` (its
initial state, before any fitting, and the fitted state) refuse a state at the packing limit
(exit 3, only ``failure.json``) unless ``--allow-packing``; ``sensitivity`` flags each sweep
point. Other violated criteria are one warning line each (:class:`._run.WarningLog`), the
geometry's gap/radius criterion one note. A fit or sweep that does not converge writes its
files and exits 3. docs/inverse-problems.md describes the outputs.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._common import NotConvergedError, OutputStage, UserError, default_out, parse_float, \
    remove_stale
from ._validity import criterion_lines, geometry_notes, log_block, packs, refuse, validity_doc


__all__ = ["add_parser", "run_sensitivity", "run_fit", "run_synth", "load_cell",
           "load_cell_scene", "cell_model", "check_names"]



def _scene_args(p) -> None:
    p.add_argument("scene", metavar="SCENE",
                   help="a built-in scene name (see `gasgrain scenes`) or a TOML file")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable)")


def _param_help() -> str:
    """The ``--param`` help, from the cell's parameter table."""
    from ..scenes.couette.parameters import PARAMETERS

    def one(p):
        if p.size > 1:
            return f"{p.name} (or {p.name}_0..{p.name}_{p.size - 1})"
        key = f"ln {p.scene_key}" if p.name.startswith("log_") else p.scene_key
        return f"{p.name} ({key}{', 2D' if p.dims == (2,) else ''})"

    names = ", ".join(one(p) for p in PARAMETERS)
    return f"a parameter (repeatable): {names}"


def _param_arg(p) -> None:
    p.add_argument("--param", dest="params", action="append", default=[], metavar="NAME",
                   help=_param_help())


def add_parser(subparsers) -> None:
    """Register ``sensitivity``, ``fit`` and ``synth``."""
    s = subparsers.add_parser(
        "sensitivity", help="normalised sensitivities dln(sqrtT)/dln(param) over a sweep",
        description="Implicit-gradient sensitivities of the sqrt(T) profile, batched over a "
                    "sweep of one parameter; writes sensitivity.csv, sensitivity.png, "
                    "summary.json.")
    _scene_args(s)
    _param_arg(s)
    s.add_argument("--sweep", metavar="KEY=START:STOP:N[:log]",
                   help="sweep a parameter (e.g. flow.stokes=10:1000:64:log); default: none")
    s.add_argument("--check-fd", action="store_true",
                   help="also central finite differences; report fd_max_rel_diff")
    s.add_argument("--chunk", type=int, default=8, metavar="N",
                   help="solves per batched call (rounded up to a multiple of the device "
                        "count; default %(default)s)")
    s.add_argument("--out", default=default_out("sensitivity"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    s.set_defaults(func=run_sensitivity)

    f = subparsers.add_parser(
        "fit", help="fit parameters to a measured sqrt(T) profile",
        description="Weighted least squares through the steady solve (Levenberg-Marquardt); "
                    "MEASURED.csv has columns r_over_d, sqrtT_over_dU, sigma. Writes fit.json, "
                    "fit.csv, fit.png.")
    _scene_args(f)
    f.add_argument("measured", metavar="MEASURED.csv", help="the measured profile (CSV)")
    _param_arg(f)
    f.add_argument("--init", action="append", default=[], metavar="NAME=VALUE",
                   help="initial value of a fitted parameter (default: the scene's value)")
    f.add_argument("--method", default="lm", choices=("lm", "optimistix", "adam", "lbfgs"),
                   help="optimiser (default %(default)s)")
    f.add_argument("--profile", metavar="NAME",
                   help="also a profile-likelihood interval for this fitted parameter")
    f.add_argument("--max-iter", type=int, default=None, metavar="N",
                   help="iteration limit (default: 100 for lm/optimistix)")
    f.add_argument("--scale-covariance", action="store_true",
                   help="rescale the covariance by chi2/dof (when sigma is not trusted)")
    f.add_argument("--allow-packing", action="store_true",
                   help="write the fit even where the fitted state reaches the packing limit "
                        "(otherwise: exit 3, failure.json with the validity block)")
    f.add_argument("--out", default=default_out("fit"), metavar="DIR",
                   help="output folder (default: %(default)s)")
    f.set_defaults(func=run_fit)

    y = subparsers.add_parser(
        "synth", help="write a simulated (synthetic) measured profile",
        description="Solve the scene and write sqrt(T)/dU at the cell centres with Gaussian "
                    "noise, in the format `gasgrain fit` reads, labelled as simulated.")
    _scene_args(y)
    y.add_argument("--noise", type=parse_float, required=True, metavar="REL",
                   help="relative noise: sigma = REL * sqrtT (>= 0)")
    y.add_argument("--noise-abs", type=parse_float, default=0.0, metavar="ABS",
                   help="absolute noise added to sigma, in units of dU (default 0)")
    y.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (>= 0)")
    y.add_argument("--allow-packing", action="store_true",
                   help="write the profile even where the sampled state reaches the packing "
                        "limit (otherwise: exit 3, failure.json with the validity block)")
    y.add_argument("--out", default=default_out("synth"), metavar="DIR",
                   help="output folder for measured.csv and measured.json (default: "
                        "%(default)s)")
    y.set_defaults(func=run_synth)


def load_cell_scene(source, overrides):
    """The Couette scene of ``source`` with ``overrides`` (recorded for the run's provenance),
    float64 switched on; no model is built and nothing is compiled, so every other input can
    be checked before any work. :class:`UserError` on any problem."""
    from ..scenes.spec import SceneError, load_scene

    try:
        scene = load_scene(source, overrides)
    except SceneError as exc:
        raise UserError(str(exc)) from None
    from ._run import record_scene

    record_scene(scene)
    if scene.numerics.precision != "float64":
        raise UserError("numerics.precision=float32: the inverse problems run in float64")
    from .. import enable_float64

    enable_float64()
    return scene


def cell_model(scene):
    """``(model, params)`` of a scene from :func:`load_cell_scene`, 1D or 2D
    (``geometry.dimensions``)."""
    from ..scenes.couette import model_from_scene, params_from_scene

    return model_from_scene(scene), params_from_scene(scene)


def load_cell(source, overrides):
    """``(scene, model, params)`` of a Couette scene, 1D or 2D (``geometry.dimensions``);
    :class:`UserError` on any problem. Switches JAX to float64 (the solves need it)."""
    scene = load_cell_scene(source, overrides)
    return (scene, *cell_model(scene))


def check_names(names, scene, option="--param") -> tuple:
    """Expanded parameter names; a gas parameter in a dry scene, or a side-wall parameter in
    a 1D scene, is a :class:`UserError`."""
    from inference.parameters import GAS_PARAMS, applies_to, expand_names

    if not names:
        raise UserError(f"{option}: give at least one parameter (e.g. {option} rdiss_scale)")
    try:
        out = expand_names(names)
    except ValueError as exc:
        raise UserError(f"{option}: {exc}") from None
    if scene.dry:
        bad = [n for n in out if n in GAS_PARAMS]
        if bad:
            raise UserError(f"{option} {bad[0]}: the scene is dry (flow.stokes=inf), so the gas "
                            f"parameters have no effect; set flow.stokes to a finite value")
    dims = scene.geometry.dimensions
    bad = [n for n in out if not applies_to(n, dims)]
    if bad:
        raise UserError(f"{option} {bad[0]}: a side-wall parameter has no effect in a 1D scene "
                        f"(set geometry.dimensions=2)")
    return out


def _check_out_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")


def _finite_summary(v):
    return v if (not isinstance(v, float) or math.isfinite(v)) else None


# --------------------------------------------------------------------------- sensitivity
SENSITIVITY_OUTPUTS = ("sensitivity.csv", "sensitivity.png", "summary.json")


def _param_unit(key) -> str:
    from ..scenes.couette.parameters import row

    unit = row(key).unit
    return "1" if unit == "-" else unit


def _param_label(key) -> str:
    """Axis label of a parameter: its name, its scene key and unit."""
    from ..scenes.couette.parameters import row

    r = row(key)
    unit = _param_unit(key)
    scene_key = f"ln {r.scene_key}" if r.name.startswith("log_") else r.scene_key
    if key.startswith("k1_"):
        scene_key = f"{r.scene_key}[{key[3:]}]"
    return f"{key} ({scene_key}) [{unit}]"


def run_sensitivity(args) -> int:
    from inference.parameters import GAS_PARAMS, check_value, resolve_name
    from inference.sensitivity import parse_sweep

    scene = load_cell_scene(args.scene, args.overrides)
    names = check_names(args.params, scene)
    out = Path(args.out)
    _check_out_dir(out)
    if not 1 <= args.chunk <= 4096:
        raise UserError(f"--chunk={args.chunk} must be in [1, 4096]")
    key = values = None
    log = False
    if args.sweep:
        try:
            raw, values, log = parse_sweep(args.sweep)
            key = resolve_name(raw)
        except ValueError as exc:
            raise UserError(str(exc) if str(exc).startswith("--sweep") else
                            f"--sweep: {exc}") from None
        if key == "k1":
            raise UserError("--sweep k1: sweep one coefficient (k1_0 ... k1_3)")
        if scene.dry and key in GAS_PARAMS:
            raise UserError(f"--sweep {key}: the scene is dry (flow.stokes=inf)")
        check_names([key], scene, option="--sweep")
        for v in values:
            try:
                check_value(key, float(v))
            except ValueError as exc:
                raise UserError(f"--sweep: {exc}") from None

    from inference.forward import state_validity
    from inference.sensitivity import sensitivity_map

    from ._run import WarningLog

    model, params = cell_model(scene)
    sm = sensitivity_map(model, params, names, key, values, check_fd=args.check_fd,
                         chunk=args.chunk, progress=True)
    import jax

    nb, nr = sm.y.shape
    blocks = []
    for j in range(nb):
        if not sm.ok[j]:
            blocks.append(None)
            continue
        pj = jax.tree.map(lambda a, j=j: np.asarray(a)[j], sm.params)
        blocks.append(state_validity(scene, model, pj, sm.Y[j], sm.z[j]).block)
    packed = np.array([packs(b) for b in blocks], dtype=bool)
    label = key or "point"
    shown = (lambda j: f"{key} = {sm.sweep_values[j]:.6g}") if key else (lambda j: "the point")

    wlog = WarningLog()
    notes = []
    for b in blocks:
        for m in geometry_notes(b or {}):
            if m not in notes:
                notes.append(m)
    for m in notes:
        wlog.note(m)
    flagged: dict[str, list[int]] = {}
    first_line: dict[str, str] = {}
    for j, b in enumerate(blocks):
        for name, line in criterion_lines(b or {}).items():
            flagged.setdefault(name, []).append(j)
            first_line.setdefault(name, line)
    for name, idx in flagged.items():
        if key is None:
            wlog.warn(first_line[name])
            continue
        vals = ", ".join(f"{sm.sweep_values[j]:.4g}" for j in idx)
        tail = " (marked on sensitivity.png)" if name == "packing" else ""
        wlog.warn(f"{name} violated at {len(idx)} of {nb} sweep points ({key} = {vals})"
                  f"{tail}; e.g. {first_line[name]}")
    failed = [dict(index=j, value=(float(sm.sweep_values[j]) if key else None),
                   reason=sm.reasons[j]) for j in range(nb) if not sm.ok[j]]
    if failed:
        what = ", ".join(f"{sm.sweep_values[f['index']]:.4g}" for f in failed) if key else ""
        wlog.warn(f"{len(failed)} of {nb} sweep point(s) did not converge"
                  f"{f' ({key} = {what})' if key else ''}: their rows in sensitivity.csv have "
                  f"empty fields; summary.json 'failed' gives each reason")

    cols = [(label, np.repeat(sm.sweep_values, nr)), ("r_over_d", np.tile(sm.r_over_d, nb)),
            ("sqrtT_over_dU", sm.y.ravel())]
    cols += [(f"dlnsqrtT_dln_{n}", sm.S[:, :, k].ravel()) for k, n in enumerate(names)]
    units = {"r_over_d": "d", "sqrtT_over_dU": "dU",
             **{f"dlnsqrtT_dln_{n}": "1" for n in names}}
    if key:
        units[label] = _param_unit(key)
    depth = "depth-averaged " if model.nz else ""
    comments = [f"{scene.name}: normalised sensitivities dln(sqrtT)/dln(param) of the "
                f"{depth}sqrt(T)/dU profile",
                f"quantity: {depth}sqrt(T)/dU" + (" (2D cell)" if model.nz else ""),
                "empty fields: a sweep point whose solve did not converge (summary.json failed)"]
    if packed.any():
        comments.append("sweep points at the packing limit (not predictions): " + ", ".join(
            shown(j) for j in np.flatnonzero(packed)))
    summary = dict(
        scene=scene.name, params=list(names),
        sweep=dict(key=key, values=sm.sweep_values.tolist() if key else [], log=log,
                   unit=_param_unit(key) if key else None),
        converged=sm.ok.tolist(), all_converged=bool(sm.ok.all()),
        failed=failed,
        sensitivity="dln(sqrtT)/dln(param) (implicit forward-mode gradients)",
        cells=model.grid.n, dimensions=model.dimensions, devices=len(jax.devices()),
        quantity=("depth-averaged sqrt(T)/dU" if model.nz else "sqrt(T)/dU"),
        validity=blocks, at_packing_limit=packed.tolist(),
        violated={name: idx for name, idx in flagged.items()},
        geometry_notes=notes, warnings=wlog.lines,
    )
    if args.check_fd:
        summary["fd_max_rel_diff"] = _finite_summary(sm.fd_max_rel_diff)
    from ._common import write_csv

    with OutputStage(out) as st:
        write_csv(st, "sensitivity.csv", cols, units=units, comments=comments)
        st.write_json("summary.json", summary)
        _plot_sensitivity(sm, st.path("sensitivity.png"), log, scene.name, packed,
                          depth_averaged=bool(model.nz), xlabel=_xlabel(scene))
    wlog.flush()
    if not sm.ok.any():
        raise NotConvergedError(f"{scene.name}: no sweep point converged; wrote {out}")
    msg = f"{scene.name}: sensitivities of {', '.join(names)} at {nb} point(s)"
    flags = ([f"{len(failed)} failed"] if failed else []) + (
        [f"{int(packed.sum())} at the packing limit"] if packed.any() else [])
    if flags:
        msg += f" ({', '.join(flags)})"
    if args.check_fd:
        msg += f"; fd_max_rel_diff {sm.fd_max_rel_diff:.2e}"
    print(msg + f"; wrote {', '.join(st.names)} to {out}")
    return 0


def _edges(values, log):
    """Cell edges around sorted or reversed ``values`` (geometric midpoints on a log axis)."""
    v = np.asarray(values, dtype=float)
    if v.size == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if log else np.array([v[0] - 0.5, v[0] + 0.5])
    t = np.log(v) if log else v
    mid = 0.5 * (t[1:] + t[:-1])
    e = np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])
    return np.exp(e) if log else e


def _xlabel(scene) -> str:
    """The profile coordinate's axis label: the radius of the annulus, the distance across
    the planar cell (both columns are ``r_over_d``)."""
    if scene is not None and scene.geometry.kind != "annulus":
        return "x/d (distance from the inner bump plane, in particle diameters)"
    return "r/d (radius in particle diameters)"


def _plot_sensitivity(sm, path, log, title, packed=None, depth_averaged=False,
                      xlabel=_xlabel(None)):
    """Write :func:`sensitivity_figure` to ``path``."""
    import matplotlib.pyplot as plt

    fig = sensitivity_figure(sm, log, title, packed, depth_averaged, xlabel)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sensitivity_figure(sm, log, title, packed=None, depth_averaged=False,
                       xlabel=_xlabel(None)):
    """The figure of ``sensitivity.png``: heat maps of dln sqrtT / dln p over r/d and the
    swept parameter (its name, scene key and unit on the axis; curves for one point); failed
    rows grey and hatched (not white, the colour of zero), rows at the packing limit outlined
    in red and hatched, each named in the legend; labelled colourbars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    packed = np.zeros(sm.ok.shape, bool) if packed is None else np.asarray(packed, bool)
    p = len(sm.names)
    fig, axes = plt.subplots(1, p, figsize=(4.6 * p, 3.9), squeeze=False)
    quantity = "depth-averaged √T" if depth_averaged else "√T"
    for k, ax in enumerate(axes[0]):
        S = np.where(sm.ok[:, None], sm.S[:, :, k], np.nan)
        what = f"∂ln {quantity} / ∂ln {sm.names[k]}"
        if sm.sweep_key is None or S.shape[0] == 1:
            if sm.ok[0]:
                ax.plot(sm.r_over_d, S[0], "--" if packed[0] else "-",
                        label="at the packing limit (not a prediction)" if packed[0] else None)
                if packed[0]:
                    ax.legend(fontsize=7)
            else:
                ax.text(0.5, 0.5, "solve did not converge\n(summary.json: failed)",
                        ha="center", va="center", transform=ax.transAxes, color="0.4")
            ax.set_ylabel(f"{what} [1]")
        else:
            # the colour scale of the points inside the theory (a packed row saturates)
            inside = S[~packed] if (sm.ok & ~packed).any() else S
            finite = np.abs(inside[np.isfinite(inside)])
            vmax = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
            over = bool(np.nanmax(np.abs(S)) > vmax) if np.isfinite(S).any() else False
            cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.6")
            m = ax.pcolormesh(sm.r_over_d, sm.sweep_values, np.ma.masked_invalid(S),
                              shading="nearest", cmap=cmap, vmin=-vmax, vmax=vmax)
            cb = fig.colorbar(m, ax=ax, extend="both" if over else "neither")
            cb.set_label(f"{what} [1]", fontsize=8)
            edges = _edges(sm.sweep_values, log)
            lo_e, hi_e = np.minimum(edges[:-1], edges[1:]), np.maximum(edges[:-1], edges[1:])
            x0, x1 = float(sm.r_over_d.min()), float(sm.r_over_d.max())
            dx = 0.5 * (sm.r_over_d[1] - sm.r_over_d[0]) if sm.r_over_d.size > 1 else 0.5
            handles = []
            for j in np.flatnonzero(~sm.ok):
                ax.add_patch(Rectangle((x0 - dx, lo_e[j]), x1 - x0 + 2 * dx, hi_e[j] - lo_e[j],
                                       facecolor="0.6", edgecolor="0.25", hatch="//", lw=0.0))
            if (~sm.ok).any():
                handles.append(Patch(facecolor="0.6", edgecolor="0.25", hatch="//",
                                     label="solve did not converge"))
            for j in np.flatnonzero(packed):
                ax.add_patch(Rectangle((x0 - dx, lo_e[j]), x1 - x0 + 2 * dx, hi_e[j] - lo_e[j],
                                       facecolor="none", edgecolor="tab:red", hatch="x",
                                       lw=1.0))
            if packed.any():
                handles.append(Patch(facecolor="none", edgecolor="tab:red", hatch="x",
                                     label="at the packing limit (not a prediction)"))
            if handles:
                ax.legend(handles=handles, fontsize=7, loc="upper center",
                          bbox_to_anchor=(0.5, -0.2), ncol=1, frameon=False)
            ax.set_ylabel(_param_label(sm.sweep_key), fontsize=8)
            if log:
                ax.set_yscale("log")
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_title(what, fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- fit
FIT_OUTPUTS = ("fit.json", "fit.csv", "fit.png", "failure.json")


def _parse_init(items, names) -> dict:
    from inference.parameters import check_value, resolve_name

    init = {}
    for item in items:
        key, eq, text = str(item).partition("=")
        try:
            name = resolve_name(key)
        except ValueError as exc:
            raise UserError(f"--init {item}: {exc}") from None
        if not eq or name not in names:
            raise UserError(f"--init {item}: must look like NAME=VALUE with NAME a fitted "
                            f"parameter ({', '.join(names)})")
        try:
            value = parse_float(text.strip())
        except UserError as exc:
            raise UserError(f"--init {item}: {exc}") from None
        if not math.isfinite(value):
            raise UserError(f"--init {item}: the initial value must be a finite number")
        try:
            check_value(name, value)
        except ValueError as exc:
            raise UserError(f"--init {item}: {exc}") from None
        init[name] = value
    return init


def _fit_backend(data):
    """The forward backend a fit of ``data`` uses (:func:`inference.fit.fit_profile`)."""
    from inference import forward

    return forward.COUETTE if data.z_over_d is None else forward.COUETTE_FIELDS


def run_fit(args) -> int:
    from inference.measured import check_against_scene, read_profile_csv
    from inference.parameters import resolve_name

    scene = load_cell_scene(args.scene, args.overrides)
    names = check_names(args.params, scene)
    out = Path(args.out)
    _check_out_dir(out)
    try:
        data = read_profile_csv(args.measured)
        check_against_scene(data, scene, str(args.measured))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if len(data) <= len(names):
        raise UserError(f"{args.measured}: {len(data)} rows cannot determine {len(names)} "
                        "parameters (need more rows than parameters)")
    init = _parse_init(args.init, names)
    prof = None
    if args.profile:
        try:
            prof = resolve_name(args.profile)
        except ValueError as exc:
            raise UserError(f"--profile: {exc}") from None
        if prof not in names:
            raise UserError(f"--profile {prof}: must be one of the fitted parameters "
                            f"({', '.join(names)})")
    if args.max_iter is not None and not 1 <= args.max_iter <= 100000:
        raise UserError(f"--max-iter={args.max_iter} must be in [1, 100000]")

    from inference import forward
    from inference.fit import fit_profile, profile_likelihood
    from inference.forward import state_validity
    from inference.parameters import get_value, set_values

    from ._run import WarningLog

    model, params = cell_model(scene)
    wlog = WarningLog()
    allow = bool(getattr(args, "allow_packing", False))
    # the initial state (the scene at the --init values) is judged before any fitting: a
    # fit that starts on a jammed layer takes its first Jacobian and steps there
    v0 = np.array([init.get(n, float(np.asarray(get_value(params, n)))) for n in names])
    p0 = set_values(params, names, v0)
    ev0 = forward.evaluate(model, p0, backend=_fit_backend(data))
    block0 = state_validity(scene, model, p0, ev0.Y, ev0.z).block if bool(ev0.ok) else None
    initial = dict(values=dict(zip(names, map(float, v0))), converged=bool(ev0.ok),
                   at_packing_limit=packs(block0), validity=block0)
    base = dict(command="fit", scene=scene.name, measured=str(args.measured),
                simulated_data=data.simulated, names=list(names),
                init={n: init.get(n) for n in names}, dimensions=model.dimensions,
                cells=model.grid.n, cells_z=model.nz or None)
    if packs(block0) and not allow:
        log_block(wlog, block0, False)
        wlog.flush()
        refuse(scene, block0, "the initial state (set another start with --init NAME=VALUE)",
                dict(base, initial_state=initial), out, FIT_OUTPUTS)
    res = fit_profile(model, params, data, names, init=init, method=args.method,
                      max_iter=args.max_iter, scale_covariance=args.scale_covariance,
                      state=(ev0.Y, ev0.z) if bool(ev0.ok) else None)
    fitted = set_values(params, res.names, np.asarray(res.values))
    final_ok = res.state_ok and res.Y is not None and bool(np.all(np.isfinite(res.y_model)))
    block = state_validity(scene, model, fitted, res.Y, res.z).block if final_ok else None
    doc = res.to_dict()
    point = data.z_over_d is not None
    doc.update(base, quantity=("sqrt(T)/dU at (r, z)" if point else
                               "depth-averaged sqrt(T)/dU" if model.nz else "sqrt(T)/dU"),
               **validity_doc(block),
               initial_state={k: v for k, v in initial.items() if k != "validity"})
    if block is not None:
        log_block(wlog, block, allow)
    elif block0 is not None:
        log_block(wlog, block0, allow)
    if packs(block0) and not packs(block):
        wlog.warn("the initial state is at the packing limit: the fit started on a jammed "
                  "layer (--init NAME=VALUE sets another start)")
    if packs(block) and not allow:
        wlog.flush()
        refuse(scene, block, "the fitted state", doc, out, FIT_OUTPUTS)
    if prof is not None and res.converged:
        pl = profile_likelihood(model, params, data, names, prof, res)
        doc["profile_likelihood"] = dict(
            name=prof, values=pl["values"].tolist(),
            delta_chi2=[_finite_summary(float(v)) for v in pl["delta_chi2"]],
            interval_68=pl["interval"])
    doc["at_packing_limit"] = packs(block) or packs(block0)
    from inference.measured import profile_columns, profile_comments

    from ._common import write_csv

    with OutputStage(out) as st:
        st.write_json("fit.json", doc)
        cols = profile_columns(data) + [("model_sqrtT_over_dU", res.y_model),
                                        ("normalised_residual", res.residuals)]
        units = {"r_over_d": "d", "z_over_d": "d", "sqrtT_over_dU": "dU", "sigma": "dU",
                 "model_sqrtT_over_dU": "dU", "normalised_residual": "1"}
        comments = [c for c in profile_comments(data, model.dimensions)
                    if c.startswith("quantity:")]
        comments.insert(0, f"{scene.name}: fit of {', '.join(res.names)} to {args.measured}; "
                           "normalised_residual = (model - data)/sigma")
        if packs(block):
            comments.append("the fitted state is at the packing limit (not a prediction)")
        write_csv(st, "fit.csv", cols, units={c: units[c] for c, _ in cols}, comments=comments)
        _plot_fit(data, res, st.path("fit.png"), scene.name,
                  depth_averaged=bool(model.nz) and not point, packed=packs(block),
                  xlabel=_xlabel(scene))
    remove_stale(out, FIT_OUTPUTS, st.names)
    wlog.flush()
    text = ", ".join(f"{n} = {v:.6g} ± {s:.2g}" for n, v, s in
                     zip(res.names, res.values, res.stderr))
    if not res.converged:
        raise NotConvergedError(f"{scene.name}: fit did not converge ({res.message}); "
                                f"wrote {out}")
    packed = " (fitted state at the packing limit)" if packs(block) else ""
    print(f"{scene.name}: {text}; chi2/dof {res.chi2_per_dof:.3g}, {res.iterations} "
          f"iterations, {res.n_forward_solves} forward solves{packed}; wrote "
          f"{', '.join(st.names)} to {out}")
    return 0


def _plot_fit(data, res, path, title, depth_averaged=False, packed=False,
              xlabel=_xlabel(None)):
    """Write :func:`fit_figure` to ``path``."""
    import matplotlib.pyplot as plt

    fig = fit_figure(data, res, title, depth_averaged, packed, xlabel)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fit_figure(data, res, title, depth_averaged=False, packed=False, xlabel=_xlabel(None)):
    """The figure of ``fit.png``: data with error bars and the fitted model (dashed and
    labelled when the fitted state is at the packing limit) over r/d, the quantity
    "depth-averaged" on a 2D cell; normalised residuals below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(2, 1, figsize=(6, 5), sharex=True,
                               gridspec_kw=dict(height_ratios=[3, 1]))
    label = "simulated data" if data.simulated else "data"
    a.errorbar(data.r_over_d, data.sqrtT_over_dU, data.sigma, fmt="o", ms=3, label=label)
    o = np.argsort(res.r_over_d)
    fit_label = "fit (at the packing limit: not a prediction)" if packed else "fit"
    if data.z_over_d is None:
        a.plot(res.r_over_d[o], res.y_model[o], "--" if packed else "-", label=fit_label)
    else:  # point values at several depths: the model at each point, not a curve
        a.plot(res.r_over_d, res.y_model, "x", ms=4, label=fit_label)
    quantity = ("√T/ΔU at (r, z)" if data.z_over_d is not None else
                "depth-averaged √T/ΔU" if depth_averaged else "√T/ΔU")
    a.set_ylabel(f"{quantity} [1]")
    a.legend(fontsize=8)
    pars = ", ".join(f"{n}={v:.4g}±{s:.2g}" for n, v, s in zip(res.names, res.values,
                                                               res.stderr))
    a.set_title(f"{title}: {pars}; χ²/dof={res.chi2_per_dof:.3g}", fontsize=8)
    b.axhline(0.0, color="k", lw=0.5)
    b.plot(res.r_over_d, res.residuals, "o", ms=3)
    b.set_ylabel("(model − data)/σ [1]", fontsize=8)
    b.set_xlabel(xlabel)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- synth
SYNTH_OUTPUTS = ("measured.csv", "measured.json", "failure.json")


def run_synth(args) -> int:
    from inference.parameters import SCALAR_NAMES

    scene = load_cell_scene(args.scene, args.overrides)
    for name, v in (("--noise", args.noise), ("--noise-abs", args.noise_abs)):
        if not (math.isfinite(v) and 0.0 <= v <= 10.0):
            raise UserError(f"{name}={v} must be in [0, 10]")
    if args.noise == 0.0 and args.noise_abs == 0.0:
        raise UserError("--noise=0 and --noise-abs=0: give a positive noise level")
    if args.seed < 0:
        raise UserError(f"--seed={args.seed} must be >= 0")
    out = Path(args.out)
    _check_out_dir(out)

    from inference import forward
    from inference.measured import profile_columns, profile_comments, synthesize
    from inference.parameters import get_value

    from ._common import write_csv
    from ._run import WarningLog

    model, params = cell_model(scene)
    truth = {n: float(get_value(params, n)) for n in SCALAR_NAMES
             if not (n == "stokes" and scene.dry)}
    shown = [k for k in ("rdiss_scale", "stokes", "nu_mean", "e", "e_w") if k in truth]
    label = f"{scene.name} {' '.join('--set ' + o for o in args.overrides)}".strip()
    ev = forward.evaluate(model, params)
    if not bool(ev.ok):
        raise NotConvergedError(f"{scene.name}: the steady solve did not converge "
                                "(nothing written)")
    block = forward.state_validity(scene, model, params, ev.Y, ev.z).block
    meta = dict(command="synth", simulated=True, generator="gasgrain synth",
                noise_rel=args.noise, noise_abs=args.noise_abs, seed=args.seed,
                true_parameters=truth, dimensions=model.dimensions, cells=model.grid.n,
                cells_z=model.nz or None,
                quantity="depth-averaged sqrt(T)/dU" if model.nz else "sqrt(T)/dU",
                **validity_doc(block))
    wlog = WarningLog()
    allow = bool(getattr(args, "allow_packing", False))
    log_block(wlog, block, allow)
    if packs(block) and not allow:
        wlog.flush()
        refuse(scene, block, "the state to sample", meta, out, SYNTH_OUTPUTS)
    data = synthesize(model, params, args.noise, args.seed, noise_abs=args.noise_abs,
                      label=label, truth={k: truth[k] for k in shown}, evaluation=ev)
    neg = int(np.sum(data.sqrtT_over_dU < 0))
    if neg:
        raise UserError(f"--noise {args.noise:g}: the noise made sqrt(T)/dU negative at {neg} "
                        f"of {len(data)} points, which gasgrain fit rejects; give a smaller "
                        "--noise or --noise-abs")
    comments = profile_comments(data, model.dimensions)
    if packs(block):
        comments.append("the sampled state is at the packing limit (not a prediction)")
    meta["rows"] = len(data)
    meta["at_packing_limit"] = packs(block)
    with OutputStage(out) as st:
        cols = profile_columns(data)
        write_csv(st, "measured.csv", cols,
                  units={"r_over_d": "d", "sqrtT_over_dU": "dU", "sigma": "dU"},
                  comments=comments)
        st.write_json("measured.json", meta)
    remove_stale(out, SYNTH_OUTPUTS, st.names)
    wlog.flush()
    packed = "; the state is at the packing limit" if packs(block) else ""
    print(f"{scene.name}: wrote SIMULATED profile ({len(data)} rows, noise {args.noise:g}, "
          f"seed {args.seed}{packed}) to {out / 'measured.csv'} and {out / 'measured.json'}")
    return 0
