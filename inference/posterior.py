r"""The full posterior of cell parameters given a measured profile, by the No-U-Turn sampler.

Target. With the measured profile :math:`(r_i, \tilde y_i, \sigma_i)` (:mod:`inference.measured`)
and the steady model profile :math:`y(\vartheta)` (interpolated to :math:`r_i` by :math:`W`),

.. math::

    \ln \pi(\vartheta) = -\tfrac12 \sum_i \left(\frac{(W y(\vartheta))_i - \tilde y_i}
    {\sigma_i}\right)^2 + \ln p(\vartheta),

the Gaussian likelihood of :mod:`inference.fit` (:math:`-\chi^2/2`) plus the prior of
:mod:`inference.priors`, in the fit's unconstrained coordinates :math:`\vartheta` (logit, log
or identity per parameter, :mod:`inference.parameters`).

Sampler. The No-U-Turn sampler with multinomial trajectory sampling (Hoffman & Gelman 2014,
JMLR 15, 1593; Betancourt 2017, arXiv:1701.02434) of **blackjax** (``blackjax.nuts``'s kernel;
the MCMC itself is not written here). Warm-up is Stan's windowed adaptation (Stan Reference
Manual §15.2; Hoffman & Gelman 2014 §3.2): dual averaging of the step size towards an
acceptance rate of ``target_accept``, and a dense (or diagonal) mass matrix from Welford
covariance estimates over doubling windows, assembled from blackjax's building blocks
(``dual_averaging_adaptation``, ``mass_matrix_adaptation``, ``build_schedule``). The mass
matrix starts from the Laplace (Gauss–Newton) covariance of the least-squares fit, and the
chains start near its optimum. ``algorithm="rwm"`` runs random-walk Metropolis
(``blackjax.additive_step_random_walk``) on the same log density instead, with a Gaussian
proposal whose covariance is adapted the same way (scaled by a factor tuned towards an
acceptance of 0.234, Roberts, Gelman & Gilks 1997): the baseline of the benchmark.

Coordinates. The chains may move in reparametrised coordinates :math:`\phi` with
:math:`\vartheta = \vartheta(\phi)` (:mod:`inference.reparam`): the target is then
:math:`\ln\pi(\vartheta(\phi)) + \ln|\det\partial\vartheta/\partial\phi|`, the same posterior,
and the draws are mapped back to :math:`\vartheta` and the values. By default (``reparam=
"auto"``), when ``rdiss_scale`` and ``e`` are both sampled, these are the dissipation
coordinates (u = log total dissipation, v = log ratio of gas to collisional dissipation),
which turn the L-shaped (ln R, logit e) ridge of a temperature profile into a nearly straight
band that one metric fits.

One log-density evaluation is **one steady solve**, warm-started from the converged state of
the chain's current position (so each trajectory is solved from its starting point) and
differentiated implicitly (:func:`gasgrain.scenes.couette.steady_state`): a first, non-
differentiated Newton solve finds the state and whether it converged; the differentiable
evaluation then restarts from that root (zero Newton steps) or, if the solve failed, from the
chain's own converged state at its current position, so a failed solve gives log density
:math:`-\infty` with a finite (zero) gradient, never NaN. NUTS treats :math:`-\infty` as a
divergence, so the trajectory stops there and the point is never accepted; every such
evaluation is counted (``failed_solves``), as are proposals outside the prior's support
(``outside_support``, which need no solve).

Dimensions. The same code serves the 1D and the 2D cell (``backend`` default
:data:`inference.forward.COUETTE`): in 2D the observed profile is the depth average
(:func:`gasgrain.scenes.couette.profile`), each evaluation is one warm-started 2D Newton-Krylov
solve from the chain's own last converged state, and its gradient the implicit one at the 2D
root; the predictive band is solved by the compiled solver the fit already built.

Chains. Chains are split over ``jax.devices()`` with ``shard_map`` along one mesh axis (as the
sweeps of :mod:`inference.sharding`), including across processes started with
``jax.distributed.initialize``; within a device they run one after the other (``lax.map``),
not vectorised, so no solve is spent on a chain whose trajectory has already ended and the
counts are exact. Random numbers are ``fold_in(fold_in(key(seed), chain), step)``, so a chain's
draws do not depend on how chains are laid out over devices or processes.

Around the draws. The host loops over transitions (each one jitted program over all chains),
so ``progress=True`` updates a ``tqdm`` bar on stderr once per transition (phase, chains,
divergent transitions, time left). :meth:`PosteriorResult.checks` holds the convergence checks
(split r-hat <= :data:`RHAT_MAX`, bulk and tail ESS >= :data:`ESS_MIN_PER_CHAIN` per chain, no
divergence) with one warning line of advice per failed check; :func:`start_validity` and
:func:`draws_validity` apply the validity criteria of :mod:`gasgrain.scenes.validity` to the
least-squares state and to the draws :func:`predictive` solved; :func:`inference_data` and
:func:`write_netcdf` give the draws as an ArviZ ``InferenceData`` (optional ``arviz`` extra).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import sys
import threading
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from gasgrain import compilation
from gasgrain.scenes import couette

from . import forward
from .measured import MeasuredProfile, interpolation_matrix
from .parameters import expand_names, from_unconstrained, get_values, set_values, \
    to_unconstrained, dvalue_dtheta
from .priors import log_prior, priors_for, support
from .reparam import IDENTITY, Reparam, choose as choose_reparam


__all__ = ["PosteriorResult", "LogDensity", "sample", "predictive", "laplace_from_fit",
           "log_density_at", "ALGORITHMS", "RHAT_MAX", "ESS_MIN_PER_CHAIN", "start_validity",
           "draws_validity", "inference_data", "write_netcdf", "arviz_available",
           "ARVIZ_MISSING"]

ALGORITHMS = ("nuts", "rwm")
#: largest split rank-normalised r-hat accepted (Vehtari et al. 2021, §4)
RHAT_MAX = 1.01
#: smallest bulk and tail ESS per chain accepted (Vehtari et al. 2021, §4)
ESS_MIN_PER_CHAIN = 100


# ----------------------------------------------------------------------------------------------
# exact counting of log-density evaluations (host callback; one call per evaluation)

_LOCK = threading.Lock()
_COUNTS = {"evaluations": 0, "failed_solves": 0, "outside_support": 0}


def _count(outside, failed):
    with _LOCK:
        _COUNTS["evaluations"] += 1
        _COUNTS["outside_support"] += int(np.asarray(outside).sum())
        _COUNTS["failed_solves"] += int(np.asarray(failed).sum())


def _counts() -> dict:
    with _LOCK:
        return dict(_COUNTS)


# ----------------------------------------------------------------------------------------------
# the log density


class Problem(NamedTuple):
    """Traced data of one posterior: interpolation ``W`` (m, n), data ``yd`` and ``sd`` (m,)."""

    W: Any
    yd: Any
    sd: Any


@dataclasses.dataclass(frozen=True)
class LogDensity:
    """The log posterior of ``names`` (static; hashable, so compiled programs are cached).

    :meth:`solve` is the non-differentiated warm solve, :meth:`loglik` the log likelihood
    with its state ``(ll, (Y, z, ok))`` and a safe implicit gradient, :meth:`make` the log
    density of one chain (warm-started from its converged state ``(Y0, z0)``) and
    :meth:`value_grad_state` the log density, its gradient and the converged state at once.
    """

    model: Any
    names: tuple
    priors: tuple
    column: str = "sqrtT_over_dU"
    backend: Any = forward.COUETTE_1D
    reparam: Reparam = IDENTITY  # the sampler moves in phi, theta = reparam.to_theta(phi)

    def log_prior_phi(self, phi):
        r"""``(theta, ln p_phi(phi), inside)``: the prior of :mod:`inference.priors` at
        :math:`\vartheta(\phi)` plus :math:`\ln|\det\partial\vartheta/\partial\phi|`
        (:mod:`inference.reparam`; zero for the identity), and whether the point lies inside
        the support."""
        rp = self.reparam
        theta = rp.to_theta(phi)
        lp = log_prior(self.priors, theta) + rp.log_det(phi)
        ins = jnp.isfinite(lp) & rp.valid(phi)
        return theta, jnp.where(ins, lp, -jnp.inf), ins

    def params_at(self, params, theta):
        return set_values(params, self.names, from_unconstrained(self.names, theta))

    def solve(self, params, theta, Y0, z0):
        """``(Y, z, ok)`` warm-started from ``(Y0, z0)`` (not differentiated)."""
        p = jax.lax.stop_gradient(self.params_at(params, theta))
        (Y, z), info = self.backend.steady_with_info(self.model, p, Y0, z0)
        y = self.backend.observables(self.model, p, Y, z)[self.column]
        ok = (self.backend.successful(info) & jnp.all(jnp.isfinite(Y))
              & jnp.all(jnp.isfinite(z)) & jnp.all(jnp.isfinite(y)))
        return Y, z, ok

    def _raw(self, theta, Y0, z0, params, problem):
        p = self.params_at(params, theta)
        (Y, z), info = self.backend.steady_with_info(self.model, p, Y0, z0)
        y = self.backend.observables(self.model, p, Y, z)[self.column]
        rho = (problem.W @ y - problem.yd) / problem.sd
        ll = -0.5 * jnp.sum(rho**2)
        ok = (self.backend.successful(info) & jnp.all(jnp.isfinite(Y))
              & jnp.all(jnp.isfinite(z)) & jnp.isfinite(ll))
        ll = jnp.where(ok, ll, -jnp.inf)
        return ll, (jax.lax.stop_gradient(Y), jax.lax.stop_gradient(z), ok)

    def loglik(self, theta, Y0, z0, params, problem):
        r"""``(ll, (Y, z, ok))``: :math:`-\chi^2/2` after one warm solve; ``-inf`` with a zero
        gradient where the solve failed (the implicit adjoint of a failed solve, which may be
        NaN, is discarded by a ``custom_vjp``)."""
        return _safe_loglik(self, theta, Y0, z0, params, problem)

    def make(self, params, problem, Y0, z0):
        """``phi -> ln pi(phi)`` for a chain whose converged state is ``(Y0, z0)`` (``phi`` is
        ``theta`` without a reparametrisation)."""

        def inside(theta):
            ll, (_, _, ok) = self.loglik(theta, Y0, z0, params, problem)
            return ll, ~ok

        def outside(theta):
            return jnp.asarray(-jnp.inf, dtype=theta.dtype), jnp.asarray(False)

        def logdensity(phi):
            theta, lp, ins = self.log_prior_phi(phi)
            ll, failed = jax.lax.cond(ins, inside, outside, theta)
            jax.debug.callback(_count, ~ins, failed)
            return ll + lp

        return logdensity

    def value_grad_state(self, params, problem, phi, Y0, z0):
        """``(ln pi, grad, Y, z, ok)`` at ``phi`` from ``(Y0, z0)`` (one solve)."""
        def f(ph):
            th, lp, ins = self.log_prior_phi(ph)
            ll, (Y, z, ok) = jax.lax.cond(
                ins, lambda t: self.loglik(t, Y0, z0, params, problem),
                lambda t: (jnp.asarray(-jnp.inf, t.dtype), (Y0, z0, jnp.asarray(False))), th)
            jax.debug.callback(_count, ~ins, ins & ~ok)
            return ll + lp, (Y, z, ok)

        (val, (Y, z, ok)), g = jax.value_and_grad(f, has_aux=True)(phi)
        return val, g, Y, z, ok


@functools.partial(jax.custom_vjp, nondiff_argnums=(0,))
def _safe_loglik(ld, theta, Y0, z0, params, problem):
    return ld._raw(theta, Y0, z0, params, problem)


def _safe_fwd(ld, theta, Y0, z0, params, problem):
    ll, vjp, aux = jax.vjp(lambda th: ld._raw(th, Y0, z0, params, problem), theta,
                           has_aux=True)
    return (ll, aux), (vjp, aux[2], Y0, z0, params, problem)


def _safe_bwd(ld, res, ct):
    vjp, ok, Y0, z0, params, problem = res
    (g,) = vjp(jnp.where(ok, ct[0], 0.0))
    zeros = lambda t: jax.tree.map(jnp.zeros_like, t)
    return jnp.where(ok, g, 0.0), zeros(Y0), zeros(z0), zeros(params), zeros(problem)


_safe_loglik.defvjp(_safe_fwd, _safe_bwd)
# ----------------------------------------------------------------------------------------------
# chains: state, transition with adaptation, re-anchoring of the warm-start state


class ChainState(NamedTuple):
    theta: Any  # (p,) the sampler's coordinates phi (= theta without a reparametrisation)
    logdensity: Any
    grad: Any  # (p,)
    Y: Any  # converged state at theta: the warm start of the next trajectory
    z: Any
    step_size: Any
    inv_mass: Any  # (p, p) or (p,)
    da: Any  # dual-averaging state
    mm: Any  # mass-matrix (Welford) state


class StepInfo(NamedTuple):
    accept: Any
    divergent: Any
    n_leapfrog: Any
    moved: Any


def _adaptation(target, dense):
    from blackjax.adaptation.mass_matrix import mass_matrix_adaptation
    from blackjax.adaptation.step_size import dual_averaging_adaptation

    return dual_averaging_adaptation(target), mass_matrix_adaptation(not dense)


@functools.lru_cache(maxsize=16)
def _programs(ld: LogDensity, algorithm: str, max_doublings: int, target: float, dense: bool,
              devices: tuple):
    """Jitted programs over all chains (``shard_map`` over ``devices``, ``lax.map`` within):
    ``new(theta, Y, z, inv_mass0, step0)``, ``anchor(state, do, params, problem)`` (solve at
    the chain's position, refresh value, gradient and warm-start state where ``do``),
    ``step(state, chain, step, stage, window_end, warm, seed, params, problem)`` (one
    transition plus the window adaptation) and ``finish(state)`` (end of warm-up)."""
    import blackjax
    from blackjax.mcmc.hmc import HMCState
    from blackjax.mcmc.random_walk import RWState

    (da_init, da_update, da_final), (mm_init, mm_update, mm_final) = _adaptation(target, dense)
    p = len(ld.names)
    if algorithm == "nuts":
        kernel = blackjax.nuts.build_kernel()
    else:
        kernel = blackjax.additive_step_random_walk.build_kernel()

    def new_one(theta, Y, z, inv_mass0, step0):
        return ChainState(theta, jnp.asarray(-jnp.inf, theta.dtype), jnp.zeros_like(theta), Y,
                          z, step0, inv_mass0, da_init(step0), mm_init(p, inv_mass0))

    def anchor_one(c: ChainState, do, params, problem):
        def refresh(c):
            val, g, Y, z, ok = ld.value_grad_state(params, problem, c.theta, c.Y, c.z)
            keep = lambda a, b: jnp.where(ok, a, b)
            return c._replace(logdensity=keep(val, c.logdensity), grad=keep(g, c.grad),
                              Y=keep(Y, c.Y), z=keep(z, c.z)), ok

        return jax.lax.cond(do, refresh, lambda c: (c, jnp.asarray(True)), c)

    def step_one(c: ChainState, chain, step, stage, window_end, warm, seed, params, problem):
        key = jax.random.fold_in(jax.random.fold_in(jax.random.PRNGKey(seed), chain), step)
        f = ld.make(params, problem, c.Y, c.z)
        if algorithm == "nuts":
            new, info = kernel(key, HMCState(c.theta, c.logdensity, c.grad), f, c.step_size,
                               c.inv_mass, max_doublings)
            theta, val, g = new.position, new.logdensity, new.logdensity_grad
            rate = info.acceptance_rate
            div, nlf = info.is_divergent, info.num_integration_steps
        else:
            cov = c.inv_mass if c.inv_mass.ndim == 2 else jnp.diag(c.inv_mass)
            chol = jnp.linalg.cholesky(cov + 1e-12 * jnp.eye(p)) * c.step_size

            def random_step(k, position):
                return chol @ jax.random.normal(k, (p,), dtype=position.dtype)

            new, info = kernel(key, RWState(c.theta, c.logdensity), f, random_step)
            theta, val, g = new.position, new.logdensity, c.grad
            rate = info.acceptance_rate
            div, nlf = jnp.asarray(False), jnp.asarray(1)
        moved = jnp.any(theta != c.theta)
        # Stan's windowed adaptation (as blackjax.adaptation.window_adaptation, per chain)
        da = da_update(c.da, jnp.nan_to_num(rate))
        mm = jax.lax.cond(stage == 1, lambda m: mm_update(m, theta), lambda m: m, c.mm)
        step_size = jnp.exp(da.log_step_size)

        def end_window(args):
            da_, mm_ = args
            mm_ = mm_final(mm_)
            da_ = da_init(da_final(da_))
            return da_, mm_, jnp.exp(da_.log_step_size), mm_.inverse_mass_matrix

        da, mm, step_size, inv_mass = jax.lax.cond(
            window_end, end_window, lambda a: (a[0], a[1], step_size, c.inv_mass), (da, mm))
        keep = lambda a, b: jax.tree.map(lambda x, y: jnp.where(warm, x, y), a, b)
        da, mm = keep(da, c.da), keep(mm, c.mm)
        step_size, inv_mass = keep(step_size, c.step_size), keep(inv_mass, c.inv_mass)
        out = c._replace(theta=theta, logdensity=val, grad=g, step_size=step_size,
                         inv_mass=inv_mass, da=da, mm=mm)
        return out, StepInfo(rate, div, nlf, moved)

    def finish_one(c: ChainState):
        return c._replace(step_size=da_final(c.da))  # the averaged step size

    mesh = Mesh(np.asarray(devices), ("chains",))
    rep, sh = P(), P("chains")

    def over_chains(fn, n_sharded, n_rep):
        def local(*args):
            sharded, replicated = args[:n_sharded], args[n_sharded:]
            out = jax.lax.map(lambda xs: fn(*xs, *replicated), sharded)
            # strong types, so a state passed back in never retraces on weak_type
            return jax.tree.map(lambda a: jax.lax.convert_element_type(a, a.dtype), out)

        return compilation.jit(jax.shard_map(local, mesh=mesh, in_specs=(sh,) * n_sharded +
                                     (rep,) * n_rep, out_specs=sh, check_vma=False))

    return (mesh, over_chains(new_one, 5, 0), over_chains(anchor_one, 2, 2),
            over_chains(step_one, 2, 7), over_chains(finish_one, 1, 0))


def _put(tree, mesh, spec):
    sh = NamedSharding(mesh, spec)

    def put(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sh, lambda idx: x[idx])

    return jax.tree.map(put, tree)


def _gather(tree):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        tree = multihost_utils.process_allgather(tree, tiled=True)
    return jax.tree.map(np.asarray, tree)


def _allsum(x: np.ndarray) -> np.ndarray:
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(np.asarray(x))).sum(axis=0)
    return np.asarray(x)


# ----------------------------------------------------------------------------------------------
# Laplace approximation and initial positions


def laplace_from_fit(fit, names) -> tuple[np.ndarray, np.ndarray]:
    r"""Mean and covariance in :math:`\vartheta` of the Laplace (Gauss–Newton) approximation
    at a least-squares optimum: :math:`C_\vartheta = D^{-1} C_v D^{-1}`,
    :math:`D = \mathrm{diag}(dv/d\vartheta)` (exact at a stationary point)."""
    v = np.asarray(fit.values, dtype=float)
    th = np.asarray(to_unconstrained(names, v))
    d = np.asarray(dvalue_dtheta(names, v))
    cov = np.asarray(fit.covariance, dtype=float) / np.outer(d, d)
    return th, cov


def _initial_metric(cov, priors, dense):
    p = len(priors)
    width = np.array([hi - lo for lo, hi in (support(q) for q in priors)])
    cap = np.where(np.isfinite(width), (width / 4.0) ** 2, 1e4)
    ok = cov is not None and np.all(np.isfinite(cov))
    if ok:
        w, V = np.linalg.eigh(0.5 * (cov + cov.T))
        ok = bool(np.all(w > 0))
    if not ok:
        cov = np.diag(np.minimum(cap, 1.0))
    else:
        s = np.sqrt(np.diag(cov))
        f = np.minimum(1.0, np.sqrt(cap) / s)  # cap the sd at a quarter of the prior width
        cov = cov * np.outer(f, f)
    return cov if dense else np.diag(cov).copy()


# ----------------------------------------------------------------------------------------------
# result


@dataclasses.dataclass
class PosteriorResult:
    """Draws and diagnostics of :func:`sample` (numpy arrays; chains first)."""

    names: tuple
    priors: tuple
    algorithm: str
    theta: np.ndarray  # (chains, draws, p) unconstrained draws
    values: np.ndarray  # (chains, draws, p) parameter values
    logdensity: np.ndarray  # (chains, draws)
    accept: np.ndarray  # (chains, draws)
    divergent: np.ndarray  # (chains, draws)
    n_leapfrog: np.ndarray  # (chains, draws) log-density evaluations per transition
    step_size: np.ndarray  # (chains,)
    inv_mass: np.ndarray  # (chains, p, p) or (chains, p)
    counts: dict  # evaluations, failed_solves, outside_support, state_solves, warm-up split
    timing: dict  # compile_s, warmup_s, sampling_s, wall_s
    seed: int
    warmup: int
    laplace_mean: np.ndarray | None = None  # theta
    laplace_cov: np.ndarray | None = None  # theta
    fit_values: np.ndarray | None = None
    fit_stderr: np.ndarray | None = None
    state: tuple | None = None  # a converged (Y, z) near the posterior (the fit's)
    phi: np.ndarray | None = None  # (chains, draws, p) sampler coordinates (reparametrised)
    reparam: dict | None = None  # the sampling coordinates (inference.reparam), as a dict

    @property
    def chains(self) -> int:
        return int(self.theta.shape[0])

    @property
    def draws(self) -> int:
        return int(self.theta.shape[1])

    def diagnostics(self) -> dict:
        """Per parameter: split rank-normalised r-hat and bulk/tail ESS (Vehtari et al. 2021,
        Bayesian Anal. 16, 667), by ``blackjax.diagnostics``, of the values. r-hat needs two
        chains (None with one); a value that cannot be computed (e.g. a chain that never
        moved) is None."""
        from blackjax import diagnostics as dg

        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        out = {}
        for k, n in enumerate(self.names):
            x = jnp.asarray(self.values[:, :, k])
            rhat = num(dg.rhat(x)) if self.chains > 1 else None
            out[n] = dict(rhat=rhat, ess_bulk=num(dg.ess_bulk(x)), ess_tail=num(dg.ess_tail(x)))
        return out

    def checks(self, diag: dict | None = None) -> dict:
        """The convergence checks of ``posterior.json`` (``diagnostics``): the thresholds
        (:data:`RHAT_MAX`, :data:`ESS_MIN_PER_CHAIN` times the number of chains for the bulk
        and the tail ESS, no divergent transition after warm-up), per parameter which of them
        fail (``flags``; a statistic that could not be computed fails), and one warning line
        with advice per failed check (``warnings``); ``ok`` when none fails."""
        diag = diag or self.diagnostics()
        ess_min = ESS_MIN_PER_CHAIN * self.chains
        flags = {}
        for n, d in diag.items():
            flags[n] = dict(
                rhat=self.chains > 1 and not (d["rhat"] is not None and d["rhat"] <= RHAT_MAX),
                ess_bulk=not (d["ess_bulk"] is not None and d["ess_bulk"] >= ess_min),
                ess_tail=not (d["ess_tail"] is not None and d["ess_tail"] >= ess_min))
        ndiv = int(self.divergent.sum())
        fmt = lambda v, f: "n/a" if v is None else format(v, f)
        warnings = []
        bad = [n for n in self.names if flags[n]["rhat"]]
        if bad:
            vals = ", ".join(f"{n} {fmt(diag[n]['rhat'], '.3f')}" for n in bad)
            warnings.append(
                f"r-hat above {RHAT_MAX:g} ({vals}): the chains have not mixed; run more "
                "warm-up and draws (--warmup, --draws), or sample in other coordinates "
                "(--reparam) or with a tighter --prior")
        for kind, what in (("ess_bulk", "bulk", ), ("ess_tail", "tail")):
            bad = [n for n in self.names if flags[n][kind]]
            if bad:
                vals = ", ".join(f"{n} {fmt(diag[n][kind], '.0f')}" for n in bad)
                use = "the mean and sd" if kind == "ess_bulk" else "the 5 % and 95 % quantiles"
                warnings.append(
                    f"{what} ESS below {ESS_MIN_PER_CHAIN} per chain, {ess_min} for "
                    f"{self.chains} chain(s) ({vals}): too few effective draws for {use}; "
                    "run more draws (--draws) or chains (--chains), or sample in other "
                    "coordinates (--reparam) or with a tighter --prior")
        if ndiv:
            warnings.append(
                f"{ndiv} divergent transition(s) after warm-up: the sampler may miss part of "
                "the posterior; raise --target-accept (e.g. 0.95) and --warmup, or sample in "
                "other coordinates (--reparam) or with a tighter --prior")
        return dict(
            thresholds=dict(rhat_max=RHAT_MAX, ess_min_per_chain=ESS_MIN_PER_CHAIN,
                            ess_bulk_min=ess_min, ess_tail_min=ess_min, divergences_max=0),
            flags=flags, divergences=ndiv > 0, warnings=warnings, ok=not warnings,
            rule="split rank-normalised r-hat <= 1.01 and bulk and tail ESS >= 100 per "
                 "chain (Vehtari et al. 2021, Bayesian Anal. 16, 667), no divergent "
                 "transition after warm-up")

    def draws_table(self) -> tuple[list, np.ndarray]:
        """``(columns, rows)`` of the draws CSV: chain, draw, the values, the unconstrained
        ``theta_<name>``, log density, acceptance statistic, divergent, leapfrog steps."""
        c, d, p = self.theta.shape
        cols = (["chain", "draw"] + list(self.names) + [f"theta_{n}" for n in self.names]
                + ["logdensity", "accept", "divergent", "n_leapfrog"])
        parts = [np.repeat(np.arange(c), d), np.tile(np.arange(d), c),
                 self.values.reshape(-1, p), self.theta.reshape(-1, p), self.logdensity.ravel(),
                 self.accept.ravel(), self.divergent.ravel().astype(int),
                 self.n_leapfrog.ravel()]
        if self.phi is not None:  # the sampler's own coordinates (reparametrised)
            cols += [f"phi_{n}" for n in self.reparam.get("coordinates", self.names)]
            parts.append(self.phi.reshape(-1, p))
        return cols, np.column_stack(parts)

    def summary(self) -> dict:
        """The ``posterior.json`` contract (see ``gasgrain sample --help``)."""
        diag = self.diagnostics()
        params = {}
        for k, n in enumerate(self.names):
            x = self.values[:, :, k].ravel()
            q5, q50, q95 = np.quantile(x, [0.05, 0.5, 0.95])
            d = dict(mean=float(x.mean()), sd=float(x.std(ddof=1)), q05=float(q5),
                     q50=float(q50), q95=float(q95), **diag[n],
                     theta_mean=float(self.theta[:, :, k].mean()),
                     theta_sd=float(self.theta[:, :, k].std(ddof=1)),
                     prior=self.priors[k].to_dict())
            if self.fit_values is not None:
                d["fit_value"] = float(self.fit_values[k])
                d["fit_stderr"] = float(self.fit_stderr[k])
            params[n] = d
        ess = min((v["ess_bulk"] for v in diag.values() if v["ess_bulk"] is not None),
                  default=None)
        rhats = [v["rhat"] for v in diag.values() if v["rhat"] is not None]
        samp = self.timing.get("sampling_s", float("nan"))
        return dict(
            names=list(self.names), params=params, algorithm=self.algorithm,
            chains=self.chains, draws=self.draws, warmup=self.warmup, seed=self.seed,
            divergences=int(self.divergent.sum()),
            divergences_warmup=int(self.counts.get("divergences_warmup", 0)),
            failed_solves=int(self.counts["failed_solves"]),
            outside_support=int(self.counts["outside_support"]),
            log_density_evaluations=int(self.counts["evaluations"]),
            forward_solves=int(self.counts["forward_solves"]),
            failed_solves_sampling=int(self.counts["failed_solves_sampling"]),
            step_size=self.step_size.tolist(), mean_accept=float(self.accept.mean()),
            mean_leapfrog_steps=float(self.n_leapfrog.mean()),
            wall_time_s=float(self.timing["wall_s"]), timing=dict(self.timing),
            ess_min=ess, ess_per_second=(float(ess / samp) if ess is not None and samp > 0
                                         else None),
            rhat_max=max(rhats) if rhats else None, diagnostics=self.checks(diag),
            reparam=self.reparam or dict(kind="none"),
            laplace=None if self.laplace_mean is None else dict(
                theta_mean=self.laplace_mean.tolist(), theta_cov=self.laplace_cov.tolist()),
        )


# ----------------------------------------------------------------------------------------------
# progress


class _Lines:
    """A stream for tqdm where stderr is not a terminal (a CI log, a file): each refresh
    becomes one line of its own instead of a carriage-return overwrite."""

    def __init__(self, stream):
        self._stream = stream
        self._last = None

    def write(self, text):
        for piece in str(text).replace("\r", "\n").split("\n"):
            piece = piece.strip()
            if piece and piece != self._last:
                self._stream.write(piece + "\n")
                self._last = piece

    def flush(self):
        self._stream.flush()


class _ProgressBar:
    """The sampler's progress on stderr (``tqdm``): one bar over warm-up and sampling
    (``total`` transitions, each one step of every chain), with the phase, the number of
    chains, the divergent transitions of the phase so far and tqdm's estimate of the time
    left. On a terminal it redraws at most twice a second; elsewhere (a CI log) it prints
    one line every 30 s and a last one at the end. ``GASGRAIN_PROGRESS=0`` turns it off."""

    TTY_INTERVAL_S = 0.5
    LOG_INTERVAL_S = 30.0

    def __init__(self, total: int, chains: int, enabled: bool = True):
        self._bar = None
        self._chains = int(chains)
        self._div = 0
        self._total = int(total)
        self._on = (bool(enabled) and total > 0
                    and os.environ.get("GASGRAIN_PROGRESS", "") != "0")

    def phase(self, name: str) -> None:
        """Start the phase ``name`` (the bar itself at the first phase)."""
        self._div = 0
        if not self._on:
            return
        if self._bar is None:
            from tqdm import tqdm

            tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
            try:  # a terminal that reports no width (a bare pty) gets a fixed one
                width = os.get_terminal_size(sys.stderr.fileno()).columns if tty else 0
            except (OSError, ValueError, AttributeError):
                width = 0
            self._bar = tqdm(
                total=self._total, desc=name, unit="step",
                postfix=self._text(), file=sys.stderr if tty else _Lines(sys.stderr),
                mininterval=self.TTY_INTERVAL_S if tty else self.LOG_INTERVAL_S,
                dynamic_ncols=width > 0, ncols=None if width > 0 else 100,
                nrows=None if width > 0 else 24, ascii=not tty, leave=True,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                           "[{elapsed}<{remaining}{postfix}]")
        else:
            self._bar.set_description_str(name, refresh=False)
            self._postfix()

    def _text(self) -> str:
        return f"{self._chains} chains, {self._div} divergent"

    def _postfix(self):
        self._bar.set_postfix_str(self._text(), refresh=False)

    def step(self, divergent: int = 0) -> None:
        """One transition of every chain; ``divergent``: how many of them diverged."""
        if self._bar is None:
            return
        if divergent:
            self._div += int(divergent)
            self._postfix()
        self._bar.update(1)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


# ----------------------------------------------------------------------------------------------
# driver


def _problem(ld, params, data, Y, z):
    r_model = np.asarray(ld.backend.observables(ld.model, params, Y, z)["r_over_d"])
    W = interpolation_matrix(r_model, data.r_over_d)
    return Problem(np.asarray(W), np.asarray(data.sqrtT_over_dU, dtype=float),
                   np.asarray(data.sigma, dtype=float))


def sample(model, params, data: MeasuredProfile, names, *, priors=(), chains: int = 4,
           draws: int = 1000, warmup: int = 500, seed: int = 0, algorithm: str = "nuts",
           max_doublings: int = 8, target_accept: float | None = None, dense: bool = True,
           fit=None, init_spread: float = 0.5, progress: bool = False,
           column: str = "sqrtT_over_dU", backend=None, reparam="auto",
           max_sampling_s: float | None = None) -> PosteriorResult:
    """Draw from the posterior of ``names`` given ``data`` (module docstring).

    Parameters
    ----------
    model, params : the cell (``params`` holds the fixed values)
    data : the measured profile
    names : sampled parameters (``k1`` expands to its four coefficients)
    priors : ``Prior`` objects or ``NAME=DIST(a, b)`` strings (default: flat in theta within
        :data:`inference.priors.DEFAULT_BOUNDS`)
    chains, draws, warmup, seed : chains must be a multiple of ``len(jax.devices())``
    algorithm : ``"nuts"`` or ``"rwm"`` (the random-walk baseline)
    max_doublings : NUTS tree depth limit (at most 2**max_doublings leapfrog steps)
    target_accept : step-size target (default 0.8 for NUTS, 0.234 for RWM)
    fit : a :class:`inference.fit.FitResult` of the same problem (else one is run), giving the
        initial positions, the initial mass matrix and the Laplace approximation
    init_spread : chains start at the fit's optimum plus ``init_spread`` times a Laplace draw
    backend : the forward model (default: the cell, 1D or 2D, depth-averaged profile)
    reparam : the sampling coordinates (:mod:`inference.reparam`): ``"auto"`` (default: the
        dissipation coordinates (u, v) when both ``rdiss_scale`` and ``e`` are sampled and
        the data's leading direction is a sum of the two rates, else none), ``"none"``,
        ``"dissipation"`` (``ValueError`` where it does not apply) or a
        :class:`~inference.reparam.Reparam`. The posterior is the same in every case.
    max_sampling_s : stop the sampling phase after this many seconds (fewer draws; for
        benchmarks that give two samplers the same wall time)
    """
    t_wall = time.perf_counter()
    names = expand_names(names)
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm={algorithm!r} must be one of {', '.join(ALGORITHMS)}")
    pri = priors_for(names, priors)
    nd = len(jax.devices())
    if chains < 1 or chains % nd:
        raise ValueError(f"chains={chains} must be a positive multiple of the {nd} device(s)")
    if draws < 2 or warmup < 0:
        raise ValueError("draws must be >= 2 and warmup >= 0")
    target = target_accept or (0.8 if algorithm == "nuts" else 0.234)
    if max_sampling_s is not None and jax.process_count() > 1:
        raise ValueError("max_sampling_s is for single-process runs (the processes would stop "
                         "at different draws)")
    backend = backend or forward.COUETTE
    if fit is None:
        from .fit import fit_profile

        fit = fit_profile(model, params, data, names, backend=backend, column=column)
    if fit.Y is None:
        raise RuntimeError("the least-squares fit that starts the chains did not converge")
    if isinstance(reparam, Reparam):
        rp, rp_note = reparam, ""
    else:
        rp, rp_note = choose_reparam(reparam, model, params, data, names, fit, priors=pri,
                                     backend=backend, column=column)
    ld = LogDensity(model, names, pri, column, backend, rp)
    th_hat, cov = laplace_from_fit(fit, names)
    supp = np.array([support(q) for q in pri])
    Y_fit, z_fit = np.asarray(fit.Y), np.asarray(fit.z)
    prob = _problem(ld, params, data, Y_fit, z_fit)
    inv_mass0 = _initial_metric(cov, pri, dense)
    # initial positions: optimum (moved inside the support) + a scaled Laplace draw
    margin = np.where(np.isfinite(supp[:, 1] - supp[:, 0]), 1e-3 * (supp[:, 1] - supp[:, 0]), 0)
    centre = np.clip(th_hat, supp[:, 0] + margin, supp[:, 1] - margin)
    rng = np.random.default_rng(seed)
    M = inv_mass0 if inv_mass0.ndim == 2 else np.diag(inv_mass0)
    L = np.linalg.cholesky(M + 1e-12 * np.eye(len(names)))
    th0 = centre + init_spread * rng.standard_normal((chains, len(names))) @ L.T
    th0 = np.clip(th0, supp[:, 0] + margin, supp[:, 1] - margin)
    # into the sampler's coordinates phi (the identity without a reparametrisation): the
    # metric by the Jacobian of theta -> phi at the optimum, then the map's own guess for the
    # coordinates the data do not determine (Reparam.initial), and the positions around it
    opt_phi = np.asarray(rp.from_theta(jnp.asarray(centre)))
    if rp.kind != "none":
        K = np.asarray(jax.jacfwd(rp.from_theta)(jnp.asarray(centre)))
        centre_phi, M = rp.initial(opt_phi, K @ M @ K.T)
        inv_mass0 = M if dense else np.diag(M).copy()
        L = np.linalg.cholesky(M + 1e-12 * np.eye(len(names)))
        th0 = centre_phi + init_spread * rng.standard_normal((chains, len(names))) @ L.T

    devices = tuple(jax.devices())
    mesh, new_fn, anchor_fn, step_fn, finish_fn = _programs(
        ld, algorithm, int(max_doublings), float(target), bool(dense), devices)
    rep = lambda t: _put(t, mesh, P())
    shc = lambda t: _put(t, mesh, P("chains"))
    params_r, prob_r = rep(params), rep(prob)
    tile = lambda a: np.broadcast_to(np.asarray(a), (chains,) + np.shape(a)).copy()
    step0 = 0.5 if algorithm == "nuts" else 2.38 / np.sqrt(len(names))
    chain_ids = shc(np.arange(chains, dtype=np.int32))
    scalar = lambda v, dt: jnp.asarray(v, dt)
    everyone = shc(np.ones(chains, dtype=bool))

    # compile first (timed apart), then start every chain with one solve at its position
    c0 = time.perf_counter()
    new_args = (shc(th0), shc(tile(Y_fit)), shc(tile(z_fit)), shc(tile(inv_mass0)),
                shc(np.full(chains, float(step0))))
    state = new_fn(*new_args)
    anchor_fn.lower(state, everyone, params_r, prob_r).compile()
    step_args = lambda i, st, we, warm: (state, chain_ids, scalar(i, jnp.int32),
                                         scalar(st, jnp.int32), scalar(we, bool),
                                         scalar(warm, bool), scalar(seed, jnp.uint32),
                                         params_r, prob_r)
    step_fn.lower(*step_args(0, 0, False, True)).compile()
    finish_fn.lower(state).compile()
    compile_s = time.perf_counter() - c0
    before = _counts()
    state, _ = anchor_fn(state, everyone, params_r, prob_r)
    lds = _gather(state.logdensity)
    if not np.all(np.isfinite(lds)):  # restart those chains at the optimum itself
        th0[~np.isfinite(lds)] = opt_phi
        state, _ = anchor_fn(new_fn(shc(th0), *new_args[1:]), everyone, params_r, prob_r)
        lds = _gather(state.logdensity)
        if not np.all(np.isfinite(lds)):
            raise RuntimeError("the log density is -inf at the least-squares optimum (the "
                               "solve failed or the optimum lies outside the prior's support)")
    sched = _schedule(warmup)
    n_anchor = [chains]
    bar = _ProgressBar(warmup + draws, chains,
                       enabled=bool(progress) and jax.process_index() == 0)

    def run(n, offset, warm, desc):
        nonlocal state
        rows, infos = [], []
        t_start = time.perf_counter()
        bar.phase(desc)
        for i in range(n):
            if (not warm and max_sampling_s is not None and i >= 2
                    and time.perf_counter() - t_start > max_sampling_s):
                break
            st, we = sched[i] if warm else (0, False)
            state, info = step_fn(*step_args(offset + i, st, we, warm))
            # the new position's converged state becomes the chain's warm start
            state, _ = anchor_fn(state, info.moved, params_r, prob_r)
            info = _gather(info)
            n_anchor[0] += int(info.moved.sum())
            if warm:
                infos.append(info.divergent)
            else:
                rows.append(_gather((state.theta, state.logdensity)))
                infos.append(info)
            bar.step(int(np.sum(info.divergent)))
        return rows, infos

    try:
        t0 = time.perf_counter()
        _, winfo = run(warmup, 0, True, "warm-up")
        if warmup:
            state = finish_fn(state)
        jax.block_until_ready(state.theta)
        t1 = time.perf_counter()
        mid = _counts()
        rows, infos = run(draws, warmup, False, "sampling")
        t2 = time.perf_counter()
    finally:
        bar.close()
    after = _counts()
    phi = np.stack([r[0] for r in rows], axis=1)
    theta = np.asarray(rp.to_theta(jnp.asarray(phi)))
    lden = np.stack([r[1] for r in rows], axis=1)
    acc = np.stack([i.accept for i in infos], axis=1)
    div = np.stack([i.divergent for i in infos], axis=1)
    nlf = np.stack([i.n_leapfrog for i in infos], axis=1)
    values = np.asarray(from_unconstrained(names, theta))
    delta = {k: int(_allsum(np.array(after[k] - before[k]))) for k in after}
    delta_s = {k: int(_allsum(np.array(after[k] - mid[k]))) for k in after}
    counts = dict(delta, state_solves=n_anchor[0],
                  forward_solves=delta["evaluations"] - delta["outside_support"],
                  failed_solves_sampling=delta_s["failed_solves"],
                  divergences_warmup=int(sum(np.sum(w) for w in winfo)))
    fin = _gather(state)
    timing = dict(compile_s=compile_s, warmup_s=t1 - t0, sampling_s=t2 - t1,
                  wall_s=time.perf_counter() - t_wall)
    return PosteriorResult(
        names=names, priors=pri, algorithm=algorithm, theta=theta, values=values,
        logdensity=lden, accept=acc, divergent=div, n_leapfrog=nlf, step_size=fin.step_size,
        inv_mass=fin.inv_mass, counts=counts, timing=timing, seed=int(seed), warmup=int(warmup),
        laplace_mean=th_hat, laplace_cov=cov, fit_values=np.asarray(fit.values),
        fit_stderr=np.asarray(fit.stderr), state=(Y_fit, z_fit),
        phi=None if rp.kind == "none" else phi,
        reparam=dict(rp.to_dict(names), **({"note": rp_note} if rp_note else {})))


def log_density_at(model, params, data: MeasuredProfile, names, thetas, state, *, priors=(),
                   chains: int = 4, dense: bool = True, column: str = "sqrtT_over_dU",
                   backend=forward.COUETTE_1D):
    """Log posterior, its gradient and the solve flag at the points ``thetas`` (n, p), each
    solved warm from ``state = (Y, z)``, ``chains`` at a time by the sampler's own compiled
    programs (so no extra compilation when ``chains`` matches a run). A failed solve gives
    ``-inf`` and a zero gradient. Returns ``(values, grads, ok)``."""
    names = expand_names(names)
    pri = priors_for(names, priors)
    ld = LogDensity(model, names, pri, column, backend)
    devices = tuple(jax.devices())
    mesh, new_fn, anchor_fn, _, _ = _programs(ld, "nuts", 8, 0.8, bool(dense), devices)
    Y0, z0 = (np.asarray(a) for a in state)
    prob = _problem(ld, params, data, Y0, z0)
    rep = lambda t: _put(t, mesh, P())
    shc = lambda t: _put(t, mesh, P("chains"))
    params_r, prob_r = rep(params), rep(prob)
    p = len(names)
    tile = lambda a: np.broadcast_to(np.asarray(a), (chains,) + np.shape(a)).copy()
    eye = np.eye(p) if dense else np.ones(p)
    thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
    vals, grads, oks = [], [], []
    for s0 in range(0, thetas.shape[0], chains):
        idx = np.minimum(np.arange(s0, s0 + chains), thetas.shape[0] - 1)
        c = new_fn(shc(thetas[idx]), shc(tile(Y0)), shc(tile(z0)), shc(tile(eye)),
                   shc(np.full(chains, 0.5)))
        c, ok = anchor_fn(c, shc(np.ones(chains, dtype=bool)), params_r, prob_r)
        v, g, ok = _gather((c.logdensity, c.grad, ok))
        k = min(chains, thetas.shape[0] - s0)
        vals.append(v[:k])
        grads.append(g[:k])
        oks.append(ok[:k] & np.isfinite(v[:k]))
    return np.concatenate(vals), np.concatenate(grads), np.concatenate(oks)


def _schedule(warmup: int):
    if warmup <= 0:
        return []
    from blackjax.adaptation.staged_adaptation import build_schedule

    return [(int(a), bool(b)) for a, b in np.asarray(build_schedule(warmup))]


# ----------------------------------------------------------------------------------------------
# posterior predictive


@functools.lru_cache(maxsize=8)
def _profile_batch(ld: LogDensity):
    def one(theta, params, Y0, z0):
        Y, z, ok = ld.solve(params, theta, Y0, z0)
        y = ld.backend.observables(ld.model, ld.params_at(params, theta), Y, z)[ld.column]
        return y, ok, Y, z

    return compilation.jit(
        lambda th, params, Y0, z0: jax.lax.map(lambda t: one(t, params, Y0, z0), th))


@functools.lru_cache(maxsize=8)
def _observed(ld: LogDensity):
    return compilation.jit(
        lambda params, Y, z: ld.backend.observables(ld.model, params, Y, z)[ld.column])


def _profiles_2d(ld: LogDensity, th, params, Y0, z0):
    """2D: each draw solved by the compiled solver of ``gasgrain solve`` (the one the fit
    already compiled), warm from the fit's state, so no second 2D Newton loop is compiled."""
    ys, oks, Ys, zs = [], [], [], []
    for t in th:
        p = ld.params_at(params, jnp.asarray(t))
        sol = couette.solve_couette(ld.model, p, jnp.asarray(Y0), jnp.asarray(z0))
        y = np.asarray(_observed(ld)(p, sol.Y, sol.z))
        oks.append(bool(forward._successful(sol)) and bool(np.all(np.isfinite(y))))
        ys.append(y)
        Ys.append(np.asarray(sol.Y))
        zs.append(np.asarray(sol.z))
    return np.stack(ys), np.array(oks), np.stack(Ys), np.stack(zs)


def predictive(result: PosteriorResult, model, params, data: MeasuredProfile, *,
               n: int = 200, seed: int = 0, column: str = "sqrtT_over_dU",
               backend=forward.COUETTE_1D) -> dict:
    """Posterior-predictive band of the profile over ``n`` draws (evenly thinned).

    Each draw is solved warm from the fit's state. Returns ``r_model``, the model profile
    quantiles ``model_q05/q50/q95`` at the cell centres, at the data positions the same for
    the model (``data_model_q*``) and for a replicated measurement (model plus
    :math:`\\sigma_i \\xi_i`, ``data_pred_q*``), and ``failed`` (draws whose solve failed).
    The draws themselves: ``index`` (``(k, 2)``: chain and draw of each solved draw),
    ``theta`` (their unconstrained values), ``Y``/``z`` (their converged states),
    ``data_model`` and ``data_replicated`` (``(k, m)``, at the data positions).
    """
    ld = LogDensity(model, tuple(result.names), tuple(result.priors), column, backend)
    th = result.theta.reshape(-1, result.theta.shape[-1])
    idx = np.unique(np.linspace(0, th.shape[0] - 1, min(n, th.shape[0])).astype(int))
    Y0, z0 = result.state
    if getattr(model, "nz", 0):
        ys, ok, Ys, zs = _profiles_2d(ld, th[idx], params, Y0, z0)
    else:
        ys, ok, Ys, zs = _profile_batch(ld)(jnp.asarray(th[idx]), params, jnp.asarray(Y0),
                                            jnp.asarray(z0))
    ok = np.asarray(ok)
    ys, Ys, zs = (np.asarray(a)[ok] for a in (ys, Ys, zs))
    r_model = np.asarray(backend.observables(model, params, jnp.asarray(Y0),
                                             jnp.asarray(z0))["r_over_d"])
    W = interpolation_matrix(r_model, data.r_over_d)
    yd = ys @ W.T
    rng = np.random.default_rng(seed)
    rep = yd + np.asarray(data.sigma)[None, :] * rng.standard_normal(yd.shape)
    q = lambda a: np.quantile(a, [0.05, 0.5, 0.95], axis=0)
    m, dm, dp = q(ys), q(yd), q(rep)
    kept = idx[ok]
    return dict(r_model=r_model, model_q05=m[0], model_q50=m[1], model_q95=m[2],
                data_model_q05=dm[0], data_model_q50=dm[1], data_model_q95=dm[2],
                data_pred_q05=dp[0], data_pred_q50=dp[1], data_pred_q95=dp[2],
                n_draws=int(ok.sum()), failed=int((~ok).sum()),
                index=np.column_stack(np.divmod(kept, result.draws)), theta=th[kept],
                Y=Ys, z=zs, data_model=yd, data_replicated=rep)


# ----------------------------------------------------------------------------------------------
# validity of the draws' states


def start_validity(scene, model, params, fit, names):
    """The validity (:class:`gasgrain.scenes.validity.Validity`) of the state the chains
    start from: the least-squares fit's state ``(fit.Y, fit.z)`` at its values."""
    from .forward import state_validity

    p = set_values(params, tuple(names), jnp.asarray(np.asarray(fit.values, dtype=float)))
    return state_validity(scene, model, p, np.asarray(fit.Y), np.asarray(fit.z))


def draws_validity(scene, model, params, result: PosteriorResult, band: dict) -> dict:
    """Per validity criterion, the share of the posterior's draws whose state violates it.

    Evaluated on the draws :func:`predictive` solved (``band``: evenly thinned over every
    chain, each solved warm from the least-squares state), with the criteria of ``gasgrain
    solve`` (:func:`inference.forward.state_validity`: the same post-processing and
    :func:`gasgrain.scenes.validity.assess_scene`, each draw judged with its own parameter
    values). Returns ``draws_evaluated``, ``draws_total``, ``selection`` (how they were
    chosen), ``share_violated`` (criterion -> fraction of the evaluated draws),
    ``any_violated`` (the fraction violating at least one criterion) and ``geometry_notes``
    (properties of the cell's geometry, the same for every draw: never counted as a
    violation)."""
    from gasgrain.scenes import validity as _v

    from .forward import state_validity

    criteria = [c for c in _v.CRITERIA if c not in _v.GEOMETRY_CRITERIA]
    names = tuple(result.names)
    counts = dict.fromkeys(criteria, 0)
    n_any, notes = 0, []
    for th, Y, z in zip(band["theta"], band["Y"], band["z"]):
        vals = from_unconstrained(names, jnp.asarray(th))
        v = state_validity(scene, model, set_values(params, names, vals), Y, z)
        crit = v.block["criteria"]
        bad = [c for c in criteria if crit[c]["violated"]]
        for c in bad:
            counts[c] += 1
        n_any += bool(bad)
        for line in v.block.get("geometry_notes", []):
            if line not in notes:
                notes.append(line)
    n = len(band["theta"])
    share = {c: (counts[c] / n if n else None) for c in criteria}
    return dict(
        draws_evaluated=n, draws_total=int(result.chains * result.draws),
        selection=("the draws of the predictive band: evenly thinned over every chain, each "
                   "solved warm from the least-squares state (--predictive-draws)"),
        share_violated=share, any_violated=(n_any / n if n else None),
        geometry_notes=notes)


# ----------------------------------------------------------------------------------------------
# ArviZ InferenceData


def _arviz():
    """``arviz`` (imported without its import-time FutureWarning), or None if missing."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import arviz
    except ImportError:
        return None
    return arviz


def _netcdf_engine() -> str | None:
    import importlib.util

    for engine, module in (("h5netcdf", "h5netcdf"), ("netcdf4", "netCDF4")):
        if importlib.util.find_spec(module) is not None:
            return engine
    return None


ARVIZ_MISSING = ("posterior.nc (ArviZ InferenceData) not written: it needs the optional "
                 "extra, pip install 'gasgrain[arviz]' (arviz and h5netcdf)")


def inference_data(result: PosteriorResult, data: MeasuredProfile | None = None,
                   band: dict | None = None, attrs: dict | None = None):
    """The draws as an ArviZ ``InferenceData``: ``posterior`` (one variable per parameter,
    its value, dims ``chain, draw``), ``sample_stats`` (``diverging``, ``lp`` the log
    posterior density in the sampler's coordinates, ``acceptance_rate``, ``n_steps``
    leapfrog steps, ``step_size``), and with ``data`` ``observed_data`` (``sqrtT_over_dU``,
    dim ``point``) and ``constant_data`` (``r_over_d``, ``sigma``); with ``band``
    (:func:`predictive`) ``posterior_predictive``: the replicated measurement of the draws
    the band solved, as one chain (``attrs`` ``source_chain``/``source_draw`` give each
    one's chain and draw in ``posterior``). ``None`` if ArviZ is not installed."""
    az = _arviz()
    if az is None:
        return None
    c, d, _ = result.values.shape
    post = {n: np.asarray(result.values[:, :, k]) for k, n in enumerate(result.names)}
    stats = dict(diverging=np.asarray(result.divergent, dtype=bool),
                 lp=np.asarray(result.logdensity, dtype=float),
                 acceptance_rate=np.asarray(result.accept, dtype=float),
                 n_steps=np.asarray(result.n_leapfrog),
                 step_size=np.broadcast_to(np.asarray(result.step_size, float)[:, None],
                                           (c, d)).copy())
    kw, dims = {}, {}
    if data is not None:
        kw["observed_data"] = {"sqrtT_over_dU": np.asarray(data.sqrtT_over_dU, float)}
        kw["constant_data"] = {"r_over_d": np.asarray(data.r_over_d, float),
                               "sigma": np.asarray(data.sigma, float)}
        dims = {k: ["point"] for k in ("sqrtT_over_dU", "r_over_d", "sigma")}
        if band is not None and band.get("n_draws"):
            kw["posterior_predictive"] = {
                "sqrtT_over_dU": np.asarray(band["data_replicated"], float)[None]}
    import blackjax

    meta = dict(inference_library="blackjax", inference_library_version=blackjax.__version__,
                sampler=result.algorithm, warmup=int(result.warmup), seed=int(result.seed),
                units="parameters dimensionless; sqrtT_over_dU = sqrt(T)/dU; r_over_d = r/d")
    meta.update(attrs or {})
    import warnings

    with warnings.catch_warnings():  # e.g. "more chains than draws": the shapes are right
        warnings.simplefilter("ignore")
        idata = az.from_dict(posterior=post, sample_stats=stats, dims=dims, attrs=meta, **kw)
    idata.posterior.attrs.update(meta)
    if "posterior_predictive" in kw:
        pp = idata.posterior_predictive
        pp.attrs.update(
            source_chain=np.asarray(band["index"][:, 0], dtype=np.int64),
            source_draw=np.asarray(band["index"][:, 1], dtype=np.int64),
            note="replicated measurements (model + sigma * N(0, 1)) of the draws the "
                 "predictive band solved, evenly thinned over every chain, as one chain")
    return idata


def arviz_available() -> bool:
    """Whether :func:`write_netcdf` can write: ArviZ and a NetCDF backend are installed."""
    import importlib.util

    return importlib.util.find_spec("arviz") is not None and _netcdf_engine() is not None


def write_netcdf(result: PosteriorResult, path, data=None, band=None, attrs=None) -> dict:
    """Write :func:`inference_data` to ``path`` (NetCDF 4 through h5netcdf or netCDF4).
    Returns ``{"written": bool, "engine": ..., "note": ...}`` for ``posterior.json``; writes
    nothing (``written`` False, a note saying how to get the file) when ArviZ or a NetCDF
    backend is missing."""
    engine = _netcdf_engine()
    idata = inference_data(result, data, band, attrs) if engine else None
    if idata is None:
        return dict(written=False, engine=None, note=ARVIZ_MISSING)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        idata.to_netcdf(str(path), engine=engine)
    az = _arviz()
    groups = list(idata.groups())
    return dict(written=True, engine=engine, arviz_version=az.__version__, groups=groups,
                note="ArviZ InferenceData: az.from_netcdf('posterior.nc')")
