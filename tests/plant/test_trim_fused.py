"""The compiled trim (one CasADi call; seeded batches) against the Python
procedure it replaces: the same equilibria to 1e-10 on many random
specimens, inputs and effect gains, and on every failure the same error
class and message."""

import math

import numpy as np
import pytest

from samara_ctrl.plant import CATALOGUE, TrimError, specimen, trim, trim_batch
from samara_ctrl.plant import _trim_fused as tf
from samara_ctrl.plant.effects import neutral_parameters
from samara_ctrl.plant.equilibrium import LAMBDA_RANGE, _N_SCAN, _paper_python
from samara_ctrl.plant.linearization import linearize_batch
from samara_ctrl.plant.model import PARAM_NAMES, get_model

IX = {k: i for i, k in enumerate(PARAM_NAMES)}
GAINS = [k for k, v in neutral_parameters().items() if v == 1.0]


def _random_cases(n, seed, wide=False):
    """Random specimens (catalogue perturbed) and inputs as columns ``(P, U, names)``."""
    rng = np.random.default_rng(seed)
    cols, us, names = [], [], []
    for i in range(n):
        base = specimen(CATALOGUE[i % len(CATALOGUE)])
        p = base.vector().copy()
        for k in ("mass", "radius", "chord", "f"):
            p[IX[k]] *= rng.uniform(0.7, 1.3)
        if wide:       # reaches every failure of the paper's procedure
            p[IX["r0"]], p[IX["rf"]] = rng.uniform(0.0, 0.6), rng.uniform(0.65, 1.0)
            u = [rng.uniform(-1.5, 1.5), rng.choice([-1, 1]) * 10 ** rng.uniform(-3, 3),
                 rng.uniform(-3, 3)]
        else:
            p[IX["r0"]], p[IX["rf"]] = rng.uniform(0.05, 0.35), rng.uniform(0.75, 0.98)
            u = [rng.uniform(-0.35, 0.35), 10 ** rng.uniform(-2, 0), rng.uniform(-1, 1)]
        if i % 3 == 0:                      # effect gains away from neutral
            for k in GAINS:
                p[IX[k]] = rng.uniform(0.8, 1.3)
        cols.append(p)
        us.append(u)
        names.append(f"{base.name}-{i}")
    return np.array(cols).T, np.array(us).T, names


def _outcome(fn):
    try:
        return fn()
    except TrimError as exc:
        return exc


def _assert_same_trim(new, old):
    assert new.x.shape == old.x.shape
    scale = np.maximum(np.abs(old.x), 1e-300)
    assert np.max(np.abs(new.x - old.x) / np.where(old.x == 0, 1.0, scale)) < 1e-10
    assert np.max(np.abs(new.lam - old.lam) / old.lam) < 1e-10
    assert np.all(new.residual <= 1e-9)


@pytest.mark.parametrize("wide", [False, True])
def test_single_trim_equals_python_procedure(wide):
    P, U, names = _random_cases(150, seed=11 + wide, wide=wide)
    failures = 0
    for j in range(P.shape[1]):
        params = specimen(CATALOGUE[j % len(CATALOGUE)]).replace(
            **{k: float(P[IX[k], j]) for k in ("mass", "radius", "chord", "f", "r0", "rf")},
            **{k: float(P[IX[k], j]) for k in GAINS})
        p = params.vector()
        u = U[:, j]
        if abs(u[0]) >= math.pi / 2:
            continue
        new = _outcome(lambda: trim(params, u[0], u[1], u[2]))
        old = _outcome(lambda: _paper_python(p[:, None], u[:, None], get_model().n_nodes,
                                             [params.name]))
        assert type(new) is (type(old) if isinstance(old, TrimError) else type(new))
        if isinstance(old, TrimError):
            failures += 1
            assert isinstance(new, TrimError) and str(new) == str(old)
        else:
            assert not isinstance(new, TrimError), new
            scale = np.where(old.x[:, 0] == 0, 1.0, np.abs(old.x[:, 0]))
            assert np.max(np.abs(new.x - old.x[:, 0]) / scale) < 1e-10
            assert abs(new.lam - old.lam[0]) <= 1e-10 * old.lam[0]
            assert new.residual <= 1e-9
    assert failures > 20 if wide else failures == 0


def test_single_trim_is_the_python_iteration():
    """Same scan, same Newton steps: the compiled trim reproduces the loop to round-off."""
    for name in CATALOGUE:
        for psi in (-0.3, 0.0, 0.2):
            params = specimen(name)
            p = params.vector()[:, None]
            old = _paper_python(p, np.array([[psi], [params.cd0], [0.0]]), 12, [name])
            new = trim(params, psi)
            assert np.max(np.abs(new.x - old.x[:, 0]) / np.maximum(np.abs(old.x[:, 0]), 1)) < 1e-14
            assert abs(new.lam - old.lam[0]) <= 1e-14 * old.lam[0]


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("case", ["bench", "multi", "gains"])
def test_batch_equals_python_procedure(case, compiled, monkeypatch):
    if not compiled:        # the per-interval virtual-machine functions
        monkeypatch.setattr(tf, "_COMPILE_MIN", 10 ** 9)
    rng = np.random.default_rng(5)
    n = 1500
    base = specimen("norberg")
    P = np.repeat(base.vector()[:, None], n, axis=1)
    for k in ("mass", "radius", "f"):
        P[IX[k]] *= rng.uniform(0.7, 1.3, n)
    U = np.vstack([np.zeros(n), base.cd0 * rng.uniform(0.7, 1.3, n), np.zeros(n)])
    if case in ("multi", "gains"):
        P[IX["r0"]] = rng.uniform(0.1, 0.3, n)
        U[0] = rng.uniform(-0.3, 0.3, n)
        U[2] = rng.uniform(-1, 1, n)
    if case == "gains":
        for k in GAINS:
            P[IX[k]] = rng.uniform(0.8, 1.3, n)
    new = trim_batch(P, U[0], U[1], U[2])
    old = _paper_python(P, U, 12, None)
    _assert_same_trim(new, old)
    A, B = linearize_batch(new)
    A0, B0 = linearize_batch(old)
    assert np.max(np.abs(A - A0) / np.maximum(np.abs(A0), 1)) < 1e-10
    assert np.max(np.abs(B - B0) / np.maximum(np.abs(B0), 1)) < 1e-10


