"""Plots of samara responses, with labelled axes and units (degrees and rev/s
appear only here, at the edge).

Each figure has a fixed layout (:data:`LAYOUTS`, subplot margins chosen for
its labels) rather than ``tight_layout``, which measured every text of the
figure and made the saved figure draw twice.  ``fig=REUSE`` draws into a
figure of the right shape that this module keeps (one per shape and
thread, outside pyplot) and empties for each call: the report draws its
figures that way, without creating figures or importing pyplot.
"""

from __future__ import annotations

import math
import threading

import numpy as np

__all__ = ["plot_transient", "plot_eigen_sweep", "plot_psi_sweep", "plot_closed_loop", "REUSE",
           "LAYOUTS"]

#: Pass as ``fig=`` to draw into a kept, emptied figure (see the module docstring); save it
#: before the next call with the same shape.
REUSE = "reuse"
#: Subplot margins of each figure (fractions of the figure), with room for the widest
#: expected tick labels, axis labels and the (two-line) suptitle.  Panel titles are set
#: at ``y=1.0`` explicitly: matplotlib's automatic title placement measures every tick
#: label of the panel at each draw (0.37 s of a report), and these panels have no top
#: tick labels for it to avoid.
LAYOUTS = {
    "transient": dict(left=0.085, right=0.985, bottom=0.085, top=0.93, wspace=0.24, hspace=0.09),
    "psi": dict(left=0.085, right=0.985, bottom=0.085, top=0.905, wspace=0.24, hspace=0.17),
    "eigen": dict(left=0.072, right=0.986, bottom=0.07, top=0.89, wspace=0.2, hspace=0.27),
    "closed_loop": dict(left=0.062, right=0.988, bottom=0.085, top=0.91, wspace=0.28,
                        hspace=0.09),
}
_KEPT = threading.local()


def _empty(fig):
    """Remove what a previous call drew, keeping the axes, their ticks and insets."""
    for ax in fig.axes:
        for a in (ax, *ax.child_axes):
            for art in (*a.lines, *a.collections, *a.patches, *a.texts, *a.images):
                art.remove()
            if a.legend_ is not None:
                a.legend_.remove()
            for loc in ("center", "left", "right"):
                a.set_title("", loc=loc)
            a.set_xlabel("")
            a.set_ylabel("")
            a.set_prop_cycle(None)            # colours start again from the first
            a.relim()
            a.set_autoscale_on(True)
    if fig._suptitle is not None:
        fig._suptitle.set_text("")


def _kept(nrows, ncols, figsize, sharex):
    figs = _KEPT.__dict__.setdefault("figures", {})
    key = (nrows, ncols, tuple(figsize), sharex)
    fig = figs.get(key)
    if fig is None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = figs[key] = Figure(figsize=figsize)
        FigureCanvasAgg(fig)
        fig.subplots(nrows, ncols, sharex=sharex)
    else:
        _empty(fig)
    return fig


def _figure(fig, nrows, ncols, figsize, sharex=False):
    """``(fig, axes)``: ``fig`` (default a new ``nrows x ncols`` pyplot figure; ``REUSE``:
    the kept one of that shape, emptied) and its axes, flat."""
    if fig is None:
        import matplotlib.pyplot as plt

        fig, _ = plt.subplots(nrows, ncols, figsize=figsize, sharex=sharex)
    elif isinstance(fig, str) and fig == REUSE:
        fig = _kept(nrows, ncols, figsize, sharex)
    return fig, np.asarray(fig.axes).ravel()


