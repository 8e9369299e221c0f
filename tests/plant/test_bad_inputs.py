"""Every bad input gets a clear error that says what is wrong and where.

Each test checks the *message* (``pytest.raises(..., match=...)``), not only
the exception type: a specimen file error names the file and the key, a
Python-API error names the key, a trim error names the failed condition.
"""

from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest

from samara_ctrl.plant import (
    SamaraParams,
    SimulationError,  # noqa: F401  (part of the error API under test)
    SpecimenError,
    TrimError,
    load_specimen_toml,
    simulate,
    specimen,
    trim,
)
from samara_ctrl.plant.equilibrium import _check_inputs

# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

#: A valid specimen, as raw TOML values (so that tests can put ``nan``,
#: ``true`` or ``"heavy"`` in place of a number).
GOOD = {
    "name": '"testseed"',
    "mass": "0.00013",
    "radius": "0.035",
    "chord": "0.0096",
    "f": "0.238",
    "cd0": "0.124",
    "r0": "0.2",
    "rf": "0.9",
}
REQUIRED = ("name", "mass", "radius", "chord", "f", "cd0")
API_GOOD = dict(name="demo", mass=1.3e-4, radius=0.035, chord=0.0096, f=0.238, cd0=0.124)


def write_spec(tmp_path, filename="spec.toml", drop=(), extra="", **values):
    """Write a specimen file from GOOD with ``values`` replaced and ``drop`` removed."""
    data = {**GOOD, **values}
    lines = [f"{k} = {v}" for k, v in data.items() if k not in drop]
    path = tmp_path / filename
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def file_key(path, key, rest=".*"):
    """Regex: the message starts with the file, then names ``key``."""
    return rf"^{re.escape(str(path))}: {rest}{re.escape(key)}"


@pytest.fixture(scope="module")
def norberg():
    return specimen("norberg")


# --------------------------------------------------------------------------
# specimen TOML files
# --------------------------------------------------------------------------

def test_good_file_loads(tmp_path):
    """The baseline of every test below is a valid file."""
    params, info = load_specimen_toml(write_spec(tmp_path))
    assert params.name == "testseed" and params.mass == pytest.approx(1.3e-4)
    assert info == {}


@pytest.mark.parametrize("key", REQUIRED)
def test_missing_key(tmp_path, key):
    path = write_spec(tmp_path, drop=(key,))
    with pytest.raises(SpecimenError, match=file_key(path, f"missing required key(s) ['{key}']", "")):
        specimen(path)


def test_missing_several_keys_lists_all(tmp_path):
    path = write_spec(tmp_path, drop=("mass", "cd0"))
    with pytest.raises(SpecimenError,
                       match=file_key(path, "missing required key(s) ['mass', 'cd0']", "")):
        specimen(path)


def test_unknown_key(tmp_path):
    """An extra top-level key (a typo ``mas`` next to ``mass``) is rejected."""
    path = write_spec(tmp_path, mas="0.00013")
    with pytest.raises(SpecimenError, match=file_key(path, "unknown key(s) ['mas']", "")) as ei:
        specimen(path)
    assert "allowed keys are" in str(ei.value) and "'mass'" in str(ei.value)


def test_typo_replacing_required_key_names_the_typo(tmp_path):
    path = write_spec(tmp_path, drop=("mass",), mas="0.00013")
    with pytest.raises(SpecimenError) as ei:
        specimen(path)
    msg = str(ei.value)
    assert msg.startswith(f"{path}: ")
    assert "'mass'" in msg          # the missing key (this part already holds)
    assert "'mas'" in msg           # and the unknown key that was written instead


@pytest.mark.parametrize("key, raw", [
    ("mass", '"heavy"'),
    ("radius", '"3.5 cm"'),
    ("cd0", "[0.1, 0.2]"),
    ("r0", "{ value = 0.2 }"),
    ("chord", "1979-05-27"),
])
def test_non_number(tmp_path, key, raw):
    path = write_spec(tmp_path, **{key: raw})
    with pytest.raises(SpecimenError, match=file_key(path, f"key '{key}' must be a number", "")):
        specimen(path)


@pytest.mark.parametrize("key", ["mass", "f", "cd0", "rf"])
@pytest.mark.parametrize("raw", ["true", "false"])
def test_boolean(tmp_path, key, raw):
    path = write_spec(tmp_path, **{key: raw})
    with pytest.raises(SpecimenError,
                       match=file_key(path, f"key '{key}' must be a number, got {raw.title()}", "")):
        specimen(path)


