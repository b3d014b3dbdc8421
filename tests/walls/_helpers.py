"""Fixed-shape, compiled-once evaluation of the wall models for the tests.

Every call is padded to ``NPAD`` elements so that each static configuration compiles once
per test session (the frictional quadrature takes seconds to compile on 2 cores).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np

from gasgrain.walls import bumpy_wall_ratios, flat_wall_ratios


NPAD = 8


def _pad(args):
    arrs = np.broadcast_arrays(*[np.asarray(a, float) for a in args])
    shape = arrs[0].shape
    n = arrs[0].size
    assert n <= NPAD, f"at most {NPAD} points per call"
    flat = [a.ravel() for a in arrs]
    return shape, n, [np.concatenate([a, np.full(NPAD - n, a[-1])]) for a in flat]


@functools.lru_cache(maxsize=None)
def _bumpy(friction, large_slip):
    def f(xi, e, th, mu, b0):
        return bumpy_wall_ratios(xi, e_w=e, theta_b=th, mu_w=mu, beta0_w=b0,
                                 friction=friction, large_slip=large_slip)

    return _compile(f)


@functools.lru_cache(maxsize=None)
def _flat(model):
    def f(xi, e, mu, b0):
        return flat_wall_ratios(xi, e_w=e, mu_w=mu, beta0_w=b0, model=model)

    return _compile(f)


def _compile(f):
    """(values, elementwise partial derivatives) compiled once each.

    The outputs depend elementwise on the inputs, so the forward-mode derivative along
    ``ones`` in one argument gives every element's partial derivative; all arguments are
    done at once with a JVP vmapped over one-hot tangents (one compiled program).
    """
    val = jax.jit(f)
    nargs = f.__code__.co_argcount

    def derivs(*p):
        onehot = jnp.eye(nargs)

        def along(row):
            return jax.jvp(f, p, tuple(row[i] * jnp.ones_like(x) for i, x in enumerate(p)))[1]

        ds, dd = jax.vmap(along)(onehot)  # (nargs, NPAD) each
        return [(ds[k], dd[k]) for k in range(nargs)]

    return val, jax.jit(derivs)


def _run(fns, args, which):
    shape, n, p = _pad(args)
    out = fns[which](*[jnp.asarray(x) for x in p])
    if which == 0:
        return [np.asarray(o)[:n].reshape(shape) for o in out]
    # derivatives: list over arguments of (ds, dd) -> (ds/dargs, dd/dargs)
    return tuple([np.asarray(o[j])[:n].reshape(shape) for o in out] for j in range(2))


def bumpy(xi, e_w, theta_b, mu_w=0.0, beta0_w=0.0, friction=False, large_slip=True):
    """(s_ratio, d_ratio) as numpy arrays of the broadcast shape."""
    return tuple(_run(_bumpy(friction, large_slip), (xi, e_w, theta_b, mu_w, beta0_w), 0))


def bumpy_grads(xi, e_w, theta_b, mu_w=0.0, beta0_w=0.0, friction=False, large_slip=True):
    """Elementwise partial derivatives: (ds/dparams, dd/dparams), params in call order."""
    return _run(_bumpy(friction, large_slip), (xi, e_w, theta_b, mu_w, beta0_w), 1)


def flat(xi, e_w, mu_w, beta0_w, model="quadrature"):
    return tuple(_run(_flat(model), (xi, e_w, mu_w, beta0_w), 0))


def flat_grads(xi, e_w, mu_w, beta0_w, model="quadrature"):
    return _run(_flat(model), (xi, e_w, mu_w, beta0_w), 1)
