r"""Where a solved cell lies outside the theory it was computed with: the validity block.

Pure NumPy functions on plain arrays (no JAX, no solver): :func:`assess` takes the cell-centre
fields of a converged 1D or 2D Couette-cell solution (:class:`CellFields`) and the few scene
numbers the criteria need (:class:`CellSettings`) and returns a :class:`Validity` whose
``block`` is the JSON-able ``validity`` table of ``summary.json``, ``warnings`` one line per
violated criterion, ``notes`` one line per geometry note, and ``masks`` the violating cells
(for field plots). :func:`geometry_notes` gives a scene's notes without solving it;
:func:`log_validity` logs a block. Drawing helpers for matplotlib axes, from the block alone
where they can (so they also work on a ``summary.json`` read back): :func:`draw_strips` (the
block on an axis of its own under a profile, one row per criterion), :func:`shade_profile`
(translucent r intervals on a profile axis), and :func:`shade_field` (outlines of the
violating cells on (r, z) maps, from the masks).

Units are those of the cell scenes (docs/physics.md §1): lengths in d, speeds in ΔU, T in
ΔU², times in d/ΔU (so :math:`\tau_s^* = \mathrm{St}\,W/d`).

The criteria (``CRITERIA``; each has a bound, a source and a reason)
------------------------------------------------------------------------
``dense_flow``
    :math:`\nu > \nu_f = 0.49`, the freezing point of the hard-sphere fluid (Hoover & Ree
    1968; the onset of the metastable branch in Torquato 1995, where the ``torquato`` g0 of
    docs/physics.md §2 leaves Carnahan–Starling). Above it the binary, uncorrelated
    (molecular-chaos) collisions of Jenkins & Richman (1985) are increasingly replaced by
    enduring contacts and the kinetic-theory closures are extrapolated.
``packing``
    :math:`\nu \ge \nu_m(1 - 10^{-2})`, at (within 1 %) or beyond the packing limit
    :math:`\nu_m` of the chosen g0 (0.64 for Carnahan–Starling, where it stays finite and lets
    :math:`\nu` run past it, and for Torquato; 0.636 Bagnold; 0.6436 Ma–Ahmadi). There the flow
    is jammed: no collisional steady state exists and the solution is not a prediction.
``rdiss_fit_range``
    Sangani et al. (1996)'s dissipation fit (P1 Eqs. 7–8, docs/physics.md §4.1) used outside
    its range: :math:`\nu > 0.45` (the upper end of the volume fractions the fit is taken to
    cover, [?]: the paper's table was not retrieved; docs/physics.md §4.1) or
    :math:`k_1(\nu) < 0` with the scene's coefficients (above 0.4708 by default: a fitted
    correction changing sign marks polynomial extrapolation). Applies only when gas
    dissipation is on. The detail reports how far :math:`R_{\rm diss}` is driven beyond its
    value at the end of the fit when the caller passes it.
``local_stokes``
    :math:`\mathrm{St}_T = \tau_s\sqrt T/d < 10`. Sangani et al. (1996) derive
    :math:`R_{\rm diss}` for :math:`\mathrm{St} \gg 1`, where a sphere's velocity relaxes by
    the gas only slowly between collisions so the velocity distribution stays nearly
    Maxwellian. Over a flight of one diameter at the thermal speed the viscous decay is
    :math:`1 - e^{-1/\mathrm{St}_T} \approx 1/\mathrm{St}_T` (a conservative flight length:
    the mean free path is shorter than d in dense flow); the bound 10 keeps that distortion
    below 10 %. Applies only when gas dissipation is on (dry: :math:`\tau_s = \infty`).
``cell_stokes``
    the cell Stokes number :math:`\mathrm{St} = \tau_s\Delta U/W < 1`: below the range
    :math:`\mathrm{St} \gtrsim 1` stated by P1 for Sangani et al.'s theory (global).
``small_slip_wall``
    :math:`|\xi| = |v|/\sqrt T > 0.5` at a bumpy wall while the small-slip linearisation of
    the bump average is used (``effects.large_slip = false``, docs/physics.md §6.1): the
    linearisation drops the :math:`O(\xi^2\sin^2\theta_b)` terms (the normal stress alone has
    the exact factor :math:`1 + \xi^2\sin^2\theta_b/3`, 8 % at :math:`\xi = 0.5`). The
    ``fraction`` of this criterion is of the bumpy-wall area, not of the cell volume.
``gap_over_radius``
    :math:`W/\bar r > 1/15`: P1 neglects the secondary flows driven by the centripetal
    acceleration only below this ratio (P1, section "Theory"; docs/physics.md §5.2). A
    property of the geometry, true of every solution in the cell (P1's annulus, 9/109.5,
    always exceeds it): it is a *geometry note*, never a violated criterion. Its entry has
    ``violated = False``, ``exceeded`` (the bound is exceeded), ``fraction = 1`` and the
    whole cell as ``where`` when exceeded; the note line is in ``geometry_notes``. Never
    exceeded by the planar cell.

The block
---------
``{"valid": bool, "violated": [names], "criteria": {name: entry}, "warnings": [lines],
"geometry_notes": [lines], "packing_limit": ν_m, "g0": name}``.

``violated`` lists the criteria the solution violates (in :data:`CRITERIA` order; never a
geometry note), ``valid`` is True when that list is empty, ``warnings`` has one line per
violated criterion, and ``geometry_notes`` one line per property of the geometry that lies
outside the theory (:data:`GEOMETRY_CRITERIA`; the same for every solution of a cell, so a
run prints it once, as ``gasgrain: note:``, however many cells it solves).

Each entry of ``criteria`` has ``violated``, ``scope`` (``"cell"``: a local criterion with
cell masks; ``"global"``: a scene number, the whole cell; ``"wall"``: the bumpy walls;
``"geometry"``: a geometry note, with ``exceeded`` in place of ``violated``), ``fraction``
(of the cell volume; of the wall area for ``small_slip_wall``), ``where``
(``{"r_over_d": [lo, hi]}`` and, in 2D, ``"z_over_d"``; the bounding box of the violating
cells' extents, or None), ``r_intervals`` (contiguous r intervals of the violation, for
shading), ``worst`` (the most extreme value of the criterion's quantity), ``bound``,
``quantity``, ``applies`` (False when the criterion does not apply to the scene, e.g.
``local_stokes`` in a dry cell), ``detail`` and ``source``.

Logging. :func:`log_validity` sends a block's warnings to the ``"gasgrain"`` logger
(:mod:`logging`) at WARNING and its geometry notes at INFO; the cell driver does so when a
Python caller asks (``solve_scene(scene, log_validity=True)``). Without a logging
configuration Python prints WARNING records on stderr.

Examples
--------
>>> import numpy as np
>>> r = np.linspace(105.07, 113.93, 64)
>>> f = CellFields(r=r, nu=np.full(64, 0.3), T=np.full(64, 0.01), volume=r)
>>> s = CellSettings(packing=0.64, g0="torquato", tau_s=450.0, gap_over_radius=9 / 109.5)
>>> v = assess(f, s)
>>> v.violated, v.valid
([], True)
>>> v.block["criteria"]["gap_over_radius"]["exceeded"], len(v.notes)
(True, 1)
>>> v.block["criteria"]["packing"]["violated"]
False
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np


__all__ = [
    "CRITERIA", "DENSE_FLOW_NU", "PACKING_REL_TOL", "RDISS_FIT_NU_MAX", "LOCAL_STOKES_MIN",
    "CELL_STOKES_MIN", "SMALL_SLIP_XI_MAX", "GAP_OVER_RADIUS_MAX", "GEOMETRY_CRITERIA",
    "CellFields", "WallSlip", "CellSettings", "Validity", "assess", "assess_scene",
    "settings_from_scene", "fields_from_solution", "geometry_notes", "log_validity",
    "violations", "at_packing_limit",
    "LABELS", "shade_profile", "shade_field", "outline_handles", "draw_strips",
]

#: Freezing point of hard spheres (Hoover & Ree 1968; Torquato 1995): onset of dense flow.
DENSE_FLOW_NU = 0.49
#: "At the packing limit": within this relative distance of nu_m, or beyond.
PACKING_REL_TOL = 1e-2
#: Upper end of the solid fractions covered by Sangani et al. (1996)'s fit ([?], §4.1).
RDISS_FIT_NU_MAX = 0.45
#: Smallest local Stokes number tau_s sqrt(T)/d of the dissipation theory (module docstring).
LOCAL_STOKES_MIN = 10.0
#: Smallest cell Stokes number of Sangani et al.'s theory (P1: St >~ 1).
CELL_STOKES_MIN = 1.0
#: Largest |slip|/sqrt(T) for the small-slip linearisation of the bumpy walls.
SMALL_SLIP_XI_MAX = 0.5
#: P1's bound on gap / mean radius below which secondary flows are negligible.
GAP_OVER_RADIUS_MAX = 1.0 / 15.0

CRITERIA = ("dense_flow", "packing", "rdiss_fit_range", "local_stokes", "cell_stokes",
            "small_slip_wall", "gap_over_radius")
#: The criteria that are properties of the geometry: reported as notes, never violated.
GEOMETRY_CRITERIA = ("gap_over_radius",)
_SCOPES = {"dense_flow": "cell", "packing": "cell", "rdiss_fit_range": "cell",
           "local_stokes": "cell", "cell_stokes": "global", "small_slip_wall": "wall",
           "gap_over_radius": "geometry"}
#: Plot and legend labels of the criteria.
LABELS = {"dense_flow": "dense flow (nu > 0.49)", "packing": "at packing (jammed)",
          "rdiss_fit_range": "R_diss fit extrapolated", "local_stokes": "local St < 10",
          "cell_stokes": "cell St < 1", "small_slip_wall": "small-slip wall model, |slip| > 0.5",
          "gap_over_radius": "gap/radius > 1/15"}

_SOURCES = {
    "dense_flow": "hard-sphere freezing point nu_f = 0.49 (Hoover & Ree 1968; Torquato 1995)",
    "packing": "packing limit of the chosen g0 (docs/physics.md §2)",
    "rdiss_fit_range": "Sangani et al. (1996) fit, P1 Eqs. 7-8 (docs/physics.md §4.1)",
    "local_stokes": "Sangani et al. (1996): theory for St >> 1, nearly Maxwellian velocities",
    "cell_stokes": "P1: Sangani et al.'s theory holds for St >~ 1",
    "small_slip_wall": "small-slip linearisation of the bump average (docs/physics.md §6.1)",
    "gap_over_radius": "P1: secondary flows small for gap/mean radius < 1/15 (§5.2)",
}


@dataclasses.dataclass(frozen=True)
class CellFields:
    """Cell-centre fields of a solved cell (interior cells only, no ghosts).

    r : (nr,) radial cell centres [d] (the x coordinate of the planar cell).
    nu, T : (nr,) in 1D or (nr, nz) in 2D: solid fraction [-] and granular temperature [ΔU²].
    volume : same shape as ``nu`` (or (nr,), broadcast over z): cell volumes or any weights
        proportional to them (r Δr for the annulus, Δr planar; times Δz in 2D).
    z : (nz,) axial cell centres [d] in 2D, None in 1D.
    r_faces, z_faces : optional cell faces ((nr+1,), (nz+1,)); by default midway between
        centres, the end faces half a spacing beyond the end centres.
    r_diss : optional, same shape as ``nu``: the R_diss the solution used (for the detail of
        ``rdiss_fit_range``).
    """

    r: np.ndarray
    nu: np.ndarray
    T: np.ndarray
    volume: np.ndarray
    z: np.ndarray | None = None
    r_faces: np.ndarray | None = None
    z_faces: np.ndarray | None = None
    r_diss: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class WallSlip:
    """Slip at one bumpy wall: ``xi = v / sqrt(T)`` at the wall, a scalar (1D) or one value per
    wall cell along z (2D, at ``z``), and the wall's position ``r`` [d]."""

    name: str
    r: float
    xi: np.ndarray
    z: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class CellSettings:
    """The scene numbers the criteria need (plain floats; see the module docstring).

    packing : packing limit nu_m of the g0 in use; g0 : its name (for the messages).
    tau_s : dimensionless relaxation time St W / d [d/ΔU]; None or inf for a dry cell.
    gas_dissipation : whether the viscous dissipation of Sangani et al. is in the residual.
    stokes : cell Stokes number (None or inf: dry).
    k1 : the scene's k1 coefficients (c0, c1, c2, c3).
    r_diss_ref : R_diss at the upper end of the fit (nu = 0.45) with the scene's g0, for the
        detail of ``rdiss_fit_range`` (optional).
    large_slip : whether the bumpy walls use the exact average (True) or its small-slip
        linearisation (False).
    walls : the slip at each bumpy wall (only needed when ``large_slip`` is False).
    gap_over_radius : W / mean radius (0 for the planar cell).
    """

    packing: float
    g0: str = "carnahan_starling"
    tau_s: float | None = None
    gas_dissipation: bool = True
    stokes: float | None = None
    k1: Sequence[float] = (11.26, -5.1, 16.57, -21.77)
    r_diss_ref: float | None = None
    large_slip: bool = True
    walls: Sequence[WallSlip] = ()
    gap_over_radius: float = 0.0
    dense_flow_nu: float = DENSE_FLOW_NU
    packing_rel_tol: float = PACKING_REL_TOL
    rdiss_fit_nu_max: float = RDISS_FIT_NU_MAX
    local_stokes_min: float = LOCAL_STOKES_MIN
    small_slip_xi_max: float = SMALL_SLIP_XI_MAX

    @property
    def gas(self) -> bool:
        return bool(self.gas_dissipation) and self.tau_s is not None and math.isfinite(
            float(self.tau_s))


