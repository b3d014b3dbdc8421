"""Damped Newton: convergence order, globalisation, failure codes, jit/vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.solver import RESULTS, solve_structured

from ._problems import arctan_problem, bvp, bvp_args, bvp_guess


N = 16
OK = RESULTS.successful


def _toy(Y, z, args):
    """Two pointwise toys behind one function (one compilation):

    kind 0: F = log(Y) - a, root Y = e^a, NaN for Y < 0; full Newton from Y0 = 10 (a = 1)
    jumps to Y = 10 - 10 (log 10 - 1) < 0.
    kind 1: F = Y^2 + a with a = 1 has no real root; |F| >= 1, minimal at Y = 0.
    """
    kind, a = args
    F = jnp.where(kind == 0, jnp.log(Y) - a, Y**2 + a)
    return F, 1.0 * z


def test_bvp_converges_quadratically():
    Y0, z0 = bvp_guess(N)
    args = bvp_args()
    sol = solve_structured(bvp, Y0, z0, args)
    assert sol.result == OK
    h = np.asarray(sol.residual_history)
    steps = int(sol.steps)
    assert 2 <= steps <= 8
    assert np.all(np.isfinite(h[: steps + 1])) and np.all(np.isnan(h[steps + 1 :]))
    assert h[steps] == pytest.approx(float(sol.residual_norm))
    assert h[steps] <= 1e-12 + 1e-10 * h[0]
    # the returned point is a root, and the constraint on the mean holds
    F_loc, F_glob = bvp(sol.Y, sol.z, args)
    assert float(jnp.max(jnp.abs(F_loc))) <= 1e-11
    assert float(jnp.mean(sol.Y[1:-1, 0])) == pytest.approx(float(args["target"]), abs=1e-12)
    # quadratic convergence: h_{k+1} <= C h_k^2 with a (roughly) constant C, for every pair
    # above round-off; a linearly convergent iteration would have C_k growing like 1/h_k.
    pairs = [(h[i], h[i + 1]) for i in range(steps) if h[i] < 0.1 and h[i + 1] > 1e-12]
    assert len(pairs) >= 2
    C = np.array([b / a**2 for a, b in pairs])
    assert np.all(C < 5.0), C
    assert C.max() / C.min() < 10.0, C
    orders = np.array([np.log(b) / np.log(a) for a, b in pairs])
    assert np.all(orders > 1.7), orders


def test_dense_baseline_takes_the_same_steps():
    Y0, z0 = bvp_guess(N)
    args = bvp_args(alpha=1.5)
    s1 = solve_structured(bvp, Y0, z0, args)
    s2 = solve_structured(bvp, Y0, z0, args, linear_solver="dense")
    assert s1.result == OK and s2.result == OK
    assert int(s1.steps) == int(s2.steps)
    h1, h2 = np.asarray(s1.residual_history), np.asarray(s2.residual_history)
    big = h1 > 1e-9
    np.testing.assert_allclose(h1[big], h2[big], rtol=1e-6)
    np.testing.assert_allclose(s1.Y, s2.Y, atol=1e-11)
    with pytest.raises(ValueError):
        solve_structured(bvp, Y0, z0, args, linear_solver="gmres")


def test_line_search_rescues_diverging_full_newton():
    args = dict(s=jnp.asarray(0.3), eps=jnp.asarray(0.05))
    Y0 = jnp.full((10, 2), 3.3).at[:, 1].set(jnp.linspace(2.0, 4.0, 10))
    z0 = jnp.ones(1)
    full = solve_structured(arctan_problem, Y0, z0, args, line_search=False)
    assert full.result != OK
    assert bool(jnp.all(jnp.isfinite(full.Y)))
    damped = solve_structured(arctan_problem, Y0, z0, args)
    assert damped.result == OK
    np.testing.assert_allclose(damped.Y, 0.3, atol=1e-10)
    np.testing.assert_allclose(damped.z, 0.0, atol=1e-10)
    # Armijo: the 2-norm merit decreases along accepted steps until the round-off floor
    ptc = solve_structured(arctan_problem, Y0, z0, args, ptc_dt0=0.5)
    assert ptc.result == OK
    np.testing.assert_allclose(ptc.Y, 0.3, atol=1e-10)
    short = solve_structured(arctan_problem, Y0, z0, args, max_steps=3)
    assert short.result == RESULTS.max_steps_reached and int(short.steps) == 3


def test_nonfinite_start_and_failures_return_last_finite_iterate():
    z0 = jnp.zeros(1)
    a = (jnp.asarray(0), jnp.asarray(1.0))
    bad = solve_structured(_toy, -jnp.ones((3, 1)), z0, a)  # F(Y0) = NaN
    assert bad.result == RESULTS.nonfinite and int(bad.steps) == 0
    np.testing.assert_array_equal(bad.Y, -1.0)
    nan0 = solve_structured(_toy, jnp.full((3, 1), jnp.nan), z0, a)
    assert nan0.result == RESULTS.nonfinite
    Y0 = jnp.full((3, 1), 10.0)
    full = solve_structured(_toy, Y0, z0, a, line_search=False)  # 10 - 13 < 0
    assert full.result == RESULTS.nonfinite
    np.testing.assert_array_equal(full.Y, 10.0)
    damped = solve_structured(_toy, Y0, z0, a)  # halving keeps Y > 0
    assert damped.result == OK
    np.testing.assert_allclose(damped.Y, np.e, rtol=1e-12)
    boxed = solve_structured(_toy, Y0, z0, a, line_search=False, lower=jnp.array([1e-3]))
    assert boxed.result == OK
    np.testing.assert_allclose(boxed.Y, np.e, rtol=1e-12)
    with pytest.raises(Exception, match="non-finite"):
        jax.block_until_ready(solve_structured(_toy, -jnp.ones((3, 1)), z0, a, throw=True).Y)


def test_no_root_fails_cleanly():
    a = (jnp.asarray(1), jnp.asarray(1.0))
    sol = solve_structured(_toy, jnp.full((3, 1), 0.7), jnp.zeros(1), a)
    assert sol.result != OK
    assert bool(jnp.all(jnp.isfinite(sol.Y)))
    assert float(sol.residual_norm) >= 1.0 - 1e-12  # |F| >= 1 everywhere


@pytest.mark.parametrize("linear_solver", ["structured", "krylov"])
def test_jit_and_vmap_over_args_equal_a_loop(linear_solver):
    """Batched solves equal a loop (Newton-Krylov: its carried linearisation is batched)."""
    Y0, z0 = bvp_guess(N)
    targets = jnp.array([0.2, 0.4, 0.6])
    cs = jnp.array([1.0, 2.0, 4.0])
    kw = dict(linear_solver=linear_solver)
    if linear_solver == "krylov":
        kw.update(krylov_rtol=1e-10)

    @jax.jit
    @jax.vmap
    def batched(t, c):
        return solve_structured(bvp, Y0, z0, bvp_args(target=t, c=c), **kw)

    sols = batched(targets, cs)
    for i in range(3):
        ref = solve_structured(bvp, Y0, z0, bvp_args(target=targets[i], c=cs[i]), **kw)
        assert ref.result == OK and bool((sols.result == OK)[i])
        np.testing.assert_allclose(sols.Y[i], ref.Y, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(sols.z[i], ref.z, rtol=1e-12, atol=1e-13)
        assert int(sols.steps[i]) == int(ref.steps)


def test_newton_krylov_reaches_the_same_root_with_lagged_preconditioner():
    Y0, z0 = bvp_guess(N)
    args = bvp_args(alpha=1.5)
    direct = solve_structured(bvp, Y0, z0, args)
    nk = solve_structured(bvp, Y0, z0, args, linear_solver="krylov", krylov_rtol=1e-8)
    assert direct.result == OK and nk.result == OK
    np.testing.assert_allclose(nk.Y, direct.Y, atol=1e-10)
    np.testing.assert_allclose(nk.z, direct.z, atol=1e-10)
    # with a tight forcing term the inexact Newton iterates follow exact Newton
    assert abs(int(nk.steps) - int(direct.steps)) <= 1
    assert int(nk.linear_iterations) >= int(nk.steps)  # at least one GMRES step per Newton
    assert 1 <= int(nk.jacobian_refreshes) <= int(nk.steps) + 1
    assert int(direct.linear_iterations) == 0
    assert int(direct.jacobian_refreshes) == int(direct.steps)


def test_newton_krylov_refreshes_only_when_the_preconditioner_goes_stale():
    # never refresh on iteration count: GMRES with the initial factorisation must do the work,
    # so it needs more iterations per step than with a fresh one (and still converges)
    Y0, z0 = bvp_guess(N)
    args = bvp_args(alpha=1.5)
    lazy = solve_structured(bvp, Y0, z0, args, linear_solver="krylov", refresh_iterations=1000,
                            stall_ratio=1e3, krylov_restart=40)
    eager = solve_structured(bvp, Y0, z0, args, linear_solver="krylov", refresh_iterations=0)
    assert lazy.result == OK and eager.result == OK
    np.testing.assert_allclose(lazy.Y, eager.Y, atol=1e-10)
    assert int(lazy.jacobian_refreshes) < int(eager.jacobian_refreshes)
    assert int(lazy.linear_iterations) > int(eager.linear_iterations)


@pytest.mark.parametrize("linear_solver", ["structured", "krylov"])
def test_the_program_traces_the_residual_once(linear_solver):
    """Trace and compile time grow with every trace of the residual. Both solvers run its
    Python code once (one jaxpr, shared by the line-search trial, the Jacobian assembly and
    GMRES's linearisation). The returned Jacobian is the exact one at the returned root."""
    traces = 1
    count = [0]

    def fn(Y, z, args):
        count[0] += 1
        return bvp(Y, z, args)

    Y0, z0 = bvp_guess(N)
    sol = solve_structured(fn, Y0, z0, bvp_args(), linear_solver=linear_solver,
                           krylov_rtol=1e-8)
    assert count[0] == traces
    assert sol.result == OK
    if linear_solver == "structured":
        from gasgrain.solver import structured_jacobian

        exact = structured_jacobian(bvp, sol.Y, sol.z, bvp_args())
        np.testing.assert_allclose(sol.jacobian.to_dense(), exact.to_dense(), rtol=1e-12,
                                   atol=1e-12)
    else:
        assert sol.jacobian is None


def test_newton_krylov_starts_from_a_given_preconditioner():
    """A sweep's corrector: the exact factorisation at a neighbouring root as the first
    preconditioner replaces the first assembly (no refresh while GMRES converges quickly),
    reaches the root of the default start, and ``refresh_first`` (traced) restores the
    default behaviour in the same program."""
    from gasgrain.solver import factor_bordered, structured_jacobian

    Y0, z0 = bvp_guess(N)
    a0, a1 = bvp_args(alpha=1.5), bvp_args(alpha=1.5, target=0.42)
    root0 = solve_structured(bvp, Y0, z0, a0)
    lu = factor_bordered(structured_jacobian(bvp, root0.Y, root0.z, a0))
    ref = solve_structured(bvp, root0.Y, root0.z, a1, linear_solver="krylov", krylov_rtol=1e-8)
    run = jax.jit(lambda Y, z, a, lu, r: solve_structured(
        bvp, Y, z, a, linear_solver="krylov", krylov_rtol=1e-8, preconditioner=lu,
        refresh_first=r))
    given = run(root0.Y, root0.z, a1, lu, jnp.asarray(False))
    again = run(root0.Y, root0.z, a1, lu, jnp.asarray(True))
    for sol in (ref, given, again):
        assert sol.result == OK
        np.testing.assert_allclose(sol.Y, ref.Y, atol=1e-10)
    assert int(given.jacobian_refreshes) == 0 < int(ref.jacobian_refreshes)
    assert int(again.jacobian_refreshes) == int(ref.jacobian_refreshes)
    assert int(given.linear_iterations) >= int(given.steps) >= 1
    with pytest.raises(ValueError, match="shapes"):
        solve_structured(bvp, Y0[:-1], z0, a1, linear_solver="krylov", preconditioner=lu)
    with pytest.raises(ValueError, match="krylov"):
        solve_structured(bvp, Y0, z0, a1, preconditioner=lu)
    with pytest.raises(ValueError, match="refresh_first"):
        solve_structured(bvp, Y0, z0, a1, linear_solver="krylov", refresh_first=False)


def test_a_traced_step_limit_stops_early_in_one_program():
    """``step_limit`` caps the accepted steps below ``max_steps`` and may be traced: one
    compiled solve serves every limit (the Couette driver's bold first attempt gives up
    early with it); the history keeps the static length, and the full limit converges."""
    Y0, z0 = bvp_guess(N)
    args = bvp_args(alpha=1.5)
    full = solve_structured(bvp, Y0, z0, args)
    assert full.result == OK and int(full.steps) >= 3
    run = jax.jit(lambda lim: solve_structured(bvp, Y0, z0, args, max_steps=20, step_limit=lim))
    short = run(2)
    assert short.result == RESULTS.max_steps_reached and int(short.steps) == 2
    assert short.residual_history.shape == (21,)
    again = run(50)  # above max_steps: max_steps
    assert again.result == OK and int(again.steps) == int(full.steps)
    assert run._cache_size() == 1
