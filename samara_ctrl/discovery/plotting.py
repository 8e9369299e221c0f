"""Figures of a fitted :class:`~samara_ctrl.discovery.Discovery` (matplotlib, imported lazily).

:func:`plot_transient` (held-out flight: measured, baseline, augmented),
:func:`plot_localisation` (baseline residual / noise against time) and
:func:`plot_steady` (held-out relative error per steady row).
"""

from __future__ import annotations

import math

import numpy as np
from pathlib import Path

from samara_ctrl.errors import InputError

from .equilibria import STEADY_CHANNELS
from .transient import PHASES

__all__ = ["plot_transient", "plot_localisation", "plot_steady"]

_UNITS = {"theta": "rad", "theta_dot": "rad/s", "phi_dot": "rad/s", "v0": "m/s",
          "phi": "rad", "z": "m"}


def plot_transient(d, fig=None, flight: int = 0):
    """Before/after overlay of one held-out flight.

    Parameters
    ----------
    d : Discovery
        Fitted on transient flights.
    fig : matplotlib Figure, optional
        With one axis per channel; default a new figure.
    flight : int, optional
        Which flight.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    InputError
        If ``flight`` is out of range.
    """
    import matplotlib.pyplot as plt

    prob = d.problem_
    test, masks = prob.data, prob.test
    res_b, res_a = prob.predictions["none"], prob.predictions[d.effect_]
    if not -len(test) <= flight < len(test):
        raise InputError(f"flight={flight} is out of range: there are {len(test)} flights")
    fd, rb, ra, m = test[flight], res_b[flight], res_a[flight], masks[flight]
    chans = list(fd.channels)
    if fig is None:
        fig, axes = plt.subplots(len(chans), 1, figsize=(9, 2.3 * len(chans)), sharex=True)
    axes = np.atleast_1d(np.asarray(fig.axes))
    for ax, c in zip(axes, chans):
        y = fd.channels[c]
        ax.plot(fd.t, y, ".", ms=2, color="0.5", label="measured")
        ax.plot(fd.t, y + rb[c], "--", color="tab:red", label="baseline (f, C_D0 refit)")
        if d.effect_ != "none":
            ax.plot(fd.t, y + ra[c], "-", color="tab:blue", label=f"with {d.effect_}")
        if not np.all(m):
            ax.axvspan(fd.t[m][0], fd.t[m][-1], color="y", alpha=0.1, label="held out")
        ax.set_ylabel(f"{c} ({_UNITS[c]})")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time t (s)")
    gb, ga = d.gap_before_["all"], d.gap_after_["all"]
    src = Path(str(fd.flight.source)).name          # a long path would run off the figure
    how = d.holdout_.split(";")[0]                   # the scheme; the details are in the JSON
    fig.suptitle(f"{d.base.name}, {src} predicted while held out ({how})\n"
                 f"effect: {d.effect_}; held-out gap, all flights: {gb:.4f} -> {ga:.4f}",
                 fontsize=10)
    fig.tight_layout()
    return fig


def plot_steady(d, fig=None):
    """Held-out relative error per row and channel: baseline against the selection.

    Parameters
    ----------
    d : Discovery
        Fitted on steady rows.
    fig : matplotlib Figure, optional
        With one axis per measured channel; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    prob, cv = d.problem_, d.heldout_relative_errors_
    chans = [c for k, c in enumerate(STEADY_CHANNELS) if prob.mask[:, k].any()]
    if fig is None:
        fig, _ = plt.subplots(len(chans), 1, figsize=(9, 2.4 * len(chans)), sharex=True)
    axes = np.atleast_1d(np.asarray(fig.axes))
    labels = [f"{i}: " + r.source.rsplit("/", 1)[-1] + f"\npsi {math.degrees(ps):.1f} deg"
              for i, (r, ps) in enumerate(zip(prob.rows, prob.psi))]
    xs = np.arange(len(prob.rows))
    for ax, c in zip(axes, chans):
        k = STEADY_CHANNELS.index(c)
        ax.bar(xs - 0.2, 100 * cv["none"][:, k], 0.4, color="tab:red",
               label="baseline (f, C_D0 refit)")
        if d.effect_ != "none":
            ax.bar(xs + 0.2, 100 * cv[d.effect_][:, k], 0.4, color="tab:blue",
                   label=f"with {d.effect_}")
        ax.axhline(0, color="0.3", lw=0.8)
        ax.set_ylabel(f"{c} error (%)")
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xticks(xs, labels, rotation=30, ha="right", fontsize=8)
    axes[-1].set_xlabel("held-out steady row")
    gb, ga = d.gap_before_["all"], d.gap_after_["all"]
    fig.suptitle(f"steady data ({d.holdout_.split(';')[0]}); effect: {d.effect_}; "
                 f"gap {gb:.4f} -> {ga:.4f} (RMS relative error)")
    fig.tight_layout()
    return fig


def plot_localisation(d, fig=None):
    """Baseline residual / noise RMS against time, per channel, phases shaded.

    Parameters
    ----------
    d : Discovery
        Fitted on transient flights.
    fig : matplotlib Figure, optional
        With one axis per channel; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    prob = d.problem_
    res, data = prob.localisation_residuals, prob.data
    chans = list(dict.fromkeys(c for rr in res for c in rr))
    if fig is None:
        fig, _ = plt.subplots(len(chans), 1, figsize=(9, 2.2 * len(chans)), sharex=True)
    axes = np.atleast_1d(np.asarray(fig.axes))
    loc = d.localisation_
    shades = ("tab:orange", "tab:green", "tab:purple")
    for ax, c in zip(axes, chans):
        for rr, fd in zip(res, data):
            if c in rr:
                ax.plot(fd.t - fd.t[0], rr[c] / fd.sigma[c], lw=0.8,
                        label=fd.flight.source.rsplit("/", 1)[-1])
        t_end = max(fd.t[-1] - fd.t[0] for fd in data)
        for (label, a, b), col in zip(PHASES, shades):
            ax.axvspan(a, min(b, t_end), color=col, alpha=0.07)
        ax.axhspan(-1, 1, color="0.5", alpha=0.15)
        ax.set_ylabel(f"{c}\nresidual / noise")
        ax.set_title(f"{c}: RMS {loc['channels'][c]:.2f} x noise", fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
    for (label, a, b), col in zip(PHASES, shades):
        axes[0].text(a + 0.01, 0.92, label, transform=axes[0].get_xaxis_transform(),
                     fontsize=8, color=col, va="top")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("time since the first sample (s)")
    fig.suptitle(f"{d.base.name}: baseline (f, C_D0 refit) residual; worst: channel "
                 f"{loc['worst_channel']}, phase '{loc['worst_phase']}', equation "
                 f"{loc['worst_equation']}", fontsize=10)
    fig.tight_layout()
    return fig