@pytest.mark.parametrize("raw", ["5", '""', "true"])
def test_bad_name(tmp_path, raw):
    path = write_spec(tmp_path, name=raw)
    with pytest.raises(SpecimenError, match=file_key(path, "'name' must be a non-empty string", "")):
        specimen(path)


@pytest.mark.parametrize("key, unit", [("mass", " kg"), ("radius", " m"), ("chord", " m"),
                                       ("f", ""), ("rho", " kg/m^3"), ("g", " m/s^2")])
@pytest.mark.parametrize("raw", ["0", "0.0", "-0.01", "-1"])
def test_non_positive(tmp_path, key, unit, raw):
    path = write_spec(tmp_path, **{key: raw})
    with pytest.raises(SpecimenError,
                       match=file_key(path, f"'{key}' must be > 0{unit}, got {float(raw)!r}", "")):
        specimen(path)


@pytest.mark.parametrize("r0, rf, bad", [
    ("0.9", "0.9", "r0=0.9"),     # r0 == rf
    ("0.95", "0.9", "r0=0.95"),   # r0 > rf
    ("-0.1", "0.9", "r0=-0.1"),   # r0 < 0
    ("0.2", "1.1", "rf=1.1"),     # rf > 1
    ("0.2", "-0.5", "rf=-0.5"),   # rf < r0
])
def test_span_limits(tmp_path, r0, rf, bad):
    path = write_spec(tmp_path, r0=r0, rf=rf)
    with pytest.raises(SpecimenError, match=file_key(path, "need 0 <= r0 < rf <= 1", "")) as ei:
        specimen(path)
    assert bad in str(ei.value)


def test_span_limits_at_the_bounds_are_valid(tmp_path):
    assert specimen(write_spec(tmp_path, r0="0.0", rf="1.0")).rf == 1.0


@pytest.mark.parametrize("key", ["mass", "radius", "chord", "f", "cd0", "r0", "rho"])
@pytest.mark.parametrize("raw, shown", [("nan", "nan"), ("+nan", "nan"), ("-nan", "nan"),
                                        ("inf", "inf"), ("+inf", "inf"), ("-inf", "-inf")])
def test_non_finite(tmp_path, key, raw, shown):
    path = write_spec(tmp_path, **{key: raw})
    with pytest.raises(SpecimenError,
                       match=file_key(path, f"'{key}' must be finite, got {shown}", "")):
        specimen(path)


@pytest.mark.parametrize("text, where", [
    ("mass = = 1\n", "line 1"),
    ('name = "a"\nmass = 0.1\nradius = \n', "line 3"),
    ('name = "unterminated\n', "line 1"),
    ("[provenance\n", "line 1"),
    ('mass = 1\nmass = 2\n', "line 2"),          # duplicate key
])
def test_invalid_toml(tmp_path, text, where):
    path = tmp_path / "broken.toml"
    path.write_text(text)
    with pytest.raises(SpecimenError, match=file_key(path, "not valid TOML", "")) as ei:
        specimen(path)
    assert where in str(ei.value)


def test_undecodable_file(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00mass = 1\n")
    with pytest.raises(SpecimenError, match=file_key(path, "cannot read specimen file", "")):
        specimen(path)


@pytest.mark.parametrize("name", ["nope.toml", "sub/dir/nope.toml"])
def test_nonexistent_file(tmp_path, name):
    path = tmp_path / name
    with pytest.raises(SpecimenError, match=file_key(path, "specimen file not found", "")):
        specimen(path)
    with pytest.raises(SpecimenError, match=file_key(path, "specimen file not found", "")):
        specimen(str(path))          # the str form takes the same route


def test_directory_is_not_a_specimen_file(tmp_path):
    with pytest.raises(SpecimenError, match=file_key(tmp_path, "specimen file not found", "")):
        load_specimen_toml(tmp_path)


@pytest.mark.parametrize("name", ["nosuch", "samara-6", "Norbergg", ""])
def test_unknown_catalogue_name(name):
    with pytest.raises(SpecimenError, match=rf"^unknown specimen {re.escape(repr(name))}: "
                                            r"use a catalogue name \(samara-1, .*norberg.*\)"):
        specimen(name)


def test_catalogue_name_is_case_insensitive():
    assert specimen("NORBERG").name == "norberg"


def test_specimen_error_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="specimen file not found"):
        specimen(tmp_path / "x.toml")


def test_override_is_validated():
    with pytest.raises(SpecimenError, match=r"^specimen 'norberg': "
                                            r"'mass' must be > 0 kg, got 0\.0"):
        specimen("norberg", mass=0)