def test_bad_seeds_are_refused_not_followed():
    """Whatever the seed, an accepted column is the full scan's equilibrium."""
    P, U, _ = _random_cases(400, seed=3)
    old = _paper_python(P, U, 12, None)
    rng = np.random.default_rng(0)
    n = P.shape[1]
    seeds = np.where(np.arange(n) % 2 == 0,                  # anywhere on the grid, or
                     np.geomspace(*LAMBDA_RANGE, 200)[rng.integers(0, 200, n)],
                     old.lam * np.exp(rng.uniform(-0.03, 0.03, n)))   # near the root
    grid = np.geomspace(*LAMBDA_RANGE, _N_SCAN)
    k_of = np.searchsorted(grid, seeds, side="right") - 1
    accepted = refused = 0
    for k in np.unique(k_of):
        cols = np.flatnonzero(k_of == k)
        if not 0 <= k < _N_SCAN - 1:
            continue
        x, lam, res, ok = tf._run(12, int(k), cols.size, U[:, cols], P[:, cols], seeds[cols][None])
        ok = ok.ravel() > 0
        accepted += ok.sum()
        refused += (~ok).sum()
        ref = old.lam[cols][ok]
        assert np.all(np.abs(lam.ravel()[ok] - ref) <= 1e-10 * ref)
        assert np.all(res.ravel()[ok] <= 1e-9)
    assert accepted > 50 and refused > 50


def test_batch_failures_raise_what_the_python_procedure_raises():
    P, U, names = _random_cases(300, seed=17, wide=True)
    for lo in range(0, 300, 30):                     # batches of 30 mixing good and bad columns
        sl = slice(lo, lo + 30)
        new = _outcome(lambda: trim_batch(P[:, sl], U[0, sl], U[1, sl], U[2, sl],
                                          names=names[sl]))
        old = _outcome(lambda: _paper_python(P[:, sl], U[:, sl], 12, names[sl]))
        assert type(new) is type(old)
        if isinstance(old, TrimError):
            assert str(new) == str(old)
        else:
            _assert_same_trim(new, old)
    # a large batch (seeded path) with one column without a root, and the same without it
    Pb, Ub, _ = _random_cases(600, seed=4)
    Ub[:, 250] = [0.0, -0.1, 0.0]
    new, old = (_outcome(lambda: trim_batch(Pb, *Ub)), _outcome(lambda: _paper_python(Pb, Ub, 12, None)))
    assert type(new) is type(old) is TrimError and str(new) == str(old)
    assert "specimen #250" in str(new)
    # a large batch where most columns fail in one way or another
    Pw, Uw, names = _random_cases(400, seed=23, wide=True)
    new, old = (_outcome(lambda: trim_batch(Pw, *Uw, names=names)),
                _outcome(lambda: _paper_python(Pw, Uw, 12, names)))
    assert type(new) is type(old) is TrimError and str(new) == str(old)
    # ... and its columns that do trim, alone
    good = np.array([not isinstance(_outcome(lambda: _paper_python(Pw[:, [j]], Uw[:, [j]], 12,
                                                                   None)), TrimError)
                     for j in range(Pw.shape[1])])
    _assert_same_trim(trim_batch(Pw[:, good], *Uw[:, good]), _paper_python(Pw[:, good], Uw[:, good],
                                                                            12, None))


def test_fallback_columns_are_decided_by_the_python_procedure(monkeypatch):
    """Columns the compiled trim does not accept (a root only in the wide scan) still trim."""
    base = specimen("norberg")
    p = np.repeat(base.vector()[:, None], 3, axis=1)
    cd0 = [base.cd0, 150.0, 0.2]           # C_D0 = 150: lambda > 10 (wide scan only)
    new = trim_batch(p, 0.0, cd0)
    old = _paper_python(p, np.vstack([np.zeros(3), cd0, np.zeros(3)]), 12, None)
    _assert_same_trim(new, old)
    assert new.lam[1] > LAMBDA_RANGE[1]
    single = trim(base, cd0=150.0)
    assert single.lam == pytest.approx(old.lam[1], rel=1e-12)
    # the compiled path refusing everything changes nothing but the speed
    monkeypatch.setattr(tf, "trim_one", lambda p, psi, cd0, w, n: (None, np.array([psi, cd0, w]),
                                                                   None, None))
    again = trim(base, psi=0.1)
    ref = _paper_python(base.vector()[:, None], np.array([[0.1], [base.cd0], [0.0]]), 12, None)
    assert np.array_equal(again.x, ref.x[:, 0])


def test_other_node_counts():
    base = specimen("samara-2")
    for n_nodes in (4, 20):
        new = trim(base, 0.1, n_nodes=n_nodes)
        old = _paper_python(base.vector()[:, None], np.array([[0.1], [base.cd0], [0.0]]),
                            n_nodes, None)
        assert np.max(np.abs(new.x - old.x[:, 0]) / np.maximum(np.abs(old.x[:, 0]), 1)) < 1e-12
    P, U, _ = _random_cases(200, seed=8)
    new = trim_batch(P, *U, n_nodes=6)
    _assert_same_trim(new, _paper_python(P, U, 6, None))
