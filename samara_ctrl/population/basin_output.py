"""The files of a release-basin map: its CSV table and its figure.

:meth:`BasinMap.to_csv <samara_ctrl.population.basin.BasinMap.to_csv>` and
:meth:`BasinMap.plot <samara_ctrl.population.basin.BasinMap.plot>` call these.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .basin import AUTOROTATES, AXES

__all__ = ["plot_basin", "write_basin_csv"]

#: Colours of the classes, in the order of ``CLASS_NAMES``.
COLOURS = ("#2a9d8f", "#e76f51", "#8d99ae")


def plot_basin(bm, ax=None):
    """Draw ``bm``: classes in colour, contours of the time to autorotation, the trim.

    Parameters
    ----------
    bm : BasinMap
        The map.
    ax : matplotlib.axes.Axes, optional
        Draw the class map there; default: a new figure with a second
        panel, the time to autorotation in colour with contours of the
        height lost.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    if ax is None:
        from matplotlib.figure import Figure
        fig = Figure(figsize=(12.5, 5.6))
        ax, ax2 = fig.subplots(1, 2)
        fig.subplots_adjust(left=0.07, right=0.97, bottom=0.19, top=0.87, wspace=0.22)
    else:
        fig, ax2 = ax.figure, None
    ta = np.ma.masked_invalid(bm.time_to_autorotation)
    ax.pcolormesh(bm.x, bm.y, bm.code, cmap=ListedColormap(COLOURS), vmin=-0.5,
                  vmax=2.5, shading="nearest")
    handles = [Patch(color=c, label=f"{name} ({n})")
               for c, (name, n) in zip(COLOURS, bm.counts.items())]
    if ta.count() > 3 and float(ta.max() - ta.min()) > 0:
        cs = ax.contour(bm.x, bm.y, ta, levels=6, colors="k", linewidths=0.7)
        ax.clabel(cs, fmt="%.2g s", fontsize=7)
    ax.set_title("class; contours: time to autorotation (s)", fontsize=10)
    axes_list = [ax] if ax2 is None else [ax, ax2]
    if ax2 is not None:
        mesh = ax2.pcolormesh(bm.x, bm.y, ta, cmap="viridis", shading="nearest")
        fig.colorbar(mesh, ax=ax2, label="time to autorotation (s)")
        hl = np.ma.masked_where(bm.code != AUTOROTATES, bm.height_lost)
        if hl.count() > 3 and float(hl.max() - hl.min()) > 0:
            cs = ax2.contour(bm.x, bm.y, hl, levels=6, colors="w", linewidths=0.7)
            ax2.clabel(cs, fmt="%.2g m", fontsize=7)
        ax2.set_title("time to autorotation; contours: height lost (m)", fontsize=10)
    tx, ty = (_trim_value(bm.trim, a) for a in bm.axes)
    inside = (bm.x.min() <= tx <= bm.x.max()) and (bm.y.min() <= ty <= bm.y.max())
    for a in axes_list:
        a.set_xlabel(AXES[bm.axes[0]][2])
        a.set_ylabel(AXES[bm.axes[1]][2])
        if inside:
            a.plot([tx], [ty], marker="*", ms=14, color="gold", mec="k", ls="none")
    in_slice = all(math.isclose(v, _trim_value(bm.trim, k), rel_tol=1e-9, abs_tol=1e-9)
                   for k, v in bm.fixed.items())
    label = "trim" if in_slice else "trim, projected (the fixed values differ)"
    handles.append(Line2D([], [], marker="*", ms=12, color="gold", mec="k", ls="none",
                          label=label if inside else "trim (outside the map)"))
    if ax2 is None:
        ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.9)
    else:
        fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=9, frameon=False)
    fixed = ", ".join(f"{k} = {v:.3g} {AXES[k][1]}" for k, v in bm.fixed.items())
    s = bm.settings
    fig.suptitle(f"Release basin of {bm.specimen!r}: psi = {math.degrees(s['psi']):.3g} "
                 f"deg, t_end = {s['t_end']:g} s, |theta| limit {s['theta_limit_deg']:g} deg"
                 f"\nfixed: {fixed}", fontsize=11)
    return fig


def _trim_value(trim: dict, axis: str) -> float:
    k = AXES[axis][0]
    v = trim[("theta", "theta_dot", "phi_dot", "v0")[k]]
    return math.degrees(v) if axis == "theta0_deg" else v


def write_basin_csv(bm, path):
    """Write one row per release state of ``bm``: the four release values, class and results.

    Parameters
    ----------
    bm : BasinMap
        The map.
    path : path-like
        The CSV file (written atomically).

    Returns
    -------
    Path
    """
    import csv

    from samara_ctrl.output_files import atomic_write
    with atomic_write(path, newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow([*AXES, "class", "code", "time_to_autorotation_s", "height_lost_m",
                     "peak_descent_speed_m_s", "tumble_time_s", "failed"])
        for i, yv in enumerate(bm.y):
            for j, xv in enumerate(bm.x):
                vals = {**bm.fixed, bm.axes[0]: xv, bm.axes[1]: yv}
                num = [bm.time_to_autorotation[i, j], bm.height_lost[i, j],
                       bm.peak_descent_speed[i, j], bm.tumble_time[i, j]]
                wr.writerow([f"{vals[a]:.10g}" for a in AXES]
                            + [bm.class_names[bm.code[i, j]], int(bm.code[i, j])]
                            + ["" if not np.isfinite(v) else f"{v:.6g}" for v in num]
                            + [int(bm.failed[i, j])])
    return Path(path)
