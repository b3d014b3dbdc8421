"""``gasgrain figure NAME``: reproduce a figure of the source papers.

Figures are kept in a registry, :data:`FIGURES`: each entry is a :class:`Figure` with a help
line, a function adding its options to its sub-parser, and a runner taking the argparse
namespace. Register a new one with :func:`register`.

Bare ``gasgrain figure`` prints its help on stdout and exits 0. Every option and the scene are
checked before anything is built or compiled (bad input: exit 2, one line, no files); floats
are read by :func:`._common.parse_float` (only the literal ``inf`` means infinity).

``gasgrain figure fig2 [--scene SCENE] [--set KEY=VALUE ...] [--stokes inf --stokes 50 ...]
[--slip-threshold 0.01] [--out DIR]`` — P1 Fig. 2 (:mod:`gasgrain.studies.fig2`): the
depth-averaged sqrt(T)/dU against r/d in the 2D (r, z) cell for Stokes numbers from dry (inf)
down to viscous-dominated (default inf, 1000, 300, 100, 50, 40), warm-started in decreasing St,
with ``geometry.dimensions=2`` and ``effects.gas_momentum=true`` unless ``--set`` says otherwise
(``flow.stokes`` is chosen with ``--stokes``). Writes ``fig2.csv`` (long format, columns
``stokes, r_over_d, sqrtT_over_dU, nu, us_over_dU, ug_over_dU, ug_minus_us_max_over_dU``
after ``#`` lines saying the columns are depth averages and giving their units; the gas
columns are empty for the dry cell), ``fig2.png`` (r/d axis inverted as in P1: outer bumps at
114d left, inner at 105d right; a Stokes number at the packing limit dashed, its jammed layer
shaded grey) and ``summary.json`` (per St: converged, Newton iterations, largest
|u_g - u_s|/dU and where, slip-layer width in d, ``at_packing_limit``, the validity block and
its warnings; at the top the geometry notes and the warning lines printed). A study flags, it
does not refuse: on stderr each geometry note once (``gasgrain: note:``) and one warning line
per violated criterion over all cases, with the number of cases
(:func:`gasgrain.studies.fig2.validity_report`), before the table on stdout. A Stokes number
that does not converge is reported, not fatal; if none converges only ``summary.json`` is
written (exit 3).

``gasgrain figure fig3 [--dimensions 2|1] [--scene SCENE] [--set KEY=VALUE ...] [--nu 0.05
--nu 0.40] [--delta 0.2] [--allow-packing] [--out DIR]`` — P1 Fig. 3 (:mod:`inference.fig3`):
relative variation of the depth-averaged sqrt(T)/dU profile when R_diss changes by ±delta,
re-solved and predicted to first order from implicit gradients, at the Fig. 2 conditions
(St = 50). By default on P1's 2D (r, z) cell (scene ``microgravity-cell``, 64 x 16; a coarser
grid with ``--set geometry.cells=32 --set geometry.cells_z=8``); ``--dimensions 1`` uses the
radial-only cell (default scene ``microgravity-cell-1d``) for comparison; with ``--scene`` and
``--dimensions`` both given, ``geometry.dimensions`` is set before the ``--set`` overrides.
Each of the three states of a case (base, (1 ± delta) R_diss) gets its validity block. A
base state at the packing limit is refused as ``gasgrain solve`` refuses it: exit 3, only
``failure.json`` (diagnosis, suggestions, the summary with every block); ``--allow-packing``
writes the figure anyway. A re-solved state at the packing limit is the response being
measured reaching the limit: it is flagged (one warning line, ``at_packing_limit`` and
``packing_states`` in summary.json), not refused. A flagged case is drawn dashed with its
jammed layer shaded. The dense 1D case (nu_mean 0.40) jams in its base state against the
outer wall, so ``--dimensions 1`` needs ``--nu 0.05`` or ``--allow-packing``.
Writes ``fig3.png`` (the radius of the largest response marked), ``fig3.csv`` (columns
``nu_mean, r_over_d, sqrtT_over_dU, resolved_plus, resolved_minus, first_order_plus,
first_order_minus`` after ``#`` lines with units) and ``summary.json`` (per case: largest
variation and the r/d where it occurs, largest re-solved vs first-order difference, the
validity blocks, ``at_packing_limit``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._common import NotConvergedError, OutputStage, OutsideTheoryError, UserError, \
    default_out, parse_finite_float, parse_float, remove_stale
from ._run import WarningLog


__all__ = ["Figure", "FIGURES", "register", "add_parser", "run_fig2", "run_fig3"]


@dataclasses.dataclass(frozen=True)
class Figure:
    """One reproducible figure: ``add_arguments(parser)`` and ``run(args) -> exit code``."""

    help: str
    add_arguments: Callable
    run: Callable


FIGURES: dict[str, Figure] = {}


def register(name: str, help: str, add_arguments: Callable, run: Callable) -> None:
    """Add a figure to :data:`FIGURES` (its sub-parser is built by :func:`add_parser`)."""
    FIGURES[name] = Figure(help, add_arguments, run)


def add_parser(subparsers) -> None:
    """Register ``figure`` with one sub-command per entry of :data:`FIGURES`."""
    p = subparsers.add_parser(
        "figure", help="reproduce a figure of the source papers",
        description="Reproduce a figure of the source papers: " + ", ".join(
            f"{k} ({f.help})" for k, f in FIGURES.items()))
    sub = p.add_subparsers(dest="figure", metavar="NAME", parser_class=type(p))
    for name, fig in FIGURES.items():
        q = sub.add_parser(name, help=_escape(fig.help), description=fig.help)
        fig.add_arguments(q)
        q.add_argument("--out", default=default_out(f"figure-{name}"), metavar="DIR",
                       help="output folder (default: %(default)s)")
        q.set_defaults(func=fig.run)
    p.set_defaults(func=lambda args: _print_help(p))


def _escape(text: str) -> str:
    """A help line as argparse wants it: a literal ``%`` written ``%%`` (help strings are
    %-format templates; descriptions are not)."""
    return text.replace("%", "%%")


def _print_help(parser) -> int:
    """Bare ``gasgrain figure``: its help on stdout, exit 0 (as bare ``gasgrain`` does)."""
    parser.print_help()
    return 0


# --------------------------------------------------------------------------- fig2
# outputs of ``figure fig2``: removed from --out when a run writes only summary.json
_FIG2_FILES = ("fig2.csv", "fig2.png", "summary.json")


def _fig2_arguments(q) -> None:
    from ..studies.fig2 import SLIP_THRESHOLD

    q.add_argument("--scene", default="microgravity-cell", metavar="SCENE",
                   help="base scene, an annulus (default %(default)s: P1 Fig. 2 conditions)")
    q.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable; "
                        "geometry.dimensions=2 and effects.gas_momentum=true unless set)")
    q.add_argument("--stokes", dest="stokes", action="append", type=parse_float, default=None,
                   metavar="ST", help="Stokes number(s), inf = dry (repeatable; default: inf, "
                                      "1000, 300, 100, 50, 40)")
    q.add_argument("--slip-threshold", type=parse_float, default=SLIP_THRESHOLD, metavar="S",
                   help="|u_g - u_s|/dU above which the slip counts as not small, for the "
                        "slip-layer width (default %(default)s)")


def run_fig2(args) -> int:
    """Validate everything (exit 2, no files), run :func:`~gasgrain.studies.fig2.fig2_study`,
    write fig2.csv, fig2.png and summary.json; exit 3 (summary.json only) if no St converged."""
    from .. import enable_float64

    enable_float64()
    from ..scenes.spec import SceneError, load_scene
    from ..studies import fig2 as study
    from ._run import record_scene

    for item in args.overrides:
        if str(item).partition("=")[0].strip() == "flow.stokes":
            raise UserError("--set flow.stokes: the study sweeps St; choose the values with "
                            "--stokes (e.g. --stokes inf --stokes 50)")
    forced = ["geometry.dimensions=2", "effects.gas_momentum=true"]  # later --set wins
    try:
        scene = load_scene(args.scene, forced + list(args.overrides))
        record_scene(scene)
        study.check_scene(scene)
        values = study.check_stokes(args.stokes or study.DEFAULT_STOKES, name="--stokes")
    except (SceneError, ValueError) as exc:
        raise UserError(str(exc)) from None
    if not 0.0 < args.slip_threshold < 1.0:
        raise UserError(f"--slip-threshold={args.slip_threshold} is outside the allowed range "
                        "(0, 1)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")

    result = study.fig2_study(scene, values, progress=True, slip_threshold=args.slip_threshold)
    summary = result.summary()
    log = WarningLog()
    for line in summary["geometry_notes"]:
        log.note(line)
    for line in summary["warnings"]:
        log.warn(line)
    if not result.any_converged:
        with OutputStage(out) as st:
            st.write_json("summary.json", summary)
        for name in _FIG2_FILES:
            if name not in st.names and (out / name).is_file():
                (out / name).unlink()
        raise NotConvergedError(
            f"fig2: no Stokes number converged ({', '.join(c.label for c in result.cases)}); "
            f"try larger --stokes values or a coarser grid; wrote {out / 'summary.json'}",
            files={"summary.json": out / "summary.json"})
    sc = scene
    title = (f"P1 Fig. 2: {sc.name}, nu_mean={sc.flow.nu_mean:g}, g0={sc.material.g0}, "
             f"{sc.geometry.cells}x{sc.geometry.cells_z} cells")
    with OutputStage(out) as st:
        study.write_csv(result, st.path("fig2.csv"))
        st.write_json("summary.json", summary)
        study.plot_fig2(result, st.path("fig2.png"), title=title)
    log.flush()  # notes and warnings once each, before the table
    print(result.table())
    width = summary["slip_layer_width_max_over_d"]
    if width is not None:
        print(f"|u_g - u_s| >= {result.slip_threshold:g} dU only within {width:.3g} d of a "
              "boundary (P1: within about one diameter)")
    print(f"wrote {', '.join(st.names)} to {out}")
    return 0


# --------------------------------------------------------------------------- fig3
FIG3_SCENES = {2: "microgravity-cell", 1: "microgravity-cell-1d"}
# outputs of ``figure fig3``: removed from --out when a run writes only failure.json
_FIG3_FILES = ("fig3.csv", "fig3.png", "summary.json", "failure.json")
FIG3_COLUMNS = ("nu_mean", "r_over_d", "sqrtT_over_dU", "resolved_plus", "resolved_minus",
                "first_order_plus", "first_order_minus")


def _fig3_arguments(q) -> None:
    q.add_argument("--dimensions", type=int, choices=(1, 2), default=None,
                   help="2: P1's (r, z) cell (default); 1: the radial-only cell, for comparison")
    q.add_argument("--scene", default=None, metavar="SCENE",
                   help="base scene (default: microgravity-cell, or microgravity-cell-1d with "
                        "--dimensions 1; P1 Fig. 2 conditions)")
    q.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scene value, e.g. --set geometry.cells=32 (repeatable)")
    q.add_argument("--nu", dest="nu", action="append", type=parse_finite_float, default=None,
                   metavar="NU", help="mean solid fraction(s) (default: 0.05 and 0.40)")
    q.add_argument("--delta", type=parse_finite_float, default=0.2,
                   help="relative change of R_diss, in (0, 1) (default %(default)s)")
    q.add_argument("--allow-packing", action="store_true",
                   help="write the figure even where a state reaches the packing limit "
                        "(otherwise: exit 3, failure.json with the validity blocks)")


def _fig3_scene(args):
    """The resolved scene of ``figure fig3`` and the checks that need no solve (exit 2)."""
    from ..scenes.couette.parameters import check_scene_value
    from ..scenes.spec import SceneError
    from .inference import load_cell_scene

    overrides = list(args.overrides)
    if args.scene is None:
        source = FIG3_SCENES[args.dimensions or 2]
    else:
        source = args.scene
        if args.dimensions is not None:
            overrides.insert(0, f"geometry.dimensions={args.dimensions}")  # later --set wins
    scene = load_cell_scene(source, overrides)
    if scene.dry:
        raise UserError("flow.stokes=inf: Fig. 3 needs the gas (a finite flow.stokes)")
    if not scene.effects.gas_dissipation:
        raise UserError("effects.gas_dissipation=false: Fig. 3 varies R_diss, which needs it")
    nus = list(dict.fromkeys(args.nu or [0.05, 0.40]))
    for nu in nus:
        try:
            check_scene_value("--nu", "flow.nu_mean", nu)  # the table's bounds of nu_mean
        except SceneError as exc:
            raise UserError(str(exc)) from None
    if not 0.0 < args.delta < 1.0:
        raise UserError(f"--delta={args.delta} is outside the allowed range (0, 1)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    return scene, nus, out


def _nu_label(nu) -> str:
    return f"nu_mean {nu:g}"


def _fig3_packing_failure(scene, cases, summary) -> tuple[dict, str]:
    """``failure.json`` contents and the one-line message of a run whose base states jam."""
    jammed = [c for c in cases if c.base_at_packing_limit]
    parts = []
    for c in jammed:
        parts.append(f"{_nu_label(c.nu_mean)}: nu reaches {_packing_where(c, 'base')}")
    limit = jammed[0].validity["packing_limit"]
    fine = [c.nu_mean for c in cases if not c.base_at_packing_limit]
    diagnosis = (f"the base state reaches the packing limit {limit:g} of g0 = "
                 f"{scene.material.g0} in {len(jammed)} of {len(cases)} cases ("
                 + "; ".join(parts) + "): a jammed layer has no collisional steady state, so "
                 "the profile and its relative variation are not a prediction")
    suggestions = []
    if fine:
        suggestions.append("keep the cases that do not jam: "
                           + " ".join(f"--nu {nu:g}" for nu in fine))
    else:
        suggestions.append("a lower mean solid fraction, e.g. --nu 0.05")
    suggestions.append("--allow-packing writes the figure anyway, with the jammed states "
                       "recorded in summary.json and drawn dashed")
    failure = dict(result="packing_limit", diagnosis=diagnosis, suggestions=suggestions,
                   base_at_packing_limit=[c.nu_mean for c in jammed], summary=summary)
    message = f"fig3: {diagnosis}; try: {suggestions[0]}, or --allow-packing"
    return failure, message


_STATE_NAMES = {"base": "the base state", "plus": "the re-solve at R_diss x (1 + delta)",
                "minus": "the re-solve at R_diss x (1 - delta)"}


def _packing_where(c, state) -> str:
    """``0.639 at r/d 112.9-114`` for one state of a case at the packing limit."""
    blocks = {"base": c.validity, **c.resolved_validity}
    e = blocks[state]["criteria"]["packing"]
    r = (e.get("where") or {}).get("r_over_d")
    return f"{e['worst']:.3f}" + (f" at r/d {r[0]:.4g}-{r[1]:.4g}" if r else "")


def run_fig3(args) -> int:
    """Validate everything (exit 2, nothing compiled, no files), run
    :func:`inference.fig3.fig3_cases` with the validity of every state; a base state at
    the packing limit exits 3 with ``failure.json`` unless ``--allow-packing``; else write
    fig3.csv, fig3.png and summary.json, a jammed state flagged and drawn dashed."""
    scene, nus, out = _fig3_scene(args)

    from .. import enable_float64

    enable_float64()
    from inference.fig3 import fig3_cases

    from ..scenes.couette import model_from_scene, params_from_scene
    from ..studies.fig2 import collapse_validity

    model, params = model_from_scene(scene), params_from_scene(scene)
    cases = fig3_cases(model, params, nus, args.delta, progress=True, scene=scene)
    g0 = scene.material.g0
    note = "" if g0 == "carnahan_starling" else (
        f"g0 = {g0} (P1 used Carnahan-Starling, which lets nu pass random close packing in "
        "the dense outer layer at nu_mean 0.40)")
    report = collapse_validity(
        [(_nu_label(c.nu_mean), c.validity) for c in cases], "fig3",
        packing_note="written with --allow-packing: drawn dashed in fig3.png, the jammed layer "
                     "shaded grey")
    depth = "depth-averaged " if model.dimensions == 2 else ""
    summary = dict(
        scene=scene.name, stokes=scene.flow.stokes, g0=g0, note=note, delta=args.delta,
        dimensions=model.dimensions, cells=model.nr,
        cells_z=(model.nz if model.dimensions == 2 else None),
        profile=("depth-averaged sqrt(T)/dU (mean over z)" if model.dimensions == 2
                 else "sqrt(T)/dU"),
        effects=dataclasses.asdict(model.effects),
        quantity=f"relative variation of {depth}sqrt(T)/dU when R_diss -> (1 +- delta) R_diss",
        allow_packing=bool(args.allow_packing),
        at_packing_limit=[c.nu_mean for c in cases if c.at_packing_limit],
        base_at_packing_limit=[c.nu_mean for c in cases if c.base_at_packing_limit],
        geometry_notes=report["notes"], warnings=report["warnings"],
        violations_by_criterion=report["counts"],
        cases=[c.summary() for c in cases],
    )
    log = WarningLog()
    for line in report["notes"]:
        log.note(line)
    if summary["base_at_packing_limit"] and not args.allow_packing:
        failure, message = _fig3_packing_failure(scene, cases, summary)
        with OutputStage(out) as st:
            st.write_json("failure.json", failure)
        remove_stale(out, _FIG3_FILES, st.names)
        raise OutsideTheoryError(message + f"; wrote {out / 'failure.json'}",
                                 files={"failure.json": out / "failure.json"})
    for line in report["warnings"]:
        log.warn(line)
    for c in cases:
        for k in c.packing_states:
            if k != "base":
                log.warn(f"fig3: {_nu_label(c.nu_mean)}: {_STATE_NAMES[k]} reaches the packing "
                         f"limit (nu {_packing_where(c, k)}): its relative variation is not a "
                         "prediction there; flagged and drawn dashed in fig3.png (fig3 refuses "
                         "a jammed base state unless --allow-packing)")
    cols = [(name, np.concatenate([np.asarray(v, float) for v in values])) for name, values in (
        ("nu_mean", [np.full(c.y.shape, c.nu_mean) for c in cases]),
        ("r_over_d", [c.r_over_d for c in cases]), ("sqrtT_over_dU", [c.y for c in cases]),
        ("resolved_plus", [c.resolved_plus for c in cases]),
        ("resolved_minus", [c.resolved_minus for c in cases]),
        ("first_order_plus", [c.first_order_plus for c in cases]),
        ("first_order_minus", [c.first_order_minus for c in cases]))]
    comments = [f"sqrtT_over_dU: the {depth}base profile sqrt(T)/dU"
                + (" (mean over z of the 2D (r, z) cell)" if depth else " (1D radial cell)"),
                f"resolved_*: y((1 +- {args.delta:g}) R_diss) / y(R_diss) - 1 from re-solves; "
                "first_order_*: +- delta dln y/dln R_diss from implicit derivatives"]
    if summary["at_packing_limit"]:
        comments.append("at the packing limit (jammed, not a prediction): " + ", ".join(
            _nu_label(nu) for nu in summary["at_packing_limit"]))
    grid = f"{model.nr} x {model.nz}" if model.dimensions == 2 else f"{model.nr}"
    title = (f"P1 Fig. 3: {scene.name} ({model.dimensions}D, {grid}), "
             f"St={scene.flow.stokes:g}, g0={g0}, R_diss x (1±{args.delta:g})")
    from ._common import write_csv

    with OutputStage(out) as st:
        write_csv(st, "fig3.csv", cols, units={"nu_mean": "1", "r_over_d": "d",
                                               "sqrtT_over_dU": "dU", "resolved_plus": "1",
                                               "resolved_minus": "1", "first_order_plus": "1",
                                               "first_order_minus": "1"},
                  comments=comments)
        st.write_json("summary.json", summary)
        plot_fig3(cases, st.path("fig3.png"), title, depth_averaged=bool(depth),
                  planar=scene.geometry.kind == "planar")
    remove_stale(out, _FIG3_FILES, st.names)
    log.flush()
    for c in cases:
        flag = " (at packing limit)" if c.at_packing_limit else ""
        print(f"nu_mean {c.nu_mean:g}{flag}: max |variation| {c.max_abs_variation:.3g} at r/d "
              f"{c.r_max_response:.4g}, max |re-solved - first order| "
              f"{c.max_abs_difference:.2g}")
    if not all(c.converged for c in cases):
        raise NotConvergedError(f"fig3: a solve did not converge; wrote {out}")
    print(f"wrote {', '.join(st.names)} to {out}")
    return 0


def plot_fig3(cases, path, title: str = "", *, depth_averaged: bool = True,
              planar: bool = False):
    """One panel per case: the re-solved relative variation (solid; dashed with "(at packing
    limit)" in the legend when its re-solved state or the base state jams), the first-order
    prediction (dotted),
    the radius of the largest response (grey dash-dot), and the jammed layer (the r range
    where ``packing`` is violated in any state of the case) shaded light grey. Saves to
    ``path`` when given; returns the figure's axes. ``planar``: the x axis is the position
    across the planar cell, not a radius."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..studies.fig2 import JAMMED_COLOUR, _union

    quantity = (r"depth-averaged $\sqrt{T}/\Delta U$" if depth_averaged
                else r"$\sqrt{T}/\Delta U$")
    fig, axes = plt.subplots(1, len(cases), figsize=(5.2 * len(cases), 4.2), squeeze=False)
    for ax, c in zip(axes[0], cases):
        for k, (lo, hi) in enumerate(_union(c.packing_r_intervals)):
            ax.axvspan(lo, hi, color=JAMMED_COLOUR, lw=0, zorder=0,
                       label="jammed layer (nu at packing)" if k == 0 else None)
        ax.axhline(0.0, color="k", lw=0.5)
        tag = " (at packing limit)" if c.at_packing_limit else ""
        for key, colour, factor in (("plus", "C0", 1 + c.delta), ("minus", "C3", 1 - c.delta)):
            # a variation is y(state)/y(base) - 1: jammed when either state is
            jam = "base" in c.packing_states or key in c.packing_states
            ax.plot(c.r_over_d, getattr(c, f"resolved_{key}"), color=colour,
                    ls="--" if jam else "-", label=f"re-solved, R_diss x {factor:g}"
                    + (" (at packing limit)" if jam else ""))
            ax.plot(c.r_over_d, getattr(c, f"first_order_{key}"), color=colour, ls=":",
                    lw=1.6, label="first order")
        ax.axvline(c.r_max_response, color="0.5", lw=0.8, ls="-.",
                   label=f"largest response, r/d = {c.r_max_response:.4g}")
        ax.set_title(f"mean solid fraction {c.nu_mean:g}{tag}: max |variation| "
                     f"{c.max_abs_variation:.2g} at r/d {c.r_max_response:.4g};\n"
                     f"max |re-solved - first order| {c.max_abs_difference:.2g}", fontsize=8)
        ax.set_xlabel("position x / d across the gap  (d: grain diameter)" if planar
                      else "radius r / d  (d: grain diameter)")
        ax.set_ylabel(f"relative variation of {quantity}")
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    plt.close(fig)
    return list(axes[0])


register("fig2", "P1 Fig. 2: depth-averaged sqrt(T)/dU against r/d from dry to St = 40, "
                 "with the gas-solid slip layer", _fig2_arguments, run_fig2)
register("fig3", "P1 Fig. 3: sensitivity of the sqrt(T) profile to R_diss (+-20 %)",
         _fig3_arguments, run_fig3)
