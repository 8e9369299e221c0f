"""A population study's folder: the table, the figures, and a short HTML summary.

:func:`write_study` writes into one output folder (created if needed) and
records the files in the folder's manifest
(:class:`samara_ctrl.output_files.Manifest`): a file already there is
replaced only if an earlier ``samara-ctrl population`` wrote it and it is
unchanged since, or with ``force``.  Every file is written atomically.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

from samara_ctrl.output_files import Manifest, atomic_write_text, save_figure
from samara_ctrl.results import jsonable

__all__ = ["write_study", "summary_html", "output_names", "TOOL"]

TOOL = "samara-ctrl population"


def _has(module: str) -> bool:
    import importlib.util
    return importlib.util.find_spec(module) is not None


def output_names(scatter=True) -> list:
    """The file names :func:`write_study` writes.

    Parameters
    ----------
    scatter : object, optional
        Falsy: no scatter figure.

    Returns
    -------
    list of str
    """
    names = ["population.csv", "summary.json", "summary.html", "distributions.png", "ecdf.png",
             "fractions.png"]
    if scatter:
        names.append("scatter.png")
    if _has("pyarrow"):
        names.append("population.parquet")
    return names


def _default_scatter(res):
    for x, y in (("descent_speed", "phi_dot_rev_s"), ("lam", "dominant_re"),
                 ("theta_deg", "descent_speed")):
        if x in res.columns and y in res.columns:
            return (x, y)
    return None


def _fmt(v) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.4g}"
    return html.escape(str(v))


def summary_html(res, figures=()) -> str:
    """A one-page HTML summary of a study (tables and the figure files beside it).

    Parameters
    ----------
    res : PopulationResult
    figures : sequence of str
        Image file names in the same folder, shown in order.

    Returns
    -------
    str
    """
    s = res.summary()
    rows = [("population", s["population"]), ("members", s["members"]),
            ("studies", ", ".join(s["studies"])), ("varied", ", ".join(s["varied"]) or "none"),
            ("members with errors", s["members_with_errors"]),
            ("resampled", ", ".join(f"{k}: {v}" for k, v in s["resampled"].items()) or "none"),
            ("engine", f"{s['info'].get('engine', '?')} ({s['info'].get('workers', 1)} "
                       f"worker(s)), {s['info'].get('chunks')} chunk(s) of "
                       f"{s['info'].get('chunk_size')}"),
            ("wall time", f"{s['info'].get('wall_s', float('nan')):.3g} s")]
    out = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
           f"<title>{html.escape(s['population'])}</title>",
           "<style>body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em}"
           "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;"
           "padding:2px 8px;text-align:right}td:first-child,th:first-child{text-align:left}"
           "img{max-width:100%}</style></head><body>",
           f"<h1>Population study</h1><p>{html.escape(s['population'])}</p><table>"]
    out += [f"<tr><td>{html.escape(k)}</td><td>{_fmt(v)}</td></tr>" for k, v in rows]
    out.append("</table>")
    if s["error_kinds"]:
        out.append("<h2>Errors</h2><table><tr><th>kind</th><th>members</th></tr>")
        out += [f"<tr><td>{html.escape(k)}</td><td>{v}</td></tr>"
                for k, v in s["error_kinds"].items()]
        out.append("</table>")
    out.append("<h2>Fractions meeting each criterion</h2><table><tr><th>criterion</th>"
               "<th>k</th><th>n</th><th>fraction</th><th>95 % CI</th></tr>")
    for k, f in s["fractions"].items():
        val = "" if f["value"] is None else f"{f['value']:.2%}"
        ci = "" if f["low"] is None else f"{f['low']:.2%} to {f['high']:.2%}"
        out.append(f"<tr><td>{html.escape(k)}</td><td>{f['k']}</td><td>{f['n']}</td>"
                   f"<td>{val}</td><td>{ci}</td></tr>")
    out.append("</table><h2>Statistics</h2><table><tr><th>column</th><th>unit</th><th>n</th>"
               "<th>mean</th><th>std</th><th>5 %</th><th>median</th><th>95 %</th></tr>")
    for k, d in s["statistics"].items():
        out.append(f"<tr><td>{html.escape(k)}</td><td>{html.escape(d['unit'])}</td>"
                   f"<td>{d['n']}</td>" + "".join(f"<td>{_fmt(d.get(q, float('nan')))}</td>"
                                                  for q in ("mean", "std", "p5", "median", "p95"))
                   + "</tr>")
    out.append("</table>")
    for name in figures:
        out.append(f"<p><img src='{html.escape(name)}' alt='{html.escape(name)}'></p>")
    out.append("</body></html>")
    return "\n".join(out)


def write_study(res, out, *, force: bool = False, inputs=(), scatter=None) -> list:
    """Write a study's table, figures and summary into the folder ``out``.

    Parameters
    ----------
    res : PopulationResult
    out : path-like
        Output folder (created if missing).
    force : bool, optional
        Replace files this tool did not write (or that changed since).
    inputs : sequence of path-like, optional
        The command's input files (never overwritten).
    scatter : (str, str), optional
        Columns of the scatter figure (default: descent speed against spin).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    samara_ctrl.output_files.OutputFileError
        If a file in ``out`` would be replaced without permission (before
        anything is written).
    """
    from .plots import plot_distributions, plot_fractions, plot_scatter
    out = Path(out)
    scatter = scatter or _default_scatter(res)
    manifest = Manifest(out, TOOL)
    names = output_names(scatter)
    paths = dict(zip(names, manifest.check(names, inputs=inputs, force=force)))
    out.mkdir(parents=True, exist_ok=True)
    res.to_csv(paths["population.csv"])
    if "population.parquet" in paths:
        res.to_parquet(paths["population.parquet"])
    figs = [("distributions.png", lambda: plot_distributions(res)),
            ("ecdf.png", lambda: plot_distributions(res, kind="ecdf")),
            ("fractions.png", lambda: plot_fractions(res))]
    if scatter:
        figs.append(("scatter.png", lambda: plot_scatter(res, *scatter)))
    for name, make in figs:
        save_figure(make(), paths[name], dpi=100)
    atomic_write_text(paths["summary.json"], json.dumps(jsonable(res.summary()), indent=1))
    atomic_write_text(paths["summary.html"], summary_html(res, [n for n, _ in figs]))
    written = list(paths.values())
    manifest.record(written)
    return written
