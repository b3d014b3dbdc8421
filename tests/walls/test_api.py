"""Public API of gasgrain.walls: exports, docstring examples, and the Couette call pattern."""

import doctest

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gasgrain.walls as walls


def test_all_names_resolve():
    for mod in (walls, walls.bumpy, walls.flat, walls.joint, walls.johnson_jackson):
        for name in mod.__all__:
            assert getattr(mod, name) is not None, (mod.__name__, name)


def test_docstring_examples():
    for mod in (walls.bumpy, walls.flat, walls.joint, walls.johnson_jackson):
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


@pytest.mark.parametrize("contacts", [("translational_only", "translational_only"),
                                      ("spin_fluctuation", "translational_only"),
                                      ("spin_fluctuation", "spin_fluctuation")])
def test_joint_average_equals_the_two_walls_values_and_derivatives(contacts):
    """bumpy_and_flat_wall_ratios (one frictional quadrature for both walls) equals
    bumpy_wall_ratios and flat_wall_ratios called apart: values, forward and reverse
    derivatives in the slips and every wall parameter, over small, large and signed slips."""
    theta_b = float(walls.bump_contact_angle(1.0, 0.5, 1.0))
    xb = jnp.array([[-2.5, 0.3, 4.0], [1e-3, -0.7, 12.0]])
    xf = jnp.array([0.0, 0.5, -3.0, 40.0])
    spin = 0.3

    def kwargs(p, contact, like):
        kw = dict(e_w=p[0] * jnp.ones_like(like), mu_w=p[1] * jnp.ones_like(like),
                  beta0_w=p[2] * jnp.ones_like(like))
        if contact == "spin_fluctuation":
            kw.update(contact_model=contact, spin_ratio=p[3] * jnp.ones_like(like))
        return kw

    def apart(xb_, pb, xf_, pf):
        b = walls.bumpy_wall_ratios(xb_, theta_b=theta_b, friction=True,
                                    **kwargs(pb, contacts[0], xb_))
        f = walls.flat_wall_ratios(xf_, **kwargs(pf, contacts[1], xf_))
        return b, f

    def joint(xb_, pb, xf_, pf):
        return walls.bumpy_and_flat_wall_ratios(
            xb_, dict(theta_b=theta_b, friction=True, **kwargs(pb, contacts[0], xb_)),
            xf_, kwargs(pf, contacts[1], xf_))

    pb = jnp.array([0.85, 0.3, 0.4, spin])
    pf = jnp.array([0.7, 0.1, -0.2, spin])
    args = (xb, pb, xf, pf)
    ref, out = jax.jit(apart)(*args), jax.jit(joint)(*args)
    for a, b in zip(jax.tree.leaves(ref), jax.tree.leaves(out)):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15)

    def loss(f):
        return lambda *a: sum(jnp.sum(w * x) for w, x in zip((1.0, 2.0, -1.5, 0.5),
                                                           jax.tree.leaves(f(*a))))

    g_ref = jax.jit(jax.grad(loss(apart), argnums=(0, 1, 2, 3)))(*args)
    g_out = jax.jit(jax.grad(loss(joint), argnums=(0, 1, 2, 3)))(*args)
    for a, b in zip(g_ref, g_out):
        assert np.all(np.isfinite(b)) and np.abs(a).max() > 0
        np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-13)
    tangents = (jnp.ones_like(xb), jnp.array([0.1, -0.2, 0.3, 0.05]), -jnp.ones_like(xf),
                jnp.array([-0.1, 0.2, 0.1, 0.02]))
    t_ref = jax.jit(lambda *a: jax.jvp(apart, a, tangents)[1])(*args)
    t_out = jax.jit(lambda *a: jax.jvp(joint, a, tangents)[1])(*args)
    for a, b in zip(jax.tree.leaves(t_ref), jax.tree.leaves(t_out)):
        np.testing.assert_allclose(b, a, rtol=1e-11, atol=1e-13)


def test_joint_average_falls_back_where_one_wall_has_no_quadrature():
    """The sliding flat model (closed form) and a frictionless bumpy wall are called apart."""
    theta_b = float(walls.bump_contact_angle(1.0, 0.5, 1.0))
    xb, xf = jnp.array([0.5, -1.0]), jnp.array([2.0, -0.1])
    fk = dict(e_w=0.85, mu_w=0.1, beta0_w=0.4, model="sliding", sign_width=0.05)
    (sb, db), (sf, df) = walls.bumpy_and_flat_wall_ratios(
        xb, dict(e_w=0.9, theta_b=theta_b), xf, fk)
    np.testing.assert_array_equal(sf, walls.flat_wall_ratios(xf, **fk)[0])
    np.testing.assert_array_equal(db, walls.bumpy_wall_ratios(xb, e_w=0.9, theta_b=theta_b)[1])
