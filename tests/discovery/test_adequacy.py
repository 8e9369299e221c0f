"""Adequacy, coloured noise and the three verdicts (issue #10, items 1 and 5).

Constructed data, few candidates, so that each verdict is shown quickly:

* ``explained``: a listed effect (updraft) at its default size, in its own form;
* ``partially explained`` / ``unexplained``: an out-of-library effect (pitch
  damping) from the independent generator ``benchmarks/independent_flights.py``;
* no false discovery on AR(1) noise (rho 0.9) without an effect, whose noise
  model shows the colour;
* a verdict never says "too weak" (and says what was seen) when chi2/N >> 1.
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from samara_ctrl.discovery import VERDICTS, Discovery
from samara_ctrl.discovery.adequacy import chi2_threshold, ljung_box
from samara_ctrl.discovery.noise import ar1_noise_model, noise_estimate, whiten
from samara_ctrl.flightdata import generate_flight, read_data_csv

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "independent_flights.py"
_spec = importlib.util.spec_from_file_location("independent_flights", _PATH)
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)

X0S = [None, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
       [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]
_CACHE = {}


def _independent(tmp_path_factory, form, size, noise, rho, seed):
    ds = gen.make_dataset({"id": 0, "specimen": "norberg", "form": form, "size": size,
                           "noise": noise, "rho": rho, "seed": seed})
    paths = gen.write_dataset(ds, tmp_path_factory.mktemp(form))
    return [f for p in paths for f in read_data_csv(p)]


@pytest.fixture(scope="module")
def explained():
    return Discovery("norberg", candidates=["updraft", "lev_lift"]).fit(
        [generate_flight("norberg", "updraft", seed=j, x0=X0S[j]) for j in range(3)])


@pytest.fixture(scope="module")
def out_of_library(tmp_path_factory):
    fl = _independent(tmp_path_factory, "pitch_damping", 10.0, 0.02, 0.0, 11)
    return Discovery("norberg", candidates=["updraft", "lev_lift", "roll_offset"]).fit(fl)


@pytest.fixture(scope="module")
def coloured(tmp_path_factory):
    fl = _independent(tmp_path_factory, "none", None, 0.02, 0.9, 5)
    return Discovery("norberg", candidates=["updraft", "lev_lift"]).fit(fl)


# --- the noise model and the test statistics ------------------------------------------

def test_whitening_is_the_identity_scaling_for_white_noise():
    r = np.random.default_rng(0).standard_normal(200)
    assert np.array_equal(whiten(r, 2.0, 0.0), r / 2.0)


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_ar1_noise_model_recovers_rho_and_sigma(rho):
    rng = np.random.default_rng(1)
    n = [gen.ar1_noise(rng, 400, 1.0, rho) if rho else rng.standard_normal(400)
         for _ in range(3)]
    sig = [{"x": noise_estimate(e)} for e in n]
    m = ar1_noise_model([{"x": e} for e in n], sig)["x"]
    assert m["rho"] == pytest.approx(rho, abs=0.05)
    assert m["sigma"] == pytest.approx(1.0, rel=0.25)
    u = np.concatenate([whiten(e, s["x"], m["rho"]) for e, s in zip(n, sig)])
    assert np.mean(u * u) == pytest.approx(1.0, rel=0.25)
    assert ljung_box([u])[1] > 1e-3


def test_chi2_threshold_is_above_one_and_narrows_with_more_samples():
    assert chi2_threshold(100) > chi2_threshold(10000) > 1.0
    assert chi2_threshold(1000, n_sigma=1000) > chi2_threshold(1000)


# --- the verdicts ----------------------------------------------------------------------

def test_listed_effect_is_explained(explained):
    r = explained.report()
    assert r["verdict"] == "explained" and r["effect"] == "updraft", r["verdict_text"]
    a = r["adequacy"]
    assert a["adequate"] and a["chi2_per_n"] <= a["threshold"] < 1.5
    assert all(ch["white"] for ch in a["channels"].values())
    assert set(r["noise_model"]) == set(a["channels"])
    assert all(m["rho"] == 0.0 for m in r["noise_model"].values())     # white noise
    for key in ("effect", "parameters", "gap_before", "gap_after", "candidates",
                "localisation", "verdict_text", "adequacy", "noise_model"):
        assert key in r


def test_out_of_library_effect_is_not_named(out_of_library):
    d = out_of_library
    r = d.report()
    assert r["verdict"] in ("partially explained", "unexplained"), r["verdict_text"]
    assert r["effect"] == "none"
    assert r["adequacy"]["chi2_per_n"] > r["adequacy"]["threshold"]
    where = r["adequacy"]["where"]
    assert where["channel"] in r["adequacy"]["channels"] and where["equation"] in (
        "pitch", "yaw", "heave")
    assert f"channel {where['channel']}" in r["verdict_text"]
    assert where["equation"] in r["verdict_text"]


def test_verdict_never_says_too_weak_when_far_above_the_noise(out_of_library):
    r = out_of_library.report()
    assert r["verdict"] in VERDICTS
    assert "too weak" not in r["verdict_text"]
    assert "x the noise RMS" in r["verdict_text"] and "chi2/N" in r["verdict_text"]


def test_coloured_noise_gives_no_false_discovery(coloured):
    r = coloured.report()
    assert r["effect"] == "none" and r["selected"] == "none", r["verdict_text"]
    rhos = [m["rho"] for m in r["noise_model"].values()]
    assert min(rhos) > 0.7
    assert "too weak" not in r["verdict_text"]
