"""Inverse problems on the 2D (r, z) cell: synthetic data, fit, sensitivities, bad input.

One small 2D cell (16 x 6, gas dissipation, frictionless bumps, dilute) is compiled once per
module; every evaluation runs the 2D Newton-Krylov solver and the implicit forward-mode
Jacobian at the 2D root (tangent solves on the factorisation at the root).

- a synthetic depth-averaged profile (2 % noise) from a hidden ``rdiss_scale`` = 1.3 is
  fitted back from 1.0 within 2 sigma, warm-started at every Levenberg-Marquardt step;
- the implicit sensitivities of the depth-averaged profile agree with central differences of
  re-solved profiles to 1e-5 (relative to the largest sensitivity of each parameter);
- a measured CSV with r outside the cell, or z_over_d outside the depth, exits 2 naming the
  column (checked before any solve).
"""

from __future__ import annotations

import jax
import numpy as np
import pytest

from gasgrain.cli.main import main
from gasgrain.scenes.couette import model_from_scene, params_from_scene
from gasgrain.scenes.spec import load_scene
from inference import fit, forward, measured, sensitivity
from inference.parameters import set_values, stack_params


SCENE = ("microgravity-cell", ["geometry.cells=16", "geometry.cells_z=6",
                               "effects.bump_friction=false", "flow.nu_mean=0.05",
                               "numerics.tol=1e-12"])
HIDDEN = 1.3


@pytest.fixture(scope="module")
def cell():
    sc = load_scene(*SCENE)
    model, params = model_from_scene(sc), params_from_scene(sc)
    assert model.dimensions == 2 and model.nz == 6
    return sc, model, params


@pytest.fixture(scope="module")
def fitted(cell):
    _, model, params = cell
    truth = set_values(params, ("rdiss_scale",), np.array([HIDDEN]))
    data = measured.synthesize(model, truth, 0.02, seed=7, truth={"rdiss_scale": HIDDEN})
    res = fit.fit_profile(model, params, data, ["rdiss_scale"], init={"rdiss_scale": 1.0})
    return data, res


def test_synthetic_2d_profile_is_the_depth_average(cell, fitted):
    _, model, _ = cell
    data, _ = fitted
    assert len(data) == model.nr and data.z_over_d is None and data.simulated
    np.testing.assert_allclose(data.r_over_d, model.grid.centres[1:-1])


def test_fit_recovers_hidden_rdiss_scale_within_two_sigma(fitted):
    _, res = fitted
    assert res.converged, res.message
    (value,), (se,) = res.values, res.stderr
    assert 0 < se < 0.2
    assert abs(value - HIDDEN) < 2 * se, (value, se)
    assert res.iterations <= 8
    assert 0.2 < res.chi2_per_dof < 3.0


def test_sensitivities_agree_with_central_differences(cell):
    _, model, params = cell
    names = ("rdiss_scale", "mu_sw", "e")
    sm = sensitivity.sensitivity_map(model, params, names, check_fd=True, fd_step=1e-4,
                                     progress=False)
    assert sm.ok.all()
    assert sm.S.shape == (1, model.nr, 3)
    assert np.all(np.abs(sm.S).max(axis=(0, 1)) > 1e-3)  # every parameter matters
    assert sm.fd_max_rel_diff <= 1e-5, sm.fd_max_rel_diff


def test_sweep_continuation_equals_cold_evaluations(cell):
    """A Stokes sweep (predictor-corrector along 1/St) reaches the same roots, profiles and
    Jacobians as independent cold evaluations; the Hermite predictor is the start of every
    member after the second, and the chord corrector (no Newton-Krylov fallback) converges
    without refactorising."""
    _, model, params = cell
    members = [set_values(params, ("stokes",), np.array([s])) for s in (200.0, 120.0, 70.0,
                                                                        40.0)]
    sw = forward.evaluate_batch(model, stack_params(members), progress=False)
    stats = list(forward.LAST_SWEEP)
    assert sw.ok.all() and len(stats) == 3
    assert all(s["ok"] and s["predictor"] and s["refreshes"] == 0 for s in stats[1:]), stats
    assert all(s["chord_ok"] and s["gmres"] == 0 and s["chord"] >= 1 for s in stats), stats
    for k, p in enumerate(members):
        cold = forward.evaluate(model, p)
        assert cold.ok
        np.testing.assert_allclose(sw.y[k], cold.y, rtol=0, atol=1e-8)
        for a, b in zip(jax.tree.leaves(sw.jac), jax.tree.leaves(cold.jac)):
            np.testing.assert_allclose(a[k], b, rtol=1e-6, atol=1e-8 * np.abs(b).max())


