r"""Maxwellian collision averages at a wall (private machinery for ``bumpy`` and ``flat``).

Conventions (docs/physics.md §6, all [R] unless stated)
--------------------------------------------------
Wall frame; ``x`` = slip direction, ``y`` = wall normal pointing into the flow, ``z`` = the
third direction. The velocity of a particle at the contact surface is Maxwellian with mean
``(v, 0, 0)`` and variance ``T`` per component. Everything below is written with ``T = 1``:
velocities are in units of :math:`\sqrt{T}`, so the slip enters only through
:math:`\xi = v/\sqrt{T}`, and the averages are per unit :math:`n m T` (forces) or
:math:`n m T^{3/2}` (energy rates), with ``n`` the number density at contact (the common
factor cancels in the ratios).

A contact normal (bump centre to particle centre) lies in the ``x``-``y`` plane at angle
:math:`\psi` from the wall normal, :math:`\mathbf k = (-\sin\psi, \cos\psi, 0)`. The particle
approaches with normal speed :math:`w = -\mathbf c\cdot\mathbf k \sim N(a, 1)`,
:math:`a = \xi\sin\psi`; its tangential contact velocity has an in-plane component
:math:`g_1 = \mathbf c\cdot\mathbf t_1 \sim N(b, 1)`, :math:`b = \xi\cos\psi`,
:math:`\mathbf t_1 = (\cos\psi, \sin\psi, 0)`, and an out-of-plane component
:math:`g_2 = c_z \sim N(0, 1)`; ``w``, ``g1``, ``g2`` are independent. That is the contact
velocity of the ``"translational_only"`` model (spin neglected). With
``"spin_fluctuation"`` (docs/physics.md §6.5) the spin part
:math:`-\tfrac d2\boldsymbol\omega\times\mathbf k` (zero mean, Maxwellian of rotational
temperature :math:`\Theta`) adds to :math:`(g_1, g_2)` an independent Gaussian of variance
:math:`\tfrac52\Theta/T`, i.e. :math:`(g_1, g_2)` has spread ``s`` per component,
:math:`s^2 = 1 + \tfrac52\Theta/T`, and ``w`` is unchanged (:func:`wall_average`).

Per collision (mass ``m``), the impulse on the particle is
:math:`m(1+e)w\,\mathbf k - m\,m_t\,\hat{\mathbf g}_t` with tangential impulse per unit mass
:math:`m_t = \min(\alpha|g_t|,\ \mu(1+e)w)`, :math:`\alpha = \tfrac27(1+\beta_0)`: sticking
(:math:`\alpha|g_t|\le\mu(1+e)w`, the ``(7/2) mu (1+e) c_n/(1+beta0)`` threshold of
docs/physics.md §6.1) or Coulomb sliding. The kinetic energy (translation + rotation) lost
per collision is
:math:`\tfrac12 m(1-e^2)w^2 + m(m_t|g_t| - \tfrac74 m_t^2)`; the tangential part is
:math:`\tfrac12 m_\mathrm{eff}(1-\beta_0^2)|g_t|^2` when sticking and
:math:`J_t|g_t| - J_t^2/(2m_\mathrm{eff})` when sliding, :math:`m_\mathrm{eff} = \tfrac27 m`,
:math:`J_t = m\,m_t` (the two agree on the switch, so the loss is continuous).

Collision rate per unit area and per unit normal-velocity interval is :math:`n w H(w)`, so
with a mean over the accessible contact angles written as an overbar:

.. math::
    N = \overline{(1+e)E_2\cos\psi - \sin\psi\,\langle w H m_t g_1/|g|\rangle},\quad
    S = \overline{(1+e)E_2\sin\psi + \cos\psi\,\langle w H m_t g_1/|g|\rangle},

    D = \overline{\tfrac12(1-e^2)E_3 + \langle w H (m_t|g| - \tfrac74 m_t^2)\rangle},

where :math:`E_k(a) = \langle w^k H(w)\rangle`. The ``w``-average of the frictional terms is
done in closed form (truncated Gaussian moments, split exactly at the stick/slip switch
:math:`w^* = \alpha|g|/(\mu(1+e))`), and so is the angle of :math:`g_t` (Bessel functions).
The integrand left for the Gauss–Legendre quadrature in :math:`|g_t|` is therefore smooth, and
the result is differentiable in every parameter without any smoothing of the switch (the
switch only moves the split point of an integral whose integrand is continuous there). The
``psi`` mean uses Gauss–Legendre nodes on ``[0, 1]`` scaled by ``theta_b`` and evaluated at
:math:`\pm\psi`.

Cost: ``B x 2 x n_psi x n_r`` evaluations of a few ``erf``/``exp``/Bessel calls per call with
friction (about 1.5e3 per wall face at the defaults), ``B x n_psi`` without.

Compile time (the frictional path is the costly one). XLA:CPU compiles every fused kernel
as its own LLVM module (some 40 ms each on 2 cores, more with transcendental functions), so
what counts is the number of kernels, more than the number of ops. Hence: compact Bessel fits
(:mod:`._bessel`), ``1 - erf`` rather than ``erfc`` (one op instead of ~180), one reduction
for all the ``psi`` means, and, for derivatives, the hand-written JVP of :func:`friction_sums`
inside the elementwise ``custom_jvp`` of :func:`wall_ratios` (:func:`elementwise_jvp`): every
outer ``jvp``/``vjp``/``linearize`` compiles one forward pass over one-hot tangents, instead
of transforming the quadrature op by op. Measured on the Couette call pattern (2 faces, CPU
time of XLA compilation, 2 loaded cores): value + jacfwd + vjp + linearize/vmap 17.8 s before,
4.4 s after; values and derivatives equal to 2e-13.

Run time. The frictional quadrature is most of the cost of a Couette residual (2D cell
64 x 16: 2.8 of 2.9 ms per residual evaluation, 36 bumpy and 132 flat wall faces). Its node
sums are therefore reduced row by row (:func:`friction_sums`: every node value computed once),
and the partials of :func:`elementwise_jvp` are computed with the values shared between the
directions: residual 3.3 -> 1.4 ms, its JVP 7.4 -> 2.1 ms on that cell.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jax.scipy.special import erf

from ._bessel import _rice_all


_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)
# Normal speeds above W_CAP (in units of sqrt(T)) never matter for |xi| <= ~900.
W_CAP = 1.0e3
_RICE_HALF_WIDTH = 9.0


@functools.lru_cache(maxsize=None)
def legendre_unit(n: int):
    """Gauss–Legendre nodes and weights on [0, 1] (weights sum to 1)."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    return 0.5 * (x + 1.0), 0.5 * w


