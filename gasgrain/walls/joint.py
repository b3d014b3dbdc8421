r"""Bumpy and flat walls averaged together: one frictional quadrature for both.

The frictional collision average (:mod:`._collision`, docs/physics.md §6.1) is the largest
part of every Couette program: in the 2D cell's Newton-Krylov program, the node sums of the
bumpy walls and of the flat side walls and their partials are about half of all operations.
Called separately, the two walls put two copies of that graph into every compiled program.
:func:`bumpy_and_flat_wall_ratios` evaluates both walls' contacts in one call of the node sums
(:func:`._collision.joint_wall_ratios`): the same values and derivatives as
:func:`~gasgrain.walls.bumpy.bumpy_wall_ratios` and :func:`~gasgrain.walls.flat.flat_wall_ratios`
(tested to round-off), one copy of the graph. A flat wall's single contact is then computed
twice (as the two coinciding signs of the contact angle), a few per cent more work per
residual.
"""

from __future__ import annotations

from . import bumpy as _bumpy, flat as _flat
from ._collision import joint_wall_ratios


__all__ = ["bumpy_and_flat_wall_ratios"]

_BUMPY_GROUP = ("e_w", "theta_b", "mu_w", "beta0_w", "contact_model", "spin_ratio", "n_quad")
_FLAT_GROUP = ("e_w", "mu_w", "beta0_w", "contact_model", "spin_ratio")


def bumpy_and_flat_wall_ratios(xi_bumpy, bumpy: dict, xi_flat, flat: dict):
    """``(bumpy_wall_ratios(xi_bumpy, **bumpy), flat_wall_ratios(xi_flat, **flat))``, with
    one frictional quadrature for both walls when both use it (bump friction with the
    large-slip average, and the flat ``"quadrature"`` model with the same ``n_r``);
    otherwise the two calls as written.

    Examples
    --------
    >>> import numpy as np
    >>> (sb, db), (sf, df) = bumpy_and_flat_wall_ratios(
    ...     np.array([0.5]), dict(e_w=0.85, theta_b=np.pi / 6, mu_w=0.3, beta0_w=0.4,
    ...                           friction=True),
    ...     np.array([1.0, -2.0]), dict(e_w=0.85, mu_w=0.1, beta0_w=0.4))
    >>> sf.shape, bool(sf[1] < 0 < sf[0])
    ((2,), True)
    """
    joint = (bumpy.get("friction", False) and bumpy.get("large_slip", True)
             and flat.get("model", "quadrature") == "quadrature"
             and bumpy.get("n_r", 32) == flat.get("n_r", 32))
    extra = set(bumpy) - set(_BUMPY_GROUP) - {"friction", "large_slip", "n_r"}
    extra |= set(flat) - set(_FLAT_GROUP) - {"model", "n_r"}
    if not joint or extra:  # e.g. sign_width, collision_factor (sliding): as written
        return (_bumpy.bumpy_wall_ratios(xi_bumpy, **bumpy),
                _flat.flat_wall_ratios(xi_flat, **flat))
    shape_b, group_b = _bumpy.quadrature_group(
        xi_bumpy, **{k: v for k, v in bumpy.items() if k in _BUMPY_GROUP})
    shape_f, group_f = _flat.quadrature_group(
        xi_flat, **{k: v for k, v in flat.items() if k in _FLAT_GROUP})
    (sb, db), (sf, df) = joint_wall_ratios([group_b, group_f], n_r=bumpy.get("n_r", 32))
    return ((sb.reshape(shape_b), db.reshape(shape_b)),
            (sf.reshape(shape_f), df.reshape(shape_f)))
