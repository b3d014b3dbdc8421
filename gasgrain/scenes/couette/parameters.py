r"""The one parameter table of the Couette cell, and the map scene -> (model, parameters).

:data:`PARAMETERS` lists every field of :class:`~.model.CouetteParams` once: its name, the
scene key it comes from, its unit, its domain (taken from the scene field's range rule, so
the scene check, the CLI and :mod:`inference.parameters` share one set of bounds), the
transform fits use (``logit`` on (0, 1), ``log`` on (0, inf), else ``identity``), the
coordinate a sweep's predictor extrapolates in (``path``: the fit transform, except ``inverse``
for ``stokes``, in whose reciprocal the residual is affine), whether it
belongs to the gas (no effect in a dry scene), the dimensions it acts in, and a one-line
meaning. Everything else is derived from it: :data:`SCENE_KEYS`, :data:`TRANSFORMS`,
:data:`PATHS`, :data:`DOMAINS`, :data:`GAS_PARAMS`, :data:`PARAM_NAMES`,
:func:`params_from_scene` and the help texts. A :class:`CouetteParams` field without a row
(or a row without a field) makes :func:`check_table` -- run before the first scene is
mapped -- fail loudly.

The table itself is plain Python (no JAX import), so that the command line can read names,
domains and help texts before it decides to solve anything.

The dry rule lives here once: ``flow.stokes = inf`` (:attr:`Scene.dry`, whose gas effects
the scene has already switched off) becomes ``stokes = 1e300`` (finite, so that arithmetic
stays clean; no gas term is traced), and the gas parameters are reported as having no effect.
"""

from __future__ import annotations

import dataclasses
import math

from ..spec import TABLES


__all__ = [
    "Param", "PARAMETERS", "PARAM_NAMES", "SCALAR_NAMES", "SCENE_KEYS", "TRANSFORMS",
    "PATHS", "DOMAINS", "GAS_PARAMS", "DRY_STOKES", "check_table", "check_scene_value", "domain",
    "param_help",
    "params_from_scene", "model_from_scene", "cell_from_scene", "active_names",
]

#: the value of ``stokes`` in a dry scene (St = inf)
DRY_STOKES = 1e300


@dataclasses.dataclass(frozen=True)
class Param:
    """One row of the parameter table (see the module docstring)."""

    name: str
    scene_key: str
    unit: str
    transform: str
    meaning: str
    gas: bool = False
    dims: tuple = (1, 2)
    size: int = 1
    from_scene: object = None  # scene value -> parameter value (default: float)
    domain_override: tuple | None = None
    path: str = ""  # continuation coordinate of sweeps' predictors (default: transform)

    @property
    def domain(self) -> tuple[float, float]:
        """Open ``(lo, hi)`` of the value, from the scene field's rule (or the override)."""
        if self.domain_override is not None:
            return self.domain_override
        table, _, key = self.scene_key.partition(".")
        rule = TABLES[table].rules()[key]
        if rule.kind != "real":
            return (-math.inf, math.inf)
        return (rule.lo, rule.hi)


def _stokes(v):
    return DRY_STOKES if math.isinf(v) else float(v)


