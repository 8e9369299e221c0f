"""Sparse correction of one equation of motion (issue #10, item 4: unknown effects).

The hidden effects are written through an independent path: a scipy ``solve_ivp``
of the one model's CasADi right-hand side with an extra term added to one row
(the hidden truth of a test, not a second copy of the equations).  The baseline
given to the fit is the true specimen; ``f``, ``C_D0`` and the initial states are
refitted inside (``theta_dot`` is not measured, so its initial state starts at 0).
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from samara_ctrl.discovery import DiscoveryError
from samara_ctrl.discovery import sparse
from samara_ctrl.discovery.sparse import LIBRARY, SELECTION_FREQUENCY, sparse_correction
from samara_ctrl.flightdata import Flight, generate_flight
from samara_ctrl.flightdata.synthetic import DEFAULT_X0
from samara_ctrl.plant import get_model, specimen

SPEC = specimen("norberg")
#: Release states: the paper's case 2 and two others (as tests/discovery/test_discovery.py).
X0S = [DEFAULT_X0, [math.radians(30), 0.0, 2 * 2 * math.pi, -0.2],
       [math.radians(10), 0.5, 8 * 2 * math.pi, -1.0]]
#: Hidden pitch damping (1/s; the model's own d theta_ddot / d theta_dot is ~ -84 1/s at trim).
PITCH_DAMPING = 20.0
#: Hidden linear heave drag per unit mass (1/s): v0_dot gains -b v0.
HEAVE_DRAG = 3.0


def hidden(row, extra, seed, noise=0.01, t_end=3.0, rate_hz=100.0):
    """Three flights of the model plus ``extra(x)`` on state-derivative ``row``, 1 % noise
    (std = noise x RMS of the clean channel, as the generator), ``theta_dot`` not measured."""
    f, pv, u = get_model().f, SPEC.vector(), [0.0, SPEC.cd0_input(None), 0.0]
    t = np.arange(int(round(t_end * rate_hz)) + 1) / rate_hz
    rng = np.random.default_rng(seed)

    def rhs(_, x):
        xdot = np.array(f(x, u, pv)).ravel()
        xdot[row] += extra(x)
        return xdot

    out = []
    for j, x0 in enumerate(X0S):
        X = solve_ivp(rhs, (0.0, t[-1]), x0, t_eval=t, method="LSODA", rtol=1e-9,
                      atol=1e-11).y
        noisy = {c: X[i] + noise * np.sqrt(np.mean(X[i] ** 2)) * rng.standard_normal(t.size)
                 for i, c in enumerate(("theta", "theta_dot", "phi_dot", "v0"))}
        out.append(Flight(t=t, channels={c: noisy[c] for c in ("theta", "phi_dot", "v0")},
                          inputs={"psi": 0.0, "cd0": SPEC.cd0_input(None)},
                          source=f"hidden-{j}", truth={"states": X}))
    return out


@pytest.fixture(scope="module")
def pitch_flights():
    return hidden(1, lambda x: -PITCH_DAMPING * x[1], seed=101)


@pytest.fixture(scope="module")
def pitch_fit(pitch_flights):
    return sparse_correction(pitch_flights, SPEC, "pitch")


@pytest.fixture(scope="module")
def plain_flights():
    """No effect: the project's generator, 1 % white noise, theta_dot dropped."""
    return [generate_flight("norberg", seed=40 + j, x0=X0S[j], t_end=3.0, drop=("theta_dot",))
            for j in range(3)]


def test_hidden_pitch_damping_is_found_with_its_size(pitch_fit):
    """d = 20 1/s: the baseline refit leaves a residual well above the noise (RMS > 1.07,
    5 standard errors of the RMS of ~2700 unit normals); the theta_dot term is kept in
    >= 70 % of the half samples (measured 0.86), the estimate is within 3 standard errors
    of -d (measured -20.64 +- 0.86 1/s on this seed; -18.9 to -20.7 on seeds 100-105)."""
    r = pitch_fit
    assert r.residual_rms_before > 1.07, str(r)
    term = next(t for t in r.terms if t["symbol"] == "theta_dot")
    assert "pitch damping" in r.selected, str(r)
    assert term["frequency"] >= SELECTION_FREQUENCY
    assert term["coefficient"] < 0
    assert abs(term["coefficient"] + PITCH_DAMPING) < 3 * term["stderr"], str(r)
    lo, hi = term["interval"]
    assert lo <= term["coefficient"] <= hi and hi - lo < 6 * term["stderr"]
    # the correction explains the residual down to the noise
    assert r.residual_rms_after < 1.05 < r.residual_rms_before


def test_no_effect_selects_nothing(plain_flights):
    """White noise only: for each equation, no term reaches the stability rule."""
    for equation in LIBRARY:
        r = sparse_correction(plain_flights, SPEC, equation, n_resamples=30)
        assert r.selected == [], str(r)
        assert all(t["frequency"] < SELECTION_FREQUENCY for t in r.terms)
        assert all(t["coefficient"] is None for t in r.terms)
        assert r.residual_rms_before == pytest.approx(1.0, abs=0.1)


