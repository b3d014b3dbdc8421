r"""P1 Fig. 2 in the 2D cell: depth-averaged sqrt(T)/dU against r/d, from dry to viscous.

P1 (Louge et al., microgravity Couette cell), Fig. 2: "Radial profiles of the depth-averaged
√T made dimensionless with the relative boundary velocity for the Stokes numbers shown.
Centers of the inner bumps (right) and outer bumps (left) are at radial positions of 105d and
114d" — so the r/d axis runs from 114 (left) to 105 (right). Conditions: docs/physics.md §5.2, the
built-in scene ``microgravity-cell`` (nu_mean 0.40, counter-rotating bumpy walls), solved here
in (r, z) with the flat side walls (``geometry.dimensions = 2``) and the gas momentum equation
with Koch–Sangani drag (``effects.gas_momentum = true``, P1 Eq. 11), which gives u_g.

Sweep. :func:`fig2_study` solves the dry cell (St = inf: no gas, docs/physics.md §5.2) and then
decreasing St, each solve warm-started from the previous converged state
(:func:`gasgrain.scenes.couette.continuation`). The step from dry to the first finite St
adds the u_g unknowns, so that solve starts cold (with St continuation from 1e4 if the cold
start fails). A Stokes number that does not converge (at nu_mean 0.40 the dense outer layer
jams at low St: 2D grids of 16x4 and 32x8 converge at St = 40 and fail at 35 and 30) is kept
as a case with ``converged = False``; the next one starts from the last converged state.

Gas–solid slip. P1 reports that u_g − u_s is small except within about one diameter of the
boundaries. With :math:`s = |u_g - u_s|/\Delta U` on the interior cells and

.. math:: \delta(r, z) = \min(r - r_i,\; r_o - r,\; z,\; H - z)

the distance of a cell centre from the nearest boundary (bump-centre planes :math:`r_i, r_o`,
side walls :math:`z = 0, H`), :func:`slip_analysis` reports the largest :math:`s`, where it is,
and the slip-layer width :math:`w = \max\{\delta : s \ge s^*\}` (0 when :math:`s < s^*`
everywhere): farther than :math:`w` from every boundary the slip is below :math:`s^*`. The
default :math:`s^* = 0.01` (:data:`SLIP_THRESHOLD`, 1 % of ΔU) is small against the variation
of u_s across the cell (about 0.6 ΔU) and against the slip of the grains at the bumps (about
0.2 ΔU), and about the size of the core slip, which P1 calls small. :math:`w` is resolved to
the cell centres: it is at least the half-width of the first cell whenever a wall cell exceeds
:math:`s^*`.

Validity. Each converged case carries the validity block of its solution
(:mod:`gasgrain.scenes.validity`). The study flags, it never refuses: a case whose solid
fraction reaches the packing limit (the ``packing`` criterion) stays in the results with
``at_packing_limit = True``, is drawn dashed in the plot with "(at packing limit)" in its
legend entry, and the r range of its jammed layer is shaded light grey.
:func:`validity_report` collapses the per-case warnings into one line per violated criterion
("in 2 of 6 cases ...") and the geometry notes (the gap/radius ratio of P1's annulus,
the same for every case) into one note each.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np


__all__ = [
    "DEFAULT_STOKES", "SLIP_THRESHOLD", "BOUNDARIES", "CSV_COLUMNS", "SlipAnalysis", "Fig2Case",
    "Fig2Result", "CSV_UNITS", "check_scene", "check_stokes", "boundary_distance",
    "slip_analysis", "fig2_study", "collapse_validity", "validity_report", "csv_columns",
    "csv_comments", "write_csv", "plot_fig2",
]

#: Default Stokes numbers, dry first then decreasing; 40 is the lowest that converges on
#: coarse 2D grids at nu_mean 0.40 (35 and 30 jam).
DEFAULT_STOKES = (math.inf, 1000.0, 300.0, 100.0, 50.0, 40.0)
#: Default slip threshold s* in units of dU (module docstring).
SLIP_THRESHOLD = 0.01
#: Names of the four boundaries of the (r, z) cell, in the order of :func:`boundary_distance`.
BOUNDARIES = ("inner_bumps", "outer_bumps", "side_wall_z0", "side_wall_zH")
#: Columns of :func:`write_csv` (long format: one row per Stokes number and radial cell).
CSV_COLUMNS = ("stokes", "r_over_d", "sqrtT_over_dU", "nu", "us_over_dU", "ug_over_dU",
               "ug_minus_us_max_over_dU")
#: Units of the CSV columns (cell units, docs/physics.md §1: lengths in d, speeds in dU).
CSV_UNITS = {"stokes": "1", "r_over_d": "d", "sqrtT_over_dU": "dU", "nu": "1",
             "us_over_dU": "dU", "ug_over_dU": "dU", "ug_minus_us_max_over_dU": "dU"}
#: Short names of the criteria, for the collapsed warning lines.
CRITERION_LABELS = {
    "dense_flow": "dense flow (nu > 0.49)", "packing": "packing limit reached (jammed)",
    "rdiss_fit_range": "R_diss outside Sangani et al.'s fit", "local_stokes": "local St < 10",
    "cell_stokes": "cell St < 1", "small_slip_wall": "small-slip wall model with |slip| > 0.5",
}


# --------------------------------------------------------------------------- validation
def check_scene(scene) -> None:
    """Raise ``ValueError`` (one line, naming the key) unless ``scene`` is a 2D annulus Couette
    scene with gas (a finite ``flow.stokes``; the study sets St itself)."""
    g = scene.geometry
    if g.kind != "annulus":
        raise ValueError(
            f"{scene.name}: geometry.kind={g.kind!r}: Fig. 2 is the annulus Couette cell (bump "
            "planes at 105d and 114d); use an annulus scene such as microgravity-cell")
    if g.dimensions != 2:
        raise ValueError(f"{scene.name}: geometry.dimensions={g.dimensions}: the Fig. 2 study "
                         "solves the 2D (r, z) cell (geometry.dimensions=2)")
    if scene.dry:
        raise ValueError(
            f"{scene.name}: flow.stokes=inf: a dry scene has its gas effects switched off, so "
            "finite St would stay dry; start from a scene with gas (e.g. microgravity-cell)")


def check_stokes(values, name: str = "stokes") -> tuple[float, ...]:
    """The Stokes numbers as floats, unique and sorted from dry (inf) down; ``ValueError``
    naming ``name`` for an empty list or a value outside (0, inf]."""
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"{name}={v!r} is not a number") from None
        if not x > 0.0:  # also NaN
            raise ValueError(f"{name}={x} is outside the allowed range (0, inf] (inf = dry)")
        out.append(x)
    if not out:
        raise ValueError(f"{name}: give at least one Stokes number")
    return tuple(sorted(set(out), reverse=True))


# --------------------------------------------------------------------------- slip analysis
@dataclasses.dataclass
class SlipAnalysis:
    """Gas–solid slip of one converged 2D solve (module docstring; lengths in d, speeds in dU).

    Attributes
    ----------
    threshold : float
        s*, in dU.
    max_over_dU, r_over_d, z_over_d : float
        Largest |u_g − u_s| over the interior cells and the centre of that cell.
    distance_over_d : float
        δ of that cell; ``nearest_boundary`` names the boundary (:data:`BOUNDARIES`).
    layer_width_over_d : float
        w = max δ over the cells with s >= s* (0 if none).
    layer_width_by_boundary : dict
        The same, per nearest boundary.
    max_over_z : ndarray, (nr,)
        max over z of |u_g − u_s| at each radial cell.
    """

    threshold: float
    max_over_dU: float
    r_over_d: float
    z_over_d: float
    distance_over_d: float
    nearest_boundary: str
    layer_width_over_d: float
    layer_width_by_boundary: dict
    max_over_z: np.ndarray

    def summary(self) -> dict:
        return dict(
            max_over_dU=self.max_over_dU, at_r_over_d=self.r_over_d, at_z_over_d=self.z_over_d,
            at_distance_from_boundary_over_d=self.distance_over_d,
            at_nearest_boundary=self.nearest_boundary, threshold_over_dU=self.threshold,
            layer_width_over_d=self.layer_width_over_d,
            layer_width_by_boundary_over_d=dict(self.layer_width_by_boundary),
        )


def boundary_distance(r, z, bump_planes, depth):
    """``(delta, which)`` on the ``(nr, nz)`` cell grid: distance of each centre from the nearest
    boundary and its index in :data:`BOUNDARIES` (bump planes ``r_i, r_o``; side walls 0, H)."""
    r_i, r_o = bump_planes
    R, Z = np.meshgrid(np.asarray(r, float), np.asarray(z, float), indexing="ij")
    d = np.stack([R - r_i, r_o - R, Z, depth - Z])
    return d.min(axis=0), d.argmin(axis=0)


def slip_analysis(fields, bump_planes, depth, threshold: float = SLIP_THRESHOLD):
    """:class:`SlipAnalysis` of the 2D ``fields`` (``r_over_d (nr,)``, ``z_over_d (nz,)``,
    ``ug_over_dU`` and ``us_over_dU (nr, nz)``), or None without a gas velocity."""
    if "ug_over_dU" not in fields:
        return None
    s = np.abs(np.asarray(fields["ug_over_dU"]) - np.asarray(fields["us_over_dU"]))
    delta, which = boundary_distance(fields["r_over_d"], fields["z_over_d"], bump_planes, depth)
    i, j = np.unravel_index(int(np.argmax(s)), s.shape)
    big = s >= threshold
    by = {name: float(delta[big & (which == k)].max(initial=0.0))
          for k, name in enumerate(BOUNDARIES)}
    return SlipAnalysis(
        threshold=float(threshold), max_over_dU=float(s[i, j]),
        r_over_d=float(fields["r_over_d"][i]), z_over_d=float(fields["z_over_d"][j]),
        distance_over_d=float(delta[i, j]), nearest_boundary=BOUNDARIES[int(which[i, j])],
        layer_width_over_d=float(delta[big].max(initial=0.0)), layer_width_by_boundary=by,
        max_over_z=s.max(axis=1),
    )


# --------------------------------------------------------------------------- the study
@dataclasses.dataclass
class Fig2Case:
    """One Stokes number: depth-averaged ``profile`` (empty unless converged) and slip."""

    stokes: float
    converged: bool
    newton_iterations: int
    profile: dict
    slip: SlipAnalysis | None = None
    note: str = ""
    validity: dict | None = None  # the validity block of the solution (None unless converged)
    warnings: list = dataclasses.field(default_factory=list)

    @property
    def dry(self) -> bool:
        return math.isinf(self.stokes)

    @property
    def label(self) -> str:
        return "dry" if self.dry else f"St = {self.stokes:g}"

    @property
    def at_packing_limit(self) -> bool:
        """True when the solid fraction reaches the packing limit somewhere (the ``packing``
        criterion of the validity block): a jammed state, flagged and drawn dashed."""
        return bool(self.converged and self.validity
                    and self.validity["criteria"]["packing"]["violated"])

    @property
    def packing_r_intervals(self) -> list:
        """The r/d intervals of the jammed layer (empty unless :attr:`at_packing_limit`)."""
        if not self.at_packing_limit:
            return []
        return [list(map(float, iv)) for iv in self.validity["criteria"]["packing"]["r_intervals"]]

    def summary(self) -> dict:
        out = dict(stokes=self.stokes, label=self.label, converged=self.converged,
                   newton_iterations=self.newton_iterations,
                   at_packing_limit=self.at_packing_limit)
        if self.converged:
            y = np.asarray(self.profile["sqrtT_over_dU"])
            out.update(sqrtT_over_dU_inner=float(y[0]), sqrtT_over_dU_outer=float(y[-1]),
                       sqrtT_over_dU_min=float(y.min()), nu_max=float(np.max(self.profile["nu"])))
        out["slip"] = None if self.slip is None else self.slip.summary()
        out["validity"] = self.validity
        out["warnings"] = list(self.warnings)
        if self.note:
            out["note"] = self.note
        return out


@dataclasses.dataclass
class Fig2Result:
    """Output of :func:`fig2_study`: the base ``scene``, one :class:`Fig2Case` per St (dry
    first), the slip threshold, and the half-widths of the first cells (in d)."""

    scene: object
    cases: list
    slip_threshold: float
    first_cell_over_d: dict

    @property
    def any_converged(self) -> bool:
        return any(c.converged for c in self.cases)

    def summary(self) -> dict:
        sc, wet = self.scene, [c.slip for c in self.cases if c.slip is not None]
        report = validity_report(self)
        return dict(
            figure="P1 Fig. 2", scene=sc.name,
            quantity="depth-averaged sqrt(T)/dU against r/d",
            bump_planes_r_over_d=list(sc.bump_planes), depth_over_d=sc.geometry.depth,
            nu_mean=sc.flow.nu_mean, g0=sc.material.g0, cells=sc.geometry.cells,
            cells_z=sc.geometry.cells_z, effects=dataclasses.asdict(sc.effects),
            stokes_definition="St = tau_s dU / W, W = distance between bump-centre planes",
            slip_threshold_over_dU=self.slip_threshold,
            slip_layer_definition="largest distance from the nearest boundary (bump plane or "
                                  "side wall) of a cell centre where |u_g - u_s| >= threshold",
            first_cell_half_width_over_d=self.first_cell_over_d,
            p1_statement="u_g - u_s is small except within about one diameter of the "
                         "boundaries",
            slip_layer_width_max_over_d=max((s.layer_width_over_d for s in wet), default=None),
            not_converged=[c.stokes for c in self.cases if not c.converged],
            at_packing_limit=[c.stokes for c in self.cases if c.at_packing_limit],
            geometry_notes=report["notes"],
            warnings=report["warnings"],
            violations_by_criterion=report["counts"],
            cases=[c.summary() for c in self.cases],
        )

    def table(self) -> str:
        """A short text table: one line per St (converged or not)."""
        head = (f"{'St':>8} {'conv':>5} {'Newton':>6} {'max|ug-us|/dU':>14} {'at r/d':>8} "
                f"{'z/d':>6} {'from':>13} {'layer/d':>8}")
        lines = [head]
        for c in self.cases:
            st = "dry" if c.dry else f"{c.stokes:g}"
            row = f"{st:>8} {'yes' if c.converged else 'NO':>5} {c.newton_iterations:>6}"
            s = c.slip
            if not c.converged:
                row += "  not converged" + (f" ({c.note})" if c.note else "")
            elif s is None:
                row += f" {'(no gas)' if c.dry else '(no u_g)':>14}"
            else:
                row += (f" {s.max_over_dU:>14.4f} {s.r_over_d:>8.2f} {s.z_over_d:>6.2f} "
                        f"{s.nearest_boundary:>13} {s.layer_width_over_d:>8.2f}")
            lines.append(row)
        return "\n".join(lines)


def _first_cells(fields, bump_planes) -> dict:
    r, z = np.asarray(fields["r_over_d"]), np.asarray(fields["z_over_d"])
    return dict(radial_inner=float(r[0] - bump_planes[0]),
                radial_outer=float(bump_planes[1] - r[-1]), z=float(z[0]))


def _finite(res) -> bool:
    arrays = list(res.profile.values()) + list((res.fields or {}).values())
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


def fig2_study(scene, stokes_values=DEFAULT_STOKES, progress: bool = True, *,
               slip_threshold: float = SLIP_THRESHOLD) -> Fig2Result:
    """Solve the 2D ``scene`` at each Stokes number (dry first, then decreasing, warm-started;
    module docstring) and analyse the gas–solid slip of each converged solve.

    Parameters
    ----------
    scene : Scene
        A 2D annulus scene with gas (:func:`check_scene`); its ``flow.stokes`` is replaced.
    stokes_values : iterable of float
        St values, ``inf`` = dry; sorted and deduplicated (:func:`check_stokes`).
    progress : bool
        Progress bar over St on stderr.
    slip_threshold : float
        s* in units of dU, in (0, 1).

    Returns
    -------
    Fig2Result
    """
    check_scene(scene)
    values = check_stokes(stokes_values)
    if not 0.0 < slip_threshold < 1.0:
        raise ValueError(f"slip_threshold={slip_threshold} is outside the allowed range (0, 1)")
    from ..scenes.couette import continuation

    planes, depth = scene.bump_planes, float(scene.geometry.depth)
    results = continuation(scene, "flow.stokes", values, progress=progress)
    cases, first = [], {}
    for St, res in zip(values, results):
        ok, note = bool(res.converged), ""
        if ok and not _finite(res):
            ok, note = False, "converged flag set but the fields hold non-finite values"
        prof = {k: np.asarray(v) for k, v in res.profile.items()} if ok else {}
        slip = slip_analysis(res.fields, planes, depth, slip_threshold) if ok else None
        if ok and not first:
            first = _first_cells(res.fields, planes)
        validity = res.validity if ok else None
        cases.append(Fig2Case(stokes=St, converged=ok, profile=prof, slip=slip, note=note,
                              newton_iterations=int(res.summary.get("newton_iterations", -1)),
                              validity=None if validity is None else validity.block,
                              warnings=[] if validity is None else
                              [w for _, w in _violations(validity.block)]))
    return Fig2Result(scene=scene, cases=cases, slip_threshold=float(slip_threshold),
                      first_cell_over_d=first)


# --------------------------------------------------------------------------- validity
def _violations(block) -> list[tuple[str, str]]:
    """``(criterion, warning line)`` of each criterion a validity block violates."""
    from ..scenes.validity import violations

    return list(violations(block).items())


def _notes(block) -> list[str]:
    """The geometry notes of a validity block."""
    return list((block or {}).get("geometry_notes") or [])


#: Criteria whose ``worst`` is a minimum (the smaller, the farther outside the theory).
_LOWER_IS_WORSE = frozenset({"local_stokes", "cell_stokes"})


def collapse_validity(labelled, prefix: str, packing_note: str = "") -> dict:
    """The validity of several solved cases in a few lines. ``labelled``: ``(label, block)``
    per case (``block`` a validity block, or None for a case that was not assessed).
    Returns ``notes`` (each distinct geometry note once), ``warnings`` (one line per
    violated criterion, prefixed ``prefix: ``, saying in how many of the assessed cases it
    is violated and quoting the case where it covers the largest share of the cell, ties
    going to the most extreme value of the criterion's quantity) and
    ``counts`` (criterion -> number of cases). The packing line always names
    ``--allow-packing`` and ends with ``packing_note`` when given."""
    done = [(label, b) for label, b in labelled if b]
    notes = list(dict.fromkeys(n for _, b in done for n in _notes(b)))
    by: dict[str, list] = {}
    for label, b in done:
        for name, line in _violations(b):
            e = b["criteria"].get(name, {})
            worst = e.get("worst")
            worst = 0.0 if worst is None else float(worst)
            severity = -worst if name in _LOWER_IS_WORSE else worst
            by.setdefault(name, []).append((label, line, (float(e.get("fraction") or 0.0),
                                                          severity)))
    warnings = []
    for name, hits in by.items():
        label, line, _ = max(hits, key=lambda h: h[2])
        if len(hits) == 1:
            text = f"{prefix}: {label}: {line}"
        else:
            text = (f"{prefix}: {CRITERION_LABELS.get(name, name.replace('_', ' '))} in "
                    f"{len(hits)} of {len(done)} cases ({', '.join(h[0] for h in hits)}); "
                    f"largest at {label}: {line}")
        if name == "packing":
            if "--allow-packing" not in text:
                text += "; gasgrain solve refuses such a state unless --allow-packing"
            if packing_note:
                text += f"; {packing_note}"
        warnings.append(text)
    return dict(notes=notes, warnings=warnings, counts={k: len(v) for k, v in by.items()})


def validity_report(result: "Fig2Result") -> dict:
    """:func:`collapse_validity` over the converged cases of the study, plus one line for
    the Stokes numbers that did not converge. A study flags, it does not refuse: the packing
    line says so."""
    out = collapse_validity(
        [(c.label, c.validity) for c in result.cases if c.converged], "fig2",
        packing_note="flagged, not refused (a study): drawn dashed in fig2.png, the jammed "
                     "layer shaded grey")
    failed = [c.label for c in result.cases if not c.converged]
    if failed:
        out["warnings"].append(
            f"fig2: {', '.join(failed)} did not converge ({len(failed)} of "
            f"{len(result.cases)}; left out of fig2.csv and fig2.png)")
    return out


# --------------------------------------------------------------------------- outputs
def csv_columns(result: Fig2Result) -> list:
    """The columns of ``fig2.csv`` (:data:`CSV_COLUMNS`, long format: one row per converged St
    and radial cell), as ``(name, values)``; the gas columns are ``nan`` where there is no gas
    velocity (the dry cell)."""
    rows = []
    for c in result.cases:
        if not c.converged:
            continue
        p = c.profile
        n = len(p["r_over_d"])
        nan = np.full(n, np.nan)
        ug = np.asarray(p["ug_over_dU"]) if "ug_over_dU" in p else nan
        slip = c.slip.max_over_z if c.slip is not None else nan
        rows.append(np.column_stack([np.full(n, c.stokes), p["r_over_d"], p["sqrtT_over_dU"],
                                     p["nu"], p["us_over_dU"], ug, slip]))
    table = np.vstack(rows) if rows else np.empty((0, len(CSV_COLUMNS)))
    return [(name, table[:, k]) for k, name in enumerate(CSV_COLUMNS)]


def csv_comments(result: Fig2Result) -> list[str]:
    """The ``# `` comment lines of ``fig2.csv``: what the columns are (depth averages over z
    of the 2D cell), and the Stokes numbers at the packing limit."""
    lines = ["depth-averaged over z (2D (r, z) cell): sqrtT_over_dU is the depth average of "
             "sqrt(T)/dU, nu, us_over_dU and ug_over_dU depth averages; "
             "ug_minus_us_max_over_dU is the largest |u_g - u_s|/dU over z",
             "stokes = inf: the dry cell (no gas columns)"]
    jammed = [c.label for c in result.cases if c.at_packing_limit]
    if jammed:
        lines.append("at the packing limit (jammed, not a prediction): " + ", ".join(jammed))
    return lines


class _OneFile:
    """``write_text(name, text)`` onto one path (what :func:`gasgrain.cli._common.write_csv`
    writes through)."""

    def __init__(self, path):
        self.path = path

    def write_text(self, name, text):
        from pathlib import Path

        Path(self.path).write_text(text, encoding="utf-8")


def write_csv(result: Fig2Result, path) -> None:
    """Write ``fig2.csv`` to ``path``: the comment lines of :func:`csv_comments`, a units line
    (:data:`CSV_UNITS`), the header and the rows of :func:`csv_columns`
    (:func:`gasgrain.cli._common.write_csv`; readers skip the ``#`` lines)."""
    from ..cli._common import write_csv as _write

    _write(_OneFile(path), "fig2.csv", csv_columns(result), units=CSV_UNITS,
           comments=csv_comments(result))


#: Fill colour of the jammed layer (the r range where ``packing`` is violated).
JAMMED_COLOUR = "0.85"


def _union(intervals) -> list:
    out = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1]:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return out


