r"""Parameters by name: reading, writing and transforming the fields of ``CouetteParams``.

Names are the :class:`gasgrain.scenes.couette_model.CouetteParams` field names; the vector
``k1`` (Sangani's fit :math:`k_1(\nu) = k_{1,0}(1 + k_{1,1}\nu + k_{1,2}\nu^2 + k_{1,3}\nu^3)`,
PHYSICS.md §4.1 [R]) is addressed as a whole (``k1``, expanded to its four coefficients) or one
coefficient at a time (``k1_0`` ... ``k1_3``). Scene keys (``flow.stokes``, ``gas.rdiss_scale``)
are accepted as aliases (:data:`SCENE_KEYS`).

Fits work in unconstrained coordinates :math:`\vartheta` (PHYSICS.md §4.1, issue "Inference"):

=================================  ==========================  ===========================
parameters                         transform                   domain of the value
=================================  ==========================  ===========================
``e``, ``e_w``                     :math:`\vartheta = \mathrm{logit}\,v`      (0, 1)
``rdiss_scale``, ``stokes``        :math:`\vartheta = \ln v`                  (0, inf)
every other                        identity                    the reals
=================================  ==========================  ===========================

so that a bounded parameter cannot leave its bounds, whatever step the optimiser takes.
All functions are pure; the transforms are ``jax.numpy`` and differentiable.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from gasgrain.scenes.couette_model import CouetteParams


__all__ = [
    "SCALAR_NAMES", "SCENE_KEYS", "TRANSFORMS", "expand_names", "resolve_name", "get_value",
    "get_values", "set_values", "to_unconstrained", "from_unconstrained", "dvalue_dtheta",
    "jacobian_columns", "stack_params", "check_value",
]

_FIELDS = tuple(n for n in CouetteParams.PARAM_NAMES if n != "k1")
#: every scalar parameter name, the four ``k1`` coefficients last
SCALAR_NAMES = _FIELDS + tuple(f"k1_{i}" for i in range(4))

#: scene keys (``table.key``) -> parameter names (aliases accepted on the command line)
SCENE_KEYS = {
    "material.e": "e", "material.mu_f": "mu_f", "material.beta0": "beta0",
    "bumps.e": "e_w", "bumps.mu": "mu_w", "bumps.beta0": "beta0_w",
    "flow.nu_mean": "nu_mean", "flow.stokes": "stokes", "flow.inner_speed": "inner_speed",
    "flow.outer_speed": "outer_speed", "gas.rdiss_scale": "rdiss_scale",
}

#: transform of each scalar parameter: "logit", "log" or "identity"
TRANSFORMS = {n: "identity" for n in SCALAR_NAMES} | {
    "e": "logit", "e_w": "logit", "rdiss_scale": "log", "stokes": "log",
}

# physical domain of the value (open bounds) used to validate user input
_DOMAIN = {
    "e": (0.0, 1.0), "e_w": (0.0, 1.0), "rdiss_scale": (0.0, np.inf), "stokes": (0.0, np.inf),
    "nu_mean": (0.0, 0.6), "mu_f": (0.0, np.inf), "mu_w": (0.0, np.inf),
    "beta0": (-1.0, 1.0), "beta0_w": (-1.0, 1.0),
}


def resolve_name(name: str) -> str:
    """The parameter name of ``name`` (a parameter name or a scene-key alias).

    Raises ``ValueError`` naming the bad name and the allowed ones.
    """
    name = str(name).strip()
    name = SCENE_KEYS.get(name, name)
    if name == "k1" or name in SCALAR_NAMES:
        return name
    allowed = ", ".join(SCALAR_NAMES + ("k1",))
    raise ValueError(f"unknown parameter '{name}' (allowed: {allowed}; or a scene key "
                     f"such as flow.stokes)")


def expand_names(names) -> tuple[str, ...]:
    """Scalar names in order, ``k1`` expanded to ``k1_0..k1_3``; duplicates are an error."""
    out: list[str] = []
    for raw in names:
        n = resolve_name(raw)
        for s in ([f"k1_{i}" for i in range(4)] if n == "k1" else [n]):
            if s in out:
                raise ValueError(f"parameter '{s}' is given twice")
            out.append(s)
    if not out:
        raise ValueError("no parameter given")
    return tuple(out)


def _k1_index(name: str) -> int | None:
    return int(name[3]) if name.startswith("k1_") else None


def get_value(params: CouetteParams, name: str) -> jnp.ndarray:
    """The scalar value of ``name`` (a scalar name, see :data:`SCALAR_NAMES`)."""
    i = _k1_index(name)
    return params.k1[..., i] if i is not None else getattr(params, name)


def get_values(params: CouetteParams, names) -> jnp.ndarray:
    """Values of ``names`` stacked on the last axis, shape ``batch + (p,)``."""
    return jnp.stack([jnp.asarray(get_value(params, n)) for n in names], axis=-1)


def set_values(params: CouetteParams, names, values) -> CouetteParams:
    """A copy of ``params`` with ``names`` set to ``values`` (last axis ``p``; traceable)."""
    values = jnp.asarray(values)
    k1 = params.k1
    repl = {}
    for j, n in enumerate(names):
        i = _k1_index(n)
        if i is not None:
            k1 = k1.at[..., i].set(values[..., j])
        else:
            repl[n] = values[..., j].astype(getattr(params, n).dtype)
    new = eqx.tree_at(lambda p: [getattr(p, n) for n in repl], params, list(repl.values())) \
        if repl else params
    return eqx.tree_at(lambda p: p.k1, new, k1)


def check_value(name: str, value: float) -> None:
    """Raise ``ValueError`` unless ``value`` lies in the open domain of ``name``."""
    lo, hi = _DOMAIN.get(name, (-np.inf, np.inf))
    if not (np.isfinite(value) and lo < value < hi) and not (name == "stokes" and value > 0):
        raise ValueError(f"{name}={value} is outside the allowed range ({lo}, {hi})")


def to_unconstrained(names, values) -> jnp.ndarray:
    r"""Values -> unconstrained coordinates (:math:`\mathrm{logit}`, :math:`\ln` or identity)."""
    values = jnp.asarray(values, dtype=jnp.float64)
    cols = []
    for j, n in enumerate(names):
        v = values[..., j]
        t = TRANSFORMS[n]
        cols.append(jnp.log(v) - jnp.log1p(-v) if t == "logit" else jnp.log(v) if t == "log"
                    else v)
    return jnp.stack(cols, axis=-1)


def from_unconstrained(names, theta) -> jnp.ndarray:
    r"""Unconstrained coordinates -> values; finite for every finite ``theta``."""
    theta = jnp.asarray(theta, dtype=jnp.float64)
    cols = []
    for j, n in enumerate(names):
        t = TRANSFORMS[n]
        x = theta[..., j]
        cols.append(jax.nn.sigmoid(x) if t == "logit" else jnp.exp(x) if t == "log" else x)
    return jnp.stack(cols, axis=-1)


def dvalue_dtheta(names, values) -> jnp.ndarray:
    r""":math:`dv/d\vartheta` of each transform at ``values``: :math:`v(1 - v)`, :math:`v` or 1."""
    values = jnp.asarray(values, dtype=jnp.float64)
    cols = []
    for j, n in enumerate(names):
        v = values[..., j]
        t = TRANSFORMS[n]
        cols.append(v * (1 - v) if t == "logit" else v if t == "log" else jnp.ones_like(v))
    return jnp.stack(cols, axis=-1)


def jacobian_columns(jac: CouetteParams, names) -> jnp.ndarray:
    """Columns of a pytree Jacobian (``jax.jacfwd`` w.r.t. ``CouetteParams``; leaves shaped
    ``batch + (n_obs,) + leaf_shape``) for ``names``: shape ``batch + (n_obs, p)``."""
    cols = []
    for n in names:
        i = _k1_index(n)
        cols.append(jac.k1[..., i] if i is not None else getattr(jac, n))
    return jnp.stack(cols, axis=-1)


def stack_params(params_list) -> CouetteParams:
    """A batched ``CouetteParams`` (leading axis) from a list of unbatched ones."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params_list)
