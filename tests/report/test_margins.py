"""Loop margins in the conventional form (issue #11): python-control's crossings,
infinity where there is none, never the -179 dB of an integrator's pole."""

import json
import math

import control as ct
import numpy as np
import pytest

from samara_ctrl.report import write_report
from samara_ctrl.report_margins import INF_NOTES, classical_margins, lqr_channel_loop


@pytest.fixture(scope="module")
def designs(norberg, norberg_trim):
    from samara_ctrl.controllers import controlled_plant, design_lqr
    cp = controlled_plant(norberg)
    return {loop: design_lqr(cp, loop, trim=norberg_trim) for loop in ("pitch", "heave", "mimo")}


def _closed_loop_stable(L, k):
    """Whether ``1 + k L`` is stable, from the closed-loop poles (the ground truth)."""
    cl = ct.feedback(k * L, 1)
    p = np.asarray(cl.poles())
    return bool(np.all(np.abs(p) < 1)) if L.isdtime() else bool(np.all(p.real < 0))


def test_continuous_loops_equal_python_control():
    s = ct.tf("s")
    L = 4 / (s + 1) ** 3                         # GM = 2 (6.02 dB) at sqrt(3) rad/s
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(L)
    m = classical_margins(L)
    assert m["gain_margin_up_db"] == pytest.approx(20 * math.log10(gm), rel=1e-12)
    assert m["gain_margin_up_db"] == pytest.approx(20 * math.log10(2.0), rel=1e-9)
    assert m["phase_crossover_up_rad_s"] == pytest.approx(wpc) == pytest.approx(math.sqrt(3))
    assert m["phase_margin_deg"] == pytest.approx(pm) and m["crossover_rad_s"] == pytest.approx(wgc)
    assert m["stability_margin"] == pytest.approx(sm)
    assert m["gain_margin_down_db"] is None and m["notes"] == {
        "gain_margin_down_db": INF_NOTES["gain_margin_down_db"]}
    assert m["corrections"] == []
    # no phase crossover at all: python-control says inf, so do we (None + note "inf")
    L = 1 / (s * (s + 1))
    assert ct.stability_margins(L)[0] == math.inf
    m = classical_margins(L)
    assert m["gain_margin_up_db"] is None and m["notes"]["gain_margin_up_db"].startswith("inf")
    assert m["phase_margin_deg"] == pytest.approx(ct.stability_margins(L)[1])


@pytest.mark.parametrize("loop", ["pitch", "heave", "mimo"])
def test_lqr_margins_against_python_control_and_the_closed_loop_poles(designs, loop):
    c = designs[loop]
    for j in range(len(c.inputs)):
        L = lqr_channel_loop(c, j)
        gms, pms, sms, wpcs, wgcs, wss = (np.atleast_1d(v) for v in
                                          ct.stability_margins(L, returnall=True))
        m = classical_margins(L)
        # phase and stability margins are python-control's, unchanged
        k = int(np.argmin(np.abs(pms)))
        assert m["phase_margin_deg"] == pytest.approx(pms[k], rel=1e-12)
        assert m["crossover_rad_s"] == pytest.approx(wgcs[k], rel=1e-12)
        assert m["stability_margin"] == pytest.approx(sms.min(), rel=1e-12)
        # python-control's only phase crossovers (if any) are at w = 0, on the integrator's
        # pole z = 1, where it evaluated L at its pole: those are dropped, never -179 dB
        assert np.all(wpcs == 0.0)
        assert any(abs(pole - 1) < 1e-9 for pole in L.poles())
        assert sum("dropped" in t for t in m["corrections"]) == wpcs.size
        # the Nyquist-frequency crossing python-control's filter drops is the real GM up
        nyq = float(np.real(np.asarray(L(-1.0)).ravel()[0]))
        assert nyq < 0
        assert m["phase_crossover_up_rad_s"] == pytest.approx(math.pi / c.dt)
        k_up = 10 ** (m["gain_margin_up_db"] / 20)
        assert k_up == pytest.approx(-1 / nyq, rel=1e-12)
        assert 1.5 < k_up < 2.2
        # the ground truth: the closed loop of k L, stable just inside, unstable just outside
        assert _closed_loop_stable(L, k_up * (1 - 1e-4))
        assert not _closed_loop_stable(L, k_up * (1 + 1e-4))
        # no gain-reduction margin: stable for every reduction down to (near) zero
        assert m["gain_margin_down_db"] is None
        assert m["notes"]["gain_margin_down_db"].startswith("inf")
        assert all(_closed_loop_stable(L, kk) for kk in np.logspace(-4, 0, 41))


def test_report_shows_conventional_margins(tmp_path):
    write_report("norberg", tmp_path, controller="lqr")
    page = (tmp_path / "report.html").read_text()
    md = (tmp_path / "report.md").read_text()
    d = json.loads((tmp_path / "report.json").read_text())
    for text in (page, md):
        assert "−179" not in text and "-179" not in text and "212.9" not in text
        assert "GM down (dB below nominal)" in text and "∞" in text
        assert "python-control" in text and "control.stability_margins" in text
    for name, ctrl in d["controller"].items():
        for ch, m in ctrl["margins"].items():
            if ch == "mimo_disk_margin":
                continue
            assert m["gain_margin_down_db"] is None
            assert m["notes"]["gain_margin_down_db"].startswith("inf")
            assert 3 < m["gain_margin_up_db"] < 7          # finite: the Nyquist crossing
            assert m["phase_margin_deg"] > 30 and m["disk_margin"] > 0.3