def plot_fig2(result: Fig2Result, path=None, *, ax=None, title: str = ""):
    """Depth-averaged √T/ΔU against r/d, one curve per converged St, in P1's layout: the
    axis runs from the outer bump plane (left, 114d) to the inner one (right, 105d), both
    marked. The dry cell is black, the wet cases viridis; a case at the packing limit is drawn
    dashed with "(at packing limit)" in its legend entry, and the r range of the jammed layer
    (``packing`` violated in any such case) is shaded light grey, with its own legend entry.
    Saves to ``path`` when given; returns the axes."""
    import matplotlib

    if ax is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
    r_i, r_o = result.scene.bump_planes
    wet = [c for c in result.cases if c.converged and not c.dry]
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, max(len(wet), 1)))
    jammed = [c for c in result.cases if c.at_packing_limit]
    layer = _union([iv for c in jammed for iv in c.packing_r_intervals])
    for k, (lo, hi) in enumerate(layer):
        ax.axvspan(lo, hi, color=JAMMED_COLOUR, lw=0, zorder=0,
                   label=(f"jammed layer (nu at packing): {', '.join(c.label for c in jammed)}"
                          if k == 0 else None))
    k = 0
    for c in result.cases:
        if not c.converged:
            continue
        if c.dry:
            colour = "k"
        else:
            colour, k = colours[k], k + 1
        label = c.label + (" (at packing limit)" if c.at_packing_limit else "")
        ax.plot(c.profile["r_over_d"], c.profile["sqrtT_over_dU"], label=label, color=colour,
                ls="--" if c.at_packing_limit else "-")
    # the outer bump plane named at the top (the cold outer layer keeps the curves low there),
    # the inner one at the bottom (the curves are highest at the hot inner wall)
    for x, name, dx, ha, y, dy, va in ((r_o, "outer bumps", 3, "left", 1.0, -4, "top"),
                                       (r_i, "inner bumps", -3, "right", 0.0, 4, "bottom")):
        ax.axvline(x, color="0.5", lw=0.8, ls=":")
        ax.annotate(f"{name}\n{x:g}d", (x, y), xycoords=("data", "axes fraction"),
                    xytext=(dx, dy), textcoords="offset points", ha=ha, va=va,
                    fontsize=7, color="0.35")
    ax.set_xlim(r_o, r_i)  # P1: outer bumps left, inner bumps right
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("radius r / d  (d: grain diameter)")
    ax.set_ylabel(r"depth-averaged $\sqrt{T}\,/\,\Delta U$"
                  "\n" r"($\Delta U$: relative speed of the bumpy walls)")
    failed = [c.label for c in result.cases if not c.converged]
    if failed:
        ax.text(0.02, 0.02, "not converged: " + ", ".join(failed), transform=ax.transAxes,
                fontsize=7, color="C3")
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title, fontsize=9)
    if fig is not None:
        fig.tight_layout()
    if path is not None:
        ax.figure.savefig(path, dpi=120)
    if fig is not None:
        plt.close(fig)
    return ax
