"""Parameter names, transforms and the measured-profile CSV (no solves: fast)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.scenes.couette import params_from_scene
from gasgrain.scenes.spec import load_scene
from inference import measured, parameters as P


@pytest.fixture(scope="module")
def params():
    return params_from_scene(load_scene("microgravity-cell-1d"))


def test_expand_and_resolve_names():
    assert P.expand_names(["rdiss_scale", "k1"]) == ("rdiss_scale", "k1_0", "k1_1", "k1_2", "k1_3")
    assert P.expand_names(["flow.stokes", "bumps.e"]) == ("stokes", "e_w")
    with pytest.raises(ValueError, match="bogus"):
        P.expand_names(["bogus"])
    with pytest.raises(ValueError, match="twice"):
        P.expand_names(["k1", "k1_2"])


def test_get_set_values_roundtrip(params):
    names = ("rdiss_scale", "k1_2", "e")
    new = P.set_values(params, names, jnp.array([1.3, 20.0, 0.9]))
    np.testing.assert_allclose(P.get_values(new, names), [1.3, 20.0, 0.9])
    # untouched fields and k1 coefficients are unchanged
    np.testing.assert_allclose(new.k1[jnp.array([0, 1, 3])], params.k1[jnp.array([0, 1, 3])])
    assert float(new.stokes) == float(params.stokes)
    # traceable: a gradient through set/get is the identity
    g = jax.grad(lambda v: P.get_values(P.set_values(params, names, v), names).sum())(
        jnp.array([1.0, 2.0, 0.5]))
    np.testing.assert_allclose(g, 1.0)


@pytest.mark.parametrize("name,value", [("e", 0.95), ("e_w", 0.02), ("rdiss_scale", 1e-3),
                                        ("stokes", 50.0), ("k1_1", -5.1), ("mu_w", 0.1)])
def test_transform_roundtrip_and_derivative(name, value):
    names = (name,)
    th = P.to_unconstrained(names, jnp.array([value]))
    np.testing.assert_allclose(P.from_unconstrained(names, th), [value], rtol=1e-12)
    d = jax.grad(lambda t: P.from_unconstrained(names, t)[0])(th)
    np.testing.assert_allclose(d, P.dvalue_dtheta(names, jnp.array([value])), rtol=1e-10)


def test_transforms_keep_bounds_for_any_theta():
    names = ("e", "e_w", "rdiss_scale", "stokes")
    th = jnp.array([[-30.0, 30.0, -30.0, 30.0], [30.0, -30.0, 30.0, -30.0]])
    v = np.asarray(P.from_unconstrained(names, th))
    assert np.all(v[:, :2] > 0) and np.all(v[:, :2] < 1)
    assert np.all(v[:, 2:] > 0) and np.all(np.isfinite(v))
    assert P.TRANSFORMS["nu_mean"] == "identity"


def test_check_value():
    P.check_value("e", 0.5)
    with pytest.raises(ValueError, match="e=1.5"):
        P.check_value("e", 1.5)
    with pytest.raises(ValueError, match="rdiss_scale"):
        P.check_value("rdiss_scale", -1.0)


def test_interpolation_matrix_is_exact_for_linear_and_clamps():
    r = np.linspace(0.0, 9.0, 10)
    rd = np.array([-1.0, 0.0, 0.25, 4.5, 8.99, 9.0, 12.0])
    W = measured.interpolation_matrix(r, rd)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    y = 2.0 * r + 1.0
    np.testing.assert_allclose(W @ y, np.interp(rd, r, y), rtol=1e-14)


def test_csv_roundtrip_and_errors(tmp_path):
    data = measured.MeasuredProfile(np.array([1.0, 2.0, 3.0]), np.array([0.2, 0.3, 0.25]),
                                    np.array([0.01, 0.02, 0.01]), ["SIMULATED DATA - test"])
    f = tmp_path / "d.csv"
    measured.write_profile_csv(f, data)
    back = measured.read_profile_csv(f)
    np.testing.assert_allclose(back.sqrtT_over_dU, data.sqrtT_over_dU)
    assert back.simulated
    # columns in another order, extra columns, comments anywhere
    g = tmp_path / "g.csv"
    g.write_text("# measured\nsigma,extra,r_over_d,sqrtT_over_dU\n0.1,7,1.5,0.3\n# mid\n"
                 "0.2,8,2.5,0.4\n")
    back = measured.read_profile_csv(g)
    np.testing.assert_allclose(back.r_over_d, [1.5, 2.5])
    assert not back.simulated
    bad = {
        "sigma": "r_over_d,sqrtT_over_dU\n1,2\n",
        "not a number": "r_over_d,sqrtT_over_dU,sigma\n1,x,0.1\n",
        "sigma must be > 0": "r_over_d,sqrtT_over_dU,sigma\n1,0.2,0\n",
        "no data rows": "r_over_d,sqrtT_over_dU,sigma\n",
        "non-finite": "r_over_d,sqrtT_over_dU,sigma\n1,nan,0.1\n",
        "fields": "r_over_d,sqrtT_over_dU,sigma\n1,0.2\n",
    }
    for k, (msg, text) in enumerate(bad.items()):
        h = tmp_path / f"b{k}.csv"
        h.write_text(text)
        with pytest.raises(ValueError, match=msg):
            measured.read_profile_csv(h)
    with pytest.raises(ValueError, match="cannot read"):
        measured.read_profile_csv(tmp_path / "missing.csv")


def test_sweep_path_coordinates_and_their_derivative():
    """A 2D sweep's predictor coordinates (forward._path_coordinates, from the table's PATHS):
    1/St for the Stokes number (the residual is affine in it), the fit transforms otherwise;
    dp/du against central differences of the coordinate map, entry by entry."""
    from gasgrain.scenes.couette import model_from_scene
    from gasgrain.scenes.couette.parameters import PATHS, TRANSFORMS
    from inference import forward

    assert PATHS["stokes"] == "inverse"
    assert all(PATHS[n] == TRANSFORMS[n] for n in PATHS if n != "stokes")
    sc = load_scene("microgravity-cell", ["geometry.cells=8", "geometry.cells_z=4"])
    model, params = model_from_scene(sc), params_from_scene(sc)
    host = jax.tree.map(np.asarray, params)
    u, dpdu = forward._path_coordinates(model, host)
    kinds = forward._flat_paths(model, host)
    i = kinds.index("inverse")
    assert kinds.count("inverse") == 1
    np.testing.assert_allclose(u[i], 1.0 / float(params.stokes), rtol=1e-15)
    assert {"log", "logit", "identity"} <= set(kinds)
    p = np.concatenate([np.ravel(np.asarray(x, float)) for x in jax.tree.leaves(
        jax.tree.map(lambda a, keep: a if keep else None, host,
                     forward._active_spec(model, host)))])
    inverse = {"log": np.exp, "logit": lambda t: 1.0 / (1.0 + np.exp(-t)),
               "inverse": lambda t: 1.0 / t, "identity": lambda t: t}
    for j, kind in enumerate(kinds):
        np.testing.assert_allclose(inverse[kind](u[j]), p[j], rtol=1e-12, atol=1e-12)
        h = 1e-6 * max(1.0, abs(u[j]))
        fd = (inverse[kind](u[j] + h) - inverse[kind](u[j] - h)) / (2 * h)
        np.testing.assert_allclose(dpdu[j], fd, rtol=1e-6, atol=1e-12)
