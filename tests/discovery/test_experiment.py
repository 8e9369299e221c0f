"""The next experiment (issue #10, item 6): the flight that tells hypotheses apart.

* updraft vs a v0 sensor bias are equivalent on theta, theta_dot, phi_dot and
  v0 (once the release v0 is refitted): their separation there is ~0, and the
  suggestion is to measure z (the updraft makes the altitude drift);
* LEV lift vs updraft: the suggestion beats the obvious flight (case 2, psi 0);
* three hypotheses: the smallest pairwise separation is maximised;
* the order of the hypotheses does not matter; bad inputs; JSON round trip.
"""

import dataclasses
import importlib.util
import json
import math
import time
from pathlib import Path

import pytest

from samara_ctrl.discovery import experiment
from samara_ctrl.discovery.experiment import (DEFAULT_MEASURED, ExperimentSuggestion,
                                              suggest_experiment)
from samara_ctrl.discovery.problem import DiscoveryError

#: 1 % of each channel's RMS on a norberg flight (the synthetic flights' noise)
NOISE = {"theta": 0.004, "phi_dot": 0.7, "v0": 0.008}
#: with the unmeasured channels at 1 % of their RMS over case 2 (the module's default)
NOISE_ALL = {**NOISE, "theta_dot": 0.0068, "phi": 1.39, "z": 0.0145}
UPDRAFT = {"name": "updraft", "values": {"f": 0.238, "cd0": 0.124, "w": 0.1}}
V0_BIAS = {"name": "v0_bias", "values": {"f": 0.238, "cd0": 0.124, "b_v0": 0.1}}
LEV = {"name": "lev_lift", "values": {"f": 0.238, "cd0": 0.124, "k_lev": 1.2}}
_CACHE = {}


def flight_separation(norberg, hyps, noise=NOISE_ALL, *, release="case 2", psi=0.0,
                      cd0_factor=1.0, duration=3.0, channels=DEFAULT_MEASURED):
    """chi2 separation of one given flight: a suggestion with a one-flight grid."""
    return suggest_experiment(norberg, hyps, noise, releases=(release,), psi_range=(psi, psi),
                              cd0_factors=(cd0_factor,), durations=(duration,),
                              channels=channels, measured=channels)


def _suggest(norberg, key, hyps):
    if key not in _CACHE:
        t = time.perf_counter()
        s = suggest_experiment(norberg, hyps, NOISE)
        _CACHE[key] = (s, time.perf_counter() - t)
    return _CACHE[key]


# ---------------------------------------------------------------------------
# 1. equivalent on the measured channels: only z separates
def test_updraft_vs_v0_bias_needs_z(norberg):
    same = flight_separation(norberg, [UPDRAFT, V0_BIAS])
    other = flight_separation(norberg, [LEV, UPDRAFT])
    assert other.separation_chi2 > 100
    assert same.separation_chi2 < 1e-6 * other.separation_chi2
    assert same.separation_rms < 1e-4 and "no candidate flight separates" in same.text
    rates = flight_separation(norberg, [UPDRAFT, V0_BIAS],
                              channels=("theta", "theta_dot", "phi_dot", "v0"))
    assert rates.separation_chi2 < 1e-6 * other.separation_chi2
    with_z = flight_separation(norberg, [UPDRAFT, V0_BIAS],
                               channels=("theta", "phi_dot", "v0", "z"))
    assert with_z.separation_chi2 > 25

    s, seconds = _suggest(norberg, "w-bias", [UPDRAFT, V0_BIAS])
    assert s.extra_channel == "z"
    assert s.channels == ["theta", "phi_dot", "v0", "z"]
    assert s.separation_chi2 > 25
    assert s.baseline_separation < 1e-3
    assert "measure z in addition to theta, phi_dot, v0" in s.text and s.text.startswith("fly ")
    assert s.duration_s == 4.0                    # chi2 never drops with more samples
    assert seconds < 15                           # <= 5 s on an idle 2-core machine


# 2. not equivalent: at least as good as the obvious flight
def test_lev_vs_updraft_beats_the_obvious_flight(norberg):
    s, seconds = _suggest(norberg, "lev-w", [LEV, UPDRAFT])
    obvious = flight_separation(norberg, [LEV, UPDRAFT], s.noise)          # case 2, psi 0, 3 s
    same_length = flight_separation(norberg, [LEV, UPDRAFT], s.noise, duration=s.duration_s)
    assert s.separation_chi2 > 0
    assert s.separation_chi2 > obvious.separation_chi2
    assert s.separation_chi2 >= same_length.separation_chi2
    # the suggestion's own number is reproduced by evaluating its flight
    again = flight_separation(norberg, [LEV, UPDRAFT], s.noise, release=s.release_state["name"],
                              psi=s.psi, cd0_factor=s.cd0_factor, duration=s.duration_s,
                              channels=s.channels)
    assert again.separation_chi2 == pytest.approx(s.separation_chi2, rel=1e-9)
    assert s.baseline_separation <= s.separation_chi2
    assert seconds < 15


def test_three_hypotheses_maximise_the_smallest_pair(norberg):
    s, seconds = _suggest(norberg, "three", [UPDRAFT, V0_BIAS, LEV])
    assert len(s.pairwise) == 3
    assert s.separation_chi2 == min(p["separation_chi2"] for p in s.pairwise)
    assert s.extra_channel == "z" and s.separation_chi2 > 25
    assert all(r["separation_chi2"] <= s.separation_chi2 for r in s.ranking)
    assert seconds < 20