def phi(z):
    """Standard normal density."""
    return _INV_SQRT_2PI * jnp.exp(-0.5 * z * z)


def e2_odd(a):
    r""":math:`E_2(a) - E_2(-a) = (a^2+1)\,\mathrm{erf}(a/\sqrt2) + 2a\varphi(a)` (exactly odd)."""
    return (a * a + 1.0) * erf(a / np.sqrt(2.0)) + 2.0 * a * phi(a)


def e3_even(a):
    r""":math:`E_3(a) + E_3(-a) = (a^3+3a)\,\mathrm{erf}(a/\sqrt2) + 2(a^2+2)\varphi(a)`."""
    return (a * a * a + 3.0 * a) * erf(a / np.sqrt(2.0)) + 2.0 * (a * a + 2.0) * phi(a)


def upper_moments(h, a):
    r""":math:`U_k = \int_h^\infty w^k \varphi(w - a)\,dw` for k = 0..3 (unit variance).

    Returns ``(U0, U1, U2, U3, phi(h - a))``. Derivative used by :func:`friction_terms`:
    :math:`\partial_a U_k = k U_{k-1} + h^k\varphi(h - a)` (shift ``w = a + z``).
    """
    z = h - a
    # = ndtr(-z). 1 - erf rather than erfc: XLA expands f64 erfc into ~180 ops (compile time),
    # erf is one op; the absolute error (< 3e-16) is what matters, every U_k enters sums
    # of O(1 + a^2) terms.
    q0 = 0.5 - 0.5 * erf(z / np.sqrt(2.0))
    pz = phi(z)
    j2 = q0 + z * pz
    j3 = (z * z + 2.0) * pz
    u1 = a * q0 + pz
    u2 = a * a * q0 + 2.0 * a * pz + j2
    u3 = a * a * a * q0 + 3.0 * a * a * pz + 3.0 * a * j2 + j3
    return q0, u1, u2, u3, pz


