"""plot_closed_loop draws each run's own wind and only the references its loop tracks."""

import math

import control as ct
import numpy as np
import pytest

from samara_ctrl.closed_loop import ClosedLoopResult, OpenLoop, tracked_outputs
from samara_ctrl.plots import plot_closed_loop


def _run(w_peak, tracked, theta_ref, v0_ref):
    t = np.linspace(0.0, 1.0, 51)
    x = np.vstack([0.35 + 0.01 * t, np.zeros_like(t), 84 + t, -0.83 + 0.01 * t,
                   np.zeros_like(t), 0.124 + 0 * t])
    w = w_peak * np.sin(math.pi * t) ** 2
    u = np.vstack([np.zeros_like(t), 0.124 + 0 * t, w])
    resp = ct.TimeResponseData(t, x, x, u, state_labels=["theta", "theta_dot", "phi_dot", "v0",
                                                         "psi", "cd0"],
                               input_labels=["psi_cmd", "cd0_cmd", "w"])
    ts = t[::5]
    ref = np.vstack([np.full(ts.size, theta_ref), np.full(ts.size, v0_ref)])
    return ClosedLoopResult(resp, ts, np.zeros((2, ts.size)), ref, np.zeros(ts.size), 0, 1.0,
                            tracked=tracked)


def _lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_each_run_draws_its_own_wind_and_tracked_references():
    import matplotlib.pyplot as plt
    heave = _run(0.0, ("v0",), 0.35, -0.75)              # still air, tracks v0 only
    gust = _run(0.5, ("theta", "v0"), 0.36, -0.83)       # a gust, tracks both
    opened = _run(0.5, (), 0.35, -0.83)                   # open loop: tracks nothing
    fig = plot_closed_loop([("heave", heave), ("gust", gust), ("open", opened)])
    ax = fig.axes
    wind = _lines(ax[5])
    assert set(wind) == {"heave: w", "gust: w", "open: w"}
    assert np.allclose(wind["heave: w"].get_ydata(), 0.0)
    assert np.allclose(wind["gust: w"].get_ydata(), gust.response.inputs[2])
    assert max(wind["gust: w"].get_ydata()) == pytest.approx(0.5, rel=1e-3)
    theta, v0 = _lines(ax[0]), _lines(ax[1])
    assert "heave reference" not in theta                # the heave loop tracks no theta
    assert "open reference" not in theta and "open reference" not in v0
    assert "gust reference" in theta and "gust reference" in v0 and "heave reference" in v0
    assert np.allclose(theta["gust reference"].get_ydata(), math.degrees(0.36))
    assert np.allclose(v0["heave reference"].get_ydata(), -0.75)
    assert np.allclose(v0["gust reference"].get_ydata(), -0.83)
    # each run's reference is drawn in that run's colour
    assert v0["heave reference"].get_color() == v0["heave"].get_color()
    assert v0["gust reference"].get_color() == v0["gust"].get_color() != v0["heave"].get_color()
    plt.close(fig)


def test_a_controller_that_does_not_say_gets_every_finite_reference():
    import matplotlib.pyplot as plt
    run = _run(0.0, None, 0.35, np.nan)                   # v0 has no reference (NaN)
    fig = plot_closed_loop([("custom", run)])
    assert "custom reference" in _lines(fig.axes[0])
    assert "custom reference" not in _lines(fig.axes[1])
    plt.close(fig)


def test_tracked_outputs_of_the_toolbox_controllers(norberg, norberg_trim):
    from samara_ctrl.closed_loop import simulate_closed_loop
    from samara_ctrl.controllers import LimitedCommands, controlled_plant, design_lqr
    cp = controlled_plant(norberg)
    heave = design_lqr(cp, "heave", trim=norberg_trim)
    assert tracked_outputs(heave) == ("v0",)
    assert tracked_outputs(design_lqr(cp, "mimo", trim=norberg_trim)) == ("theta", "v0")
    assert tracked_outputs(LimitedCommands(heave, cp, norberg_trim, 0.02)) == ("v0",)
    assert tracked_outputs(OpenLoop(cp, norberg_trim)) == ()
    assert tracked_outputs(lambda t, x, ref: (0.0, 0.124)) is None
    res = simulate_closed_loop(cp, heave, 0.1, trim=norberg_trim)
    assert res.tracked == ("v0",)
