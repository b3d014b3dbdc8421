r"""Scenes as user-facing objects: geometry + materials + operating point + effects + numerics.

A :class:`Scene` is a frozen, hashable dataclass with one frozen table per TOML table
(``[geometry]``, ``[flow]``, ``[material]``, ``[bumps]``, ``[side_walls]``, ``[gas]``,
``[effects]``, ``[numerics]``). Every field has a default, a type and an allowed range; building a
scene checks them all and raises :class:`SceneError` (a ``ValueError``) with one line naming the
dotted key (``material.e``) and what is allowed. The defaults are the conditions of P1 Fig. 2
(the ``microgravity-cell`` built-in scene), so a TOML file lists only what it changes.

Units are dimensionless, as in docs/physics.md §1 ("natural dimensionless form"): lengths in sphere
diameters d, speeds in ΔU = |inner_speed − outer_speed|, temperatures in ΔU². The cell Stokes
number is St = τ_s ΔU / W with W the distance between the bump-centre planes
(W = r_outer − r_inner for the annulus, ``gap`` for the planar cell; docs/physics.md §1, [?]).

Structure (kind, dimensions, cell counts, closure names, effects, precision) is static for the
solver; the real-valued fields are the operating point and the parameters gradients flow to.

Examples
--------
>>> from gasgrain.scenes import load_scene
>>> s = load_scene("microgravity-cell", ["material.e=0.9", "flow.stokes=inf"])
>>> s.material.e, s.dry, s.effects.gas_dissipation
(0.9, True, False)
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.resources
import math
from pathlib import Path
from typing import Any, ClassVar

from . import _toml
from ._checks import SceneError, Table, check_problem_size, check_speeds, choice, flag, integer, \
    real, reals, suggest


__all__ = [
    "SceneError", "Geometry", "Flow", "Material", "Bumps", "SideWalls", "Gas", "Effects",
    "Numerics", "Scene", "TABLES", "scene_from_dict", "scene_to_dict", "scene_to_toml",
    "apply_overrides", "load_scene", "builtin_scenes", "scene_keys",
]

_frozen = dataclasses.dataclass(frozen=True)


@_frozen
class Geometry(Table):
    """``[geometry]``: the cell between the bump-centre planes (docs/physics.md §5.2).

    kind : ``"annulus"`` (radii ``r_inner`` < ``r_outer``, in d) or ``"planar"`` (``gap`` in d;
        the r_i -> inf limit of the annulus at fixed gap; the radii are then ignored).
    dimensions : 1 (radial profile, no side walls: an infinitely deep cell) or 2 (r, z with
        flat side walls at z = 0 and ``depth``). cells / cells_z : finite volumes across the gap
        (>= 8) and the depth (>= 4, 2D only). stretch : clustering of the cells toward the
        walls, 0 = uniform, in [0, 0.9).
    """

    table: ClassVar[str] = "geometry"
    kind: str = choice("annulus", "annulus", "planar")
    r_inner: float = real(105.0, 0.0, lo_open=True)
    r_outer: float = real(114.0, 0.0, lo_open=True)
    gap: float = real(9.0, 0.0, lo_open=True)
    dimensions: int = integer(1, 1, 2)
    cells: int = integer(64, 8, why="too few cells to resolve the wall layers")
    depth: float = real(10.0, 0.0, lo_open=True)
    cells_z: int = integer(16, 4, why="too few cells across the depth")
    stretch: float = real(0.0, 0.0, 0.9, hi_open=True)

    def _check(self):
        check_problem_size(self.cells, self.cells_z if self.dimensions == 2 else 0)
        if self.kind == "annulus" and not self.r_outer > self.r_inner:
            raise SceneError(
                f"geometry.r_outer={self.r_outer:g} must exceed geometry.r_inner="
                f"{self.r_inner:g} (annulus: r_outer > r_inner > 0)", "geometry.r_outer")


#: Upper bound (open) of a mean solid fraction: flow.nu_mean here, ``shear --nu`` and
#: ``figure fig3 --nu`` (one range for every command).
NU_MEAN_MAX = 0.6


@_frozen
class Flow(Table):
    """``[flow]``: operating point. ``nu_mean`` is the mean solid fraction in (0, 0.6) fixed by
    the global constraint ∫ν dV = ν̄ V (§5.2); ``stokes`` St = τ_s ΔU/W > 0, ``inf`` = dry (no
    gas at all); boundary speeds in any unit (ΔU = |inner − outer| is the velocity unit)."""

    table: ClassVar[str] = "flow"
    nu_mean: float = real(0.40, 0.0, NU_MEAN_MAX, lo_open=True, hi_open=True)
    stokes: float = real(50.0, 0.0, lo_open=True, allow_inf=True, why="inf means dry")
    inner_speed: float = real(0.5)
    outer_speed: float = real(-0.5)

    def _check(self):
        if self.inner_speed == self.outer_speed:
            raise SceneError(
                f"flow.outer_speed={self.outer_speed:g} must differ from flow.inner_speed "
                f"(their difference is the velocity unit)", "flow.outer_speed")
        check_speeds({"flow.inner_speed": self.inner_speed,
                      "flow.outer_speed": self.outer_speed}, self.inner_speed - self.outer_speed)


# Effective restitution with friction (docs/physics.md §3.4): plain-float forms of the closures.
from ..closures.friction import E_EFF_FORMS as _E_EFF  # noqa: E402


@_frozen
class Material(Table):
    """``[material]``: grain–grain impacts (e, μ_f, β0) and closure choices (docs/physics.md §2–3).

    g0 : radial distribution (§2). closures : transport set, ``jenkins_richman`` (§3.1),
    ``lun`` (§3.2) or ``gidaspow`` (§3.3). dissipation : Γ_c form, ``jenkins_richman``
    24(1−e)/√π or ``lun`` 12(1−e²)/√π (§3.1). friction_model : e_eff = e − (π/2)μ_f
    (``first_order``), its second-order and sliding-slaved forms, or e − (3/2)μ_f exp(−3μ_f)
    (``exp_fit``) (§3.4); e_eff must lie in (0, 1].
    """

    table: ClassVar[str] = "material"
    e: float = real(0.95, 0.0, 1.0, lo_open=True)
    mu_f: float = real(0.1, 0.0)
    beta0: float = real(0.4, -1.0, 1.0)
    g0: str = choice("carnahan_starling", "carnahan_starling", "bagnold", "lun_savage",
                     "ma_ahmadi", "torquato")
    closures: str = choice("jenkins_richman", "jenkins_richman", "lun", "gidaspow")
    dissipation: str = choice("jenkins_richman", "jenkins_richman", "lun")
    friction_model: str = choice("first_order", "first_order", "second_order", "sliding_slaved",
                                 "exp_fit")

    @property
    def e_eff(self) -> float:
        """Effective restitution e_eff(e, μ_f) of docs/physics.md §3.4 (replaces e in Γ_c)."""
        return _E_EFF[self.friction_model](self.e, self.mu_f)

    def _check(self):
        e_eff = self.e_eff
        if not 0.0 < e_eff <= 1.0:
            side = "<= 0" if not e_eff > 0.0 else "> 1 (a collision would create energy)"
            fix = ("lower material.mu_f" if not e_eff > 0.0 or self.friction_model not in (
                "second_order", "sliding_slaved") else "lower material.mu_f (the "
                f"{self.friction_model} expansion rises beyond mu_f = 0.175) or use "
                "material.friction_model = first_order or exp_fit")
            raise SceneError(
                f"material.e={self.e:g}, material.mu_f={self.mu_f:g} and material."
                f"friction_model={self.friction_model} give the effective restitution e_eff="
                f"{e_eff:.4g} {side}; e_eff must lie in (0, 1] (docs/physics.md §3.4): {fix}",
                "material.mu_f")


@_frozen
class Bumps(Table):
    """``[bumps]``: grain–bump impacts and the half-cylinder bump geometry (docs/physics.md §6.1).

    ``diameter`` d_w and ``gap`` s are in d; sin θ_b = (d_w + s)/(1 + d_w) must not exceed 1,
    so s <= 1 (a wider gap lets a grain fall between the bumps). P1's bump geometry is [?]:
    the defaults d_w = d, s = d/2 follow docs/physics.md §6.1. contact_model : the tangential
    contact velocity of the frictional impacts (docs/physics.md §6.5): ``spin_fluctuation``
    (default: translation plus a Maxwellian spin fluctuation whose rotational temperature is
    slaved to T, Θ/T from the grains' e, μ_f, §3.4) or ``translational_only`` (neglects the
    particles' spin).
    """

    table: ClassVar[str] = "bumps"
    e: float = real(0.85, 0.0, 1.0, lo_open=True)
    mu: float = real(0.1, 0.0)
    beta0: float = real(0.4, -1.0, 1.0)
    diameter: float = real(1.0, 0.0, lo_open=True)
    gap: float = real(0.5, 0.0, 1.0, why="sin(theta_b) = (diameter + gap)/(1 + diameter) <= 1")
    contact_model: str = choice("spin_fluctuation", "spin_fluctuation", "translational_only")


@_frozen
class SideWalls(Table):
    """``[side_walls]``: flat frictional walls at z = 0 and z = depth (docs/physics.md §6.2), used
    in 2D only. model : ``quadrature`` (Maxwellian average of §6.1 at θ_b = 0) or ``sliding``
    (all collisions sliding, Jenkins 1992). speed in the units of the boundary speeds.
    contact_model : as ``bumps.contact_model`` (docs/physics.md §6.5), for ``quadrature``."""

    table: ClassVar[str] = "side_walls"
    e: float = real(0.85, 0.0, 1.0, lo_open=True)
    mu: float = real(0.1, 0.0)
    beta0: float = real(0.4, -1.0, 1.0)
    speed: float = real(0.0)
    model: str = choice("quadrature", "quadrature", "sliding")
    contact_model: str = choice("spin_fluctuation", "spin_fluctuation", "translational_only")


@_frozen
class Gas(Table):
    """``[gas]``: viscous dissipation of Sangani et al. (1996), P1 Eqs. 7–8 (docs/physics.md §4.1).

    R_diss = rdiss_scale·[1 + 3√(ν/2) + (135/64)ν ln ν + k1(ν)ν − ν g0 ln ε_m] with
    k1(ν) = k1[0](1 + k1[1]ν + k1[2]ν² + k1[3]ν³) (default 11.26, −5.1, 16.57, −21.77);
    ε_m = ``eps_m`` in (0, 1) (lubrication cut-off, gap scaled by d). viscosity_model: the gas
    stress uses μ_g (``pure``) or (1 − ν)μ_g (``volume_fraction``), §4.3 [?].
    """

    table: ClassVar[str] = "gas"
    rdiss_scale: float = real(1.0, 0.0, lo_open=True)
    eps_m: float = real(0.01, 0.0, 1.0, lo_open=True, hi_open=True)
    k1: tuple[float, float, float, float] = reals((11.26, -5.1, 16.57, -21.77))
    viscosity_model: str = choice("pure", "pure", "volume_fraction")


@_frozen
class Effects(Table):
    """``[effects]``: which terms the residual holds (an effect that is off is not traced).

    gas_dissipation Φ_v (§4.1); gas_momentum (u_g unknowns with drag, §4.2, §5.2);
    slip_production Ψ (§4.3, needs gas_momentum); curvature (centripetal radial balance,
    §5.2); bump_friction (§6.1); large_slip (full collision average of §6.1 rather than its
    small-slip linearisation). With flow.stokes = inf (dry) the three gas effects are off.
    """

    table: ClassVar[str] = "effects"
    gas_dissipation: bool = flag(True)
    gas_momentum: bool = flag(False)
    slip_production: bool = flag(False)
    curvature: bool = flag(True)
    bump_friction: bool = flag(True)
    large_slip: bool = flag(True)

    @property
    def dry(self) -> bool:
        """No gas term at all (neither viscous dissipation nor gas momentum)."""
        return not (self.gas_dissipation or self.gas_momentum)


@_frozen
class Numerics(Table):
    """``[numerics]``: Newton tolerance on the scaled residual, step budget, and precision
    (float64 by default; float32 only when asked for)."""

    table: ClassVar[str] = "numerics"
    tol: float = real(1e-10, 0.0, lo_open=True)
    max_steps: int = integer(60, 1)
    precision: str = choice("float64", "float64", "float32")


TABLES: dict[str, type[Table]] = {
    cls.table: cls for cls in (Geometry, Flow, Material, Bumps, SideWalls, Gas, Effects, Numerics)
}
_GAS_EFFECTS = ("gas_dissipation", "gas_momentum", "slip_production")


@_frozen
class Scene:
    """A complete, validated scene (see the module docstring). Build one from Python, from a
    dict (:func:`scene_from_dict`) or from TOML (:func:`load_scene`).

    A dry scene (``flow.stokes = inf``) has no gas: its three gas effects are switched off
    here, whatever the ``[effects]`` table said.
    """

    name: str = "custom"
    description: str = ""
    geometry: Geometry = dataclasses.field(default_factory=Geometry)
    flow: Flow = dataclasses.field(default_factory=Flow)
    material: Material = dataclasses.field(default_factory=Material)
    bumps: Bumps = dataclasses.field(default_factory=Bumps)
    side_walls: SideWalls = dataclasses.field(default_factory=SideWalls)
    gas: Gas = dataclasses.field(default_factory=Gas)
    effects: Effects = dataclasses.field(default_factory=Effects)
    numerics: Numerics = dataclasses.field(default_factory=Numerics)

    def __post_init__(self):
        for key in ("name", "description"):
            if not isinstance(getattr(self, key), str):
                raise SceneError(f"{key} must be a string, got {getattr(self, key)!r}", key)
        for table, cls in TABLES.items():
            if not isinstance(getattr(self, table), cls):
                raise SceneError(f"Scene.{table} must be a {cls.__name__}", table)
        check_speeds({"side_walls.speed": self.side_walls.speed},
                     self.flow.inner_speed - self.flow.outer_speed)
        if self.dry:
            object.__setattr__(self, "effects", dataclasses.replace(
                self.effects, **{k: False for k in _GAS_EFFECTS}))
        if self.effects.slip_production and not self.effects.gas_momentum:
            raise SceneError("effects.slip_production=true requires effects.gas_momentum=true "
                             "(slip production needs the gas velocity)", "effects.slip_production")

    @property
    def dry(self) -> bool:
        """True when ``flow.stokes`` is infinite: no gas."""
        return math.isinf(self.flow.stokes)

    @property
    def width(self) -> float:
        """W, distance between the bump-centre planes [d]: the length in St = τ_s ΔU/W."""
        g = self.geometry
        return g.r_outer - g.r_inner if g.kind == "annulus" else g.gap

    @property
    def bump_planes(self) -> tuple[float, float]:
        """Positions of the inner and outer bump-centre planes in the profile's r/d coordinate
        (the radii for the annulus; 0 and ``gap`` for the planar cell)."""
        g = self.geometry
        return (g.r_inner, g.r_outer) if g.kind == "annulus" else (0.0, g.gap)

    @property
    def gap_over_radius(self) -> float:
        """W / mean radius (0 for planar); P1 neglects secondary flows below 1/15 (§5.2)."""
        g = self.geometry
        return self.width / (0.5 * (g.r_inner + g.r_outer)) if g.kind == "annulus" else 0.0

    @property
    def delta_u(self) -> float:
        """ΔU = |inner_speed − outer_speed|, the velocity unit."""
        return abs(self.flow.inner_speed - self.flow.outer_speed)


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """Plain nested dict (TOML/JSON-able; tuples become lists) that :func:`scene_from_dict`
    turns back into an equal scene."""
    out: dict[str, Any] = {"name": scene.name, "description": scene.description}
    for table in TABLES:
        values = dataclasses.asdict(getattr(scene, table))
        out[table] = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
    return out


def scene_to_toml(scene: Scene) -> str:
    """The scene as a TOML document that :func:`load_scene` reads back to an equal scene."""
    return _toml.dumps(scene_to_dict(scene))


def _unknown(dotted: str) -> SceneError:
    table, _, key = dotted.partition(".")
    if not key:
        return SceneError(f"unknown table '{table}'{suggest(table, TABLES)}", dotted)
    # nearest key of the (nearest) table first, then the same key in another table, then any
    close = [table] if table in TABLES else difflib.get_close_matches(table, TABLES, 1, 0.6)
    near_keys = TABLES[close[0]].keys() if close else ()
    nearest = difflib.get_close_matches(key, near_keys, 1, 0.6)
    owners = [t for t, cls in TABLES.items() if key in cls.keys()]
    if nearest:
        hint = f" (did you mean '{close[0]}.{nearest[0]}'?)"
    elif owners:
        hint = f" (did you mean '{owners[0]}.{key}'?)"
    else:
        hint = suggest(dotted, [f"{t}.{k}" for t, cls in TABLES.items() for k in cls.keys()])
    return SceneError(f"unknown key '{dotted}'{hint}", dotted)


def _build(data: Any) -> Scene:
    if not isinstance(data, dict):
        raise SceneError("a scene must be a table of tables")
    kwargs: dict[str, Any] = {}
    for top, value in data.items():
        if top in ("name", "description"):
            kwargs[top] = value
            continue
        if top not in TABLES:
            if isinstance(value, dict):
                raise _unknown(top)
            hint = suggest(top, ["name", "description"]) or (
                f" (a scene has name, description and the tables {', '.join(TABLES)})")
            raise SceneError(f"unknown key '{top}'{hint}", top)
        if not isinstance(value, dict):
            raise SceneError(f"{top} must be a table ([{top}]), got {value!r}", top)
        cls = TABLES[top]
        for key in value:
            if key not in cls.keys():
                raise _unknown(f"{top}.{key}")
        kwargs[top] = cls(**value)
    return Scene(**kwargs)


def scene_from_dict(data: dict[str, Any], *, source: str | None = None) -> Scene:
    """Build and validate a :class:`Scene` from a nested dict (missing tables and keys take
    their defaults). ``source`` (a file name) prefixes error messages."""
    try:
        return _build(data)
    except SceneError as exc:
        if source is None:
            raise
        raise SceneError(f"{source}: {exc}", exc.key) from None


def _check_key(dotted: str) -> None:
    if dotted in ("name", "description"):
        return
    table, _, key = dotted.partition(".")
    if not key:
        hint = suggest(dotted, ["name", "description"]) or " (keys look like table.key, e.g. " \
            "material.e)"
        raise SceneError(f"unknown key '{dotted}'{hint}", dotted)
    if table not in TABLES or key not in TABLES[table].keys():
        raise _unknown(dotted)


def apply_overrides(scene: Scene, overrides=()) -> Scene:
    """A new scene with ``table.key=value`` overrides applied in order (``--set``).

    Values are read as TOML values, bare words as strings, ``inf`` as a float, e.g.
    ``["material.e=0.9", "flow.stokes=inf", "effects.gas_momentum=true", "gas.k1=[1,2,3,4]",
    "geometry.kind=planar"]``. The result is validated as a whole (cross-field checks see every
    override). Effects a dry scene switched off stay off when St is made finite again.
    """
    data = scene_to_dict(scene)
    for item in overrides:
        dotted, eq, text = str(item).partition("=")
        dotted = dotted.strip()
        if not eq or not dotted:
            raise SceneError(f"override '{item}' must look like table.key=value", dotted or None)
        _check_key(dotted)
        value = _toml.parse_value(text, dotted)
        table, _, key = dotted.partition(".")
        if key:
            data[table][key] = value
        else:
            data[table] = value
    return scene_from_dict(data)


_BUILTIN = importlib.resources.files(__package__).joinpath("builtin")


def _builtin_texts() -> dict[str, str]:
    texts = {p.name[: -len(".toml")]: p for p in _BUILTIN.iterdir() if p.name.endswith(".toml")}
    return {name: texts[name].read_text(encoding="utf-8") for name in sorted(texts)}


def builtin_scenes() -> dict[str, str]:
    """Names of the built-in scenes -> their one-line descriptions."""
    return {name: str(_toml.loads_named(text, f"builtin/{name}.toml").get("description", ""))
            for name, text in _builtin_texts().items()}


def load_scene(source: str | Path, overrides=()) -> Scene:
    """Load a built-in scene by name, or a TOML file by path, then apply ``overrides``.

    ``source`` is a file when it is a :class:`~pathlib.Path` or ends in ``.toml``; otherwise a
    built-in name is looked up first, then an existing file of that name. A TOML file without ``name`` is named after its file stem. Errors (unknown scene,
    unreadable or malformed file, bad value, unknown key) raise :class:`SceneError` in one line.
    """
    text_source, path = str(source), Path(source)
    texts = _builtin_texts()
    is_file = isinstance(source, Path) or text_source.endswith(".toml")
    if not is_file and text_source in texts:
        label = f"builtin/{text_source}.toml"
        scene = scene_from_dict(_toml.loads_named(texts[text_source], label), source=label)
    elif is_file or path.is_file():
        data = _toml.read_toml(path)
        data.setdefault("name", path.stem)
        scene = scene_from_dict(data, source=str(path))
    else:
        raise SceneError(
            f"unknown scene '{text_source}'{suggest(text_source, texts)}: neither a "
            f"built-in scene ({', '.join(texts)}) nor a TOML file")
    return apply_overrides(scene, overrides)


def scene_keys() -> dict[str, str]:
    """Every dotted key -> ``"<default>  allowed: <range>"``, for help texts and documentation."""
    out = {}
    for table, cls in TABLES.items():
        defaults = cls()
        for key, rule in cls.rules().items():
            value = getattr(defaults, key)
            shown = _toml._value(list(value) if isinstance(value, tuple) else value)
            out[f"{table}.{key}"] = f"{shown:<34} allowed: {rule.describe()}"
    return out