def friction_terms(a, b, e, mu, beta0, n_r):
    r"""Frictional contributions at one contact angle, averaged over the Maxwellian.

    Parameters
    ----------
    a, b : arrays, same shape
        Mean normal approach speed and mean in-plane tangential velocity [sqrt(T)].
    e, mu, beta0 : arrays of the same shape as ``a`` (or broadcastable, same rank)
        Normal restitution, Coulomb friction, tangential restitution of sticking contacts.
    n_r : int
        Gauss–Legendre nodes in the tangential speed :math:`r = |g_t|`.

    Returns
    -------
    (ft, dt) : arrays shaped like ``a``
        :math:`\langle w H(w)\, m_t g_1/|g|\rangle` and
        :math:`\langle w H(w)(m_t|g| - \tfrac74 m_t^2)\rangle`.

    Notes
    -----
    In polar coordinates :math:`(r, \varphi)` of :math:`g_t = (g_1, g_2)` the angle is
    integrated in closed form: the density of :math:`r` is Rice,
    :math:`r e^{-(r^2+b^2)/2} I_0(rb)`, and :math:`\langle\cos\varphi\,|\,r\rangle = I_1/I_0`
    (:mod:`gasgrain.walls._bessel`). The
    normal speed is integrated in closed form as well (moments of the truncated Gaussian on
    :math:`[0, w^*]` = sliding and :math:`[w^*, \infty)` = sticking,
    :math:`w^* = \alpha r/(\mu(1+e))`). What is left, a smooth (analytic) function of ``r``,
    is integrated with Gauss–Legendre on
    :math:`[\max(0, \sqrt{b^2+1} - L - 1), \sqrt{b^2+1} + L]`, ``L = 9``
    (the Rice tail beyond is below 1e-17). Against a scipy ``quad`` reference (direct
    ``min`` of the two impulses, split at the switch) the relative error with ``n_r = 32`` is
    about 2e-9 for ``mu >= 0.05`` and 1.5e-6 at ``mu = 0.02`` (the switch then sits at small
    ``r``, where the frictional terms are themselves small); 1e-5 with ``n_r = 24``, below
    3e-9 with ``n_r = 48``.

    Derivatives (:func:`friction_sums` with tangents; exact for this quadrature): with
    :math:`c_1 = \mu(1+e)`, the integrands :math:`m_t` and the loss are continuous at the
    switch, so their derivatives in :math:`w^*` vanish there
    (:math:`\partial_{w^*} m_t = \varphi^* w^*(c_1 w^* - \alpha r) = 0`, likewise the loss)
    and the partials are taken at fixed :math:`w^*`, from
    :math:`\partial_a U_k = k U_{k-1} + w^{*k}\varphi(w^* - a)`,
    :math:`\partial_a E_k = k E_{k-1}`, the Bessel identities of the Rice densities and the
    node motion :math:`r = r_{lo}(b) + \mathrm{span}(b)\,t`.
    """
    return friction_sums(*_friction_inputs(a, b, e, mu, beta0), n_r)


def _friction_inputs(a, b, e, mu, beta0, scale=None):
    """``(a, b, c1, alpha)`` of :func:`friction_sums`; with ``scale`` (the spread
    :math:`s` of the tangential contact velocity, see :func:`wall_average`) ``b`` and ``c1``
    are divided by ``s``: the sums in the scaled variable ``g_t / s`` have unit variance."""
    c1 = mu * (1.0 + e)  # Coulomb impulse per unit normal speed
    alpha = (2.0 / 7.0) * (1.0 + beta0)
    if scale is not None:
        b, c1 = b / scale, c1 / scale
    # ``a`` keeps its own shape: b, c1, alpha may be shared along an axis of a (the +-psi
    # contacts of _psi_level), and friction_sums computes what depends on them only once
    b, c1, alpha = jnp.broadcast_arrays(b, c1, alpha)
    shape = jnp.broadcast_shapes(jnp.shape(a), b.shape)
    return jnp.broadcast_to(a, shape), b, c1, alpha