@pytest.mark.parametrize("filename, name", [("spec.toml", '"a: b"'), ("a: b.toml", '"ok"')])
def test_reworded_message_survives_colon_in_name_or_path(tmp_path, filename, name):
    path = write_spec(tmp_path, filename=filename, name=name, mass="0")
    with pytest.raises(SpecimenError) as ei:
        specimen(path)
    assert str(ei.value) == f"{path}: 'mass' must be > 0 kg, got 0.0"


# --------------------------------------------------------------------------
# loading never modifies the file
# --------------------------------------------------------------------------

def _snapshot(path):
    st = os.stat(path)
    return path.read_bytes(), st.st_mtime_ns, st.st_size


@pytest.mark.parametrize("kind", ["good", "bad value", "missing key", "bad toml"])
def test_loading_does_not_modify_the_file(tmp_path, kind):
    path = {
        "good": lambda: write_spec(tmp_path, extra="\n[provenance]\nsource = 'test'\n"),
        "bad value": lambda: write_spec(tmp_path, mass="-1"),
        "missing key": lambda: write_spec(tmp_path, drop=("cd0",)),
        "bad toml": lambda: write_spec(tmp_path, extra="x = = 1\n"),
    }[kind]()
    # an old mtime, so that any rewrite (even within the clock tick) shows up
    os.utime(path, ns=(1_000_000_000_000_000_000, 1_000_000_000_000_000_000))
    before = _snapshot(path)
    for _ in range(2):
        try:
            specimen(path)
            load_specimen_toml(str(path))
        except SpecimenError:
            assert kind != "good"
    assert _snapshot(path) == before


def test_loading_catalogue_does_not_modify_it():
    from samara_ctrl.plant.specimens import _resolve
    path = _resolve("norberg")
    before = _snapshot(path)
    specimen("norberg")
    load_specimen_toml(path)
    assert _snapshot(path) == before


# --------------------------------------------------------------------------
# the same checks through the Python API
# --------------------------------------------------------------------------

def api(**changes):
    return SamaraParams(**{**API_GOOD, **changes})


def test_api_good():
    assert api().inertia == pytest.approx(0.238 * 1.3e-4 * 0.035**2 / 3)


@pytest.mark.parametrize("key", [k for k in REQUIRED if k != "name"])
def test_api_missing_key(key):
    kw = {k: v for k, v in API_GOOD.items() if k != key}
    with pytest.raises(TypeError, match=rf"missing 1 required positional argument: '{key}'"):
        SamaraParams(**kw)


def test_api_unknown_key():
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'mas'"):
        SamaraParams(**API_GOOD, mas=1.0)


def test_api_unknown_params_key():
    with pytest.raises(SpecimenError, match=r"unknown parameter\(s\) \['mas'\]; the model's "
                                            r"parameters are \['mass'"):
        SamaraParams.from_params(api(), {"mas": 1.0})


@pytest.mark.parametrize("key", ["mass", "radius", "chord", "f", "cd0", "r0", "rf", "g"])
@pytest.mark.parametrize("val", ["heavy", None, [1.0], True, False, 1 + 2j])
def test_api_non_number(key, val):
    with pytest.raises(SpecimenError,
                       match=rf"^specimen 'demo': '{key}' must be a number, got {re.escape(repr(val))}$"):
        api(**{key: val})


@pytest.mark.parametrize("val", [None, 5, "", True])
def test_api_bad_name(val):
    with pytest.raises(SpecimenError, match=r"'name' must be a non-empty string"):
        api(name=val)


@pytest.mark.parametrize("key, unit", [("mass", " kg"), ("radius", " m"), ("chord", " m"),
                                       ("f", ""), ("rho", " kg/m^3"), ("g", " m/s^2")])
@pytest.mark.parametrize("val", [0, 0.0, -1e-9, -1])
def test_api_non_positive(key, unit, val):
    with pytest.raises(SpecimenError,
                       match=rf"^specimen 'demo': '{key}' must be > 0{re.escape(unit)}, "
                             rf"got {re.escape(repr(float(val)))}$"):
        api(**{key: val})


@pytest.mark.parametrize("r0, rf", [(0.9, 0.9), (0.95, 0.9), (-0.1, 0.9), (0.2, 1.1), (0.2, 0.0)])
def test_api_span_limits(r0, rf):
    with pytest.raises(SpecimenError, match=rf"^specimen 'demo': need 0 <= r0 < rf <= 1 .*"
                                            rf"got r0={re.escape(repr(r0))}, rf={re.escape(repr(rf))}$"):
        api(r0=r0, rf=rf)