def test_sweep_falls_back_to_newton_krylov_when_the_chord_gives_up(cell, monkeypatch):
    """A chord corrector allowed one iteration and no refactorisation gives up on the members
    it cannot finish; Newton-Krylov continues from its best iterate and reaches the root of a
    cold evaluation."""
    _, model, params = cell
    monkeypatch.setattr(forward, "CHORD_MAX_STEPS", 1)
    monkeypatch.setattr(forward, "CHORD_REFRESHES", 0)
    forward._chord_fn.cache_clear()  # the limits are read when the program is traced
    try:
        members = [set_values(params, ("stokes",), np.array([s])) for s in (200.0, 120.0, 70.0)]
        sw = forward.evaluate_batch(model, stack_params(members), progress=False)
        stats = list(forward.LAST_SWEEP)
    finally:
        forward._chord_fn.cache_clear()
    assert sw.ok.all()
    fell_back = [s for s in stats if not s["chord_ok"]]
    assert fell_back and all(s["ok"] and s["gmres"] > 0 and s["chord"] == 1 for s in fell_back)
    cold = forward.evaluate(model, members[-1])
    np.testing.assert_allclose(sw.y[-1], cold.y, rtol=0, atol=1e-8)


def test_sweep_newton_options_are_the_drivers(cell):
    """The sweep's corrector solves with the driver's settings (tolerance floor, pseudo-time
    mask, Krylov, block pattern), only with the warm pseudo time step."""
    from gasgrain.scenes import couette
    from gasgrain.scenes.couette import solve as couette_solve

    _, model, _ = cell
    _, kw = forward._couette_newton(model)
    ref = dict(couette_solve._solver_kwargs(model), ptc_dt0=couette.PTC_DT0_WARM)
    assert set(kw) == set(ref)
    for k, v in ref.items():
        if k == "pattern":
            np.testing.assert_array_equal(kw[k].colours, v.colours)
            np.testing.assert_array_equal(kw[k].candidates, v.candidates)
        else:
            np.testing.assert_array_equal(np.asarray(kw[k]), np.asarray(v), err_msg=k)


def test_hermite_predictor_is_exact_on_cubic_paths():
    """On a state cubic in the parameters along a line the Hermite predictor (last two
    roots and their tangents) is exact; off the line it falls back to the tangent (first
    order), whose error is the path's curvature."""
    rng = np.random.default_rng(3)
    A, B, C, D = (rng.normal(size=(5, 3)) for _ in range(4))
    a, c, d = rng.normal(size=3)
    e = np.array([0.6, 0.8])  # the line u(s) = u0 + s e

    def path(s_):
        return A + B * s_ + C * s_**2 + D * s_**3, np.array([a * s_ + c * s_**2 + d * s_**3])

    def root(u):
        s_ = (u - u0) @ e
        Y, z = path(s_)
        # dY/du: the derivative along e only (the state depends on s alone)
        dY = np.stack([(B + 2 * C * s_ + 3 * D * s_**2) * e[i] for i in range(2)])
        dz = np.stack([[(a + 2 * c * s_ + 3 * d * s_**2) * e[i]] for i in range(2)])
        return forward._Root(u, np.ones(2), Y, z, dY, dz, None)  # dp/du = 1

    u0 = np.array([0.3, -1.0])
    r0, r1 = root(u0), root(u0 + 0.5 * e)
    target = root(u0 + 1.2 * e)
    Y, z = forward._predict(r1, r0, target.u)
    np.testing.assert_allclose(Y, target.Y, atol=1e-12)
    np.testing.assert_allclose(z, target.z, atol=1e-12)
    Yt, _ = forward._predict(r1, None, target.u)  # tangent only
    s1, s2 = 0.5, 1.2
    tangent = path(s1)[0] + (B + 2 * C * s1 + 3 * D * s1**2) * (s2 - s1)
    np.testing.assert_allclose(Yt, tangent, atol=1e-12)
    assert np.abs(Yt - target.Y).max() > 0.1
    off = target.u + np.array([0.8, -0.6]) * 0.1  # not on the line: first order only
    Yo, _ = forward._predict(r1, r0, off)
    np.testing.assert_allclose(Yo, forward._predict(r1, None, off)[0], atol=0)
    assert forward._predict(r1, r0, np.array([np.inf, 0.0])) is None


