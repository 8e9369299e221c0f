"""Issue #11: every public entry point accepts a catalogue name, a TOML path or a
SamaraParams, and gives the same answer for all three."""

from pathlib import Path

import numpy as np
import pytest

from samara_ctrl.plant import as_params

TOML = Path(__file__).resolve().parents[1] / "plant" / "data" / "specimens" / "norberg.toml"
FORMS = {"name": "norberg", "toml": TOML, "str-toml": str(TOML), "params": None}


def _spec(form):
    return as_params("norberg") if form == "params" else FORMS[form]


def _trim(s):
    from samara_ctrl.plant import trim
    return trim(s).x


def _simulate(s):
    from samara_ctrl.plant import simulate
    return np.asarray(simulate(s, t_end=0.2).states)[:, -1]


def _system(s):
    from samara_ctrl.plant import samara_system
    sys = samara_system(s)
    return np.asarray(sys._rhs(0.0, [0.3, 0.0, 80.0, -0.8], [0.0, 0.124, 0.0]))


def _analyse(s):
    from samara_ctrl.stability import analyse
    return np.array([analyse(s).dominant.value.real])


def _controlled(s):
    from samara_ctrl.controllers import controlled_plant
    return np.array([controlled_plant(s).params.mass])


def _generate(s):
    from samara_ctrl.flightdata import generate_flight
    return np.asarray(generate_flight(s, seed=1).channels["v0"])[-3:]


ENTRY_POINTS = {"trim": _trim, "simulate": _simulate, "samara_system": _system,
                "analyse": _analyse, "controlled_plant": _controlled,
                "generate_flight": _generate}


@pytest.mark.parametrize("entry", ENTRY_POINTS)
def test_entry_point_accepts_name_path_and_params(entry):
    fn = ENTRY_POINTS[entry]
    ref = fn(_spec("params"))
    for form in ("name", "toml", "str-toml"):
        assert np.allclose(fn(_spec(form)), ref, rtol=0, atol=0), (entry, form)
