"""Public API of gasgrain.walls: exports, docstring examples, and the Couette call pattern."""

import doctest

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gasgrain.walls as walls


def test_all_names_resolve():
    for mod in (walls, walls.bumpy, walls.flat, walls.johnson_jackson):
        for name in mod.__all__:
            assert getattr(mod, name) is not None, (mod.__name__, name)


def test_docstring_examples():
    for mod in (walls.bumpy, walls.flat, walls.johnson_jackson):
        res = doctest.testmod(mod, extraglobs={"np": np}, optionflags=doctest.ELLIPSIS)
        assert res.failed == 0, mod.__name__
        assert res.attempted > 0, mod.__name__


def test_couette_call_pattern_under_jit_and_grad():
    """As the Couette residual calls it: two wall faces, static theta_b (a Python float),
    traced e_w, mu_w, beta0_w; reverse mode through all of them agrees with forward mode
    and stays finite at the edges of the domain."""
    from ._helpers import bumpy, bumpy_grads

    theta_b = float(walls.bump_contact_angle(1.0, 0.5, 1.0))

    def loss(xi, e_w, mu_w, beta0_w):
        s, d = walls.bumpy_wall_ratios(xi, e_w=e_w, theta_b=theta_b, mu_w=mu_w,
                                       beta0_w=beta0_w, friction=True, large_slip=True)
        return jnp.sum(s * xi - d)  # Q / (N sqrt T) summed over the faces

    grad = jax.jit(jax.grad(loss, argnums=(0, 1, 2, 3)))
    xi = np.array([-2.5, 4.0])
    g = grad(xi, 0.85, 0.1, 0.4)
    assert g[0].shape == (2,)
    g_s, g_d = bumpy_grads(xi, 0.85, theta_b, 0.1, 0.4, friction=True)
    s, _ = bumpy(xi, 0.85, theta_b, 0.1, 0.4, friction=True)
    np.testing.assert_allclose(g[0], np.asarray(s) + xi * g_s[0] - g_d[0], rtol=1e-10)
    for k_rev, k_fwd in ((1, 1), (2, 3), (3, 4)):  # e_w, mu_w, beta0_w
        expected = np.sum(xi * g_s[k_fwd] - g_d[k_fwd])
        assert float(g[k_rev]) == pytest.approx(expected, rel=1e-10)
    for xi_e, e_w, mu_w, b0 in [([0.0, 50.0], 1.0, 0.0, -1.0), ([-50.0, 1e-12], 0.3, 2.0, 1.0),
                                ([0.0, 0.0], 0.85, 0.0, 0.0)]:
        g = grad(np.array(xi_e), e_w, mu_w, b0)
        assert all(np.all(np.isfinite(x)) for x in g)
