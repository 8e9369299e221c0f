"""The report's figures (issue #14): fixed layouts (no tight_layout) that clip nothing,
figure objects kept and reused with the same pixels as fresh ones, no pyplot.

Every text a figure draws (titles, axis labels, the drawn tick labels, offset texts, the
suptitle) must lie inside the figure and clear of the texts and plotting areas of the
other panels, for every catalogue specimen's report figures and the CLI's figures.
Nothing is timed (benchmarks/bench_report.py prints the figures).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from samara_ctrl import plots  # noqa: E402
from samara_ctrl.plant import catalogue, specimen, trim  # noqa: E402
from samara_ctrl.plant.simulation import simulate_arrays  # noqa: E402
from samara_ctrl.report import FIGURE_DPI, _png, build_report  # noqa: E402
from samara_ctrl.stability import eigen_sweep, psi_sweep  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _drawn_texts(fig):
    """``[(owner, parent, text artist)]`` of everything drawn; owner: the axes (an inset is
    its own owner, its panel the parent), None for the figure's suptitle."""
    fig.set_dpi(FIGURE_DPI)
    fig.canvas.draw()
    out = []
    if fig._suptitle is not None and fig._suptitle.get_text():
        out.append((None, None, fig._suptitle))
    for ax in fig.axes:
        for a in (ax, *ax.child_axes):
            if not a.get_visible():
                continue
            texts = [a.title, a._left_title, a._right_title, a.xaxis.label, a.yaxis.label,
                     a.xaxis.offsetText, a.yaxis.offsetText]
            for axis in (a.xaxis, a.yaxis):
                for tick in axis._update_ticks():
                    texts += [tick.label1, tick.label2]
            out += [(a, ax, t) for t in texts if t.get_visible() and t.get_text()]
    return out


def check_layout(fig):
    """Assert nothing is clipped by the figure's edges or overlaps another panel."""
    r = fig.canvas.get_renderer()
    W, H = fig.canvas.get_width_height(physical=True)
    items = [(a, t, t.get_window_extent(r), parent) for a, parent, t in _drawn_texts(fig)]
    problems = []
    for a, t, bb, _ in items:
        if bb.x0 < -0.5 or bb.y0 < -0.5 or bb.x1 > W + 0.5 or bb.y1 > H + 0.5:
            problems.append(f"{t.get_text()!r} leaves the figure ({bb.bounds}, figure {W}x{H})")
    for a, t, bb, parent in items:
        for b in fig.axes:                  # the panels (an inset lies inside its own)
            if b is not parent and b.get_visible() and bb.overlaps(b.get_window_extent(r)):
                problems.append(f"{t.get_text()!r} overlaps another panel")
    for i, (a, t, bb, _) in enumerate(items):
        for b, u, cc, _ in items[i + 1:]:
            if a is not b and bb.overlaps(cc):
                problems.append(f"{t.get_text()!r} overlaps {u.get_text()!r}")
    assert not problems, "\n".join(problems[:10])


def _report_figures(name, psi=0.0, cd0=None):
    p = specimen(name)
    tr = trim(p, psi, cd0)
    tra = simulate_arrays(p, t_end=2.0, psi=psi, cd0=cd0)
    yield plots.plot_eigen_sweep(eigen_sweep(p, psi=psi, cd0=cd0), fig=plots.REUSE)
    yield plots.plot_psi_sweep(psi_sweep(p, cd0=cd0), fig=plots.REUSE)
    yield plots.plot_transient(tra, labels=["from rest"], trim=tr, fig=plots.REUSE,
                               title=f"{p.name}: transient from rest at ψ = "
                                     f"{math.degrees(psi):.3g}°, C_D0 = {tr.cd0:.4g}")


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_report_figures_clip_nothing(name):
    for fig in _report_figures(name):
        check_layout(fig)


def test_report_figures_away_from_the_defaults_clip_nothing():
    for fig in _report_figures("holden-2", psi=math.radians(-8.0), cd0=0.9):
        check_layout(fig)