PARAMETERS: tuple[Param, ...] = (
    Param("e", "material.e", "-", "logit", "sphere-sphere normal restitution"),
    Param("mu_f", "material.mu_f", "-", "identity", "sphere-sphere Coulomb friction"),
    Param("e_w", "bumps.e", "-", "logit", "sphere-bump normal restitution"),
    Param("mu_w", "bumps.mu", "-", "identity", "sphere-bump Coulomb friction"),
    Param("beta0_w", "bumps.beta0", "-", "identity", "sphere-bump tangential restitution"),
    Param("nu_mean", "flow.nu_mean", "-", "identity", "mean solid fraction of the cell"),
    # path: the gas enters only through mu_g ~ 1/tau_s ~ 1/St (drag and Sangani dissipation,
    # terms.pure_gas_viscosity), so the residual is affine in 1/St and a sweep's predictor
    # extrapolates in 1/St (on the 2D cell at St = 2000 ... 160 its error is 30-3000x smaller
    # than in ln St; benchmarks/results/inference_2d.md)
    Param("stokes", "flow.stokes", "-", "log",
          "cell Stokes number St = tau_s dU / W (inf = dry)", gas=True, from_scene=_stokes,
          path="inverse"),
    Param("inner_speed", "flow.inner_speed", "boundary speed", "identity",
          "speed of the inner bumpy wall"),
    Param("outer_speed", "flow.outer_speed", "boundary speed", "identity",
          "speed of the outer bumpy wall"),
    Param("rdiss_scale", "gas.rdiss_scale", "-", "log",
          "multiplier on Sangani's viscous dissipation coefficient R_diss", gas=True),
    Param("k1", "gas.k1", "-", "identity", "coefficients of Sangani's k1(nu) fit", gas=True,
          size=4, from_scene=lambda v: [float(x) for x in v]),
    Param("log_eps_m", "gas.eps_m", "-", "identity",
          "ln of the lubrication cut-off eps_m of R_diss", gas=True,
          from_scene=lambda v: math.log(v), domain_override=(-math.inf, 0.0)),
    Param("beta0", "material.beta0", "-", "identity", "sphere-sphere tangential restitution"),
    Param("e_sw", "side_walls.e", "-", "logit", "sphere-side-wall normal restitution",
          dims=(2,)),
    Param("mu_sw", "side_walls.mu", "-", "identity", "sphere-side-wall Coulomb friction",
          dims=(2,)),
    Param("beta0_sw", "side_walls.beta0", "-", "identity",
          "sphere-side-wall tangential restitution", dims=(2,)),
    Param("side_speed", "side_walls.speed", "boundary speed", "identity",
          "speed of both flat side walls", dims=(2,)),
)

_BY_NAME = {p.name: p for p in PARAMETERS}


def check_table(fields=None, rows=PARAMETERS) -> None:
    """Raise ``RuntimeError`` unless every parameter field has exactly one table row (and
    every row a field and an existing scene key)."""
    if fields is None:
        from .model import CouetteParams

        fields = tuple(CouetteParams.__dataclass_fields__)
    names = [p.name for p in rows]
    missing = [f for f in fields if f not in names]
    extra = [n for n in names if n not in fields]
    dup = sorted({n for n in names if names.count(n) > 1})
    if missing or extra or dup:
        raise RuntimeError(
            "the Couette parameter table does not match CouetteParams: "
            + "; ".join(s for s in (
                f"no table entry for {', '.join(missing)}" if missing else "",
                f"no parameter field for {', '.join(extra)}" if extra else "",
                f"duplicate entries {', '.join(dup)}" if dup else "") if s))
    for p in rows:
        table, _, key = p.scene_key.partition(".")
        if table not in TABLES or key not in TABLES[table].keys():
            raise RuntimeError(f"parameter {p.name}: unknown scene key {p.scene_key}")
        if p.transform not in ("logit", "log", "identity"):
            raise RuntimeError(f"parameter {p.name}: unknown transform {p.transform}")


#: field names of CouetteParams, in storage order (``k1`` a vector)
PARAM_NAMES = tuple(p.name for p in PARAMETERS)


def _scalars(p: Param) -> tuple[str, ...]:
    return tuple(f"{p.name}_{i}" for i in range(p.size)) if p.size > 1 else (p.name,)


#: every scalar parameter name (vectors expanded: ``k1_0 .. k1_3``), vectors last
SCALAR_NAMES = tuple(n for p in PARAMETERS if p.size == 1 for n in _scalars(p)) + tuple(
    n for p in PARAMETERS if p.size > 1 for n in _scalars(p))
_OWNER = {n: p for p in PARAMETERS for n in _scalars(p)}

#: scene keys (``table.key``) -> parameter names (vector and log-mapped keys excluded)
SCENE_KEYS = {p.scene_key: p.name for p in PARAMETERS if p.size == 1 and p.from_scene is None
              or p.name == "stokes"}
#: transform of each scalar parameter: "logit", "log" or "identity"
TRANSFORMS = {n: _OWNER[n].transform for n in SCALAR_NAMES}
#: coordinate of each scalar parameter in which a sweep's predictor extrapolates: a transform
#: of :data:`TRANSFORMS` or "inverse" (1 / value)
PATHS = {n: _OWNER[n].path or _OWNER[n].transform for n in SCALAR_NAMES}
#: open domain of each scalar parameter's value
DOMAINS = {n: _OWNER[n].domain for n in SCALAR_NAMES}
#: scalar parameters of the gas (no effect in a dry scene)
GAS_PARAMS = tuple(n for n in SCALAR_NAMES if _OWNER[n].gas)