# 3. symmetry
def test_order_of_hypotheses_does_not_matter(norberg):
    s, _ = _suggest(norberg, "lev-w", [LEV, UPDRAFT])
    swapped = suggest_experiment(norberg, [UPDRAFT, LEV], NOISE)
    assert swapped.to_dict() == s.to_dict()


# 4. bad inputs
@pytest.mark.parametrize("hyps, noise, kw, match", [
    ([UPDRAFT], NOISE, {}, "at least 2 to tell apart, got 1"),
    ("updraft", NOISE, {}, "at least 2"),
    ([UPDRAFT, {"name": "x", "values": {"k_foo": 1.0}}], NOISE, {},
     r"hypothesis 'x': unknown symbol\(s\) \['k_foo'\]"),
    ([UPDRAFT, {"name": "x", "values": {"psi": 0.1}}], NOISE, {},
     r"unknown symbol\(s\) \['psi'\]"),
    ([UPDRAFT, {"values": {"w": 1.0}}], NOISE, {}, "hypothesis 1 must be a dict with a non-empty"),
    ([UPDRAFT, UPDRAFT], NOISE, {}, r"names must differ, \['updraft'\]"),
    ([UPDRAFT, {"name": "x", "values": {"k_lev": -1.0}}], NOISE, {},
     "hypothesis 'x': .*'k_lev'.*must be > 0"),
    ([UPDRAFT, {"name": "x", "values": {"cd0": 0.0}}], NOISE, {},
     "hypothesis 'x': 'cd0' must be > 0"),
    ([UPDRAFT, {"name": "x", "values": {"w": float("nan")}}], NOISE, {}, "'w' must be finite"),
    ([UPDRAFT, V0_BIAS], {**NOISE, "v0": -0.01}, {}, "sigma\\) of channel 'v0' must be > 0"),
    ([UPDRAFT, V0_BIAS], {**NOISE, "theta": 0.0}, {}, "channel 'theta' must be > 0"),
    ([UPDRAFT, V0_BIAS], {"theta": 0.004, "v0": 0.008}, {},
     r"no sigma for the measured channel\(s\) \['phi_dot'\]"),
    ([UPDRAFT, V0_BIAS], {**NOISE, "alt": 1.0}, {}, r"noise: unknown channel\(s\) \['alt'\]"),
    ([UPDRAFT, V0_BIAS], [0.01], {}, "noise must be a dict"),
    ([UPDRAFT, V0_BIAS], NOISE, {"measured": ("theta", "height")},
     r"measured: unknown channel\(s\) \['height'\]"),
    ([UPDRAFT, V0_BIAS], NOISE, {"channels": ()}, "channels: empty"),
    ([UPDRAFT, V0_BIAS], NOISE, {"durations": (0.0,)}, "durations must be > 0, got 0.0"),
    ([UPDRAFT, V0_BIAS], NOISE, {"cd0_factors": (1.0, -2.0)}, "cd0_factors must be > 0"),
    ([UPDRAFT, V0_BIAS], NOISE, {"psi_range": (0.2, -0.2)}, "psi_range must be .*low <= high"),
    ([UPDRAFT, V0_BIAS], NOISE, {"psi_range": 0.1}, "psi_range must be a sequence of numbers"),
    ([UPDRAFT, V0_BIAS], NOISE, {"releases": ("case 9",)}, "releases must be among"),
    ([UPDRAFT, V0_BIAS], NOISE, {"rate_hz": 0}, "rate_hz must be > 0"),
])
def test_bad_inputs(norberg, hyps, noise, kw, match):
    with pytest.raises(DiscoveryError, match=match):
        suggest_experiment(norberg, hyps, noise, **kw)


# 5. JSON, printing, documentation
def test_json_round_trip_and_print(norberg):
    s, _ = _suggest(norberg, "w-bias", [UPDRAFT, V0_BIAS])
    d = json.loads(s.to_json())
    assert d["psi_deg"] == pytest.approx(math.degrees(s.psi))
    assert {"theta_deg", "theta_dot_deg_s", "phi_dot_rev_s", "name"} <= set(d["release_state"])
    assert set(d["noise"]) == {"theta", "theta_dot", "phi_dot", "v0", "phi", "z"}
    assert d["noise"]["v0"] == NOISE["v0"] and d["noise"]["z"] > 0   # default: 1 % of RMS
    back = ExperimentSuggestion(**{f.name: d[f.name] for f in dataclasses.fields(s)})
    assert back == s and back.to_dict() == d
    text = str(s)
    assert text.startswith("Next experiment: fly the ")
    assert "updraft vs v0_bias" in text and "on the current channels only" in text
    assert len(s.ranking) <= 5


def test_every_public_name_is_documented():
    path = Path(__file__).resolve().parents[1] / "test_docstrings.py"
    spec = importlib.util.spec_from_file_location("_docstring_rules", path)
    rules = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rules)
    problems = []
    for name in experiment.__all__:
        obj = getattr(experiment, name)
        if callable(obj):
            problems += rules._problems(name, obj)
            problems += [p for m, f in vars(obj).items() if not m.startswith("_")
                         and callable(getattr(f, "__func__", f)) and isinstance(obj, type)
                         for p in rules._problems(f"{name}.{m}", getattr(f, "__func__", f))]
    assert not problems, "\n".join(problems)
