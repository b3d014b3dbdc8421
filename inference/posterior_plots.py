"""Figures of a sampled posterior: corner plot with the Laplace ellipse, trace plot,
predictive band.

The corner plot is drawn in the sampler's unconstrained coordinates (``ln rdiss_scale``,
``logit e``, ...), where the Laplace (Gauss–Newton) approximation of the fit is a Gaussian:
its marginal densities are overlaid on the histograms and its 1σ and 2σ ellipses
(Δχ² = 2.30 and 6.18 for two parameters) on the pairwise scatter.

The trace plot shows, per parameter, the value of every chain against the draw number (the
divergent transitions marked) and each chain's marginal histogram, with the parameter's
split r-hat and bulk/tail ESS in the title of its row: chains that agree overlap in both
panels.
"""

from __future__ import annotations

import numpy as np

from .parameters import TRANSFORMS


__all__ = ["axis_label", "corner_plot", "trace_plot", "predictive_plot"]

_CHI2_2D = (2.30, 6.18)  # 68.3 % and 95.4 % of a 2D Gaussian


def axis_label(name: str) -> str:
    t = TRANSFORMS[name]
    return f"logit {name}" if t == "logit" else f"ln {name}" if t == "log" else name


def _ellipse(mean, cov, level, n=200):
    w, V = np.linalg.eigh(cov)
    w = np.maximum(w, 0.0)
    a = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    return mean[:, None] + V @ (np.sqrt(level * w)[:, None] * circle)