def friction_sums(a, b, c1, alpha, n_r, tangents=None):
    """Node sums of :func:`friction_terms` in ``c1 = mu (1 + e)``, ``alpha = 2 (1 + beta0)/7``.

    Returns ``(ft, dt)``; with ``tangents`` (of ``a, b, c1, alpha``, arrays) also their
    tangents, ``((ft, dt), (t_ft, t_dt))``, from the closed-form partials (plain JAX: a
    hand-written JVP, contracted with the tangents at the nodes). ``b, c1, alpha`` (one
    shape) may have size-1 axes along which ``a`` varies (the two signs of the contact angle,
    :func:`_psi_level`): the nodes, the Rice densities and the stick-slip switch, which
    depend on them only, are then computed once for both (XLA's count for the 2D residual
    at 64 x 16 with the flat-wall change of :func:`wall_ratios`: 16.6 -> 10.0 Mflop). Each
    row (value or tangent) is reduced over the nodes by its own product with the weights (a
    ``dot``), so the rows are materialised and every node-level intermediate (Rice
    densities, truncated moments) is computed once per node. A stacked elementwise
    reduction (one kernel) made XLA recompute the whole node graph for every row: 2.4x
    slower for the values, 3.8x with tangents (36 x 2 x 24 contact angles, 32 nodes, 2-core
    CPU: 2.34 -> 0.96 ms and 4.91 -> 1.28 ms), for some 5 % less compile time.
    """
    t, w_r = legendre_unit(n_r)
    t = jnp.asarray(t).reshape((1,) * jnp.ndim(a) + (-1,))
    a, b, c1, al = a[..., None], b[..., None], c1[..., None], alpha[..., None]
    # the Rice density peaks near r = |b|; centre the interval on the smooth sqrt(b^2 + 1)
    centre = jnp.sqrt(b * b + 1.0)
    cut = centre - _RICE_HALF_WIDTH - 1.0 > 0.0
    lo = jnp.where(cut, centre - _RICE_HALF_WIDTH - 1.0, 0.0)
    span = centre + _RICE_HALF_WIDTH - lo
    r = lo + span * t  # > 0 at every Gauss node
    d0, d1, q = _rice_all(r, b)

    num = al * r
    inside = num < W_CAP * c1  # False where mu = 0: everything slides with zero impulse
    w_star = jnp.where(inside, num / jnp.where(inside, c1, 1.0), W_CAP)
    _, e1, e2, e3, _ = upper_moments(jnp.zeros_like(a), a)  # half-line moments E_k(a)
    u0, u1, u2, u3, ps = upper_moments(w_star, a)  # sticking part, w > w*
    l2, l3 = e2 - u2, e3 - u3  # sliding part, w in [0, w*]
    k_d = al - 1.75 * al * al
    mt = c1 * l2 + al * r * u1  # <w H m_t>_w
    diss = c1 * r * l2 - 1.75 * c1 * c1 * l3 + k_d * r * r * u1
    rows = [d1 * mt, d0 * diss]
    if tangents is not None:  # partials at fixed w* (see friction_terms)
        ta, tb, tc, tal = (x[..., None] for x in tangents)
        l2_a = 2.0 * (e1 - u1) - w_star * w_star * ps
        l3_a = 3.0 * l2 - w_star * w_star * w_star * ps
        u1_a = u0 + w_star * ps
        # Rice densities: I0' = I1, I1' = I0 - I1/x (q = d1/b), and the node motion r_b
        cb = b / centre
        lo_b = jnp.where(cut, cb, 0.0)
        span_b = cb - lo_b
        tr = (lo_b + span_b * t) * tb  # tangent of the node positions
        t_d0 = (r * d1 - b * d0) * tb + (d0 / r - r * d0 + b * d1) * tr
        t_d1 = (r * d0 - b * d1 - q) * tb + (b * d0 - r * d1) * tr
        t_l2 = l2_a * ta
        t_ru1 = u1_a * r * ta + u1 * tr  # tangent of r u1
        t_mt = c1 * t_l2 + l2 * tc + al * t_ru1 + r * u1 * tal
        t_diss = (
            (c1 * r) * t_l2 + (r * tc + c1 * tr) * l2
            - 1.75 * c1 * c1 * l3_a * ta - 3.5 * c1 * l3 * tc
            + k_d * r * t_ru1 + (k_d * tr + (1.0 - 3.5 * al) * r * tal) * r * u1
        )
        rows = jnp.broadcast_arrays(*rows, t_d1 * mt + d1 * t_mt, t_d0 * diss + d0 * t_diss)
    w_r = jnp.asarray(w_r).reshape((1,) * t.ndim + (-1,))  # (stack, ..., node)
    if _STACKED_NODE_SUMS:  # the former single-kernel reduction (benchmark baseline)
        sums = jnp.sum(jnp.stack(rows) * w_r, axis=-1)
    else:
        sums = jnp.stack([row @ w_r.reshape(-1) for row in rows])
    out = span[None, ..., 0] * sums
    if tangents is None:
        return out[0], out[1]
    t_out = out[2:] + (span_b * tb)[None, ..., 0] * sums[:2]
    return (out[0], out[1]), (t_out[0], t_out[1])


