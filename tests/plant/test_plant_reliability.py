"""Reliability of the plant at its edges (issue #15, defects 5, 6 and 8; issue #11).

* Newton trim agrees with the paper's procedure wherever that succeeds,
  over psi in [-15, 15] deg and small C_D0, and its errors name the psi that
  was asked for and where the continuation stalled.
* Every way a specimen file or value can be wrong is a ``SpecimenError``
  naming the file, the field and the reason.
* ``simulate`` errors name only what the caller can set.
"""

import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from samara_ctrl.plant import CATALOGUE, SamaraParams, TrimError, specimen, trim
from samara_ctrl.plant.equilibrium import RESIDUAL_TOL

NORBERG = specimen("norberg")


def assert_agree(p, psi, cd0=None):
    """Newton equals the paper's trim wherever the paper's procedure succeeds."""
    try:
        a = trim(p, psi=psi, cd0=cd0)
    except TrimError:
        return False
    b = trim(p, psi=psi, cd0=cd0, method="newton")
    assert b.residual <= RESIDUAL_TOL
    assert np.allclose(a.x, b.x, rtol=1e-8, atol=1e-10), (p, math.degrees(psi), a.x, b.x)
    return True


# --- defect 5: Newton trim over psi and small C_D0 -------------------------------------

# Specimens of a seeded random sample (catalogue specimens with m, R, chord, f
# scaled by 0.5..1.5, r0 in [0.05, 0.35], rf in [0.7, 1], C_D0 in [0.005, 0.025],
# |psi| in [1.6, 15] deg) on which fixed 2.5 deg continuation steps stalled
# although the paper's procedure finds a verified equilibrium.
STALLED_BEFORE = [
    # base, mass, radius, chord, f, cd0, r0, rf, psi (rad)
    ("samara-1", 3.111019386534701e-05, 0.030685950082436488, 0.010182512535171391,
     0.16596839707686561, 0.006789165491086822, 0.2105734693759213, 0.9570244344354757,
     0.20961440662190936),
    ("samara-1", 1.9779436899214836e-05, 0.0367438657483, 0.009475095048273553,
     0.11147521523619376, 0.016320951676414334, 0.23308964899932344, 0.8327426404081633,
     0.11204599671516036),
    ("holden-1", 7.473186453048703e-05, 0.04924774690972127, 0.010931334319863857,
     0.19257395549127618, 0.016634170066189967, 0.2740747670080556, 0.9818633762401114,
     0.2600410892059728),
    ("samara-2", 1.3477606747073052e-05, 0.024560468723795942, 0.007253015146031356,
     0.18974448355633683, 0.006984326760449815, 0.24274332959371808, 0.9554279337231597,
     0.1213023859064548),
    ("samara-1", 1.7021606049355756e-05, 0.03384904338389235, 0.008642666912139281,
     0.19953575127871115, 0.0187944136833447, 0.2854546683015479, 0.9192333561463819,
     0.07014284940538508),
]


@pytest.mark.parametrize("case", STALLED_BEFORE, ids=lambda c: f"{c[0]}-psi{math.degrees(c[-1]):.1f}")
def test_newton_agrees_where_fixed_steps_stalled(case):
    base, mass, radius, chord, f, cd0, r0, rf, psi = case
    p = specimen(base).replace(mass=mass, radius=radius, chord=chord, f=f, cd0=cd0, r0=r0, rf=rf)
    assert assert_agree(p, psi)


def test_newton_agrees_on_a_seeded_sample_near_norberg():
    """Norberg with m, R, f within +-30 %, C_D0 in [0.005, 0.025], |psi| in [1.6, 15] deg."""
    rng = np.random.default_rng(20230515)
    agreed = 0
    for _ in range(50):
        m, r, f = rng.uniform(0.7, 1.3, 3)
        p = NORBERG.replace(mass=NORBERG.mass * m, radius=NORBERG.radius * r, f=NORBERG.f * f,
                            cd0=rng.uniform(0.005, 0.025))
        psi = math.radians(rng.uniform(1.6, 15.0)) * rng.choice([-1, 1])
        agreed += assert_agree(p, psi)
    assert agreed >= 45      # the paper's procedure succeeds on (nearly) all of them