def row(name: str) -> Param:
    """The table row of a (scalar or vector) parameter name."""
    return _BY_NAME.get(name) or _OWNER[name]


def domain(name: str) -> tuple[float, float]:
    return DOMAINS[name]


def active_names(dimensions: int) -> tuple[str, ...]:
    """Parameter fields that enter the residual of a cell of ``dimensions``."""
    return tuple(p.name for p in PARAMETERS if dimensions in p.dims)


def check_scene_value(label: str, scene_key: str, value) -> float:
    """``value`` checked against the range rule of ``scene_key`` (the one source of bounds);
    raises :class:`~gasgrain.scenes.spec.SceneError` naming ``label`` (e.g. a CLI option)."""
    table, _, key = scene_key.partition(".")
    return TABLES[table].rules()[key].coerce(label, value)


def param_help() -> str:
    """One line per parameter: ``name (scene key, unit, transform): meaning``."""
    return "\n".join(f"{p.name:<12} {p.scene_key:<18} [{p.unit}] {p.transform:<8} {p.meaning}"
                     for p in PARAMETERS)


def _scene_value(scene, key: str):
    table, _, k = key.partition(".")
    return getattr(getattr(scene, table), k)


_CHECKED = []


def _checked_once() -> None:
    if not _CHECKED:
        check_table()
        _CHECKED.append(True)


def params_from_scene(scene):
    """The differentiable :class:`~.model.CouetteParams` of a
    :class:`gasgrain.scenes.spec.Scene`: scalars (``k1`` a (4,) vector) in float64, or float32
    when ``numerics.precision = "float32"``; float64 needs :func:`gasgrain.enable_float64`."""
    import jax.numpy as jnp

    from ..._precision import require_float64
    from .model import CouetteParams

    # float32 only when the scene asks for it (benchmarks); never silently
    dtype = jnp.float32 if scene.numerics.precision == "float32" else jnp.float64
    if dtype == jnp.float64:
        require_float64()
    _checked_once()
    values = {}
    for p in PARAMETERS:
        v = _scene_value(scene, p.scene_key)
        v = p.from_scene(v) if p.from_scene is not None else float(v)
        values[p.name] = jnp.asarray(v, dtype=dtype)
    return CouetteParams(**values)


def model_from_scene(scene, dimensions: int | None = None):
    """The static :class:`~.model.CouetteModel` of a scene (grid, closures, effects; the
    depth grid when ``geometry.dimensions = 2``, or when ``dimensions`` says so)."""
    from ...closures import KineticTheory
    from ...geometry import make_radial_grid
    from ...walls import bump_contact_angle
    from .model import CouetteModel

    _checked_once()
    g = scene.geometry
    dims = int(g.dimensions if dimensions is None else dimensions)
    if g.kind == "annulus":
        grid = make_radial_grid("annulus", g.r_inner, g.r_outer, g.cells, g.stretch)
    else:
        grid = make_radial_grid("planar", 0.0, g.gap, g.cells, g.stretch)
    # the scene has already switched the gas effects off when dry (Scene.__post_init__)
    effects = dataclasses.replace(scene.effects, curvature=bool(scene.effects.curvature)
                                  and g.kind == "annulus")
    kt = KineticTheory(
        radial=scene.material.g0,
        transport=scene.material.closures,
        dissipation=scene.material.dissipation,
        friction=scene.material.friction_model,
    )
    theta_b = float(bump_contact_angle(scene.bumps.diameter, scene.bumps.gap, 1.0))
    extra = dict(bump_contact_model=str(scene.bumps.contact_model))
    if dims == 2:
        extra.update(nz=int(g.cells_z), depth=float(g.depth),
                     side_model=str(scene.side_walls.model),
                     side_contact_model=str(scene.side_walls.contact_model))
    return CouetteModel(
        grid=grid, kt=kt, effects=effects, theta_b=theta_b,
        gas_viscosity_model=scene.gas.viscosity_model, tol=float(scene.numerics.tol),
        max_steps=int(scene.numerics.max_steps), dtype=scene.numerics.precision, **extra,
    )


def cell_from_scene(scene, dimensions: int | None = None):
    """``(model, params)`` of a scene."""
    return model_from_scene(scene, dimensions), params_from_scene(scene)
