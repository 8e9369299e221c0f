"""The transient and closed-loop population studies (issue #12).

Each study's record is checked against the single-specimen function it
wraps (``simulate_arrays``, ``run_scenario``), on members whose trims are
built here from ``trim_batch`` column by column (so they do not depend on
the chunking).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from samara_ctrl.errors import InputError
from samara_ctrl.plant import TrimError, specimen, trim_batch
from samara_ctrl.population.chunk import Chunk, ChunkTrim
from samara_ctrl.population.registry import get_study

SP = specimen("norberg")
BAD = 2                                    # the member with C_D0 < 0: no trim


def members(m, bad=None):
    """``m`` members around norberg (mass and chord varied by a few %)."""
    rng = np.random.default_rng(12)
    p = np.repeat(SP.vector()[:, None], m, axis=1)
    p[0] *= 1 + 0.04 * rng.standard_normal(m)
    p[2] *= 1 + 0.03 * rng.standard_normal(m)
    u = np.vstack([np.zeros(m), np.full(m, SP.cd0), np.zeros(m)])
    if bad is not None:
        u[1, bad] = -0.1
    return p, u


def chunk_trim(p, u):
    m = p.shape[1]
    x, lam, res = np.full((4, m), np.nan), np.full(m, np.nan), np.full(m, np.nan)
    ok, err = np.zeros(m, dtype=bool), [""] * m
    for j in range(m):
        try:
            b = trim_batch(p[:, j], u[0, j], u[1, j], u[2, j])
        except TrimError as exc:
            err[j] = str(exc)
            continue
        x[:, j], lam[j], res[j], ok[j] = b.x[:, 0], b.lam[0], b.residual[0], True
    return ChunkTrim(x, lam, res, ok, err)


def run(study, p, u, start=0, seed=3, **options):
    c = Chunk(start, p, u, seed=seed, options=options)
    return get_study(study).run(c, chunk_trim(p, u)), c


# ----------------------------------------------------------------------
# transient
# ----------------------------------------------------------------------
def test_transient_matches_a_direct_simulation_exactly():
    from samara_ctrl.plant import SamaraParams, simulate_arrays
    from samara_ctrl.plant.model import PARAM_NAMES
    from samara_ctrl.population.transient import NEIGHBOURHOOD

    p, u = members(3)
    release = {"theta": 0.1, "phi_dot": 10.0, "v0": "trim"}
    out, _ = run("transient", p, u, release=release, t_end=2.0)
    tr = chunk_trim(p, u)
    assert out.errors == [""] * 3
    for j in range(3):
        params = SamaraParams(name="x", cd0=SP.cd0, **dict(zip(PARAM_NAMES, p[:, j])))
        xt = tr.x[:, j]
        sim = simulate_arrays(params, 2.0, [0.1, 0.0, 10.0, xt[3], 0.0, 0.0], psi=0.0,
                              cd0=SP.cd0, w=0.0, with_position=True)
        t, X = sim.time, sim.states
        tol = [NEIGHBOURHOOD["theta"], NEIGHBOURHOOD["theta_dot"],
               NEIGHBOURHOOD["phi_dot_rel"] * abs(xt[2]), NEIGHBOURHOOD["v0_rel"] * abs(xt[3])]
        d = np.max([np.abs(X[i] - xt[i]) / tol[i] for i in range(4)], axis=0)
        k = max(i for i in range(t.size) if d[i] > 1) + 1       # released outside
        assert k < t.size
        assert out.columns["tr_time_to_autorotation"][j] == t[k]
        assert out.columns["tr_height_lost"][j] == X[5, 0] - X[5, k]
        assert out.columns["tr_peak_descent_speed"][j] == np.max(-X[3])
        assert out.columns["tr_final_distance"][j] == d[-1]
        assert out.columns["tr_autorotates"][j]
    assert 0.2 < out.columns["tr_time_to_autorotation"].min() < 2.0
    assert np.all(out.columns["tr_height_lost"] > 0)


def test_released_at_trim_autorotates_at_once():
    p, u = members(2)
    out, _ = run("transient", p, u, release="trim")
    assert list(out.columns["tr_time_to_autorotation"]) == [0.0, 0.0]
    assert list(out.columns["tr_height_lost"]) == [0.0, 0.0]
    assert out.columns["tr_autorotates"].all()
    assert np.all(out.columns["tr_final_distance"] < 1e-6)


def test_default_release_is_at_rest_and_columns_are_declared():
    from samara_ctrl.population.transient import release_state

    assert list(release_state(None, [0.3, 0, 80, -0.8])) == [0.0] * 6
    assert list(release_state({"theta": "trim"}, [0.3, 0, 80, -0.8])) == [0.3] + [0.0] * 5
    p, u = members(2)
    out, _ = run("transient", p, u)
    study = get_study("transient")
    assert list(out.columns) == [c.name for c in study.columns]
    assert [c.name for c in study.columns_for({"t_end": 1.0})] == list(out.columns)
    assert out.columns["tr_autorotates"].all()


def test_failed_trim_and_failed_simulation_give_error_records(monkeypatch):
    import samara_ctrl.plant as plant
    from samara_ctrl.plant import SimulationError

    p, u = members(4, bad=BAD)
    real = plant.simulate_arrays

    def flaky(params, *a, **kw):
        if params.name == "member 3":
            raise SimulationError("pitch of 'member 3' reached |theta| >= 90 deg at t=0.1 s")
        return real(params, *a, **kw)

    monkeypatch.setattr(plant, "simulate_arrays", flaky)
    out, _ = run("transient", p, u)
    assert out.errors[0] == out.errors[1] == ""
    assert out.errors[BAD].startswith("transient: ") and "cd0=-0.1" in out.errors[BAD]
    assert out.errors[3] == "transient: pitch of 'member 3' reached |theta| >= 90 deg at t=0.1 s"
    for j in (BAD, 3):
        assert not out.columns["tr_autorotates"][j]
        assert all(math.isnan(out.columns[k][j]) for k in out.columns if k != "tr_autorotates")
    assert out.columns["tr_autorotates"][:2].all()


# ----------------------------------------------------------------------
# closed loop
# ----------------------------------------------------------------------
def test_closed_loop_record_agrees_with_run_scenario():
    from samara_ctrl.closed_loop import dryden_turbulence, run_scenario
    from samara_ctrl.controllers import controlled_plant
    from samara_ctrl.population.closed_loop_study import RNG_STREAM

    p, u = SP.vector()[:, None], np.array([[0.0], [SP.cd0], [0.0]])
    out, chunk = run("closed-loop", p, u, start=5, seed=7, gust_sigma=0.2)
    assert out.errors == [""]
    seed = int(chunk.rng(0, stream=RNG_STREAM).integers(0, 2 ** 63 - 1))
    gust = dryden_turbulence(0.2, length_scale=5.0, t_end=10.0, seed=seed)
    lo = np.array([controlled_plant().servo.lower, controlled_plant().drag.lower])
    hi = np.array([controlled_plant().servo.upper, controlled_plant().drag.upper])
    for sc, g in (("heave-step", None), ("gust", gust)):
        ref = run_scenario(SP, sc, "lqr", gust=g)
        m, pre = ref["metrics"], f"cl_lqr_{sc.replace('-', '_')}_"
        col = {k[len(pre):]: v[0] for k, v in out.columns.items() if k.startswith(pre)}
        assert col["settled"] == m["settled"] and col["criteria_hold"] == m["criteria_hold"]
        if m["settling_time"] is None:
            assert math.isnan(col["settling_time"])
        else:
            assert col["settling_time"] == m["settling_time"]
        assert col["peak_dev_theta_deg"] == m["peak_deviation"]["theta_deg"]
        assert col["peak_dev_v0"] == m["peak_deviation"]["v0"]
        assert col["limit_violation"] == m["input_limit_violation"]
        assert col["fallbacks"] == m["fallbacks"]
        us = ref["result"].u_samples
        at = (us <= lo[:, None] + 1e-12) | (us >= hi[:, None] - 1e-12)
        assert col["saturated_fraction"] == pytest.approx(np.mean(at.any(axis=0)))
        mg = ref["controller"].margins()
        chans = [v for k, v in mg.items() if k != "mimo_disk_margin"]
        assert col["phase_margin_deg"] == min(c["phase_margin_deg"] for c in chans)
        disk = mg["mimo_disk_margin"]["disk_margin"] if sc == "gust" else chans[0]["disk_margin"]
        assert col["disk_margin"] == disk > 0
    # the Dryden realisation, not the scenario's 1-cos gust, was flown
    assert out.columns["cl_lqr_gust_peak_dev_v0"][0] != \
        run_scenario(SP, "gust", "lqr")["metrics"]["peak_deviation"]["v0"]


def test_closed_loop_failed_trim_is_an_error_record():
    p, u = members(3, bad=BAD)
    out, _ = run("closed-loop", p, u, scenarios=("heave-step",), margins=False)
    assert out.errors[0] == out.errors[1] == ""
    assert out.errors[BAD].startswith("closed-loop: ") and "cd0=-0.1" in out.errors[BAD]
    assert not out.columns["cl_lqr_heave_step_settled"][BAD]
    assert math.isnan(out.columns["cl_lqr_heave_step_peak_dev_v0"][BAD])
    assert out.columns["cl_lqr_heave_step_criteria_hold"][:2].all()


def test_closed_loop_combination_error_names_controller_and_scenario(monkeypatch):
    import samara_ctrl.closed_loop as cl
    from samara_ctrl.controllers import ActuatorRangeError

    real = cl.run_scenario

    def picky(spec, scenario, controller="lqr", **kw):
        if scenario == "gust":
            raise ActuatorRangeError(f"the C_D0 box excludes the trim of {spec.name!r}")
        return real(spec, scenario, controller, **kw)

    monkeypatch.setattr(cl, "run_scenario", picky)
    p, u = members(1)
    out, _ = run("closed-loop", p, u, margins=False)
    assert out.errors == ["closed-loop lqr/gust: the C_D0 box excludes the trim of 'member 0'"]
    assert out.columns["cl_lqr_heave_step_criteria_hold"][0]
    assert not out.columns["cl_lqr_gust_settled"][0]
    assert math.isnan(out.columns["cl_lqr_gust_peak_dev_theta_deg"][0])


def test_closed_loop_mpc_record_agrees_with_run_scenario():
    from samara_ctrl.closed_loop import run_scenario

    p, u = SP.vector()[:, None], np.array([[0.0], [SP.cd0], [0.0]])
    out, _ = run("closed-loop", p, u, controllers=("mpc",), scenarios=("heave-step",))
    assert out.errors == [""]
    assert not any("margin" in k for k in out.columns)
    m = run_scenario(SP, "heave-step", "mpc", mpc_options={"codegen": False})["metrics"]
    assert out.columns["cl_mpc_heave_step_criteria_hold"][0] == m["criteria_hold"]
    assert out.columns["cl_mpc_heave_step_peak_dev_v0"][0] == m["peak_deviation"]["v0"]
    assert out.columns["cl_mpc_heave_step_fallbacks"][0] == m["fallbacks"]


def test_closed_loop_columns_follow_the_options():
    study = get_study("closed-loop")
    names = [c.name for c in study.columns]
    assert "cl_lqr_gust_settled" in names and "cl_lqr_heave_step_disk_margin" in names
    cols = [c.name for c in study.columns_for({"controllers": ["open", "lqr"],
                                               "scenarios": ["pitch-step"], "margins": False})]
    assert cols[0] == "cl_open_pitch_step_settled" and "cl_lqr_pitch_step_fallbacks" in cols
    assert not any("margin" in c for c in cols)
    assert len(set(names)) == len(names)


# ----------------------------------------------------------------------
# determinism and options
# ----------------------------------------------------------------------
def test_records_do_not_depend_on_the_chunking():
    p, u = members(8, bad=5)
    tr = chunk_trim(p, u)
    opts = {"scenarios": ("gust",), "margins": False, "release": {"theta": 0.2}, "t_end": 1.5}
    for name in ("transient", "closed-loop"):
        study = get_study(name)
        whole = study.run(Chunk(0, p, u, seed=11, options=opts), tr)
        parts = [study.run(Chunk(a, p[:, a:b], u[:, a:b], seed=11, options=opts),
                           ChunkTrim(tr.x[:, a:b], tr.lam[a:b], tr.residual[a:b], tr.ok[a:b],
                                     tr.error[a:b])) for a, b in ((0, 4), (4, 8))]
        assert whole.errors == parts[0].errors + parts[1].errors
        assert whole.errors[5] != ""
        for k, v in whole.columns.items():
            joined = np.concatenate([parts[0].columns[k], parts[1].columns[k]])
            assert v.dtype == joined.dtype
            assert np.array_equal(v, joined, equal_nan=v.dtype.kind == "f"), k
    # different members fly different gusts
    g = whole.columns["cl_lqr_gust_peak_dev_v0"]
    assert len(set(g[np.isfinite(g)])) == 7


@pytest.mark.parametrize("study,options,words", [
    ("transient", {"t_end": 0}, ["'t_end'", "> 0"]),
    ("transient", {"t_end": -1.0}, ["'t_end'", "> 0"]),
    ("transient", {"release": {"theta": 2.0}}, ["'release'", "'theta'", "pi/2"]),
    ("transient", {"release": {"psi": 0.1}}, ["'release'", "unknown", "psi"]),
    ("transient", {"release": "rest"}, ["'release'", "'trim'"]),
    ("closed-loop", {"controllers": ("lqr", "pid")}, ["'controllers'", "pid", "mpc"]),
    ("closed-loop", {"scenarios": ("hover",)}, ["'scenarios'", "hover", "heave-step"]),
    ("closed-loop", {"gust_sigma": -0.1}, ["'gust_sigma'", ">= 0", "m/s"]),
    ("closed-loop", {"closed_loop_t_end": 0.0}, ["'closed_loop_t_end'", "> 2"]),
    ("closed-loop", {"gust_in": ("storm",)}, ["'gust_in'", "storm"]),
    ("closed-loop", {"mpc_solver": "magic"}, ["'mpc_solver'", "magic", "ipopt"]),
    ("closed-loop", {"controllers": ()}, ["'controllers'", "at least one"]),
    ("closed-loop", {"mpc_options": {"horizonx": 3}}, ["'mpc_options'", "horizonx"]),
    ("closed-loop", {"margins": "yes"}, ["'margins'", "True or False"]),
])
def test_bad_options_are_refused_naming_the_option(study, options, words):
    s = get_study(study)
    with pytest.raises(InputError) as exc:
        s.check_options(options)
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))
    p, u = members(1)
    with pytest.raises(InputError):              # run refuses them too, before any work
        s.run(Chunk(0, p, u, options=options), chunk_trim(p, u))
