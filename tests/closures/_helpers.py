"""Shared helpers of the closure tests (vectorised central differences)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def central_difference(f, x, h, jit=True):
    """Fourth-order central difference of an elementwise ``f`` at the points ``x`` (vectorised).

    ``f`` is evaluated on whole arrays (four calls), ``h`` is an array or a float. ``jit=False``
    calls ``f`` eagerly (cheaper when ``f`` wraps an already-compiled function).
    """
    x = jnp.asarray(x, dtype=jnp.float64)
    h = jnp.broadcast_to(jnp.asarray(h, dtype=jnp.float64), x.shape)
    f = jax.jit(f) if jit else f
    return (8.0 * (f(x + h) - f(x - h)) - (f(x + 2 * h) - f(x - 2 * h))) / (12.0 * h)


def elementwise_grad(f):
    """d f / d x at each point of a 1-D array, by reverse-mode autodiff (jitted)."""
    return jax.jit(jax.vmap(jax.grad(f)))


def check_grad(f, x, rtol, rel_step=1e-4, min_step=1e-7, atol=0.0):
    """Assert that ``jax.grad`` of the scalar-in scalar-out ``f`` matches central differences."""
    x = jnp.asarray(x, dtype=jnp.float64)
    h = jnp.maximum(rel_step * jnp.abs(x), min_step)
    ad = elementwise_grad(f)(x)
    fd = central_difference(f, x, h)
    assert np.all(np.isfinite(ad)), ad
    np.testing.assert_allclose(np.asarray(ad), np.asarray(fd), rtol=rtol, atol=atol)


def assert_close(actual, desired, rtol, atol=0.0, msg=""):
    np.testing.assert_allclose(np.asarray(actual), np.asarray(desired), rtol=rtol, atol=atol,
                               err_msg=msg)