def corner_plot(result, path=None, title: str = "", ax_grid=None):
    """Marginal histograms and pairwise scatter of ``result.theta`` with the Laplace overlay.
    Saves to ``path`` if given; returns the figure."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result.names)
    p = len(names)
    th = result.theta.reshape(-1, p)
    mu, C = result.laplace_mean, result.laplace_cov
    have_laplace = mu is not None and C is not None and np.all(np.isfinite(C))
    fig, axes = plt.subplots(p, p, figsize=(2.8 * p + 1, 2.8 * p + 0.6), squeeze=False)
    for i in range(p):
        for j in range(p):
            ax = axes[i, j]
            if j > i:
                ax.axis("off")
                continue
            if i == j:
                ax.hist(th[:, i], bins=40, density=True, color="C0", alpha=0.6,
                        label="NUTS draws" if result.algorithm == "nuts" else "draws")
                if have_laplace and C[i, i] > 0:
                    s = np.sqrt(C[i, i])
                    lo, hi = np.min(th[:, i]), np.max(th[:, i])
                    x = np.linspace(min(lo, mu[i] - 3 * s), max(hi, mu[i] + 3 * s), 300)
                    ax.plot(x, np.exp(-0.5 * ((x - mu[i]) / s) ** 2) / (s * np.sqrt(2 * np.pi)),
                            "C3-", lw=1.2, label="Laplace (Gauss-Newton)")
                    ax.set_xlim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
                ax.set_yticks([])
                if i == 0:
                    ax.legend(fontsize=7, loc="upper right")
            else:
                ax.plot(th[:, j], th[:, i], ".", ms=1.5, alpha=0.35, color="C0")
                if have_laplace:
                    sub = np.ix_([j, i], [j, i])
                    for lev, ls in zip(_CHI2_2D, ("-", "--")):
                        e = _ellipse(mu[[j, i]], C[sub], lev)
                        ax.plot(e[0], e[1], "C3", ls=ls, lw=1.1)
                xl, yl = np.quantile(th[:, j], [0.0, 1.0]), np.quantile(th[:, i], [0.0, 1.0])
                pad = lambda r: (r[0] - 0.1 * (r[1] - r[0]), r[1] + 0.1 * (r[1] - r[0]))
                ax.set_xlim(pad(xl))
                ax.set_ylim(pad(yl))
            if i == p - 1:
                ax.set_xlabel(axis_label(names[j]))
            if j == 0 and i > 0:
                ax.set_ylabel(axis_label(names[i]))
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def trace_plot(result, path=None, title: str = "", diagnostics: dict | None = None):
    """Per parameter (one row each): the draws of every chain against the draw number, with
    the divergent transitions as red ticks under the traces, and each chain's marginal
    histogram of the value. ``diagnostics``: :meth:`PosteriorResult.diagnostics` (computed
    when not given), shown in each row's title. Saves to ``path`` if given; returns the
    figure."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result.names)
    p = len(names)
    diag = diagnostics or result.diagnostics()
    c, d = result.values.shape[:2]
    fig, axes = plt.subplots(p, 2, figsize=(9.0, 2.3 * p + 0.7), squeeze=False,
                             gridspec_kw=dict(width_ratios=[3, 1]))
    draw = np.arange(d)
    fmt = lambda v, f: "n/a" if v is None else format(v, f)
    for k, n in enumerate(names):
        ax, hx = axes[k]
        x = result.values[:, :, k]
        lo, hi = float(np.min(x)), float(np.max(x))
        pad = 0.05 * (hi - lo) if hi > lo else 0.05 * max(abs(hi), 1e-12)
        bins = np.linspace(lo - pad, hi + pad, 31)
        for j in range(c):
            ax.plot(draw, x[j], lw=0.6, alpha=0.8, color=f"C{j % 10}", label=f"chain {j}")
            hx.hist(x[j], bins=bins, orientation="horizontal", histtype="step",
                    color=f"C{j % 10}", lw=1.0)
        dj, dd = np.nonzero(np.asarray(result.divergent, dtype=bool))
        if dj.size:
            ax.plot(dd, np.full(dd.size, lo - 0.6 * pad), "|", color="red", ms=8, mew=1.2,
                    label="divergent")
        ax.set_ylim(lo - pad, hi + pad)
        hx.set_ylim(lo - pad, hi + pad)
        ax.set_xlim(0, max(d - 1, 1))
        ax.set_ylabel(f"{n} [-]")
        hx.set_xlabel("draws per bin")
        hx.tick_params(labelleft=False)
        q = diag.get(n, {})
        ax.set_title(f"{n}: r-hat {fmt(q.get('rhat'), '.3f')}, ESS bulk "
                     f"{fmt(q.get('ess_bulk'), '.0f')}, tail {fmt(q.get('ess_tail'), '.0f')}",
                     fontsize=8, loc="left")
        hx.set_title("marginal per chain", fontsize=8)
    axes[-1, 0].set_xlabel("draw (after warm-up)")
    if title:
        fig.suptitle(title, fontsize=9)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    top = 1.0 - (0.3 if title else 0.0) / fig.get_figheight()
    if c > 1 or len(handles) > c:  # chains and divergences: one legend above the panels
        for k in range(1, p):  # every row's divergences share one entry
            for h, lab in zip(*axes[k, 0].get_legend_handles_labels()):
                if lab not in labels:
                    handles.append(h)
                    labels.append(lab)
        fig.legend(handles, labels, loc="upper center", ncol=min(len(handles), 6),
                   fontsize=7, frameon=False, bbox_to_anchor=(0.5, top))
        top -= 0.12 / fig.get_figheight()
    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def predictive_plot(data, band, path=None, title: str = "", depth_averaged: bool = False):
    """Data with error bars, the 90 % credible band of the model profile and the 90 %
    posterior-predictive interval of a replicated measurement (:func:`predictive`).
    ``depth_averaged``: the profile is a 2D cell's depth average (said on the axis)."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    r = band["r_model"]
    ax.fill_between(r, band["model_q05"], band["model_q95"], color="C1", alpha=0.45,
                    lw=0, label="model, 90 % credible band")
    ax.plot(r, band["model_q50"], "C1-", lw=1.0, label="model, posterior median")
    o = np.argsort(data.r_over_d)
    ax.fill_between(np.asarray(data.r_over_d)[o], band["data_pred_q05"][o],
                    band["data_pred_q95"][o], color="C0", alpha=0.15, lw=0,
                    label="replicated data, 90 % predictive")
    lab = "simulated data" if getattr(data, "simulated", False) else "data"
    ax.errorbar(data.r_over_d, data.sqrtT_over_dU, data.sigma, fmt="o", ms=2.5, color="k",
                elinewidth=0.7, label=lab)
    ax.set_xlabel("r/d [-]")
    ax.set_ylabel(("depth-averaged " if depth_averaged else "") + r"$\sqrt{T}/\Delta U$ [-]")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