def plot_transient(responses, labels=None, trim=None, title=None, fig=None):
    """Plot theta, theta_dot, phi_dot and v0 in four panels (the paper's Figs. 7-8).

    Parameters
    ----------
    responses : TimeResponseData or list of them
        Responses from :func:`samara_ctrl.plant.simulate`.
    labels : list of str, optional
        Legend entries, one per response.
    trim : TrimResult, optional
        Steady state drawn as dotted lines.
    title : str, optional
        Figure title.
    fig : matplotlib.figure.Figure or REUSE, optional
        Figure to draw into (default: a new one; :data:`REUSE`: the kept one).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _figure(fig, 2, 2, (10, 7), sharex=True)
    if not isinstance(responses, (list, tuple)):
        responses = [responses]
    labels = labels or [None] * len(responses)
    panels = [
        ("theta", r"pitch $\theta$ (deg)", 180 / math.pi),
        ("theta_dot", r"pitch rate $\dot\theta$ (rad/s)", 1.0),
        ("phi_dot", r"yaw rate $\dot\phi$ (rev/s)", 1 / (2 * math.pi)),
        ("v0", r"vertical velocity $v_0$ (m/s)", 1.0),
    ]
    styles = ["-", "--", "-.", ":"]
    for k, resp in enumerate(responses):
        names = list(resp.state_labels)
        for ax, (key, ylabel, scale) in zip(axes, panels):
            ax.plot(resp.time, resp.states[names.index(key)] * scale, styles[k % 4], lw=1.6,
                    label=labels[k])
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
    if trim is not None:
        steady = {"theta": trim.x[0], "theta_dot": 0.0, "phi_dot": trim.x[2], "v0": trim.x[3]}
        for ax, (key, _, scale) in zip(axes, panels):
            ax.axhline(steady[key] * scale, color="k", ls=":", lw=1, label="trim")
    for ax in axes[-2:]:
        ax.set_xlabel("time t (s)")
    if any(labels) or trim is not None:
        axes[0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(**LAYOUTS["transient"])
    return fig


_PARAM_LABEL = {"mass": "m", "radius": "R", "f": "f", "cd0": r"$C_{D_0}$"}


def plot_eigen_sweep(sweep, fig=None):
    """Fig. 10: eigenvalues of A_e, A_e* and A_bar_e in one panel per parameter.

    Parameters
    ----------
    sweep : samara_ctrl.stability.EigenSweep
        The sweep (:func:`samara_ctrl.stability.eigen_sweep`).
    fig : matplotlib.figure.Figure or REUSE, optional
        Figure to draw into (default: a new one; :data:`REUSE`: the kept one).

    Returns
    -------
    matplotlib.figure.Figure
    """
    k = len(sweep.parameters)
    fig, axes = _figure(fig, 2, (k + 1) // 2, (11, 8.5))
    styles = {"A": ("o", "k", r"$A_e$", 9), "A_star": ("x", "tab:blue", r"$A_e^*$", 22),
              "A_bar": ("+", "tab:red", r"$\bar A_e$", 28)}
    for i, (ax, name) in enumerate(zip(axes, sweep.parameters)):
        for key, (marker, color, label, size) in styles.items():
            ev = sweep.eig[key][i].ravel()
            ax.scatter(ev.real, ev.imag, s=size if key != "A" else 10, marker=marker,
                       c=color if key != "A" else "none", edgecolors=color if key == "A" else None,
                       linewidths=0.8, label=label)
        ev = sweep.eig["A"][i]
        mid = ev.shape[0] // 2
        ax.scatter(ev[mid].real, ev[mid].imag, s=60, marker="*", c="gold", edgecolors="k",
                   zorder=5, label="nominal")
        ax.set_title(f"({'abcd'[i] if i < 4 else i}) {_PARAM_LABEL.get(name, name)} "
                     f"{int(round(100 * (sweep.factors[0] - 1)))}% .. "
                     f"+{int(round(100 * (sweep.factors[-1] - 1)))}%", y=1.0)
        ax.set_xlabel("real part (1/s)")
        ax.set_ylabel("imaginary part (rad/s)")
        ax.axvline(0, color="0.6", lw=0.8)
        ax.grid(True, alpha=0.3)
        # zoom on the slow (dominant) eigenvalues, as the paper's zoomed views
        slow = [sweep.eig[key][i][np.abs(sweep.eig[key][i].imag) < 20] for key in styles]
        slow = np.concatenate([s.ravel() for s in slow])
        if slow.size:
            ins = ax.child_axes[0] if ax.child_axes else ax.inset_axes([0.55, 0.3, 0.42, 0.4])
            ins.set_visible(True)
            for key, (marker, color, label, size) in styles.items():
                ev = sweep.eig[key][i].ravel()
                ev = ev[np.abs(ev.imag) < 20]
                ins.scatter(ev.real, ev.imag, s=8, marker=marker,
                            c=color if key != "A" else "none",
                            edgecolors=color if key == "A" else None, linewidths=0.6)
            ins.set_xlim(slow.real.min() - 1, min(0.5, slow.real.max() + 1))
            ins.set_ylim(-max(1.0, 1.2 * np.abs(slow.imag).max()),
                         max(1.0, 1.2 * np.abs(slow.imag).max()))
            ins.tick_params(labelsize=7)
            ins.set_title("slow eigenvalues", fontsize=7, y=1.0)
            ins.grid(True, alpha=0.3)
        elif ax.child_axes:                       # a kept figure's inset, not needed now
            ax.child_axes[0].set_visible(False)
    axes[0].legend(loc="upper left", fontsize=8)
    s = sweep.summary()
    fig.suptitle(f"{sweep.specimen}: eigenvalues under parameter perturbations (paper Fig. 10) "
                 f"about psi = {math.degrees(sweep.psi):.4g} deg, C_D0 = {sweep.cd0:.4g}\n"
                 f"largest relative eigenvalue distance: A_e* {s['A_star']['max_relative']:.2f}, "
                 f"A_bar_e {s['A_bar']['max_relative']:.2f}")
    fig.subplots_adjust(**LAYOUTS["eigen"])
    return fig


def plot_psi_sweep(sweep, fig=None):
    """Figs. 5-6: steady yaw rate, pitch, vertical velocity and tip-speed ratio over psi.

    Parameters
    ----------
    sweep : samara_ctrl.stability.PsiSweep
        The sweep (:func:`samara_ctrl.stability.psi_sweep`).
    fig : matplotlib.figure.Figure or REUSE, optional
        Figure to draw into (default: a new one; :data:`REUSE`: the kept one).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _figure(fig, 2, 2, (10, 7), sharex=True)
    psi = np.degrees(sweep.psi)
    data = [(sweep.phi_dot / (2 * math.pi), r"steady yaw rate $\dot\phi$ (rev/s)", "(5a)"),
            (np.degrees(sweep.theta), r"steady pitch $\theta$ (deg)", "(5b)"),
            (sweep.v0, r"terminal velocity $v_0$ (m/s)", "(6a)"),
            (sweep.lam, r"tip-speed ratio $\lambda$", "(6b)")]
    for ax, (y, label, tag) in zip(axes, data):
        ax.plot(psi, y, "-", color="tab:blue", lw=1.8)
        if not np.all(sweep.stable):
            ax.plot(psi[~sweep.stable], y[~sweep.stable], "rx", label="unstable")
        ax.axvline(0, color="0.6", lw=0.8)
        ax.set_ylabel(label)
        ax.set_title(f"Fig. {tag}", fontsize=9, loc="left", y=1.0)
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel(r"feathering (roll) angle $\psi$ (deg)")
    fig.suptitle(f"{sweep.specimen}: steady autorotation over the feathering angle "
                 f"(paper Figs. 5-6) at C_D0 = {sweep.cd0:.4g}")
    fig.subplots_adjust(**LAYOUTS["psi"])
    return fig


