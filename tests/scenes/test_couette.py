"""Physics checks of the 1D Couette cell: audits, limits, symmetry, effects, hard cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.scenes.couette import solve_scene
from gasgrain.scenes.couette import model_from_scene, params_from_scene
from gasgrain.scenes.couette.residual1d import initial_guess, make_residual
from gasgrain.scenes.spec import load_scene


def _solve(name="microgravity-cell-1d", *overrides, cells=48):
    scene = load_scene(name, [f"geometry.cells={cells}", *overrides])
    res = solve_scene(scene)
    assert res.converged, res.failure
    return res


def test_fig2_cell_converges_and_torque_closes():
    res = _solve()
    b = res.summary["balances"]
    assert b["torque_imbalance_rel"] < 1e-8
    assert b["power_imbalance_rel"] < 2e-2
    prof = res.profile
    assert np.all(np.isfinite(prof["sqrtT_over_dU"]))
    # the mean solid fraction constraint holds
    r = prof["r_over_d"]
    assert abs(np.sum(prof["nu"] * r) / np.sum(r) - 0.40) < 1e-9
    assert res.summary["newton_iterations"] < 40


CHEAP = ("flow.stokes=inf", "effects.bump_friction=false")


def test_power_imbalance_shrinks_at_second_order():
    errs = []
    ns = [12, 24, 48, 96]
    for n in ns:
        b = _solve("microgravity-cell-1d", *CHEAP, cells=n).summary["balances"]
        errs.append(b["power_imbalance_rel"])
    slope = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert slope > 1.8, (errs, slope)


def test_planar_limit_of_annulus():
    gap = 9.0
    planar = _solve("planar-couette", "effects.curvature=false", f"geometry.gap={gap}")
    # the torque asymmetry (r_o/r_i)**2 - 1 ~ 2 gap/r is amplified by the flat stress ratio
    # sigma/p(nu) of dense kinetic theory, so the limit needs a very large radius
    big = 1e7
    ann = _solve(
        "microgravity-cell-1d", "effects.curvature=false", f"geometry.r_inner={big}",
        f"geometry.r_outer={big + gap}",
    )
    for col in ("nu", "sqrtT_over_dU", "us_over_dU"):
        np.testing.assert_allclose(ann.profile[col], planar.profile[col], rtol=2e-4, atol=2e-5)


def test_mirror_symmetry_of_symmetric_planar_case():
    res = _solve("planar-couette", "flow.inner_speed=0.5", "flow.outer_speed=-0.5")
    p = res.profile
    np.testing.assert_allclose(p["sqrtT_over_dU"], p["sqrtT_over_dU"][::-1], rtol=1e-8)
    np.testing.assert_allclose(p["nu"], p["nu"][::-1], rtol=1e-8)
    np.testing.assert_allclose(p["us_over_dU"], -p["us_over_dU"][::-1], atol=1e-9)


def test_gas_off_equals_large_stokes_limit():
    dry = _solve("microgravity-cell-1d", "flow.stokes=inf")
    wet = _solve("microgravity-cell-1d", "flow.stokes=1e9", "effects.gas_momentum=true")
    for col in ("nu", "sqrtT_over_dU", "us_over_dU"):
        np.testing.assert_allclose(wet.profile[col], dry.profile[col], rtol=1e-6, atol=1e-9)


def test_gas_lowers_temperature_in_the_dilute_cell():
    # (in the dense cell the mean-nu constraint redistributes solids, so gas cools the dense
    # outer layer but may warm the dilute inner one; the dilute cell is nearly homogeneous)
    dry = _solve("microgravity-cell-dilute", "flow.stokes=inf").profile["sqrtT_over_dU"]
    wet = _solve("microgravity-cell-dilute", "flow.stokes=50").profile["sqrtT_over_dU"]
    assert np.all(wet < 0.97 * dry)


def _jaxpr_text(*overrides):
    scene = load_scene("microgravity-cell-1d", ["geometry.cells=8", *overrides])
    model, params = model_from_scene(scene), params_from_scene(scene)
    fn = make_residual(model)
    Y0, z0 = initial_guess(model, params)
    # named scopes survive into the lowered module's debug locations
    return jax.jit(fn).lower(Y0, z0, params).as_text(debug_info=True)


GAS_SCOPES = ("gas_dissipation", "gas_drag", "gas_momentum", "gas_slip_production")


def test_dry_scene_traces_no_gas_term():
    wet = _jaxpr_text("effects.gas_momentum=true", "effects.slip_production=true")
    assert all(f'"{s}' in wet or f"/{s}" in wet for s in GAS_SCOPES)
    dry = _jaxpr_text("flow.stokes=inf")
    assert not any(s in dry for s in GAS_SCOPES)
    assert "collisional_dissipation" in dry


def test_gas_momentum_keeps_drag_slip_small_away_from_walls():
    res = _solve("microgravity-cell-1d", "effects.gas_momentum=true", cells=64)
    p = res.profile
    r = p["r_over_d"]
    slip = np.abs(p["ug_over_dU"] - p["us_over_dU"])
    interior = (r > r[0] + 1.5) & (r < r[-1] - 1.5)
    assert slip[interior].max() < slip.max()


@pytest.mark.parametrize(
    "overrides",
    [
        ["flow.nu_mean=0.02"],
        ["flow.nu_mean=0.58"],
        ["material.e=0.999", "material.mu_f=0.0"],
        ["flow.stokes=1"],
        ["flow.stokes=1e4"],
        ["bumps.gap=0.0", "bumps.mu=0.0", "bumps.e=0.99"],
    ],
)
def test_hard_cases_converge_or_fail_cleanly(overrides):
    scene = load_scene("microgravity-cell-1d", ["geometry.cells=48", *overrides])
    res = solve_scene(scene)
    if res.converged:
        for v in res.profile.values():
            assert np.all(np.isfinite(v))
    else:
        assert res.failure["dominant_equation"]
        assert np.all(np.isfinite(res.failure["residual_history"]))


def test_continuation_matches_cold_solves():
    from gasgrain.scenes.couette import continuation

    scene = load_scene("microgravity-cell-dilute",
                       ["geometry.cells=24", "effects.bump_friction=false"])
    values = [200.0, 100.0, 50.0]
    swept = continuation(scene, "flow.stokes", values, progress=False)
    assert all(r.converged for r in swept)
    for v, r in zip(values, swept):
        cold = solve_scene(load_scene(
            "microgravity-cell-dilute",
            ["geometry.cells=24", "effects.bump_friction=false", f"flow.stokes={v}"]))
        np.testing.assert_allclose(r.profile["sqrtT_over_dU"], cold.profile["sqrtT_over_dU"],
                                   rtol=1e-8)
    # warm starts take fewer Newton steps than the cold start
    assert swept[-1].summary["newton_iterations"] < cold.summary["newton_iterations"]


def test_residual_rows_equal_the_residual_and_give_the_exact_jacobian():
    """The 1D residual's ``rows`` (the global row alone, which the solvers transpose instead of
    the whole residual) equal that row of the residual, and the assembled Jacobian equals
    jax.jacfwd at a perturbed state (gas on, so every term is traced)."""
    from gasgrain.solver import value_and_structured_jacobian

    scene = load_scene("microgravity-cell-1d", ["geometry.cells=12", "flow.stokes=80"])
    model, params = model_from_scene(scene), params_from_scene(scene)
    fn = make_residual(model)
    Y0, z0 = initial_guess(model, params)
    Y = Y0 + 1e-2 * jax.random.normal(jax.random.PRNGKey(1), Y0.shape)
    z = z0 + 0.05
    dense, glob = fn.rows(Y, z, params)
    assert dense.shape == (Y.shape[0], 0)
    np.testing.assert_array_equal(glob, fn(Y, z, params)[1])
    _, J = value_and_structured_jacobian(fn, Y, z, params)
    n, m = Y.shape

    def flat(v):
        F_loc, F_glob = fn(v[: n * m].reshape(n, m), v[n * m:], params)
        return jnp.concatenate([F_loc.ravel(), F_glob])

    ref = jax.jacfwd(flat)(jnp.concatenate([Y.ravel(), z]))
    np.testing.assert_allclose(J.to_dense(), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.abs(np.asarray(J.row)).max() > 0
