"""NaN-safe elementwise helpers for the closures (private).

The "double-where" pattern (jax-md ``safe_mask``): the unsafe operation is evaluated on a
substituted, harmless argument wherever the mask is off, and the result is then replaced by the
limit value. Both the value and the gradient are then finite everywhere, because no branch of
the computation ever sees a singular input.
"""

from __future__ import annotations

import jax.numpy as jnp


def as_float(x):
    """``x`` as an inexact jnp array (float64 under ``jax_enable_x64``)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.inexact):
        x = x.astype(jnp.result_type(float))
    return x


def safe_sqrt(x):
    r"""$\sqrt{x}$ for $x > 0$, and 0 (with zero gradient) for $x \le 0$.

    The true derivative $1/(2\sqrt{x})$ is unbounded as $x \to 0^+$; at $x \le 0$ this
    returns the masked gradient 0 instead of ``inf``/``nan``.
    """
    x = as_float(x)
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def safe_xlogx(x):
    r"""$x \ln x$ for $x > 0$, and its limit 0 for $x \le 0$ (with zero gradient there).

    The derivative $1 + \ln x$ is finite for every $x > 0$ (about $-12.8$ at $x = 10^{-6}$) and
    diverges only at $x = 0$, where the masked gradient 0 is returned.
    """
    x = as_float(x)
    pos = x > 0
    xs = jnp.where(pos, x, 1.0)
    return jnp.where(pos, xs * jnp.log(xs), 0.0)


def safe_cbrt_pos(x):
    r"""$x^{1/3}$ for $x > 0$ and 0 for $x \le 0$ (zero gradient where masked)."""
    x = as_float(x)
    pos = x > 0
    return jnp.where(pos, jnp.cbrt(jnp.where(pos, x, 1.0)), 0.0)


def packing_margin(dtype) -> float:
    """Relative distance below a packing limit at which a divergent ``g0`` is clipped.

    ``1e-9`` in float64 (``max(1e-9, 64 eps)`` in general), so that ``g0`` stays finite
    (about ``1e9`` to ``1e10`` at the clip for the divergent radial functions).
    """
    return max(1e-9, 64.0 * float(jnp.finfo(dtype).eps))


def clip_below(nu, nu_max):
    """``nu`` clipped to ``nu_max * (1 - margin)`` (see :func:`packing_margin`).

    Above the clip the value is constant and the gradient with respect to ``nu`` is 0.
    """
    nu = as_float(nu)
    top = nu_max * (1.0 - packing_margin(nu.dtype))
    return jnp.minimum(nu, top)