def plot_closed_loop(runs, cplant=None, title=None, fig=None):
    """Closed-loop responses: theta, v0, phi_dot, psi, cd0 and the wind.

    Each run draws its own wind ``w(t)`` and its own references: a
    reference only for an output its controller tracks
    (:attr:`ClosedLoopResult.tracked <samara_ctrl.closed_loop.ClosedLoopResult>`;
    every finite reference when the controller does not say), in the
    run's colour, dotted and labelled ``"<run> reference"``.

    Parameters
    ----------
    runs : list of (label, ClosedLoopResult)
        The runs, each drawn in its own colour and line style.
    cplant : ControlledPlant, optional
        Draws the actuator limits.
    title : str, optional
        Figure title.
    fig : matplotlib.figure.Figure or REUSE, optional
        Figure with six axes to draw into (default: a new one; :data:`REUSE`:
        the kept one).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = _figure(fig, 2, 3, (13, 7), sharex=True)
    for k, (label, res) in enumerate(runs):
        r = res.response
        t, x, u = r.time, r.states, r.inputs
        style = ["-", "--", "-.", ":"][k % 4]
        color = f"C{k % 10}"
        ax[0].plot(t, np.degrees(x[0]), style, color=color, label=label)
        ax[1].plot(t, x[3], style, color=color, label=label)
        ax[2].plot(t, x[2] / (2 * math.pi), style, color=color, label=label)
        ax[3].plot(t, np.degrees(x[4]), style, color=color, label=label)
        ax[4].plot(t, x[5], style, color=color, label=label)
        names = list(r.input_labels) if r.input_labels is not None else []
        w = u[names.index("w")] if "w" in names else u[2]
        ax[5].plot(t, w, style, color=color, label=f"{label}: w")
        tracked = getattr(res, "tracked", None)
        ref = np.asarray(res.ref_samples, dtype=float)
        for row, (a, name, scale) in enumerate(((ax[0], "theta", 180 / math.pi),
                                                (ax[1], "v0", 1.0))):
            if (tracked is not None and name not in tracked) or ref.size == 0 \
                    or not np.all(np.isfinite(ref[row])):
                continue
            a.step(res.t_samples, ref[row] * scale, ":", color=color, where="post", lw=1.2,
                   label=f"{label} reference")
    if cplant is not None:
        for a, lo, hi, sc in ((ax[3], cplant.servo.lower, cplant.servo.upper, 180 / math.pi),
                              (ax[4], cplant.drag.lower, cplant.drag.upper, 1.0)):
            for v in (lo, hi):
                a.axhline(v * sc, color="r", lw=0.8, ls="--")
    labels = [r"pitch $\theta$ (deg)", r"vertical velocity $v_0$ (m/s)",
              r"yaw rate $\dot\phi$ (rev/s)", r"feathering $\psi$ (deg)",
              r"drag coefficient $C_{D_0}$ (–)", r"vertical wind $w$ (m/s)"]
    for a, lab in zip(ax, labels):
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    for a in ax[3:]:
        a.set_xlabel("time t (s)")
    for a in (ax[0], ax[1], ax[5]):
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(**LAYOUTS["closed_loop"])
    return fig
