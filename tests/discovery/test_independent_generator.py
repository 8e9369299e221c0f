"""The independent flight generator of the discovery benchmark (issue #10, item 7).

``benchmarks/independent_flights.py`` is a test oracle: a separately written
numpy/scipy model of the paper.  These tests state what it is worth:

* without an effect it agrees with :func:`samara_ctrl.plant.simulate` to
  better than 1e-4 of each channel's peak (measured ~7e-6: the midpoint rule
  on 160 cells against 12-node Gauss-Legendre) from the paper's case-2 start;
* its copies of the toolbox's own effect forms agree likewise;
* every effect form changes the measured trajectory;
* its lift-only LEV differs from the toolbox's ``k_lev`` form (so the
  benchmark tests a form mismatch, not the toolbox's own form);
* its CSV files are read back by :func:`samara_ctrl.flightdata.read_data_csv`;
* its AR(1) noise has the requested lag-1 autocorrelation;
* the same seed gives the same datasets, and there are >= 150 of them.
"""

import ast
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from samara_ctrl.flightdata import read_data_csv
from samara_ctrl.plant import simulate, specimen

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "independent_flights.py"
_spec = importlib.util.spec_from_file_location("independent_flights", _PATH)
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)

#: Agreement stated for the benchmark: max |difference| / max |channel| per channel.
AGREEMENT = 1e-4
T = np.arange(151) / 100.0          # 1.5 s at 100 Hz


def _rel(y, ref):
    return np.max(np.abs(y - ref), axis=1) / np.max(np.abs(ref), axis=1)


def test_generator_does_not_use_the_toolbox_model():
    imported = []
    for node in ast.walk(ast.parse(_PATH.read_text())):
        if isinstance(node, ast.Import):
            imported += [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            imported += [(node.module, a.name) for a in node.names]
    toolbox = [(m, n) for m, n in imported if m.startswith("samara_ctrl")]
    assert toolbox == [("samara_ctrl.plant", "specimen")]       # parameter values only
    assert not any(m.startswith("casadi") for m, _ in imported)


@pytest.mark.parametrize("name", ["norberg", "samara-3"])
def test_no_effect_agrees_with_simulate(name):
    y = gen.simulate_states(name, T, gen.CASE2_X0)
    ref = np.asarray(simulate(specimen(name), t_eval=T, x0=gen.CASE2_X0).states)
    assert np.all(_rel(y, ref) < AGREEMENT), _rel(y, ref)


@pytest.mark.parametrize("eff, toolbox", [
    ({"w": 0.15}, {"w": 0.15}),
    ({"psi0": math.radians(1.5)}, {"params": {"psi0": math.radians(1.5)}}),
    ({"m_a": 0.3 * 1.3e-4}, {"params": {"m_a": 0.3 * 1.3e-4}}),
    ({"k_both": 1.25}, {"params": {"k_lev": 1.25}}),
    ({"b2": 0.5 * 1.225 * 3e-4}, {"params": {"cds": 3e-4}}),
])
def test_toolbox_forms_agree_with_simulate(eff, toolbox):
    p = specimen("norberg")
    if "params" in toolbox:
        p = p.replace(**toolbox["params"])
    y = gen.simulate_states("norberg", T, gen.CASE2_X0, eff=eff)
    ref = np.asarray(simulate(p, t_eval=T, x0=gen.CASE2_X0, w=toolbox.get("w", 0.0)).states)
    assert np.all(_rel(y, ref) < AGREEMENT), _rel(y, ref)


def test_every_effect_form_changes_the_trajectory():
    sizes = {f: s for f, s, _ in [(f, ss[-1], r) for f, ss, r in gen._PLAN]}
    for form in gen.FORMS:
        if form == "none":
            continue
        case = {"id": 0, "specimen": "norberg", "form": form, "size": sizes[form],
                "noise": 0.01, "rho": 0.0, "seed": 3}
        truth = gen.make_dataset(case)["truth"]
        assert truth["snr"] > 1.0, (form, truth["snr"])
        assert truth["family"] == gen.FAMILY[form]


def test_lift_only_lev_differs_from_the_toolbox_k_lev():
    k = 1.15
    lift_only = gen.simulate_states("norberg", T, gen.CASE2_X0, eff={"k_lift": k})
    ref = np.asarray(simulate(specimen("norberg", k_lev=k), t_eval=T, x0=gen.CASE2_X0).states)
    # the toolbox's form is reproduced (see above); the lift-only form is far from it
    assert np.max(_rel(lift_only, ref)) > 100 * AGREEMENT
    # ... and the difference is more than a rescaling of the gain: no k_lev on a
    # fine grid comes as close to the lift-only trajectory as the tolerance
    def err(kk):
        y = simulate(specimen("norberg", k_lev=kk), t_eval=T, x0=gen.CASE2_X0).states
        return float(np.max(_rel(lift_only, np.asarray(y))))
    best = min(err(kk) for kk in np.linspace(1.0, 1.3, 13))
    assert best > 10 * AGREEMENT


def test_csv_files_are_read_back(tmp_path):
    case = gen.benchmark_cases()[20]
    ds = gen.make_dataset(case)
    paths = gen.write_dataset(ds, tmp_path / "ds")
    assert (tmp_path / "ds" / "truth.json").exists()
    for p, fl in zip(paths, ds["flights"]):
        [read] = read_data_csv(p)
        assert list(read.channels) == list(gen.CHANNELS)
        np.testing.assert_allclose(read.t, fl["t"], atol=1e-12)
        for c in gen.CHANNELS:
            np.testing.assert_allclose(read.channels[c], fl["channels"][c], rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("rho", [0.8, 0.95])
def test_ar1_noise_has_the_requested_lag1_autocorrelation(rho):
    e = gen.ar1_noise(np.random.default_rng(5), 40000, 0.7, rho)
    r1 = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert abs(r1 - rho) < 0.01
    assert abs(np.std(e) / 0.7 - 1.0) < 0.1


def test_dataset_noise_is_ar1_and_white_when_asked():
    def lag1(case):
        ds = gen.make_dataset(case)
        r = []
        for fl in ds["flights"]:
            for c in gen.CHANNELS:
                e = fl["channels"][c] - fl["clean"][c]
                r.append(np.corrcoef(e[:-1], e[1:])[0, 1])
        return float(np.mean(r))
    base = {"id": 0, "specimen": "norberg", "form": "none", "size": None, "noise": 0.02, "seed": 11}
    assert abs(lag1({**base, "rho": 0.9}) - 0.9) < 0.1
    assert abs(lag1({**base, "rho": 0.0})) < 0.1


def test_seeded_and_large_enough():
    cases = gen.benchmark_cases(0)
    assert len(cases) >= 150
    assert cases == gen.benchmark_cases(0)
    a, b = gen.make_dataset(cases[7]), gen.make_dataset(cases[7])
    for fa, fb in zip(a["flights"], b["flights"]):
        for c in gen.CHANNELS:
            np.testing.assert_array_equal(fa["channels"][c], fb["channels"][c])
    assert {c["specimen"] for c in cases} >= {"norberg", "holden-1", "holden-2", "samara-1"}
