"""Effects are named only in their physical sense, and parameter error is not structure (#10).

* A Prandtl tip loss from the independent generator (outside the library) is
  fitted best by the LEV forms with a gain below 1; the fit's residual is at
  the noise, but a LEV adds lift, so nothing is named and the verdict is
  ``unexplained`` with the LEV form as the hypothesis.  (Before this check:
  ``lev_lift`` named, ``explained``.)
* The sense is judged on the blade's out-of-plane force at trim, so a LEV
  stronger inboard with ``k_lev`` a little below 1 (the independent spanwise
  LEV's best fit) still adds lift and passes.
* AR(1) noise at rho 0.95: the held-out flight's prediction carries the
  other flights' estimation error, a smooth residual; the adequacy test
  projects it off the fitted values' directions (before: ``partially
  explained`` on these two datasets with no effect).
"""

import importlib.util
import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from samara_ctrl.discovery import Discovery
from samara_ctrl.discovery.physical import SENSE_Z, sense_check
from samara_ctrl.discovery.results import FitResult
from samara_ctrl.flightdata import read_data_csv
from samara_ctrl.plant import DEFAULT_NODES, specimen
from samara_ctrl.plant.effects import EFFECTS

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "independent_flights.py"
_spec = importlib.util.spec_from_file_location("independent_flights", _PATH)
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)
CASES = {c["id"]: c for c in gen.benchmark_cases(0)}


def _flights(case_id, tmp_path):
    ds = gen.make_dataset(CASES[case_id])
    paths = gen.write_dataset(ds, tmp_path / f"ds{case_id}")
    truth = json.loads((tmp_path / f"ds{case_id}" / "truth.json").read_text())
    return truth, [f for p in paths for f in read_data_csv(p)]


def _problem(name="norberg"):
    base = specimen(name)
    return SimpleNamespace(kind="transient", n_nodes=DEFAULT_NODES, data=[SimpleNamespace(psi=0.0)],
                           augmented=lambda fit: base.replace(
                               **{k: v for k, v in fit.parameters.items() if k not in ("cd0",)},
                               cd0=fit.parameters["cd0"]))


def _fit(name, values, se=1e-3):
    p = {"f": specimen("norberg").f, "cd0": specimen("norberg").cd0, **values}
    return FitResult(name, p, {k: se for k in p}, {}, 0.0, 1, 1, 0.0, True, "", [], [],
                     {k: se for k in p})


@pytest.mark.parametrize("values, violated", [
    ({"k_lev": 0.90}, True), ({"k_lev": 1.20}, False), ({"k_lev": 1.0}, False),
    ({"k_lev": 0.9995}, False),                         # within SENSE_Z standard errors
])
def test_lev_gain_below_one_violates_the_sense(values, violated):
    off = sense_check(_problem(), _fit("lev_lift", values), "lev_lift")
    assert bool(off) is violated
    if off:
        assert off[0]["value"] + SENSE_Z * off[0]["stderr"] < 1.0
        assert "adds lift" in off[0]["why"]


def test_inboard_lev_with_gain_slightly_below_one_still_adds_lift():
    # the independent spanwise LEV (k(root) 2.0) was fitted as k_lev 0.864, k_lspan 1.64
    name = "lev_lift+lev_span"
    assert not sense_check(_problem(), _fit(name, {"k_lev": 0.864, "k_lspan": 1.636}), name)
    # the tip loss of delta 0.25 R: k_lev 0.589, k_lspan 1.01 removes lift
    assert sense_check(_problem(), _fit(name, {"k_lev": 0.589, "k_lspan": 1.006}), name)


def test_effects_without_a_sense_are_not_checked():
    assert [n for n, e in EFFECTS.items() if e.sense] == ["lev_lift", "lev_lift_only", "lev_span"]
    assert sense_check(_problem(), _fit("updraft", {"w": -0.5}), "updraft") == []


def test_tip_loss_is_not_named_a_lev(tmp_path):
    cid = next(i for i, c in CASES.items() if c["form"] == "tip_loss" and c["size"] == 0.25
               and c["rho"] == 0.0)
    truth, flights = _flights(cid, tmp_path)
    d = Discovery(truth["specimen"], correct=False).fit(flights)
    assert d.effect_ == "none" and d.verdict_ == "unexplained"
    assert EFFECTS[d.hypothesis_.split("+")[0]].family == "lev"
    assert d.adequacy_["unphysical"] and "a LEV adds lift" in d.verdict_text_
    assert "less lift than the model" in d.verdict_text_
    # an unphysical model is not built on by forward selection
    last = d.path_[-1]
    assert last["adequate"] or last["next"].startswith("not built on")


@pytest.mark.parametrize("case_id", [134, 140])
def test_ar1_noise_at_rho_095_is_explained_by_the_baseline(case_id, tmp_path):
    case = CASES[case_id]
    assert case["form"] == "none" and case["rho"] == 0.95 and case["noise"] == 0.03
    truth, flights = _flights(case_id, tmp_path)
    d = Discovery(truth["specimen"], correct=False).fit(flights)
    assert d.effect_ == "none" and d.verdict_ == "explained", d.verdict_text_
    assert all(p > 0 for p in d.adequacy_["projected"])
    assert "projected off" in d.adequacy_["test"]
    assert math.isfinite(d.adequacy_["chi2_per_n"])
