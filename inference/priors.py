r"""Priors of the posterior sampler, as log densities in the unconstrained coordinates.

The sampler (:mod:`inference.posterior`) moves in the fit's unconstrained coordinates
:math:`\vartheta` (:mod:`inference.parameters`: logit for ``e``/``e_w``, log for
``rdiss_scale``/``stokes``, identity otherwise). A prior is stated for the parameter *value*
:math:`v` and carried to :math:`\vartheta` with the Jacobian of the transform,

.. math::

    \ln p_\vartheta(\vartheta) = \ln p_v(v(\vartheta)) + \ln \left|\frac{dv}{d\vartheta}\right|,
    \qquad \frac{dv}{d\vartheta} = v(1-v),\ v\ \text{or}\ 1

(change of variables; e.g. Gelman et al. 2013, *Bayesian Data Analysis*, 3rd ed., §1.8).
Additive constants are dropped. The priors (``--prior NAME=DIST(args)`` on the command line):

====================  =======================================================================
``flat``              the **default**: flat in :math:`\vartheta` between the stated physical
                      bounds of :data:`DEFAULT_BOUNDS` (or ``flat(lo, hi)``, bounds on the
                      value). For ``rdiss_scale`` this is log-uniform in the value, for ``e``
                      flat in logit e; zero density outside the bounds.
``lognormal(m, s)``   :math:`\ln v \sim N(m, s^2)` (positive parameters only)
``normal(m, s)``      :math:`v \sim N(m, s^2)`, restricted to the parameter's domain
``uniform(a, b)``     flat in the *value* on :math:`[a, b]` inside the domain
====================  =======================================================================

Every prior has a support :math:`[\vartheta_{lo}, \vartheta_{hi}]` (possibly infinite); outside
it the log density is :math:`-\infty` (the sampler rejects such proposals and counts them).
"""

from __future__ import annotations

import dataclasses
import math
import re

import jax.numpy as jnp
import numpy as np

from .parameters import TRANSFORMS, _DOMAIN, resolve_name


__all__ = ["DEFAULT_BOUNDS", "Prior", "default_prior", "parse_prior", "priors_for",
           "log_prior", "support"]

#: stated physical bounds of the default flat prior (on the value; flat in theta between them)
DEFAULT_BOUNDS = {
    "rdiss_scale": (1e-2, 1e2),  # R_diss within a factor 100 of Sangani et al. (1996)
    "stokes": (1.0, 1e5),  # St >~ 1, the range of Sangani et al. (1996)
    "e": (0.2, 0.999), "e_w": (0.2, 0.999),  # measured restitutions of real spheres
    "e_sw": (0.2, 0.999),  # the flat side walls of the 2D cell, likewise
    "mu_f": (0.0, 1.0), "mu_w": (0.0, 1.0), "mu_sw": (0.0, 1.0),
    "beta0": (-1.0, 1.0), "beta0_w": (-1.0, 1.0), "beta0_sw": (-1.0, 1.0),
    "side_speed": (-10.0, 10.0),
    "nu_mean": (0.005, 0.55),
    "inner_speed": (-10.0, 10.0), "outer_speed": (-10.0, 10.0),
    "log_eps_m": (-10.0, 0.0),
    "k1_0": (0.0, 10.0), "k1_1": (-20.0, 20.0), "k1_2": (-50.0, 50.0), "k1_3": (-100.0, 100.0),
}

KINDS = ("flat", "lognormal", "normal", "uniform")
_NARGS = {"flat": 2, "lognormal": 2, "normal": 2, "uniform": 2}


@dataclasses.dataclass(frozen=True)
class Prior:
    """One parameter's prior: ``kind`` in :data:`KINDS` and its two arguments."""

    name: str
    kind: str
    a: float
    b: float

    def describe(self) -> str:
        if self.kind == "flat":
            return (f"flat in the unconstrained coordinate ({TRANSFORMS[self.name]}) for "
                    f"{self.a:g} <= {self.name} <= {self.b:g}")
        return f"{self.kind}({self.a:g}, {self.b:g}) on the value of {self.name}"

    def to_dict(self) -> dict:
        return dict(kind=self.kind, args=[self.a, self.b], transform=TRANSFORMS[self.name],
                    description=self.describe())


def default_prior(name: str) -> Prior:
    """The default prior of ``name``: flat in theta within :data:`DEFAULT_BOUNDS`."""
    lo, hi = DEFAULT_BOUNDS[name]
    return Prior(name, "flat", float(lo), float(hi))


