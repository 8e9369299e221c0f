"""Figures of a population study: distributions, a scatter of two columns, and fractions.

Each function takes a :class:`~.result.PopulationResult` and returns a
matplotlib Figure (built without pyplot, so scripts and servers need no
display).  Axes carry the column's name and unit.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.errors import InputError

__all__ = ["plot_distributions", "plot_scatter", "plot_fractions", "DEFAULT_DISTRIBUTIONS"]

#: Columns shown by default, the first ones present in the result.
DEFAULT_DISTRIBUTIONS = ("descent_speed", "phi_dot_rev_s", "theta_deg", "dominant_re",
                         "margin_eig_A", "margin_eq44_cd0", "tr_time_to_autorotation",
                         "tr_height_lost")


def _figure(w, h):
    from matplotlib.figure import Figure
    return Figure(figsize=(w, h), dpi=100)


def _label(res, name):
    c = res.meta.get(name)
    unit = c.unit if c is not None and c.unit not in ("", "bool") else ""
    return f"{name} ({unit})" if unit else name


def _values(res, name):
    v = np.asarray(res[name], dtype=float)
    return v[np.isfinite(v)]


def plot_distributions(res, columns=None, *, kind: str = "hist", bins: int = 50):
    """Histograms (or empirical CDFs) of numeric columns, one panel each.

    Parameters
    ----------
    res : PopulationResult
    columns : sequence of str, optional
        Columns to show (default: the first of :data:`DEFAULT_DISTRIBUTIONS`
        that the result has, up to 6).
    kind : {"hist", "ecdf"}, optional
    bins : int, optional
        Most histogram bins (fewer for few members: about sqrt(N), at least 10).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        For an unknown column or kind.
    """
    if kind not in ("hist", "ecdf"):
        raise InputError(f"kind must be 'hist' or 'ecdf', got {kind!r}")
    if columns is None:
        columns = [c for c in DEFAULT_DISTRIBUTIONS if c in res.columns][:6]
    columns = list(columns)
    for c in columns:
        res[c]                      # noqa: B018 - raises InputError naming an unknown column
    n = max(1, len(columns))
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig = _figure(4.2 * ncol, 3.1 * nrow)
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax, name in zip(axes, columns):
        v = _values(res, name)
        if v.size == 0:
            ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
        elif kind == "hist":
            ax.hist(v, bins=int(min(bins, max(10, np.sqrt(v.size)))), color="C0", alpha=0.85)
            ax.set_ylabel("members")
            ax.axvline(np.median(v), color="k", lw=1, ls="--", label=f"median {np.median(v):.4g}")
            ax.legend(fontsize=8, loc="best")
        else:
            s = np.sort(v)
            ax.step(s, np.arange(1, s.size + 1) / s.size, where="post", color="C0")
            ax.set_ylabel("fraction of members")
            ax.set_ylim(0, 1.02)
        ax.set_xlabel(_label(res, name))
        ax.grid(alpha=0.3)
    for ax in axes[len(columns):]:
        ax.set_visible(False)
    fig.suptitle(res.population.source, fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.12 / nrow + 0.04, top=1 - 0.12 / nrow,
                        wspace=0.3, hspace=0.45)
    return fig


def plot_scatter(res, x: str, y: str, *, color: str | None = "stable", max_points: int = 20000):
    """A scatter of column ``y`` against column ``x`` (coloured by a bool column).

    Parameters
    ----------
    res : PopulationResult
    x, y : str
        Column names.
    color : str, optional
        A bool column splitting the points in two colours (default
        ``stable`` when present); None for one colour.
    max_points : int, optional
        At most this many members are drawn (an even subsample, seeded).

    Returns
    -------
    matplotlib.figure.Figure
    """
    vx, vy = np.asarray(res[x], dtype=float), np.asarray(res[y], dtype=float)
    idx = np.flatnonzero(np.isfinite(vx) & np.isfinite(vy))
    if idx.size > max_points:
        idx = np.sort(np.random.default_rng(0).choice(idx, max_points, replace=False))
    fig = _figure(5.6, 4.4)
    ax = fig.add_subplot()
    if color is not None and color in res.columns and res[color].dtype == bool:
        flag = res[color][idx]
        for val, c, lab in ((True, "C0", color), (False, "C3", f"not {color}")):
            sel = idx[flag == val]
            if sel.size:
                ax.scatter(vx[sel], vy[sel], s=6, alpha=0.6, color=c,
                           label=f"{lab} ({sel.size})", linewidths=0)
        ax.legend(fontsize=8, loc="best", markerscale=2)
    else:
        ax.scatter(vx[idx], vy[idx], s=6, alpha=0.6, color="C0", linewidths=0)
    ax.set_xlabel(_label(res, x))
    ax.set_ylabel(_label(res, y))
    ax.grid(alpha=0.3)
    ax.set_title(f"{y} against {x} ({idx.size} members)", fontsize=10)
    fig.subplots_adjust(left=0.15, right=0.97, bottom=0.12, top=0.92)
    return fig


def plot_fractions(res, names=None, *, confidence: float = 0.95):
    """The share of members meeting each criterion, with its binomial confidence interval.

    Parameters
    ----------
    res : PopulationResult
    names : sequence of str, optional
        Bool or margin columns (default: ``stable``, every ``margin_*`` and
        every bool study column).
    confidence : float, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if names is None:
        names = [k for k in res.columns if k.startswith("margin_")
                 or (res.meta.get(k) is not None and res.meta[k].unit == "bool")]
    fr = [res.fraction(k, confidence=confidence) for k in names]
    fig = _figure(6.4, 0.9 + 0.32 * max(1, len(fr)))
    ax = fig.add_subplot()
    ypos = np.arange(len(fr))[::-1]
    vals = np.array([f.value for f in fr])
    err = np.array([[f.value - f.low for f in fr], [f.high - f.value for f in fr]])
    ax.barh(ypos, vals * 100, color=["C0" if v >= 0.999 else "C1" for v in vals], alpha=0.8,
            xerr=err * 100, capsize=3, error_kw={"lw": 1})
    ax.set_yticks(ypos, [f"{f.name} ({f.k}/{f.n})" for f in fr], fontsize=8)
    ax.set_xlim(0, 105)
    ax.set_xlabel("members meeting it (%)")
    ax.grid(axis="x", alpha=0.3)
    ax.set_title(f"criteria over the population (error bars: {confidence:.0%} "
                 f"Clopper-Pearson interval)", fontsize=9)
    fig.subplots_adjust(left=0.45, right=0.97, bottom=0.5 / fig.get_figheight() + 0.05,
                        top=1 - 0.35 / fig.get_figheight())
    return fig