@pytest.mark.parametrize("name", CATALOGUE)
@pytest.mark.parametrize("cd0", [0.005, 0.01, 0.025, None])
def test_newton_agrees_over_the_readme_psi_range(name, cd0):
    """The README's claim: agreement over psi in [-15, 15] deg (not only at psi = 0)."""
    p = specimen(name)
    for deg in (-15, -10, -5, -1.6, 0, 1.6, 5, 10, 15):
        assert_agree(p, math.radians(deg), cd0)


@pytest.mark.parametrize("cd0", [0.0, -0.01])
@pytest.mark.parametrize("deg", [-10, 3, 10])
def test_newton_reaches_nonpositive_cd0_away_from_psi_zero(cd0, deg):
    """C_D0 <= 0 has no psi = 0 trim (Eq. 27) but may have one at psi != 0."""
    assert assert_agree(NORBERG, math.radians(deg), cd0)


settings_trim = settings(max_examples=40, deadline=None,
                         suppress_health_check=[HealthCheck.too_slow])


@settings_trim
@given(base=st.sampled_from(CATALOGUE), m=st.floats(0.5, 1.5), r=st.floats(0.5, 1.5),
       c=st.floats(0.5, 1.5), f=st.floats(0.5, 1.5), cd0=st.floats(0.005, 0.025),
       r0=st.floats(0.05, 0.35), rf=st.floats(0.7, 1.0), psi_deg=st.floats(-15.0, 15.0))
def test_newton_agrees_with_paper_property(base, m, r, c, f, cd0, r0, rf, psi_deg):
    b = specimen(base)
    p = b.replace(mass=b.mass * m, radius=b.radius * r, chord=b.chord * c, f=b.f * f, cd0=cd0,
                  r0=r0, rf=rf)
    assert_agree(p, math.radians(psi_deg))


def test_newton_error_names_the_asked_psi_when_there_is_no_start():
    with pytest.raises(TrimError) as ei:
        trim(NORBERG, psi=math.radians(10), cd0=1e6, method="newton")
    msg = str(ei.value)
    assert msg.startswith("no steady autorotation found for specimen 'norberg' at psi=10 deg, "
                          "cd0=1e+06"), msg
    assert "starts from the psi = 0 trim at cd0=1e+06, and there is none" in msg
    assert "give x0" in msg


def test_newton_error_names_the_asked_psi_and_where_it_stalled():
    with pytest.raises(TrimError) as ei:
        trim(NORBERG, psi=math.radians(-3), cd0=-0.01, method="newton")
    msg = str(ei.value)
    assert msg.startswith("no steady autorotation found for specimen 'norberg' at psi=-3 deg, "
                          "cd0=-0.01"), msg
    m = re.search(r"Newton continuation in cd0 from 0\.124 to -0\.01 at psi=-3 deg stalled at "
                  r"psi=-3 deg, cd0=(-?[0-9.e-]+) ", msg)
    assert m, msg
    assert -0.01 < float(m.group(1)) < 0.124       # it got part of the way
    assert "halved" in msg and "np.float64" not in msg


def test_newton_x0_error_prints_plain_numbers():
    with pytest.raises(TrimError) as ei:
        trim(NORBERG, psi=0.1, method="newton", x0=np.array([1.5, 0.0, 1.0, 1.0]))
    msg = str(ei.value)
    assert "np.float64" not in msg
    assert "at psi=5.73 deg" in msg and "Newton from x0=[1.5, 0, 1, 1] stalled at [" in msg
    assert "try without x0" in msg


# --- issue #11: the no-root message says what was searched, not that none exists -------

