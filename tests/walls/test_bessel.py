"""Compact Bessel fits and hand-written JVPs of the frictional quadrature (docs/physics.md §6.1).

References are independent of the code under test: scipy's i0e/i1e for the fits, central
differences and JAX's own differentiation of the values-only quadrature for the tangents.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import special

from gasgrain.walls import _bessel, _collision


def test_scaled_bessel_against_scipy():
    x = np.concatenate([np.linspace(0.0, 40.0, 8001), np.geomspace(40.0, 1e9, 400),
                        _bessel.X_SWITCH * (1.0 + np.array([-1e-12, 0.0, 1e-12]))])
    i0, i1 = map(np.asarray, jax.jit(_bessel.scaled_bessel)(x))
    np.testing.assert_allclose(i0, special.i0e(x), rtol=5e-12, atol=0)
    np.testing.assert_allclose(i1, special.i1e(x), rtol=5e-12, atol=1e-300)
    assert i1[0] == 0.0


def test_rice_densities_values_and_symmetry():
    r = np.linspace(0.05, 40.0, 401)[:, None]
    b = np.array([-25.0, -3.0, -1e-3, 0.0, 0.4, 2.5, 25.0])[None, :]
    r, b = np.broadcast_arrays(r, b)
    d0, d1 = map(np.asarray, _bessel.rice_densities(jnp.asarray(r), jnp.asarray(b)))
    x = np.abs(r * b)
    g = r * np.exp(-0.5 * (r - np.abs(b)) ** 2)
    np.testing.assert_allclose(d0, g * special.i0e(x), rtol=5e-12, atol=1e-300)
    np.testing.assert_allclose(d1, np.sign(b) * g * special.i1e(x), rtol=5e-12, atol=1e-300)
    e0, e1 = map(np.asarray, _bessel.rice_densities(jnp.asarray(r), jnp.asarray(-b)))
    np.testing.assert_array_equal(e0, d0)  # even / odd in b exactly
    np.testing.assert_array_equal(e1, -d1)


def test_rice_jvp_identities_vs_central_differences():
    """I0' = I1, I1' = I0 - I1/x, through the custom JVP (both branches and b = 0)."""
    r = jnp.array([0.5, 2.0, 3.0, 1.2, 0.9, 12.0, 30.0])
    b = jnp.array([0.0, 1.3, -4.0, 8.3, 11.5, 0.8, 29.0])
    f = jax.jit(_bessel.rice_densities)
    jvp = jax.jit(lambda r, b, tr, tb: jax.jvp(_bessel.rice_densities, (r, b), (tr, tb))[1])
    h = 1e-6
    for tr, tb in ((1.0, 0.0), (0.0, 1.0)):
        tan = jvp(r, b, jnp.full_like(r, tr), jnp.full_like(b, tb))
        up, dn = f(r + h * tr, b + h * tb), f(r - h * tr, b - h * tb)
        for g, u, d in zip(tan, up, dn):
            fd = (np.asarray(u) - np.asarray(d)) / (2 * h)
            np.testing.assert_allclose(np.asarray(g), fd, rtol=1e-6,
                                       atol=1e-300 + 1e-9 * float(np.max(np.abs(u))))


CASES = np.array([  # a, b, c1 = mu (1 + e), alpha = 2 (1 + beta0) / 7
    (0.8, 1.5, 0.4, 0.4),
    (-2.0, 0.0, 0.2, 0.3),
    (3.0, 14.0, 0.9, 0.5),   # lower end of the r interval cut (|b| > 9.95)
    (-0.3, -12.0, 0.05, 0.1),
    (1.0, 2.0, 0.0, 0.4),    # mu = 0: w* capped, everything slides with zero impulse
    (1.0, 2.0, 0.3, 0.0),    # beta0 = -1: w* = 0
    (25.0, 40.0, 0.5, 0.57),
]).T


def test_friction_sums_tangents_match_autodiff():
    """The closed-form partials (fixed w*, Bessel identities, node motion) against JAX's
    differentiation of the values-only quadrature, in each input direction."""
    p = tuple(jnp.asarray(c) for c in CASES)

    def both(onehot):
        tan = tuple(onehot[i] * jnp.ones_like(x) for i, x in enumerate(p))
        hand = _collision.friction_sums(*p, 32, tangents=tan)
        auto = jax.jvp(lambda *q: _collision.friction_sums(*q, 32), p, tan)
        return hand, auto

    ((v, t_hand), (v_ad, t_ad)) = jax.jit(jax.vmap(both))(jnp.eye(4))
    np.testing.assert_allclose(np.asarray(v), np.asarray(v_ad), rtol=1e-14, atol=1e-300)
    scale = np.maximum(np.abs(np.asarray(v[0][0])), np.abs(np.asarray(v[1][0])))
    for x, y in zip(t_hand, t_ad):  # each (direction, case)
        err = np.abs(np.asarray(x) - np.asarray(y))
        tol = 1e-9 * np.abs(np.asarray(y)) + 1e-11 * scale + 1e-300
        assert np.all(err <= tol), (err, tol)


def test_wall_ratios_custom_jvp_vs_central_differences_and_grad():
    """The elementwise custom JVP of the frictional ratios (all input directions, both wall
    kinds) against central differences of the values, and reverse mode against it."""
    xi = jnp.array([-7.0, -0.4, 0.0, 1.3, 30.0])
    th = jnp.array([0.848, 0.5, 0.848, 1.2, 0.0])
    e, mu, b0 = jnp.full(5, 0.85), jnp.array([0.1, 0.3, 0.2, 0.0, 0.5]), jnp.full(5, 0.4)
    p = jnp.stack([xi, th, e, mu, b0])  # (5 inputs, 5 points)
    kw = dict(friction=True, n_psi=24, n_r=32)

    def ratios(q):
        return jnp.stack(_collision.wall_ratios(*q, **kw))  # (2, 5)

    h = 1e-6
    eye = jnp.eye(5)[:, :, None] * jnp.ones((1, 1, 5))
    vals = jax.jit(jax.vmap(ratios))(jnp.concatenate([p[None] + h * eye, p[None] - h * eye]))
    fd = (vals[:5] - vals[5:]) / (2 * h)  # (direction, output, point)
    tan = jax.jit(jax.vmap(lambda t: jax.jvp(ratios, (p,), (t,))[1]))(eye)
    np.testing.assert_allclose(np.asarray(tan), np.asarray(fd), rtol=2e-6, atol=1e-8)
    # reverse mode is the transpose of the same tangent map
    g = jax.jit(jax.grad(lambda q: jnp.sum(ratios(q)[0] - 0.3 * ratios(q)[1])))(p)
    np.testing.assert_allclose(np.asarray(g), np.asarray(tan[:, 0] - 0.3 * tan[:, 1]),
                               rtol=1e-12, atol=1e-15)


def test_per_row_node_sums_equal_the_stacked_ones(monkeypatch):
    """The node sums are reduced row by row (each node value computed once; the run-time
    change of ``benchmarks/wall_quadrature.py``); the former stacked reduction, kept as that
    benchmark's baseline, gives the same values and tangents up to the order of the sums."""
    p = tuple(jnp.asarray(c) for c in CASES)
    tan = tuple(jnp.full_like(x, 0.3 + 0.1 * i) for i, x in enumerate(p))

    def run(stacked):
        monkeypatch.setattr(_collision, "_STACKED_NODE_SUMS", stacked)  # read when traced
        return jax.jit(lambda *q: _collision.friction_sums(*q, 32, tangents=tan))(*p)

    per_row, stacked = run(False), run(True)
    for a, b in zip(jax.tree.leaves(per_row), jax.tree.leaves(stacked)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13,
                                   atol=1e-15 * float(np.abs(np.asarray(b)).max()))