# Compile time against run time of the derivative pass. First measured (Couette call pattern,
# 2 faces, 2 loaded cores; XLA compile CPU time of value + jacfwd + vjp + linearize/vmap, and
# one jacfwd call): True: 4.3 s, 8 ms (primal and tangent ops share shapes and kernels, the
# node-level values are recomputed per direction); False: 6.3 s, 1.1 ms. Re-measured with the
# per-row node reductions of friction_sums (2D cell 64 x 16, quiet 2-core machine): the
# parameter Jacobian at the 2D root runs in 17.6 ms with False against 28.5 ms with True
# (56.5 ms before the per-row reductions), for 0.3 s more compile time (8.0 s against 7.7 s).
# Now that compiled programs are kept on disk, run time wins.
_BATCH_VALUES = False
#: True restores the former node reduction of :func:`friction_sums` (all rows stacked into
#: one elementwise reduction, every row recomputing the node graph); read when a program is
#: traced; ``benchmarks/wall_quadrature.py`` measures both.
_STACKED_NODE_SUMS = False


def elementwise_jvp(fn, fn_jvp):
    r"""``jax.custom_jvp`` for ``fn(*xs) -> tuple`` of arrays, elementwise in 1-D inputs.

    ``fn_jvp(primals, tangents) -> (values, tangents)`` is a forward-mode evaluation of ``fn``
    (here: plain JAX with the hand-written node-level JVP of :func:`friction_sums`). Each
    output element must depend only on the same element of each input (true of the wall
    averages: one slip and parameter set per element). The rule computes the partial
    derivatives in all the inputs with a nonzero tangent in one vectorised pass (``vmap`` of
    ``fn_jvp`` over one-hot tangents; the values computed once and shared by the directions,
    or with ``_BATCH_VALUES`` batched along them) and returns their contraction with the
    tangents. The
    tangent map is then a few multiply-adds, so reverse mode transposes only those, and every
    outer transformation (``jvp``, ``vjp``, ``linearize`` with many tangents) compiles the
    heavy graph once (compile time). Second derivatives differentiate ``fn_jvp``.
    """
    wrapped = jax.custom_jvp(fn)

    def rule(primals, tangents):
        live = [k for k, t in enumerate(tangents) if not isinstance(t, SymbolicZero)]
        if not live:
            out = fn(*primals)
            return out, tuple(jnp.zeros_like(o) for o in out)

        def along(onehot, *p):
            tan = [jnp.zeros_like(x) for x in p]
            for j, k in enumerate(live):
                tan[k] = onehot[j] * jnp.ones_like(p[k])
            return fn_jvp(p, tuple(tan))

        n = len(live)
        eye = jnp.eye(n, dtype=primals[0].dtype)
        if _BATCH_VALUES:  # values batched with the tangents (computed n times)
            reps = [jnp.broadcast_to(x, (n,) + x.shape) for x in primals]
            out, jac = jax.vmap(along)(eye, *reps)  # each jac: (n, B)
        else:
            out, jac = jax.vmap(along, in_axes=(0,) + (None,) * len(primals))(eye, *primals)
        tan_t = jnp.stack([tangents[k] for k in live])
        tan_out = jnp.einsum("onb,nb->ob", jnp.stack(jac), tan_t)  # one kernel
        return tuple(o[0] for o in out), tuple(tan_out)

    wrapped.defjvp(rule, symbolic_zeros=True)
    return wrapped


def wall_ratios(xi, theta_b, e, mu, beta0, scale=None, *, friction, n_psi, n_r, flat=False):
    r"""``(S/N, D/N)`` of :func:`wall_average`; with friction through :func:`elementwise_jvp`.

    Without friction the (cheap) quadrature is differentiated by JAX directly (``scale``,
    the spread of the tangential contact velocity, then plays no role). ``flat``: a flat
    wall (``theta_b = 0``, ``n_psi = 1``), whose contacts at +psi and -psi coincide, so
    the friction sums are computed for one of them (half the nodes). With friction: one group
    of :func:`joint_wall_ratios`.
    """
    if not friction:
        big_n, big_s, big_d = wall_average(xi, theta_b, e, mu, beta0, friction=False,
                                           n_psi=n_psi, n_r=n_r, flat=flat)
        return big_s / big_n, big_d / big_n
    return joint_wall_ratios([(xi, theta_b, e, mu, beta0, scale, n_psi, flat)], n_r=n_r)[0]