def test_bilinear_point_interpolation_is_exact_on_bilinear_fields():
    r, z = np.linspace(1.0, 2.0, 5), np.linspace(0.0, 3.0, 4)
    f = 2.0 + 0.5 * r[:, None] - 0.3 * z[None, :] + 0.2 * r[:, None] * z[None, :]
    rd, zd = np.array([1.1, 1.55, 1.9]), np.array([0.2, 1.7, 2.9])
    W = measured.interpolation_matrix_2d(r, z, rd, zd)
    np.testing.assert_allclose(W @ f.ravel(), 2.0 + 0.5 * rd - 0.3 * zd + 0.2 * rd * zd)


def _csv(path, r, z=None):
    data = measured.MeasuredProfile(np.asarray(r, float), np.full(len(r), 0.05),
                                    np.full(len(r), 0.001), [], None if z is None else
                                    np.asarray(z, float))
    measured.write_profile_csv(path, data)
    return str(path)


@pytest.mark.parametrize("case", ["r outside", "z outside", "z in 1D"])
def test_measured_csv_outside_the_cell_exits_2_naming_the_column(tmp_path, capsys, case):
    scene, sets = SCENE[0], [a for s in SCENE[1] for a in ("--set", s)]
    r_ok = np.linspace(106.0, 113.0, 6)
    if case == "r outside":
        path, col = _csv(tmp_path / "m.csv", np.append(r_ok, 120.0)), "r_over_d"
    elif case == "z outside":
        path, col = _csv(tmp_path / "m.csv", r_ok, [1.0, 2.0, 3.0, 4.0, 5.0, 11.0]), "z_over_d"
    else:
        path, col = _csv(tmp_path / "m.csv", r_ok, np.full(6, 1.0)), "z_over_d"
        scene = "microgravity-cell-1d"
    out = tmp_path / "out"
    rc = main(["fit", scene, path, *sets, "--param", "rdiss_scale", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and col in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_jacobians_of_chosen_parameters_equal_those_of_all(cell):
    """``wrt``: the Jacobian of the chosen fields only, equal to their columns of the full
    Jacobian; a Stokes sweep with ``wrt`` also differentiates the swept field (its
    predictor's tangents) but returns only the chosen ones, equal to cold evaluations. (One
    more root program in all: every call below asks for (e, stokes).)"""
    _, model, params = cell
    assert forward.wrt_fields(["k1_2", "gas.rdiss_scale"]) == ("k1", "rdiss_scale")
    assert forward.wrt_fields(["flow.stokes", "e"]) == ("e", "stokes")
    full = forward.evaluate(model, params)
    some = forward.evaluate(model, params, full.Y, full.z, wrt=["e", "flow.stokes"])
    assert some.ok
    names = {p[0].name for p, _ in jax.tree_util.tree_flatten_with_path(some.jac)[0]}
    assert names == {"e", "stokes"}
    for f in ("e", "stokes"):
        a, b = getattr(some.jac, f), getattr(full.jac, f)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-14 * np.abs(b).max())
    members = [set_values(params, ("stokes",), np.array([s])) for s in (200.0, 120.0, 70.0)]
    sw = forward.evaluate_batch(model, stack_params(members), progress=False, wrt=["e"])
    assert sw.ok.all() and all(s["chord_ok"] for s in forward.LAST_SWEEP)
    assert [p[0].name for p, _ in jax.tree_util.tree_flatten_with_path(sw.jac)[0]] == ["e"]
    for k, p in enumerate(members):
        cold = forward.evaluate(model, p, wrt=["e", "stokes"])
        np.testing.assert_allclose(sw.y[k], cold.y, rtol=0, atol=1e-8)
        np.testing.assert_allclose(sw.jac.e[k], cold.jac.e, rtol=1e-6,
                                   atol=1e-8 * np.abs(cold.jac.e).max())
