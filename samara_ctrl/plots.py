"""Plots of samara responses, with labelled axes and units (degrees and rev/s
appear only here, at the edge)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plot_transient"]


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
    fig : matplotlib.figure.Figure, optional
        Figure to draw into (default: a new one).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if fig is None:
        import matplotlib.pyplot as plt

        fig, _ = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    axes = np.asarray(fig.axes).ravel()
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
    fig.tight_layout()
    return fig