def _joint_friction_sums(fins, n_r, t_fins=None):
    """:func:`friction_sums` of several :func:`_psi_level` outputs ``fins`` (each ``(a, b, c1,
    alpha)``, ``a`` of shape ``(B, s, P)`` with ``s`` = 2 contacts, or 1 for a flat wall) in
    ONE call: every contact becomes a row of ``(N, s_max)`` (``b, c1, alpha``: ``(N, 1)``,
    shared by the signs; with a bumpy group, a flat wall's one contact is duplicated, the two
    values equal), and the sums are split back to each group's shape. Returns the list of
    ``(ft, dt)`` (and, with tangents ``t_fins`` of the same layout, the list of their
    tangents)."""

    def rows(x, s_pad):  # (B, s, P) -> (B P, s_pad)
        B, s, P = x.shape
        x = jnp.swapaxes(x, 1, 2).reshape(B * P, s)
        return jnp.concatenate([x] * (s_pad // s), axis=1) if s < s_pad else x

    shapes = [g[0].shape for g in fins]
    s_max = max(s for _, s, _ in shapes)

    def flatten(groups):
        cols = []
        for j in range(4):
            pad = s_max if j == 0 else 1
            cols.append(jnp.concatenate([rows(g[j], pad) for g in groups]))
        return cols

    sizes = np.cumsum([B * P for B, _, P in shapes])[:-1]
    out = friction_sums(*flatten(fins), n_r,
                        tangents=None if t_fins is None else flatten(t_fins))

    def unflatten(pair):
        res = []
        for (B, s, P), ft, dt in zip(shapes, *(jnp.split(x, sizes) for x in pair)):
            back = lambda x: jnp.swapaxes(x[:, :s].reshape(B, P, s), 1, 2)  # noqa: E731
            res.append((back(ft), back(dt)))
        return res

    if t_fins is None:
        return unflatten(out)
    return unflatten(out[0]), unflatten(out[1])


def joint_wall_ratios(groups, *, n_r):
    r"""Several frictional :func:`wall_ratios` calls evaluated as one.

    ``groups``: a sequence of ``(xi, theta_b, e, mu, beta0, scale, n_psi, flat)``, each with
    1-D arrays of its own length (``scale`` may be None, the translational-only contact
    velocity, which is then the spread 1). Returns the list of ``(S/N, D/N)`` of
    ``wall_ratios(xi, theta_b, e, mu, beta0, scale, friction=True, n_psi=n_psi, n_r=n_r,
    flat=flat)``, equal to them.

    Why: the frictional node sums are the largest part of a Couette program (half the
    operations of the 2D Newton-Krylov program's linearisation). Two walls with their own
    calls (the bumpy and the flat side walls of the 2D cell) put two copies of that graph,
    and of its partials, into every program; here one :func:`friction_sums` serves every
    contact of every group (:func:`_joint_friction_sums`), inside one elementwise
    ``custom_jvp`` (:func:`elementwise_jvp`) over the concatenated elements. A flat wall's
    one contact is then evaluated twice (as the two signs of the contact angle, which
    coincide at psi = 0).
    """
    groups = list(groups)
    statics = [(int(g[6]), bool(g[7])) for g in groups]
    lengths = [g[0].shape[0] for g in groups]
    cuts = np.cumsum(lengths)[:-1]
    with_scale = any(g[5] is not None for g in groups)
    cols = [jnp.concatenate([g[j] for g in groups]) for j in range(5)]
    if with_scale:
        cols.append(jnp.concatenate(
            [jnp.ones_like(g[0]) if g[5] is None else g[5] for g in groups]))

    def split(p):
        parts = [jnp.split(x, cuts) for x in p]
        return [tuple(x[i] for x in parts) for i in range(len(groups))]

    def ratios(*p):
        gps = split(p)
        fins = [_psi_level(*gp, n_psi=n_psi, flat=flat)[1]
                for gp, (n_psi, flat) in zip(gps, statics)]
        frs = _joint_friction_sums(fins, n_r)
        s_out, d_out = [], []
        for gp, fr, (n_psi, _) in zip(gps, frs, statics):
            big_n, big_s, big_d = _combine(*gp[:5], n_psi, fr, *gp[5:])
            s_out.append(big_s / big_n)
            d_out.append(big_d / big_n)
        return jnp.concatenate(s_out), jnp.concatenate(d_out)

    def post(*q):  # the ratios from the psi means
        big_n, big_s, big_d = _totals(*q)
        return big_s / big_n, big_d / big_n

    def ratios_jvp(p, tp):
        gps, tgps = split(p), split(tp)
        fins, t_fins = [], []
        for gp, tgp, (n_psi, flat) in zip(gps, tgps, statics):
            fin, t_fin = jax.jvp(lambda *q, n=n_psi, f=flat: _psi_level(*q, n_psi=n, flat=f)[1],
                                 gp, tgp)
            fins.append(fin)
            t_fins.append(t_fin)
        frs, t_frs = _joint_friction_sums(fins, n_r, t_fins)
        vals, tans = [[], []], [[], []]
        for gp, tgp, fr, t_fr, (n_psi, _) in zip(gps, tgps, frs, t_frs, statics):
            rows, t_rows = jax.jvp(
                lambda x, th, ft, dt, *sc, n=n_psi: _psi_rows(x, th, n, (ft, dt), *sc),
                (gp[0], gp[1]) + tuple(fr) + tuple(gp[5:]),
                (tgp[0], tgp[1]) + tuple(t_fr) + tuple(tgp[5:]))
            _, wt = legendre_unit(n_psi)
            k = rows.shape[0]
            sums = 0.5 * jnp.einsum("kbp,p->kb", jnp.concatenate([rows, t_rows]),
                                    jnp.asarray(wt))
            v, t = jax.jvp(post, (gp[0], gp[1], gp[2], sums[:k]),
                           (tgp[0], tgp[1], tgp[2], sums[k:]))
            for lst, x in zip(vals + tans, (*v, *t)):
                lst.append(x)
        return ((jnp.concatenate(vals[0]), jnp.concatenate(vals[1])),
                (jnp.concatenate(tans[0]), jnp.concatenate(tans[1])))

    s_all, d_all = elementwise_jvp(ratios, ratios_jvp)(*cols)
    return list(zip(jnp.split(s_all, cuts), jnp.split(d_all, cuts)))


def wall_average(xi, theta_b, e, mu, beta0, scale=None, *, friction, n_psi, n_r, flat=False):
    r"""Normal stress, shear and dissipation (units n m T, n m T^{3/2}) at slip ``xi``.

    ``xi, theta_b, e, mu, beta0`` (and ``scale``) are 1-D arrays of equal length ``B``. The
    mean over :math:`\psi\in[-\theta_b, \theta_b]` uses ``n_psi`` Gauss–Legendre nodes in
    :math:`t = |\psi|/\theta_b \in [0, 1]`; ``theta_b = 0`` (flat wall) is exact with any
    ``n_psi`` (pass ``n_psi=1``). Returns ``(N, S, D)``, each ``(B,)``.

    ``scale`` is the spread :math:`s` of the tangential contact velocity in units of
    :math:`\sqrt T` (None: 1, the translational-only model). With a Maxwellian spin
    fluctuation of rotational temperature :math:`\Theta` (zero mean spin), the contact velocity
    :math:`\mathbf g_t = \mathbf c_t - \tfrac d2\boldsymbol\omega\times\mathbf k` adds to
    :math:`\mathbf c_t` an independent Gaussian of variance
    :math:`(d^2/4)(m/I)\Theta = \tfrac52\Theta` per tangential component
    (:math:`I = md^2/10`), so :math:`s^2 = 1 + \tfrac52\Theta/T`; the normal speed is
    unchanged (the spin part is tangential). The impulses and the energy loss depend on the
    contact velocity only, so with :math:`\mathbf g_t = s\,\mathbf g'`:
    :math:`m_t = s\,\min(\alpha|g'|, (c_1/s) w)`, hence
    ``ft = s ft'(a, b/s, c1/s, alpha)`` and ``dt = s^2 dt'(a, b/s, c1/s, alpha)`` with the
    unit-variance sums of :func:`friction_sums`.
    """
    if not friction:
        return _combine(xi, theta_b, e, mu, beta0, n_psi, None)
    _, fin = _psi_level(xi, theta_b, e, mu, beta0, scale, n_psi=n_psi, flat=flat)
    return _combine(xi, theta_b, e, mu, beta0, n_psi, friction_sums(*fin, n_r), scale)


def _psi_level(xi, theta_b, e, mu, beta0, scale=None, *, n_psi, flat=False):
    """Contact angles and the friction-sum inputs ``(a, b, c1, alpha)``: ``a`` of shape
    ``(B, 2, n_psi)``, contacts at +psi (index 0) and -psi (index 1), a -> -a; ``b, c1,
    alpha`` of shape ``(B, 1, n_psi)``, the same for both. ``flat`` (``theta_b = 0``): the
    two contacts coincide and ``a`` has the one, ``(B, 1, n_psi)``."""
    t, _ = legendre_unit(n_psi)
    psi = theta_b[:, None] * jnp.asarray(t)[None, :]
    sp, cp = jnp.sin(psi), jnp.cos(psi)
    sign = jnp.asarray([1.0] if flat else [1.0, -1.0])[None, :, None]
    a2 = (xi[:, None] * sp)[:, None, :] * sign
    b2 = (xi[:, None] * cp)[:, None, :]  # (B, 1, n_psi): shared by both signs
    sc = None if scale is None else scale[:, None, None]
    fin = _friction_inputs(a2, b2, e[:, None, None], mu[:, None, None], beta0[:, None, None], sc)
    return (sp, cp), fin


def _combine(xi, theta_b, e, mu, beta0, n_psi, fr, scale=None):
    """``(N, S, D)`` from the frictionless closed forms and the friction sums ``fr``."""
    _, wt = legendre_unit(n_psi)
    # every psi mean in one reduction (one kernel)
    rows = _psi_rows(xi, theta_b, n_psi, fr, scale)
    sums = 0.5 * jnp.einsum("kbp,p->kb", rows, jnp.asarray(wt))
    return _totals(xi, theta_b, e, sums)


def _psi_rows(xi, theta_b, n_psi, fr, scale=None):
    """Integrands of the psi means, ``(K, B, n_psi)``: frictionless S and D, then (with the
    friction sums ``fr``, in the unit-variance variable when ``scale`` is given) the
    frictional N, S and D."""
    t, _ = legendre_unit(n_psi)
    psi = theta_b[:, None] * jnp.asarray(t)[None, :]
    sp, cp = jnp.sin(psi), jnp.cos(psi)
    a = xi[:, None] * sp
    rows = [e2_odd(a) * sp, e3_even(a)]
    if fr is not None:
        ft, dt = fr
        if scale is not None:  # back from g_t / s to g_t (wall_average)
            sc = scale[:, None, None]
            ft, dt = sc * ft, sc * sc * dt
        fp, dp = ft[:, 0], dt[:, 0]
        fm, dm = (fp, dp) if ft.shape[1] == 1 else (ft[:, 1], dt[:, 1])  # flat: one contact
        rows += [sp * (fp - fm), cp * (fp + fm), dp + dm]
    return jnp.stack(rows)


def _totals(xi, theta_b, e, sums):
    """``(N, S, D)`` from the psi means ``sums`` of :func:`_psi_rows` (rows x B)."""
    # Frictionless part (docs/physics.md §6.1). N in closed form: E2(a) + E2(-a) = 1 + a^2, so
    # mean(E2 cos psi) = sinc(theta_b) (1 + xi^2 sin^2 theta_b / 3) / 2.
    sin_tb = jnp.sin(theta_b)
    n0 = 0.5 * jnp.sinc(theta_b / np.pi) * (1.0 + xi * xi * sin_tb * sin_tb / 3.0)
    big_n = (1.0 + e) * n0
    big_s = (1.0 + e) * sums[0]
    big_d = 0.5 * (1.0 - e * e) * sums[1]
    if sums.shape[0] > 2:
        big_n = big_n - sums[2]
        big_s = big_s + sums[3]
        big_d = big_d + sums[4]
    return big_n, big_s, big_d


def broadcast_flat(*args):
    """Broadcast to a common shape, cast to float, ravel; returns (shape, flat arrays)."""
    arrs = [jnp.asarray(x) for x in args]
    arrs = [x if jnp.issubdtype(x.dtype, jnp.inexact) else x.astype(float) for x in arrs]
    arrs = jnp.broadcast_arrays(*arrs)
    shape = arrs[0].shape
    return shape, [x.reshape(-1) for x in arrs]