def test_cli_figures_clip_nothing(norberg, norberg_trim):
    import matplotlib.pyplot as plt

    from samara_ctrl.closed_loop import simulate_closed_loop
    from samara_ctrl.controllers import controlled_plant, design_lqr
    from samara_ctrl.plant import simulate
    fig = plots.plot_transient(simulate(norberg, t_end=1.0, x0=[0.3, 0.0, 60.0, -0.5]),
                               labels=["simulation"], trim=norberg_trim,
                               title="norberg: transient from x0=[0.3, 0.0, 60.0, -0.5]")
    check_layout(fig)
    plt.close(fig)
    cp = controlled_plant(norberg)
    res = simulate_closed_loop(cp, design_lqr(cp, "mimo", trim=norberg_trim), 1.0,
                               trim=norberg_trim)
    fig = plots.plot_closed_loop([("lqr-mimo", res)], cp,
                                 title="norberg: gust, lqr-mimo (loop mimo) - criteria HOLD")
    check_layout(fig)
    plt.close(fig)


def _pixels(png):
    from PIL import Image
    import io
    return np.asarray(Image.open(io.BytesIO(png)))


def test_a_reused_figure_draws_the_same_pixels_as_a_fresh_one(norberg, norberg_trim):
    tra = simulate_arrays(norberg, t_end=2.0)
    sweep, psis = eigen_sweep(norberg), psi_sweep(norberg)

    def draw():
        return [_png(plots.plot_psi_sweep(psis, fig=plots.REUSE)),
                _png(plots.plot_transient(tra, labels=["from rest"], trim=norberg_trim,
                                          title="t", fig=plots.REUSE)),
                _png(plots.plot_eigen_sweep(sweep, fig=plots.REUSE))]

    draw()                                        # this thread's kept figures, now used
    reused = draw()
    fresh = []
    th = threading.Thread(target=lambda: fresh.extend(draw()))   # a new thread: new figures
    th.start()
    th.join()
    for a, b in zip(reused, fresh):
        assert np.array_equal(_pixels(a), _pixels(b))
    # psi and transient shared one figure object; the transient shows no psi-sweep artist
    fig = plots.plot_transient(tra, fig=plots.REUSE)
    assert fig is plots.plot_psi_sweep(psis, fig=plots.REUSE)


def test_the_png_is_savefig_s_pixels(norberg):
    import io
    fig = plots.plot_psi_sweep(psi_sweep(norberg), fig=plots.REUSE)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=FIGURE_DPI)
    assert np.array_equal(_pixels(_png(fig)), _pixels(buf.getvalue())[..., :3])


def test_no_layout_engine_runs(monkeypatch):
    from matplotlib.figure import Figure

    def refuse(*a, **k):
        raise AssertionError("tight_layout called")
    monkeypatch.setattr(Figure, "tight_layout", refuse)
    content = build_report("norberg")
    assert content["ok"] and len(content["figures"]) == 3
    for fig in _report_figures("norberg"):
        assert fig.get_layout_engine() is None


def test_the_report_imports_no_pyplot(tmp_path):
    code = ("import json, sys\n"
            "from samara_ctrl.report import write_report\n"
            f"write_report('norberg', {str(tmp_path / 'r')!r})\n"
            "print(json.dumps([m for m in ('matplotlib.pyplot',) if m in sys.modules]))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.splitlines()[-1]) == []


def test_a_reused_figure_starts_its_colours_again(norberg):
    # before: a kept figure's colour cycle went on from its previous use (a report after a
    # two-run plot drew its transient in the second colour)
    import matplotlib
    tra = simulate_arrays(norberg, t_end=1.0)
    plots.plot_transient([tra, tra], labels=["a", "b"], fig=plots.REUSE)
    fig = plots.plot_transient(tra, labels=["a"], fig=plots.REUSE)
    first = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"][0]
    assert matplotlib.colors.same_color(fig.axes[0].lines[0].get_color(), first)