@pytest.mark.parametrize("key", ["mass", "radius", "chord", "f", "cd0", "r0", "rf", "rho", "g"])
@pytest.mark.parametrize("val", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_api_non_finite(key, val):
    with pytest.raises(SpecimenError, match=rf"^specimen 'demo': '{key}' must be finite, got "):
        api(**{key: val})


@pytest.mark.parametrize("key, val, rest", [
    ("k_lev", 0.0, "must be > 0"), ("cds", -1e-6, "must be >= 0 m^2"), ("m_a", -1e-6, "must be >= 0 kg")])
def test_api_optional_effect_params(key, val, rest):
    with pytest.raises(SpecimenError, match=rf"^specimen 'demo': '{key}'.* {re.escape(rest)}"):
        api(**{key: val})


def test_api_replace_is_validated():
    with pytest.raises(SpecimenError, match=r"'chord' must be > 0 m, got -0\.01"):
        api().replace(chord=-0.01)


def test_api_numpy_numbers_are_accepted():
    p = api(mass=np.float32(1.3e-4), radius=np.float64(0.035), chord=np.int64(1))
    assert isinstance(p.mass, float) and isinstance(p.chord, float)


# --------------------------------------------------------------------------
# trim
# --------------------------------------------------------------------------

@pytest.mark.parametrize("cd0", [0.0, -0.0, -1e-6, -0.1, -5.0])
def test_trim_cd0_non_positive_at_psi_zero(norberg, cd0):
    with pytest.raises(TrimError, match=r"Eq\. 27") as ei:
        trim(norberg, psi=0.0, cd0=cd0)
    msg = str(ei.value)
    assert msg.startswith("no steady autorotation for specimen 'norberg' at psi=0 deg")
    assert "C_D0 <= 0 admits no autorotation at psi = 0" in msg
    assert f"cd0={cd0:.4g}" in msg


def test_trim_cd0_non_positive_via_specimen(norberg):
    """A specimen whose nominal cd0 is <= 0 is valid, but has no trim (and says why)."""
    with pytest.raises(TrimError, match=r"Eq\. 27"):
        trim(norberg.replace(cd0=-0.05))


def test_trim_cd0_non_positive_newton_also_explains(norberg):
    with pytest.raises(TrimError, match=r"Eq\. 27"):
        trim(norberg, cd0=-0.1, method="newton")


@pytest.mark.parametrize("name", ["psi", "cd0", "w"])
@pytest.mark.parametrize("val", [math.nan, math.inf, -math.inf, np.float64("nan")])
def test_trim_non_finite_input(norberg, name, val):
    with pytest.raises(ValueError, match=rf"^trim input '{name}' must be finite, got "):
        trim(norberg, **{name: val})


@pytest.mark.parametrize("name, val", [
    (name, val) for name in ("psi", "cd0", "w")
    for val in ("abc", "0.1", None, [0.1], True, np.array([0.1]))
    if not (name == "cd0" and val is None)      # cd0=None means the specimen's value
])
def test_trim_non_number_input(norberg, name, val):
    with pytest.raises(TypeError, match=rf"^trim input '{name}' must be a number, got "):
        trim(norberg, **{name: val})


@pytest.mark.parametrize("deg", [90.0, -90.0, 95.0, -120.0, 360.0])
def test_trim_psi_out_of_range(norberg, deg):
    with pytest.raises(ValueError, match=r"^trim input 'psi' must be in \(-90, 90\) deg "
                                         r"\(radians: \|psi\| < pi/2\), got "):
        trim(norberg, psi=math.radians(deg))


@pytest.mark.parametrize("method", ["bogus", "Paper", "", None])
def test_trim_unknown_method(norberg, method):
    with pytest.raises(ValueError, match=rf"^unknown trim method {re.escape(repr(method))}; "
                                         r"use 'paper' or 'newton'$"):
        trim(norberg, method=method)


@pytest.mark.parametrize("params", [None, {"mass": 1.0}, 3.5])
def test_trim_params_not_a_specimen(params):
    with pytest.raises(SpecimenError, match=r"^specimen must be a catalogue name, a \.toml path "
                                            r"or a SamaraParams .*got "):
        trim(params)


def test_trim_and_simulate_accept_a_name_a_path_or_params(norberg):
    from samara_ctrl.plant.specimens import _resolve
    path = _resolve("norberg")
    ref = trim(norberg).x
    for spec in ("norberg", path, str(path)):
        assert np.array_equal(trim(spec).x, ref)
        assert simulate(spec, t_end=0.01).states.shape == (4, 11)


@pytest.mark.parametrize("x0, rest", [([0.3, 0, 80], "got [0.3, 0, 80]"),
                                      ([0.3, 0, math.nan, -0.8], "got [0.3, 0, nan, -0.8]")])
def test_trim_newton_bad_x0(norberg, x0, rest):
    with pytest.raises(ValueError, match=r"^x0 must be 4 finite numbers .*" + re.escape(rest)):
        trim(norberg, method="newton", x0=x0)


@pytest.mark.parametrize("args, exc, pattern", [
    ((math.nan, 0.1, 0.0), ValueError, r"'psi' must be finite"),
    ((0.0, "x", 0.0), TypeError, r"'cd0' must be a number"),
    ((0.0, 0.1, False), TypeError, r"'w' must be a number"),
    ((math.pi / 2, 0.1, 0.0), ValueError, r"'psi' must be in \(-90, 90\) deg"),
])
def test_check_inputs(args, exc, pattern):
    with pytest.raises(exc, match=pattern):
        _check_inputs(*args)
    _check_inputs(0.1, 0.1, 0.0)     # and a good set passes


# --------------------------------------------------------------------------
# simulate
# --------------------------------------------------------------------------

@pytest.mark.parametrize("t_end", [0, 0.0, -1, -1e-3, math.nan, math.inf, -math.inf, "1", None])
def test_simulate_bad_t_end(norberg, t_end):
    exc = TypeError if isinstance(t_end, (str, type(None))) else ValueError
    with pytest.raises(exc, match=rf"^simulate 't_end' must be a number > 0 \(s\), "
                                  rf"got {re.escape(repr(t_end))}$"):
        simulate(norberg, t_end=t_end)


def test_simulate_boolean_t_end(norberg):
    with pytest.raises(TypeError, match=r"simulate 't_end' must be a number > 0 \(s\)"):
        simulate(norberg, t_end=True, n_points=3)


@pytest.mark.parametrize("x0", [[1, 2], [0.1, 0, 80], [0.1, 0, 80, -0.8, 0], [], [[0.1, 0], [80, -0.8], [1, 1]]])
def test_simulate_bad_x0_length(norberg, x0):
    n = np.asarray(x0, dtype=float).size
    with pytest.raises(ValueError, match=rf"^x0 must have 4 entries, got {n}$"):
        simulate(norberg, t_end=0.01, x0=x0)


@pytest.mark.parametrize("x0", [[math.nan, 0, 0, 0], [0.1, 0, math.inf, -0.8],
                                [0.1, 0, 80, -math.inf], np.array([0.1, np.nan, 80, -0.8])])
def test_simulate_non_finite_x0(norberg, x0):
    with pytest.raises(ValueError, match=r"^x0 must be finite, got \["):
        simulate(norberg, t_end=0.01, x0=x0)


@pytest.mark.parametrize("deg", [95.0, -95.0, 90.0, 180.0])
def test_simulate_theta0_out_of_range(norberg, deg):
    with pytest.raises(ValueError, match=rf"^x0 theta must be in \(-90, 90\) deg, got {deg:.3g} deg$"):
        simulate(norberg, t_end=0.01, x0=[math.radians(deg), 0.0, 0.0, 0.0])


@pytest.mark.parametrize("x0", ["abcd", ["a", 0, 0, 0]])
def test_simulate_non_numeric_x0_names_x0(norberg, x0):
    with pytest.raises(ValueError, match=r"x0"):
        simulate(norberg, t_end=0.01, x0=x0)


@pytest.mark.parametrize("name", ["psi", "cd0", "w"])
def test_simulate_non_finite_input(norberg, name):
    with pytest.raises(ValueError, match=r"^inputs \(psi, cd0, w\) must be finite, got \["):
        simulate(norberg, t_end=0.01, **{name: math.nan})


@pytest.mark.parametrize("n_points", [1, 0, -5, 2.5])
def test_simulate_bad_n_points(norberg, n_points):
    with pytest.raises(ValueError, match=rf"^simulate 'n_points' must be an integer >= 2, got "):
        simulate(norberg, t_end=0.01, n_points=n_points)


@pytest.mark.parametrize("t_eval", [[0.0], [0.1, 0.2], [0.0, 0.2, 0.1], [0.0, 0.1, math.nan]])
def test_simulate_bad_t_eval(norberg, t_eval):
    with pytest.raises(ValueError, match=r"^t_eval must be finite, strictly increasing, start at 0"):
        simulate(norberg, t_eval=t_eval)


@pytest.mark.parametrize("params", [None, 7])
def test_simulate_params_not_a_specimen(params):
    with pytest.raises(SpecimenError, match=r"^specimen must be a catalogue name.*got "):
        simulate(params, t_end=0.01)