@dataclasses.dataclass
class Validity:
    """Result of :func:`assess`: ``block`` (JSON-able), ``warnings`` (one line per violated
    criterion), ``masks`` (violating cells, shaped like ``nu``, for the cell criteria)."""

    block: dict
    masks: dict

    @property
    def warnings(self) -> list[str]:
        return list(self.block["warnings"])

    @property
    def notes(self) -> list[str]:
        """The geometry notes (``block["geometry_notes"]``)."""
        return list(self.block.get("geometry_notes", []))

    @property
    def violated(self) -> list[str]:
        return list(self.block["violated"])

    @property
    def valid(self) -> bool:
        return bool(self.block["valid"])

    def packing_reached(self) -> bool:
        """True when nu is at or beyond the packing limit somewhere."""
        return bool(self.block["criteria"]["packing"]["violated"])


def _faces(centres, faces):
    c = np.asarray(centres, dtype=float)
    if faces is not None:
        return np.asarray(faces, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _intervals(flags, faces) -> list[list[float]]:
    """Contiguous runs of True in ``flags`` (1D) as [lo, hi] face intervals."""
    out, start = [], None
    for i, f in enumerate(list(flags) + [False]):
        if f and start is None:
            start = i
        elif not f and start is not None:
            out.append([float(faces[start]), float(faces[i])])
            start = None
    return out


def _entry(name, mask, fields, rf, zf, *, quantity, bound, worst, applies=True, detail=""):
    """A criterion's entry from its cell mask (shaped like nu)."""
    nu = np.asarray(fields.nu)
    mask = np.broadcast_to(np.asarray(mask, dtype=bool), nu.shape)
    vol = np.broadcast_to(np.asarray(fields.volume, dtype=float).reshape(
        np.shape(fields.volume) + (1,) * (nu.ndim - np.ndim(fields.volume))), nu.shape)
    violated = bool(mask.any()) and applies
    where, intervals = None, []
    if violated:
        cols = mask if mask.ndim == 1 else mask.any(axis=1)
        ir = np.flatnonzero(cols)
        where = {"r_over_d": [float(rf[ir.min()]), float(rf[ir.max() + 1])]}
        if mask.ndim == 2:
            iz = np.flatnonzero(mask.any(axis=0))
            where["z_over_d"] = [float(zf[iz.min()]), float(zf[iz.max() + 1])]
        intervals = _intervals(cols, rf)
    frac = float(vol[mask].sum() / vol.sum()) if violated else 0.0
    return dict(violated=violated, scope=_SCOPES[name], applies=bool(applies), fraction=frac,
                where=where, r_intervals=intervals, quantity=quantity, bound=bound,
                worst=None if worst is None else float(worst), detail=detail,
                source=_SOURCES[name])


def _fmt_where(e) -> str:
    w = e["where"]
    if not w or "r_over_d" not in w:
        return ""
    s = f" at r/d {w['r_over_d'][0]:.2f}-{w['r_over_d'][1]:.2f}"
    if "z_over_d" in w:
        s += f", z/d {w['z_over_d'][0]:.2f}-{w['z_over_d'][1]:.2f}"
    return s


def _k1(nu, c):
    c0, c1, c2, c3 = (float(x) for x in c)
    return c0 * (1.0 + nu * (c1 + nu * (c2 + nu * c3)))


def assess(fields: CellFields, settings: CellSettings) -> Validity:
    """Evaluate every criterion of the module docstring on a solved cell.

    Returns a :class:`Validity`; ``block["valid"]`` is True when no criterion is violated.
    """
    nu = np.asarray(fields.nu, dtype=float)
    T = np.asarray(fields.T, dtype=float)
    if T.shape != nu.shape:
        raise ValueError(f"T has shape {T.shape}, nu {nu.shape}: they must match")
    if nu.ndim not in (1, 2) or nu.shape[0] != np.size(fields.r):
        raise ValueError(f"nu must be (nr,) or (nr, nz) with nr = len(r) = {np.size(fields.r)},"
                         f" got {nu.shape}")
    if nu.ndim == 2 and (fields.z is None or np.size(fields.z) != nu.shape[1]):
        raise ValueError("a 2D cell needs z with one centre per column of nu")
    rf = _faces(fields.r, fields.r_faces)
    zf = _faces(fields.z, fields.z_faces) if nu.ndim == 2 else None
    s = settings
    crit, masks = {}, {}

    # dense flow and packing
    m = nu > s.dense_flow_nu
    masks["dense_flow"] = m
    crit["dense_flow"] = _entry(
        "dense_flow", m, fields, rf, zf, quantity="nu", bound=s.dense_flow_nu,
        worst=nu.max())
    lim = s.packing * (1.0 - s.packing_rel_tol)
    m = nu >= lim
    masks["packing"] = m
    crit["packing"] = _entry(
        "packing", m, fields, rf, zf, quantity="nu", bound=float(s.packing), worst=nu.max(),
        detail=(f"nu >= {lim:.4g} (within {100 * s.packing_rel_tol:g} % of {s.packing:g}, or "
                f"beyond)"))

    # Sangani's fit
    k1 = _k1(nu, s.k1)
    m = (nu > s.rdiss_fit_nu_max) | (k1 < 0.0)
    masks["rdiss_fit_range"] = m & s.gas
    detail = f"k1 min {k1.min():.3g}"
    if fields.r_diss is not None and s.r_diss_ref:
        ratio = float(np.max(np.asarray(fields.r_diss)) / s.r_diss_ref)
        detail += f"; R_diss up to {ratio:.3g} x its value at nu = {s.rdiss_fit_nu_max:g}"
    crit["rdiss_fit_range"] = _entry(
        "rdiss_fit_range", m, fields, rf, zf, quantity="nu (or k1 < 0)",
        bound=s.rdiss_fit_nu_max, worst=nu.max(), applies=s.gas, detail=detail)

    # local and cell Stokes numbers
    if s.gas:
        st_loc = float(s.tau_s) * np.sqrt(np.maximum(T, 0.0))
        m = st_loc < s.local_stokes_min
        worst = st_loc.min()
    else:
        m, worst = np.zeros(nu.shape, bool), None
    masks["local_stokes"] = m
    crit["local_stokes"] = _entry(
        "local_stokes", m, fields, rf, zf, quantity="tau_s sqrt(T)/d",
        bound=s.local_stokes_min, worst=worst, applies=s.gas)
    st = s.stokes
    st_ok = st is None or not math.isfinite(float(st)) or not s.gas
    m = np.full(nu.shape, (not st_ok) and float(st) < CELL_STOKES_MIN)
    crit["cell_stokes"] = _entry(
        "cell_stokes", m, fields, rf, zf, quantity="St", bound=CELL_STOKES_MIN,
        worst=None if st_ok else float(st), applies=not st_ok)

    # small-slip bumpy walls (fraction of the wall area)
    applies = not s.large_slip
    worst_xi, n_bad, n_all, boxes = 0.0, 0, 0, []
    for w in s.walls:
        xi = np.abs(np.atleast_1d(np.asarray(w.xi, dtype=float)))
        bad = xi > s.small_slip_xi_max
        worst_xi = max(worst_xi, float(xi.max()))
        n_all += xi.size
        n_bad += int(bad.sum())
        if bad.any():
            box = {"wall": w.name, "r_over_d": [float(w.r), float(w.r)]}
            if w.z is not None and np.size(w.z) == xi.size:
                zc = np.atleast_1d(np.asarray(w.z, dtype=float))
                box["z_over_d"] = [float(zc[bad].min()), float(zc[bad].max())]
            boxes.append(box)
    violated = applies and n_bad > 0
    crit["small_slip_wall"] = dict(
        violated=violated, scope="wall", applies=applies,
        fraction=(n_bad / n_all) if violated else 0.0,
        where={"walls": boxes} if violated else None,
        r_intervals=[], quantity="|slip|/sqrt(T) at a bumpy wall",
        bound=s.small_slip_xi_max, worst=worst_xi if s.walls else None,
        detail="fraction of the bumpy-wall area", source=_SOURCES["small_slip_wall"])

    # gap / mean radius: a property of the geometry (a note, never violated)
    m = np.full(nu.shape, s.gap_over_radius > GAP_OVER_RADIUS_MAX)
    e = _entry("gap_over_radius", m, fields, rf, zf, quantity="gap / mean radius",
               bound=GAP_OVER_RADIUS_MAX, worst=s.gap_over_radius)
    e["exceeded"], e["violated"] = e["violated"], False
    crit["gap_over_radius"] = e

    violated = [k for k in CRITERIA if crit[k]["violated"]]
    warnings = [_warning(k, crit[k], s) for k in violated]
    notes = [_note(k, crit[k]) for k in GEOMETRY_CRITERIA if crit[k]["exceeded"]]
    block = dict(valid=not violated, violated=violated, warnings=warnings,
                 geometry_notes=notes, criteria=crit, packing_limit=float(s.packing), g0=s.g0)
    return Validity(block=block, masks={k: np.asarray(v, bool) for k, v in masks.items()})


def _warning(name, e, s) -> str:
    pct = f"{100 * e['fraction']:.3g} % of the cell"
    where = _fmt_where(e)
    if name == "dense_flow":
        return (f"dense flow: nu reaches {e['worst']:.3f} > {e['bound']:g} (hard-sphere "
                f"freezing point) in {pct}{where}: kinetic theory extrapolated")
    if name == "packing":
        hint = (' (material.g0 = "torquato" diverges at packing)'
                if s.g0 == "carnahan_starling" else "")
        return (f"packing: nu reaches {e['worst']:.3f}, at or beyond the packing limit "
                f"{e['bound']:g} of g0 = {s.g0}, in {pct}{where}: jammed, no collisional "
                f"state, not a prediction{hint}; gasgrain solve refuses such a state unless "
                "--allow-packing")
    if name == "rdiss_fit_range":
        return (f"R_diss outside Sangani et al.'s fit (nu > {e['bound']:g} or k1 < 0) in "
                f"{pct}{where}; {e['detail']}")
    if name == "local_stokes":
        return (f"local Stokes number tau_s sqrt(T)/d falls to {e['worst']:.3g} < "
                f"{e['bound']:g} in {pct}{where}: below the range of the dissipation theory")
    if name == "cell_stokes":
        return f"St = {e['worst']:.3g} < 1: Sangani et al. (1996) assume St >~ 1"
    if name == "small_slip_wall":
        walls = ", ".join(b["wall"] for b in e["where"]["walls"])
        return (f"slip/sqrt(T) reaches {e['worst']:.2f} > {e['bound']:g} on "
                f"{100 * e['fraction']:.3g} % of the bumpy-wall area ({walls}) with the "
                f"small-slip wall model: turn effects.large_slip on")
    raise KeyError(name)


def _gap_note(ratio: float) -> str:
    return (f"gap/mean radius = {ratio:.3g} > 1/15: P1 neglects the secondary flows of the "
            "annulus only below 1/15, so they are not negligible here (a property of the "
            "geometry, true of every solution in this cell)")


def _note(name, e) -> str:
    if name == "gap_over_radius":
        return _gap_note(e["worst"])
    raise KeyError(name)


def geometry_notes(scene) -> list[str]:
    """The geometry notes of a :class:`gasgrain.scenes.spec.Scene` without solving it: the
    lines ``block["geometry_notes"]`` of any of its solutions holds."""
    ratio = float(scene.gap_over_radius)
    return [_gap_note(ratio)] if ratio > GAP_OVER_RADIUS_MAX else []


def log_validity(validity, logger=None, context: str = "") -> int:
    """Log a block's warnings at WARNING and its geometry notes at INFO on ``logger``
    (default ``logging.getLogger("gasgrain")``), each prefixed by ``context: `` when given.
    ``validity``: a :class:`Validity` or its block. Returns the number of warnings logged."""
    import logging

    log = logger or logging.getLogger("gasgrain")
    block = _block(validity)
    prefix = f"{context}: " if context else ""
    for line in block.get("geometry_notes", []):
        log.info("%s%s", prefix, line)
    for line in block["warnings"]:
        log.warning("%s%s", prefix, line)
    return len(block["warnings"])


def violations(validity) -> dict[str, str]:
    """``{criterion: warning line}`` of the criteria a block (or :class:`Validity`) violates
    (one line per violated criterion; geometry notes are not violations)."""
    block = _block(validity) if validity else {}
    return dict(zip(block.get("violated") or [], block.get("warnings") or []))


def at_packing_limit(validity) -> bool:
    """Whether the state of a block (or :class:`Validity`) reaches the packing limit."""
    return bool(validity) and bool(_block(validity)["criteria"]["packing"]["violated"])


# --------------------------------------------------------------------------- scene adapters
def settings_from_scene(scene, walls: Sequence[WallSlip] = (),
                        r_diss_ref: float | None = None) -> CellSettings:
    """:class:`CellSettings` of a :class:`gasgrain.scenes.spec.Scene` (dimensionless cell
    units: tau_s* = St W / d, docs/physics.md §1), with the bumpy walls' slip ``walls``.
    ``r_diss_ref``: R_diss at the end of Sangani's fit (:data:`RDISS_FIT_NU_MAX`) if already
    computed (the cell driver's compiled post-processing does), else computed here."""
    from ..closures import radial_distribution as rd

    st = float(scene.flow.stokes)
    dry = not math.isfinite(st)
    g0 = scene.material.g0
    r_ref = float(_r_diss(scene, RDISS_FIT_NU_MAX) if r_diss_ref is None else r_diss_ref)
    return CellSettings(
        packing=float(rd.PACKING[g0]), g0=g0, tau_s=None if dry else st * scene.width,
        gas_dissipation=bool(scene.effects.gas_dissipation) and not dry,
        stokes=None if dry else st, k1=tuple(float(c) for c in scene.gas.k1),
        r_diss_ref=r_ref, large_slip=bool(scene.effects.large_slip), walls=tuple(walls),
        gap_over_radius=float(scene.gap_over_radius))


def _r_diss(scene, nu):
    """Sangani's R_diss at ``nu`` with the scene's g0 and coefficients (eager JAX)."""
    from ..closures import radial_distribution as rd
    from ..closures import sangani

    return np.asarray(sangani.r_diss(nu, rd.RADIAL_DISTRIBUTIONS[scene.material.g0](nu),
                                     k1_coeffs=tuple(scene.gas.k1),
                                     log_eps_m=math.log(scene.gas.eps_m),
                                     rdiss_scale=scene.gas.rdiss_scale), dtype=float)


def fields_from_solution(scene, profile, fields=None, r_diss=None) -> CellFields:
    """:class:`CellFields` of a solved cell: the 1D ``profile`` columns (``r_over_d``, ``nu``,
    ``T_over_dU2``), or in 2D the ``fields`` maps (``r_over_d``, ``z_over_d``, ``nu``,
    ``T_over_dU2`` of shape (nr, nz)); faces and volumes from the scene's grid
    (:func:`gasgrain.geometry.make_radial_grid`; uniform z). R_diss of the solution with the
    scene's g0 and Sangani coefficients (for the detail of ``rdiss_fit_range``), or
    ``r_diss`` if already computed (the cell driver's compiled post-processing does)."""
    from ..geometry import make_radial_grid

    g = scene.geometry
    lo, hi = (g.r_inner, g.r_outer) if g.kind == "annulus" else (0.0, g.gap)
    grid = make_radial_grid(g.kind, lo, hi, g.cells, g.stretch)
    src = profile if fields is None else fields
    nu = np.asarray(src["nu"], dtype=float)
    T = np.asarray(src["T_over_dU2"], dtype=float)
    r = np.asarray(src["r_over_d"], dtype=float)
    vol = np.asarray(grid.volumes, dtype=float)
    rf = np.asarray(grid.faces, dtype=float)
    if vol.shape != r.shape:  # a profile on another grid: fall back to midpoint faces
        rf = _faces(r, None)
        vol = (r if g.kind == "annulus" else 1.0) * np.diff(rf)
    z = zf = None
    if nu.ndim == 2:
        z = np.asarray(src["z_over_d"], dtype=float)
        zf = np.linspace(0.0, float(g.depth), nu.shape[1] + 1)
        vol = vol[:, None] * np.diff(zf)[None, :]
    r_diss = _r_diss(scene, nu) if r_diss is None else np.asarray(r_diss, dtype=float)
    return CellFields(r=r, nu=nu, T=T, volume=vol, z=z, r_faces=rf, z_faces=zf,
                      r_diss=r_diss)


def assess_scene(scene, profile, fields=None, wall_xi=None, r_diss=None,
                 r_diss_ref=None) -> Validity:
    """:func:`assess` of a solved cell from its scene and outputs (what the cell solver
    calls). ``wall_xi``: ``{"inner": xi, "outer": xi}``, slip / sqrt(T) at the bumpy walls (a
    scalar in 1D, one value per wall cell along z in 2D). ``r_diss`` (on the cells of the
    profile or fields) and ``r_diss_ref`` (at :data:`RDISS_FIT_NU_MAX`): Sangani's R_diss if
    already computed, else computed here (:func:`fields_from_solution`,
    :func:`settings_from_scene`)."""
    planes = dict(zip(("inner", "outer"), scene.bump_planes))
    z = None if fields is None else np.asarray(fields["z_over_d"], dtype=float)
    walls = []
    for name, xi in (wall_xi or {}).items():
        xi = np.asarray(xi, dtype=float)
        walls.append(WallSlip(name, float(planes[name]), xi, z if xi.size > 1 else None))
    return assess(fields_from_solution(scene, profile, fields, r_diss),
                  settings_from_scene(scene, walls, r_diss_ref))


def _block(validity) -> dict:
    return validity.block if isinstance(validity, Validity) else dict(validity)


#: Shading colours of the cell criteria (the global ones are not shaded).
_COLOURS = {"packing": "tab:red", "dense_flow": "tab:orange", "rdiss_fit_range": "tab:purple",
            "local_stokes": "tab:olive"}
SHADED = tuple(_COLOURS)


def shade_profile(ax, validity, names: Sequence[str] | None = None, *, alpha: float = 0.15,
                  label: bool = True) -> list[str]:
    """Shade on a profile axis (x = r/d) the r intervals where local criteria are violated.

    ``validity`` is a :class:`Validity` or its ``block`` (e.g. read from ``summary.json``).
    Global criteria (``gap_over_radius``, ``cell_stokes``) and the wall criterion are not
    shaded (they concern the whole cell or the walls). Returns the names shaded.
    """
    crit = _block(validity)["criteria"]
    names = [n for n in (names or SHADED) if n in _COLOURS and crit.get(n, {}).get("violated")]
    for n in names:
        for k, (lo, hi) in enumerate(crit[n]["r_intervals"]):
            ax.axvspan(lo, hi, color=_COLOURS[n], alpha=alpha, lw=0,
                       label=n.replace("_", " ") if (label and k == 0) else None)
    return names


#: Line styles of the criteria's outlines on (r, z) maps (the colours are ``_COLOURS``), and
#: their widths: drawn widest first, so outlines along one edge stay visible side by side.
_STYLES = {"packing": "-", "dense_flow": "--", "rdiss_fit_range": ":", "local_stokes": "-."}
_WIDTHS = {"packing": 3.2, "dense_flow": 2.4, "rdiss_fit_range": 1.8, "local_stokes": 1.2}


def outline_handles(names: Sequence[str]):
    """Legend handles (:class:`matplotlib.lines.Line2D`) of the outlines of ``names``."""
    from matplotlib.lines import Line2D

    return [Line2D([], [], color=_COLOURS[n], ls=_STYLES[n], lw=max(_WIDTHS[n], 1.5),
                   label=LABELS[n]) for n in names]


def _outline(mask, rf, zf):
    """Segments of the boundary of the True cells of ``mask`` (nr, nz) on faces rf, zf,
    inside the map (the map's own edges bound a region that reaches them)."""
    m = np.pad(np.asarray(mask, bool), 1, mode="edge")
    segs = []
    di = m[1:, 1:-1] != m[:-1, 1:-1]  # (nr+1, nz): an edge at r face i between z faces j, j+1
    for i, j in zip(*np.nonzero(di)):
        segs.append([(rf[i], zf[j]), (rf[i], zf[j + 1])])
    dj = m[1:-1, 1:] != m[1:-1, :-1]  # (nr, nz+1)
    for i, j in zip(*np.nonzero(dj)):
        segs.append([(rf[i], zf[j]), (rf[i + 1], zf[j])])
    return segs


def shade_field(ax, r, z, validity: Validity, names: Sequence[str] | None = None, *,
                legend: bool = True) -> list[str]:
    """Outline on an (r, z) map the cells where local criteria are violated: one outline per
    criterion in its colour and line style (``packing`` solid red, ``dense_flow`` dashed
    orange, ``rdiss_fit_range`` dotted purple, ``local_stokes`` dash-dot olive; the widest
    first, so outlines along one edge show side by side), and a sparse white hatch over the
    cells at packing; the map stays visible inside the outlines. ``r``, ``z``: the cell
    centres of the map (1D; faces midway). ``legend``: add a legend of the outlines on
    ``ax`` (:func:`outline_handles` gives the handles for a legend elsewhere). Returns the
    names drawn."""
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Rectangle

    rf, zf = _faces(np.ravel(r), None), _faces(np.ravel(z), None)
    drawn = []
    for n in (names or SHADED):
        m = validity.masks.get(n)
        if m is None or m.ndim != 2 or not m.any() or not validity.block["criteria"][n]["violated"]:
            continue
        if m.shape != (rf.size - 1, zf.size - 1):
            continue  # not the grid of this map
        if n == "packing":
            cells = [Rectangle((rf[i], zf[j]), rf[i + 1] - rf[i], zf[j + 1] - zf[j])
                     for i, j in zip(*np.nonzero(m))]
            ax.add_collection(PatchCollection(cells, facecolor="none", edgecolor="white",
                                              hatch="/", lw=0.0, alpha=0.6))
        ax.add_collection(LineCollection(_outline(m, rf, zf), colors=_COLOURS[n],
                                         linestyles=_STYLES[n], linewidths=_WIDTHS[n],
                                         zorder=3 + SHADED.index(n) if n in SHADED else 3))
        drawn.append(n)
    if drawn and legend:
        ax.legend(handles=outline_handles(drawn), loc="lower left", fontsize="xx-small",
                  framealpha=0.8)
    return drawn


def draw_strips(ax, validity, r_range: Sequence[float]) -> list[str]:
    """Draw the validity block on its own axis ``ax`` (sharing x = r/d with the profile
    panels; ``r_range`` its limits): one thin row per violated criterion, a bar over each r
    interval where it is violated (a global criterion over the whole cell, the wall
    criterion at the violating walls), and one grey hatched row per geometry note. Rows never overlap, so no colours mix,
    and the data panels stay clean. With nothing violated the axis says so. Returns the
    names drawn (criteria, then geometry notes)."""
    block = _block(validity)
    crit = block["criteria"]
    lo, hi = float(r_range[0]), float(r_range[1])
    rows = []  # (name, [(x0, width)], colour, hatch)
    for n in block["violated"]:
        e = crit[n]
        if e.get("scope", _SCOPES.get(n)) == "cell" or e.get("r_intervals"):
            spans = [(a, b - a) for a, b in e["r_intervals"]]
        elif n == "small_slip_wall":
            w = 0.02 * (hi - lo)
            spans = [(min(max(b["r_over_d"][0] - w / 2, lo), hi - w), w)
                     for b in (e.get("where") or {}).get("walls", [])]
        else:
            spans = [(lo, hi - lo)]
        rows.append((n, spans, _COLOURS.get(n, "tab:brown"), None))
    for n in GEOMETRY_CRITERIA:
        if crit.get(n, {}).get("exceeded"):
            rows.append((n, [(lo, hi - lo)], "0.75", "//"))
    for k, (n, spans, colour, hatch) in enumerate(rows):
        ax.broken_barh(spans, (k - 0.35, 0.7), facecolors=colour, edgecolor="0.3" if hatch
                       else colour, hatch=hatch, lw=0.5)
    ax.set_ylim(len(rows) - 0.5 if rows else 0.5, -0.5)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([("geometry note: " if n in GEOMETRY_CRITERIA else "") + LABELS[n]
                        for n, *_ in rows], fontsize="x-small")
    ax.tick_params(axis="y", length=0)
    ax.set_xlim(lo, hi)
    if not rows:
        ax.set_yticks([])
        ax.text(0.5, 0.5, "validity: no criterion violated", transform=ax.transAxes,
                ha="center", va="center", fontsize="small")
    ax.set_title("outside the theory (validity criteria)", fontsize="x-small", loc="left")
    return [n for n, *_ in rows]
