"""Chord iteration with Anderson acceleration (a sweep's corrector): the same root as Newton,
acceleration over the plain chord, refactorisation when it stops paying, clean give-up."""

import jax.numpy as jnp
import numpy as np
import pytest

from gasgrain.solver import (
    RESULTS, factor_bordered, solve_chord, solve_structured, structured_jacobian,
)

from ._problems import bvp, bvp_args, bvp_guess


N = 16
OK = RESULTS.successful


@pytest.fixture(scope="module")
def neighbour():
    """The exact factorisation at the root of a neighbouring problem (alpha 1.5 -> 1.8), and
    Newton's root of the problem itself."""
    Y0, z0 = bvp_guess(N)
    a0, a1 = bvp_args(alpha=1.5), bvp_args(alpha=1.8, target=0.45)
    root0 = solve_structured(bvp, Y0, z0, a0)
    lu = factor_bordered(structured_jacobian(bvp, root0.Y, root0.z, a0))
    ref = solve_structured(bvp, root0.Y, root0.z, a1, rtol=1e-12, atol=1e-13)
    assert ref.result == OK
    return root0, lu, a1, ref


def test_reaches_the_newton_root_and_anderson_beats_the_plain_chord(neighbour):
    root0, lu, a1, ref = neighbour
    kw = dict(rtol=1e-12, atol=1e-13, max_steps=60, patience=60)
    accelerated = solve_chord(bvp, root0.Y, root0.z, a1, lu, depth=4, **kw)
    plain = solve_chord(bvp, root0.Y, root0.z, a1, lu, depth=0, **kw)
    for sol in (accelerated, plain):
        assert sol.result == OK
        np.testing.assert_allclose(sol.Y, ref.Y, atol=1e-10)
        np.testing.assert_allclose(sol.z, ref.z, atol=1e-10)
        assert float(sol.residual_norm) <= 1e-13 + 1e-12 * float(sol.residual_history[0])
    assert int(accelerated.jacobian_refreshes) == 0
    # the plain chord contracts linearly; the accelerated one needs clearly fewer steps
    assert int(accelerated.steps) < int(plain.steps) - 3
    h = np.asarray(accelerated.residual_history)
    assert np.all(np.isfinite(h[: int(accelerated.steps) + 1]))


def test_gives_up_with_its_best_iterate_or_refactorises(neighbour):
    """With the factorisation of a far problem (the diffusion part only) the plain chord map
    contracts too slowly: it stops early and cleanly (finite best iterate, not successful).
    Allowed to refactorise it converges, and with acceleration it needs fewer steps than
    acceleration alone."""
    _, _, a1, ref = neighbour
    Y0, z0 = bvp_guess(N)
    far = factor_bordered(structured_jacobian(bvp, Y0, z0, bvp_args(alpha=0.0, c=0.0,
                                                                     kappa=0.0)))
    kw = dict(rtol=1e-12, atol=1e-13, max_steps=40, refresh_ratio=0.3)
    gave_up = solve_chord(bvp, Y0, z0, a1, far, depth=0, **kw)
    assert gave_up.result != OK
    assert int(gave_up.steps) < 10
    assert np.all(np.isfinite(gave_up.Y)) and np.all(np.isfinite(gave_up.z))
    start = float(gave_up.residual_history[0])
    assert float(gave_up.residual_norm) < start  # the best iterate, never a worse one
    slow = solve_chord(bvp, Y0, z0, a1, far, depth=4, **kw)
    for depth in (0, 4):
        fixed = solve_chord(bvp, Y0, z0, a1, far, depth=depth, max_refreshes=2, **kw)
        assert fixed.result == OK
        assert 1 <= int(fixed.jacobian_refreshes) <= 2
        np.testing.assert_allclose(fixed.Y, ref.Y, atol=1e-10)
    assert slow.result == OK and int(fixed.steps) < int(slow.steps)


def test_shapes_are_checked(neighbour):
    root0, lu, a1, _ = neighbour
    with pytest.raises(ValueError, match="shapes"):
        solve_chord(bvp, root0.Y[:-1], root0.z, a1, lu)
    with pytest.raises(ValueError, match="shape"):
        solve_chord(bvp, root0.Y[:, 0], root0.z, a1, lu)
    assert jnp.ndim(root0.z) == 1