def test_no_root_message_says_none_found_in_the_searched_range():
    with pytest.raises(TrimError) as ei:
        trim(NORBERG, cd0=1e6)
    msg = str(ei.value)
    assert msg.startswith("no steady autorotation found for specimen 'norberg' at psi=0 deg, "
                          "cd0=1e+06, w=0 m/s: none found for lambda in [1e-06, 10000]: "), msg
    assert "every scanned tip-speed ratio" in msg
    assert "12-point log scan of lambda in [0.001, 10], then a 61-point scan" in msg


@pytest.mark.parametrize("kw", [{"cd0": 100.0}, {"cd0": 200.0}, {"psi": math.radians(-87.0)}])
def test_equilibria_beyond_lambda_10_are_found(kw):
    """Issue #11: trim searched lambda in [1e-3, 10] only and said 'no steady autorotation'
    for Norberg at C_D0 >~ 94 and psi <~ -86.4 deg; the scan now widens before giving up."""
    tr = trim(NORBERG, **kw)
    assert tr.lam > 10 and tr.residual < 1e-9


def test_proven_no_root_message_is_unchanged():
    """C_D0 <= 0 at psi = 0 is proven to have no root (Eq. 27): that claim stays."""
    with pytest.raises(TrimError, match=r"^no steady autorotation for specimen 'norberg' at "
                                        r"psi=0 deg.*Eq\. 27"):
        trim(NORBERG, cd0=-0.1)


# --- defect 6 and 8: every specimen problem is a SpecimenError naming file, field, reason --

from samara_ctrl.plant import SpecimenError, load_specimen_toml  # noqa: E402

GOOD = ('name = "t"\nmass = 0.00013\nradius = 0.035\nchord = 0.0095\nf = 0.238\n'
        'cd0 = 0.124\n')


def spec_file(tmp_path, text=GOOD, raw=None, name="spec.toml"):
    path = tmp_path / name
    if raw is not None:
        path.write_bytes(raw)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def error_of(arg):
    with pytest.raises(SpecimenError) as ei:
        specimen(arg)
    return str(ei.value)


@pytest.mark.parametrize("text, fragments", [
    (GOOD.replace("mass = 0.00013", "mass = " + "9" * 400),
     ["'mass' must be finite, got an integer of 400 digits (too large for a float)"]),
    (GOOD.replace("f = 0.238", "f = -" + "9" * 400), ["'f' must be finite", "400 digits"]),
    (GOOD.replace("mass = 0.00013", "mass = " + "9" * 5000),
     ["not valid TOML (key 'mass' at line 2", "4300 digits"]),
    (GOOD + "length = " + "1" * 400 + "\n", ["'length' must be finite", "400 digits"]),
    (GOOD + "[table2]\nv0_exp = " + "1" * 400 + "\n", ["'table2.v0_exp' must be finite"]),
    (GOOD + "[table2]\nv0_exp = \"fast\"\n", ["'table2.v0_exp' must be a number, got 'fast'"]),
    (GOOD + "table2 = 5\n", ["'table2' must be a table ([table2]), got 5"]),
    (GOOD + "label = 5\n", ["key 'label' must be a string, got 5"]),
    (GOOD + "[provenance]\nsource = 1\n", ["'provenance.source' must be a string, got 1"]),
    (GOOD + "x = " + "[" * 3000 + "]" * 3000 + "\n", ["not valid TOML (arrays or tables nested"]),
    (GOOD.replace("mass = 0.00013", "mass.value = 0.1"),
     ["key 'mass' must be a number, got {'value': 0.1}"]),
    (GOOD.replace("mass = 0.00013", "mass = true"), ["key 'mass' must be a number, got True"]),
    (GOOD.replace("mass = 0.00013", "mass = nan"), ["'mass' must be finite, got nan"]),
    (GOOD.replace("mass = 0.00013", "mass = \"1e-4\""), ["key 'mass' must be a number, got '1e-4'"]),
    (GOOD.replace('name = "t"', "name = {a = 1}"), ["'name' must be a non-empty string"]),
    (GOOD.replace("mass = 0.00013\n", ""), ["missing required key(s) ['mass']"]),
    (GOOD + "mas = 1\n", ["unknown key(s) ['mas']", "did you mean 'mass'"]),
    (GOOD.replace("mass = 0.00013", "mass = 1e-300").replace("radius = 0.035", "radius = 1e-300"),
     ["the inertia f m R^2 / 3 is 0.0, not a positive finite number"]),
    (GOOD.replace("mass = 0.00013", "mass = 1e300").replace("f = 0.238", "f = 1e300"),
     ["the inertia f m R^2 / 3 is inf"]),
])
def test_bad_specimen_file_is_a_specimen_error(tmp_path, text, fragments):
    path = spec_file(tmp_path, text)
    msg = error_of(path)
    assert msg.startswith(f"{path}: "), msg
    for fragment in fragments:
        assert fragment in msg, msg
    assert "\n" not in msg and len(msg) < 400