def _check(prior: Prior) -> Prior:
    n, k, a, b = prior.name, prior.kind, prior.a, prior.b
    lo, hi = _DOMAIN.get(n, (-math.inf, math.inf))
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"prior {n}={k}({a:g}, {b:g}): arguments must be finite")
    if k in ("flat", "uniform"):
        if not a < b:
            raise ValueError(f"prior {n}={k}({a:g}, {b:g}): needs lower < upper")
        if a < lo or b > hi or (TRANSFORMS[n] != "identity" and (a <= lo or b >= hi)):
            raise ValueError(f"prior {n}={k}({a:g}, {b:g}): bounds must lie inside the domain "
                             f"({lo:g}, {hi:g}) of {n}")
    elif b <= 0:
        raise ValueError(f"prior {n}={k}({a:g}, {b:g}): the scale (second argument) must be > 0")
    if k == "lognormal" and lo < 0:
        raise ValueError(f"prior {n}=lognormal: {n} can be negative; use normal or uniform")
    return prior


#: a decimal number (no nan, inf, hexadecimal or digit separators; overflow is caught by _check)
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_PATTERN = re.compile(r"^\s*([A-Za-z_][\w.]*)\s*=\s*([a-z]+)\s*\(([^()]*)\)\s*$")


def parse_prior(text: str) -> Prior:
    """``NAME=DIST(a, b)`` -> :class:`Prior`; ``ValueError`` naming what is wrong."""
    m = _PATTERN.match(str(text))
    if not m:
        raise ValueError(f"prior {text!r}: must look like NAME=DIST(a, b) with DIST one of "
                         f"{', '.join(KINDS)}, e.g. rdiss_scale=lognormal(0, 1)")
    raw, kind, args = m.groups()
    name = resolve_name(raw)
    if name == "k1":
        raise ValueError(f"prior {text!r}: give one coefficient (k1_0 ... k1_3)")
    if kind not in KINDS:
        raise ValueError(f"prior {text!r}: unknown distribution '{kind}' "
                         f"(allowed: {', '.join(KINDS)})")
    parts = [x.strip() for x in args.split(",")] if args.strip() else []
    if not all(_NUMBER.fullmatch(x) for x in parts):
        raise ValueError(f"prior {text!r}: arguments must be decimal numbers such as 0.5 or "
                         "1e-3")
    vals = [float(x) for x in parts]
    for x, v in zip(parts, vals):
        if not math.isfinite(v):
            raise ValueError(f"prior {text!r}: {x} overflows a float64 (arguments must be "
                             "finite)")
    if len(vals) != _NARGS[kind]:
        raise ValueError(f"prior {text!r}: {kind} takes {_NARGS[kind]} arguments")
    return _check(Prior(name, kind, *vals))


def priors_for(names, given=()) -> tuple[Prior, ...]:
    """One prior per name (in order): the given ones, else :func:`default_prior`.

    ``given`` is a sequence of :class:`Prior` or ``NAME=DIST(args)`` strings; a prior for a
    parameter that is not sampled, or two priors for one parameter, is a ``ValueError``.
    """
    out = {}
    for g in given:
        p = parse_prior(g) if isinstance(g, str) else _check(g)
        if p.name not in names:
            raise ValueError(f"prior for {p.name}: not a sampled parameter ({', '.join(names)})")
        if p.name in out:
            raise ValueError(f"prior for {p.name} is given twice")
        out[p.name] = p
    return tuple(out.get(n) or default_prior(n) for n in names)


def support(prior: Prior) -> tuple[float, float]:
    """``(theta_lo, theta_hi)`` where the prior density is positive (may be infinite)."""
    if prior.kind in ("flat", "uniform"):
        t = TRANSFORMS[prior.name]
        f = ((lambda v: math.log(v) - math.log1p(-v)) if t == "logit" else math.log
             if t == "log" else float)
        return float(f(prior.a)), float(f(prior.b))
    return -math.inf, math.inf


def log_prior(priors, theta) -> jnp.ndarray:
    r""":math:`\ln p(\vartheta)` (module docstring) of ``theta`` (last axis = parameters),
    :math:`-\infty` outside the support; differentiable inside."""
    theta = jnp.asarray(theta)
    total = jnp.zeros(theta.shape[:-1])
    for j, p in enumerate(priors):
        x = theta[..., j]
        t = TRANSFORMS[p.name]
        if t == "logit":
            v = jnp.exp(-jnp.logaddexp(0.0, -x))  # sigmoid, accurate in the tails
            log_jac = -jnp.logaddexp(0.0, -x) - jnp.logaddexp(0.0, x)  # ln v(1-v)
        elif t == "log":
            v, log_jac = jnp.exp(x), x
        else:
            v, log_jac = x, jnp.zeros_like(x)
        if p.kind == "flat":
            lp = jnp.zeros_like(x)
        elif p.kind == "uniform":
            lp = log_jac
        elif p.kind == "normal":
            lp = -0.5 * ((v - p.a) / p.b) ** 2 + log_jac
        else:  # lognormal: ln v ~ N(a, b^2); density in v is N(ln v)/v
            lv = jnp.log(v)
            lp = -0.5 * ((lv - p.a) / p.b) ** 2 - lv + log_jac
        lo, hi = support(p)
        inside = (x >= lo) & (x <= hi)
        total = total + jnp.where(inside, lp, -jnp.inf)
    return total