def test_hidden_linear_heave_drag_selects_the_v0_term():
    """b = 3 1/s: the linear drag term is the hypothesis, alone (its collinear partners
    v0 |v0| and the constant are eliminated), at -b within 3 standard errors."""
    r = sparse_correction(hidden(3, lambda x: -HEAVE_DRAG * x[3], seed=7), SPEC, "heave")
    assert r.selected == ["linear drag"], str(r)
    term = r.terms[0]
    assert term["symbol"] == "v0" and term["frequency"] >= SELECTION_FREQUENCY
    assert abs(term["coefficient"] + HEAVE_DRAG) < 3 * term["stderr"], str(r)
    assert r.residual_rms_before > 5 and r.residual_rms_after < 1.05


def test_fitted_trajectories_and_a_smaller_library(pitch_flights, pitch_fit):
    """The baseline's states (here the clean truth) only start the initial states: the
    same hypothesis; a library given by symbols is used as given."""
    fitted = [fl.truth["states"] for fl in pitch_flights]
    r = sparse_correction(pitch_flights, SPEC, "pitch", fitted=fitted, library=["theta_dot", "1"])
    assert [t["symbol"] for t in r.terms] == ["theta_dot", "1"]
    assert r.selected == ["pitch damping"], str(r)
    assert r.terms[0]["coefficient"] == pytest.approx(pitch_fit.terms[0]["coefficient"], rel=0.05)


def test_pysindy_and_numpy_give_the_same_support(monkeypatch):
    pytest.importorskip("pysindy")
    flights = hidden(1, lambda x: -PITCH_DAMPING * x[1], seed=103)
    runs = {}
    for flag in (True, False):
        monkeypatch.setattr(sparse, "_PYSINDY", flag)
        runs[flag] = sparse_correction(flights, SPEC, "pitch", n_resamples=20)
    assert runs[True].rule["optimiser"] == "pysindy STLSQ"
    assert runs[False].rule["optimiser"] == "numpy STLSQ"
    assert ([t["frequency"] for t in runs[True].terms]
            == [t["frequency"] for t in runs[False].terms])


def test_numpy_fallback_without_pysindy(plain_flights, monkeypatch):
    monkeypatch.setattr(sparse, "_PYSINDY", False)
    r = sparse_correction(plain_flights, SPEC, "yaw", n_resamples=10)
    assert r.rule["optimiser"] == "numpy STLSQ" and r.selected == []


@pytest.mark.parametrize("call, message", [
    (lambda fl: sparse_correction(fl, SPEC, "roll"),
     ["unknown equation 'roll'", "'pitch'", "localisation"]),
    (lambda fl: sparse_correction(fl, SPEC, "heave", library=["v0", "v0^3"]),
     ["unknown heave library term(s) ['v0^3']", "v0 |v0|"]),
    (lambda fl: sparse_correction([Flight(t=None, channels={"theta": 0.3, "v0": -0.8},
                                          source="rows.csv:2")], SPEC, "pitch"),
     ["rows.csv:2: a steady row", "transient", "'t' column"]),
    (lambda fl: sparse_correction([Flight(t=fl[0].t, channels={"theta": fl[0].channels["theta"]},
                                          source="cam.csv")], SPEC, "heave"),
     ["cam.csv: no channel of the heave equation (v0 or z)", "measure one"]),
    (lambda fl: sparse_correction(fl, SPEC, "pitch", fitted=[np.zeros((4, 5))]),
     ["fitted needs one (4, n) state array per flight", "got 1 for 3 flights"]),
    (lambda fl: sparse_correction(fl, SPEC, "pitch", n_resamples=1),
     ["n_resamples must be a whole number >= 2, got 1"]),
    (lambda fl: sparse_correction([], SPEC, "pitch"), ["at least one transient flight"]),
])
def test_bad_inputs_name_the_problem(plain_flights, call, message):
    with pytest.raises(DiscoveryError) as err:
        call(plain_flights)
    for part in message:
        assert part in str(err.value)


def test_json_round_trip_has_the_fields(pitch_fit):
    d = pitch_fit.to_dict()
    assert json.loads(pitch_fit.to_json()) == d
    assert set(d) >= {"equation", "terms", "selected", "rule", "residual_rms_before",
                      "residual_rms_after", "note", "elapsed_s"}
    assert d["equation"] == "pitch" and d["selected"] == ["pitch damping"]
    assert "a hypothesis, not a named effect" in d["note"]
    assert d["rule"]["frequency"] == SELECTION_FREQUENCY and d["rule"]["n_resamples"] == 50
    for t in d["terms"]:
        assert set(t) == {"name", "symbol", "unit", "frequency", "selected", "coefficient",
                          "stderr", "interval"}
    kept = d["terms"][0]
    assert kept["unit"] == "1/s" and len(kept["interval"]) == 2 and kept["stderr"] > 0
    text = str(pitch_fit)
    assert "pitch damping" in text and "hypothesis" in text and "freq" in text


def test_fast_enough(pitch_fit):
    """Three flights of 301 samples: measured 0.5-1.1 s on 2 shared cores (the
    issue's budget is 2 s); a loose bound here, as the machine is shared."""
    assert pitch_fit.elapsed_s < 6.0