def test_bad_file_shapes_are_specimen_errors(tmp_path):
    latin = spec_file(tmp_path, raw=GOOD.replace('"t"', '"caf\xe9"').encode("latin-1"))
    assert error_of(latin) == (f"{latin}: cannot read specimen file (not UTF-8 text: byte 0xe9 "
                               f"at offset 11; TOML must be UTF-8)")
    assert error_of(tmp_path) == f"{tmp_path}: specimen file not found (it is a directory)"
    assert error_of(Path("/dev/null")) == ("/dev/null: specimen file not found (it is not a "
                                           "regular file)")
    assert "a path cannot contain a NUL byte" in error_of("a\0b.toml")
    long = "x" * 5000 + ".toml"
    assert error_of(long).startswith(f"{long}: cannot read specimen file (File name too long)")
    for bad in (None, 5):
        with pytest.raises(SpecimenError, match=r"^a specimen file must be given as a path"):
            load_specimen_toml(bad)


def test_unreadable_file_is_a_specimen_error(tmp_path, monkeypatch):
    path = spec_file(tmp_path)

    def denied(self, *a, **k):
        raise PermissionError(13, "Permission denied", str(self))
    monkeypatch.setattr(Path, "open", denied)
    assert error_of(path) == f"{path}: cannot read specimen file (Permission denied)"


def test_utf8_bom_is_accepted(tmp_path):
    path = spec_file(tmp_path, raw=b"\xef\xbb\xbf" + GOOD.encode())
    assert specimen(path) == specimen(spec_file(tmp_path, name="plain.toml"))


@pytest.mark.parametrize("kw, fragment", [
    ({"mass": 10**400}, "'mass' must be finite, got an integer of 401 digits"),
    ({"foo": 1}, "unknown parameter(s) ['foo']"),
    ({"mas": 1}, "did you mean 'mass' for 'mas'?"),
    ({"mass": "1"}, "'mass' must be a number, got '1'"),
    ({"mass": 1j}, "'mass' must be a number, got 1j"),
])
def test_bad_override_is_a_specimen_error(kw, fragment):
    msg = error_of_override(kw)
    assert msg.startswith("specimen 'norberg': ") and fragment in msg, msg


def error_of_override(kw):
    with pytest.raises(SpecimenError) as ei:
        specimen("norberg", **kw)
    return str(ei.value)


def test_api_huge_int_is_a_specimen_error():
    with pytest.raises(SpecimenError, match=r"^specimen 'x': 'cd0' must be finite, got an "
                                            r"integer of 401 digits"):
        SamaraParams("x", 1e-4, 0.03, 0.01, 0.2, 10**400)


