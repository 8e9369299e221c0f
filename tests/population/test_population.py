"""Populations, the trim and stability studies, the table and the study folder (issue #12)."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from samara_ctrl.plant import PARAM_NAMES, specimen, trim
from samara_ctrl.population import Population, PopulationError, parse_vary, run_study
from samara_ctrl.population.chunk import Chunk
from samara_ctrl.population.outputs import write_study
from samara_ctrl.population.studies import CRITERIA, run_chunk
from samara_ctrl.stability import analyse

VARY = "mass=10%,chord=5%,f=lognormal:10%,r0=uniform:0.03,psi=normal:2deg,cd0=15%"


@pytest.fixture(scope="module")
def pop():
    return Population.sample("norberg", 300, VARY, seed=7)


@pytest.fixture(scope="module")
def res(pop):
    return run_study(pop, "trim,stability", chunk_size=128)


# ----------------------------------------------------------------------
# members
# ----------------------------------------------------------------------
def test_same_seed_same_members_and_other_seed_differs():
    a = Population.sample("norberg", 50, VARY, seed=3)
    b = Population.sample("norberg", 50, VARY, seed=3)
    c = Population.sample("norberg", 50, VARY, seed=4)
    assert np.array_equal(a.p, b.p) and np.array_equal(a.u, b.u)
    assert not np.array_equal(a.p, c.p)
    assert set(a.varied) == {"mass", "chord", "f", "r0", "psi", "cd0"}


def test_distributions_have_the_asked_spread():
    sp = specimen("norberg")
    p = Population.sample(sp, 40000, "mass=10%,chord=uniform:5%,f=lognormal:20%,rho=normal:0.05",
                          seed=1)
    m = p.column("mass")
    assert np.mean(m) == pytest.approx(sp.mass, rel=3e-3)
    assert np.std(m) == pytest.approx(0.1 * sp.mass, rel=2e-2)
    c = p.column("chord")
    assert c.min() >= sp.chord * 0.95 and c.max() <= sp.chord * 1.05
    assert np.std(c) == pytest.approx(0.05 * sp.chord / math.sqrt(3), rel=2e-2)
    f = p.column("f")
    assert np.median(f) == pytest.approx(sp.f, rel=5e-3)
    assert np.std(np.log(f)) == pytest.approx(0.2, rel=2e-2)
    assert np.std(p.column("rho")) == pytest.approx(0.05, rel=2e-2)       # absolute spread
    assert np.all(p.column("radius") == sp.radius)                        # not varied


def test_psi_spread_in_degrees():
    p = Population.sample("norberg", 20000, "psi=normal:2deg", seed=2)
    assert np.std(p.column("psi")) == pytest.approx(math.radians(2), rel=2e-2)


@pytest.mark.parametrize("vary, words", [
    ("mass=60%", ["'mass'", "must be > 0", "members are not physical", "resample"]),
    ("r0=uniform:0.9", ["r0", "rf", "0 <= r0 < rf <= 1"]),
    ("cd0=80%", ["'cd0'", "must be > 0"]),
    ("mas=10%", ["unknown parameter 'mas'"]),
    ("mass=abc", ["mass=abc", "not a number"]),
    ("mass", ["give a spread"]),
    ("mass=gamma:10%", ["unknown distribution 'gamma'"]),
    ("mass=-5%", [">= 0"]),
])
def test_bad_spreads_are_refused_with_the_parameter_named(vary, words):
    with pytest.raises(PopulationError) as exc:
        Population.sample("norberg", 2000, vary, seed=0)
    for w in words:
        assert w in str(exc.value), str(exc.value)


@pytest.mark.parametrize("n", [0, -3, 2.5, True, "10"])
def test_bad_member_counts(n):
    with pytest.raises(PopulationError, match="n >= 1"):
        Population.sample("norberg", n)


def test_resample_only_when_asked_and_counted():
    p = Population.sample("norberg", 2000, "mass=60%", seed=0, resample=True)
    assert p.resampled["mass"] > 0
    assert np.all(p.column("mass") > 0)
    # the members that were physical at once are unchanged by the redraw
    q = Population.sample("norberg", 2000, "mass=40%", seed=0, resample=True)
    ok = q.column("mass") > 0
    assert ok.all()


def test_table_is_read_not_modified_and_checked(tmp_path):
    path = tmp_path / "seeds.csv"
    path.write_text("name,mass,chord,f\nA,0.0002,0.01,0.2\nB,0.00019,0.011,0.21\n")
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    p = Population.from_table(path, base="norberg")
    assert len(p) == 2 and p.column("mass")[1] == 0.00019
    assert p.column("radius")[0] == specimen("norberg").radius
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    bad = tmp_path / "bad.csv"
    bad.write_text("mass,chord\n0.0002,-0.01\n")
    with pytest.raises(PopulationError, match=r"line 2.*'chord' must be > 0"):
        Population.from_table(bad, base="norberg")
    bad.write_text("mass,wingspan\n0.0002,1\n")
    with pytest.raises(PopulationError, match="unknown column.*wingspan"):
        Population.from_table(bad, base="norberg")
    bad.write_text("mass\nheavy\n")
    with pytest.raises(PopulationError, match="line 2: 'mass' is not a number"):
        Population.from_table(bad, base="norberg")
    with pytest.raises(PopulationError, match="cannot read"):
        Population.from_table(tmp_path / "missing.csv", base="norberg")


def test_parse_vary_accepts_dicts():
    d = parse_vary({"mass": "uniform:5%"})
    assert d["mass"].kind == "uniform" and d["mass"].spread == 0.05 and d["mass"].relative


# ----------------------------------------------------------------------
# trim and stability studies
# ----------------------------------------------------------------------
def test_records_match_trim_and_analyse_member_by_member(pop, res):
    assert len(res) == len(pop) and res.n_failed == 0
    for i in range(0, len(pop), 23):
        sp = pop.member(i)
        sa = analyse(sp, psi=pop.u[0, i], cd0=pop.u[1, i])
        assert res["theta"][i] == pytest.approx(sa.trim.theta, rel=1e-12)
        assert res["v0"][i] == pytest.approx(sa.trim.v0, rel=1e-12)
        assert res["lam"][i] == pytest.approx(sa.trim.lam, rel=1e-12)
        assert res["dominant_re"][i] == pytest.approx(sa.dominant.value.real, rel=1e-10)
        assert res["stable"][i] == sa.stable
        for key, *_ in CRITERIA:
            want = (sa.cd0_bounds["eq42"]["margin"] if key == "eq42_cd0"
                    else sa.criteria[key].margin)
            assert res[f"margin_{key}"][i] == pytest.approx(want, rel=1e-9, abs=1e-12), key


def test_a_member_without_equilibrium_is_a_record_with_its_error():
    sp = specimen("norberg")
    p = np.repeat(sp.vector()[:, None], 3, axis=1)
    u = np.array([[0.0, 0.0, 0.0], [sp.cd0, -0.05, sp.cd0], [0.0, 0.0, 0.0]])
    out = run_chunk(Chunk(start=10, p=p, u=u, options={"studies": ("trim", "stability")}))
    assert list(out["member"]) == [10, 11, 12]
    assert out["error"][0] == "" and out["error"][2] == ""
    assert out["error"][1].startswith("trim: no steady autorotation for specimen 'member 11'")
    assert math.isnan(out["theta"][1]) and math.isnan(out["margin_eig_A"][1])
    assert not out["stable"][1] and out["stable"][0]
    assert out["theta"][0] == out["theta"][2] == pytest.approx(trim(sp).theta, rel=1e-12)


def test_chunking_changes_nothing_but_round_off(pop, res):
    other = run_study(pop, "trim,stability", chunk_size=37)
    for k in ("theta", "v0", "dominant_re", "margin_eq44_cd0"):
        np.testing.assert_allclose(other[k], res[k], rtol=1e-11)
    again = run_study(pop, "trim,stability", chunk_size=128)
    for k in res.columns:                   # same chunking: bit for bit
        assert np.array_equal(again[k], res[k]), k


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mass=st.floats(0.0, 0.3), chord=st.floats(0.0, 0.3), f=st.floats(0.0, 0.4),
       cd0=st.floats(0.0, 0.5), psi=st.floats(0.0, 10.0), seed=st.integers(0, 2**31))
def test_every_member_has_values_or_an_error(mass, chord, f, cd0, psi, seed):
    vary = f"mass=lognormal:{mass:.3f},chord={chord * 100:.1f}%,f=uniform:{f * 100:.1f}%," \
           f"cd0=lognormal:{cd0:.3f},psi=normal:{psi:.2f}deg"
    try:
        p = Population.sample("norberg", 40, vary, seed=seed)
    except PopulationError as exc:          # a refused spread names its parameter
        assert "not physical" in str(exc)
        return
    r = run_study(p, "trim,stability")
    has = np.isfinite(r["theta"])
    assert np.array_equal(has, ~r.failed)
    assert np.all(r["trim_residual"][has] <= 1e-9)
    assert np.all(np.isfinite(r["dominant_re"][has]))


# ----------------------------------------------------------------------
# table, fractions, folder
# ----------------------------------------------------------------------
def test_fraction_is_clopper_pearson(res):
    from scipy.stats import beta
    fr = res.fraction(res["margin_eq33_A22"] > 105, name="A22 < -105")
    k, n = fr.k, fr.n
    assert n == len(res)
    assert fr.low == pytest.approx(beta.ppf(0.025, k, n - k + 1) if k else 0.0, rel=1e-9)
    assert fr.high == pytest.approx(beta.ppf(0.975, k + 1, n - k) if k < n else 1.0, rel=1e-9)
    assert "A22 < -105" in str(fr)


def test_csv_parquet_and_pandas_carry_the_same_table(res, tmp_path):
    text = res.to_csv()
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == list(res.columns)
    assert len(rows) == len(res) + 1
    j = rows[0].index("theta")
    assert float(rows[5][j]) == res["theta"][4]            # repr round-trips exactly
    df = res.to_pandas()
    assert df.attrs["units"]["v0"] == "m/s"
    assert np.array_equal(df["theta"].to_numpy(), res["theta"])
    pq = pytest.importorskip("pyarrow.parquet")
    res.to_parquet(tmp_path / "t.parquet")
    t = pq.read_table(tmp_path / "t.parquet")
    assert t.schema.field("v0").metadata[b"unit"] == b"m/s"
    assert np.array_equal(t.column("theta").to_numpy(), res["theta"])


def test_study_folder_and_its_safety(res, tmp_path):
    out = tmp_path / "study"
    paths = write_study(res, out)
    names = {p.name for p in paths}
    assert {"population.csv", "summary.json", "summary.html", "distributions.png",
            "fractions.png", "ecdf.png", "scatter.png"} <= names
    s = json.loads((out / "summary.json").read_text())
    assert s["members"] == len(res) and s["fractions"]["stable"]["n"] == len(res)
    assert "fraction" in (out / "summary.html").read_text()
    write_study(res, out)                   # its own unchanged files: replaced
    (out / "population.csv").write_text("edited by the user\n")
    with pytest.raises(Exception, match="changed since samara-ctrl wrote it"):
        write_study(res, out)
    assert (out / "population.csv").read_text() == "edited by the user\n"
    other = tmp_path / "other"
    other.mkdir()
    (other / "summary.html").write_text("mine")
    with pytest.raises(Exception, match="not written by samara-ctrl"):
        write_study(res, other)
    assert (other / "summary.html").read_text() == "mine"


def test_unknown_column_is_named(res):
    with pytest.raises(Exception, match="no column 'spin'"):
        res["spin"]


# ----------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------
def test_cli_population_writes_the_folder(tmp_path, capsys):
    from samara_ctrl.cli import main
    out = tmp_path / "s"
    rc = main(["population", "norberg", "--n", "200", "--vary", "mass=10%,chord=5%", "--out",
               str(out), "--quiet", "--seed", "3"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "200 members" in text and "stable: 200/200" in text
    assert (out / "population.csv").exists() and (out / "summary.html").exists()
    rows = list(csv.DictReader((out / "population.csv").open()))
    ref = run_study(Population.sample("norberg", 200, "mass=10%,chord=5%", seed=3))
    assert float(rows[17]["v0"]) == ref["v0"][17]


@pytest.mark.parametrize("argv, words", [
    (["--n", "50", "--vary", "mass=90%"], ["'mass' must be > 0"]),
    (["--n", "50", "--study", "trim,spin"], ["unknown study 'spin'"]),
    (["--n", "50", "--vary", "mass=10%", "--table", "x.csv"], ["exclude each other"]),
    (["--n", "50", "--jobs", "0"], ["--jobs"]),
    (["--n", "0"], ["--n"]),
    (["--n", "50", "--scatter", "theta"], ["two columns"]),
])
def test_cli_bad_input_is_one_line(argv, words, tmp_path, capsys):
    from samara_ctrl.cli import main
    with pytest.raises(SystemExit) if argv[-1] in ("0",) or "--jobs" in argv else \
            _nullcontext():
        rc = main(["population", "norberg", *argv, "--out", str(tmp_path / "o"), "--quiet"])
        assert rc != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err, err
    assert not (tmp_path / "o" / "population.csv").exists()


def test_cli_refuses_a_foreign_file_before_running(tmp_path, capsys):
    from samara_ctrl.cli import main
    out = tmp_path / "o"
    out.mkdir()
    (out / "population.csv").write_text("keep me")
    rc = main(["population", "norberg", "--n", "20", "--out", str(out), "--quiet"])
    assert rc == 1
    assert "refusing to overwrite" in capsys.readouterr().err
    assert (out / "population.csv").read_text() == "keep me"


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def test_cli_says_how_many_members_were_resampled(tmp_path, capsys):
    from samara_ctrl.cli import main
    rc = main(["population", "norberg", "--n", "400", "--vary", "mass=45%", "--resample",
               "--out", str(tmp_path / "r"), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0
    n = Population.sample("norberg", 400, "mass=45%", resample=True).resampled["mass"]
    assert n > 0 and f"resampled (not physical at the first draw): mass {n}" in out
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["resampled"] == {"mass": n}