def test_cli_huge_int_is_one_line_not_a_traceback(tmp_path, capsys):
    from samara_ctrl.cli import main
    path = spec_file(tmp_path, GOOD.replace("mass = 0.00013", "mass = " + "9" * 400))
    for argv in (["trim", str(path)], ["linearize", str(path)],
                 ["simulate", str(path), "--t-end", "0.01"]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert f"{path}: 'mass' must be finite, got an integer of 400 digits" in err


toml_values = st.one_of(
    st.integers(min_value=-10**500, max_value=10**500).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda v: "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                               "-inf" if v == -math.inf else repr(v))),
    st.sampled_from(["true", "false", '"x"', '""', "[1, 2]", "{ a = 1 }", "1979-05-27",
                     "[]", "{}", "0", "-0.0"]),
    st.text(max_size=12).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(["name", "mass", "radius", "chord", "f", "cd0", "r0", "rf", "rho",
                            "g", "k_lev", "cds", "m_a", "length", "label", "zzz"]),
       value=toml_values, bom=st.booleans())
def test_any_value_loads_or_is_a_specimen_error(tmp_path, key, value, bom):
    lines = [ln for ln in GOOD.splitlines() if not ln.startswith(f"{key} =")]
    text = "\n".join(lines + [f"{key} = {value}"]) + "\n"
    path = spec_file(tmp_path, raw=(b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8"))
    try:
        p = specimen(path)
    except SpecimenError as exc:
        msg = str(exc)
        assert msg.startswith(f"{path}: ") and "\n" not in msg and len(msg) < 500, msg
        return
    assert all(math.isfinite(v) for k, v in p.to_dict().items() if k != "name")


@settings(max_examples=100, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(raw=st.binary(max_size=200))
def test_any_bytes_load_or_are_a_specimen_error(tmp_path, raw):
    path = spec_file(tmp_path, raw=GOOD.encode()[: len(raw) % 60] + raw)
    try:
        specimen(path)
    except SpecimenError as exc:
        assert str(exc).startswith(f"{path}: ")


# --- defect 8: simulate's messages name only what the caller can set ------------------

from samara_ctrl.plant import simulate  # noqa: E402
from samara_ctrl.plant.simulation import DEFAULT_DT, MAX_DEFAULT_POINTS, default_points  # noqa: E402


@pytest.mark.parametrize("t_end", [0.0005, 1e-9, DEFAULT_DT / 2])
def test_short_t_end_reports_start_and_end(t_end):
    resp = simulate(NORBERG, t_end=t_end)
    assert list(resp.time) == [0.0, t_end]
    assert np.all(np.isfinite(resp.states))


def test_default_grid_is_bounded():
    assert default_points(3.0) == 3001
    assert default_points(1e-6) == 2
    assert default_points(1e12) == MAX_DEFAULT_POINTS


def test_cli_short_t_end_runs_and_never_names_n_points(capsys):
    from samara_ctrl.cli import main
    rc = main(["simulate", "norberg", "--t-end", "0.0005"])
    out, err = capsys.readouterr()
    assert rc == 0 and "n_points" not in out + err, err


def test_api_bad_n_points_still_names_n_points():
    with pytest.raises(ValueError, match=r"^simulate 'n_points' must be an integer >= 2, got 1$"):
        simulate(NORBERG, t_end=0.0005, n_points=1)


def test_radius_whose_square_overflows_is_a_specimen_error():
    """Found by hypothesis: R = 1.34e154 made R**2 raise OverflowError (not SpecimenError)."""
    from samara_ctrl.plant import SamaraParams
    with pytest.raises(SpecimenError, match="inertia f m R\\^2 / 3 is inf"):
        SamaraParams("x", mass=1e-4, radius=1.3407807929942597e+154, chord=0.01, f=0.2, cd0=0.1)


def test_newton_trim_at_a_subnormal_psi_does_not_overflow():
    """A psi change of 1e-310 rad once overflowed the continuation's first step size
    (``_PSI_STEP / |dpsi|``, a RuntimeWarning in a hypothesis example); compared now."""
    import warnings

    from samara_ctrl.plant import specimen, trim
    sp = specimen("norberg")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        t = trim(sp, psi=1e-310, method="newton")
    assert t.theta == pytest.approx(trim(sp).theta, rel=1e-9)
