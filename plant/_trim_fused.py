"""The paper's trim as one CasADi call (private to :mod:`.equilibrium`).

:func:`fused_trim` builds, from the same scale-free model evaluations the
Python procedure uses (``equilibrium._ref_functions``, i.e. the model's own
``f``; nothing is written again), one SX function
``(u, p) -> (x, lam, residual, ok)`` that runs

1. the :data:`~.equilibrium.LAMBDA_RANGE` log scan of the yaw balance Eq. 20
   and picks the first ``-`` to ``+`` sign change;
2. :data:`N_NEWTON` safeguarded Newton steps on ``log(lambda)``, the steps
   of :func:`~.equilibrium.solve_lambda` (bisection when a step leaves the
   bracket), frozen at the first step that meets its stopping test, so the
   iterates are those of the Python loop;
3. ``tan(theta)``, the heave balance Eq. 18, ``phi_dot``, ``v0`` and the
   scaled residual of the full model ``f`` at the result.

``ok`` is 1 only when every check of the Python path passes (a root in the
range, Newton converged within the fixed step count, a positive
``phi_dot^2``, residual <= ``RESIDUAL_TOL``).  Where it is 0 the caller runs
the Python procedure instead, which gives its answer or raises its
:class:`~.equilibrium.TrimError`: the compiled path never decides a failure.

Batches (:func:`trim_columns`) skip most of the scan.  The Eq. 20 root is
scale-free: it depends on the inputs and the span (and the effect gains),
not on the mass, radius, chord or ``f``.  A few *anchor* columns are trimmed
by the full function; each other column is seeded with the first-order
prediction from its nearest anchor (the exact implicit derivative
``dlambda/d(u, p) = -Y_(u,p) / Y_lambda``, which is 0 for every parameter
that only scales the loads).  The seeded function for grid interval ``k``
evaluates the grid only up to ``k + 1`` and accepts the column only when
every grid value up to ``k`` is negative and the value at ``k + 1`` is not:
exactly the condition under which the full scan picks interval ``k``; then
:data:`N_NEWTON_SEEDED` Newton steps start from the seed.  A column that
fails this is trimmed by the full function.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .model import INPUTS, PARAM_NAMES, get_model, parallel_map

#: Newton steps unrolled into the compiled trim; a column that needs more
#: falls back to the Python loop (which allows 60).
N_NEWTON = 10
#: Newton steps of the seeded (batch) variant, which starts next to the root.
N_NEWTON_SEEDED = 4
#: Batches up to this size use the full function for every column.
_DIRECT = 64
#: Anchor columns of a larger batch: one in this many, within these bounds.
_ANCHOR_EVERY, _ANCHORS_MIN, _ANCHORS_MAX = 32, 32, 512
_IG = PARAM_NAMES.index("g")


def _finite(v):
    return ca.fabs(v) < ca.inf


def _newton_steps(newton, lam, lo, hi, u, p, n_steps):
    """``n_steps`` of the safeguarded Newton of ``solve_lambda``, frozen once converged."""
    done = ca.SX(0)
    for _ in range(n_steps):
        y, dy = newton(lam, u, p)[:2]
        neg = y < 0
        lo_n = ca.if_else(neg, lam, lo)
        hi_n = ca.if_else(neg, hi, lam)
        step = lam * ca.exp(-y / (dy * lam))
        fin = _finite(step)
        close = ca.logic_and(fin, ca.fabs(step - lam) <= 1e-13 * lam)
        inside = ca.logic_and(fin, ca.logic_and(step >= lo_n, step <= hi_n))
        new = ca.if_else(ca.logic_or(close, inside), step, ca.sqrt(lo_n * hi_n))
        lam = ca.if_else(done, lam, new)
        lo = ca.if_else(done, lo, lo_n)
        hi = ca.if_else(done, hi, hi_n)
        done = ca.logic_or(done, close)
    return lam, done


def _finish(fns, lam, u, p):
    """State, scaled residual and the lift check at the Eq. 20 root ``lam``."""
    from .equilibrium import _IR, RESIDUAL_TOL
    theta = ca.atan(fns["yaw_newton"](lam, u, p)[2])
    a, b = fns["heave"](lam, theta, u, p)
    phi_dot = ca.sqrt(-a / b)
    x = ca.vertcat(theta, 0, phi_dot, u[2] - lam * phi_dot * p[_IR])
    xd = get_model(fns["n_nodes"]).f(x, u, p)
    w2 = ca.fmax(phi_dot ** 2, 1e-300)            # as equilibrium.scaled_residual
    res = ca.mmax(ca.vertcat(ca.fabs(xd[0]) / ca.sqrt(w2), ca.fabs(xd[1]) / w2,
                             ca.fabs(xd[2]) / w2, ca.fabs(xd[3]) / p[_IG]))
    ok = ca.logic_and(ca.logic_and(b > 0, a < 0), res <= RESIDUAL_TOL)
    return x, res, ok


@functools.lru_cache(maxsize=None)
def fused_trim(n_nodes: int, k: int | None = None) -> ca.Function:
    """The compiled trim (see module doc).

    ``k=None``: ``(u, p) -> (x, lam, residual, ok)`` with the full scan;
    ``k`` an interval of the scan grid: ``(u, p, seed) -> (...)``, seeded.
    """
    from .equilibrium import LAMBDA_RANGE, _N_SCAN, _ref_functions
    fns = dict(_ref_functions(n_nodes), n_nodes=n_nodes)
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    grid = np.geomspace(*LAMBDA_RANGE, _N_SCAN)
    top = _N_SCAN - 1 if k is None else k + 1
    ys = [fns["yaw"](g, u, p) for g in grid[:top + 1]]
    if k is None:
        lo, hi, has_root = ca.SX(grid[0]), ca.SX(grid[1]), ca.SX(0)
        for j in range(_N_SCAN - 2, -1, -1):          # the lowest sign change wins
            up = ca.logic_and(ys[j] < 0, ys[j + 1] >= 0)
            lo = ca.if_else(up, grid[j], lo)
            hi = ca.if_else(up, grid[j + 1], hi)
            has_root = ca.logic_or(has_root, up)
        lam0, n_steps, ins, names = ca.sqrt(lo * hi), N_NEWTON, [u, p], ["u", "p"]
    else:
        seed = ca.SX.sym("seed")
        has_root = ys[k + 1] >= 0
        for y in ys[:k + 1]:
            has_root = ca.logic_and(has_root, y < 0)
        lo, hi = ca.SX(grid[k]), ca.SX(grid[k + 1])
        lam0 = ca.fmin(ca.fmax(seed, lo), hi)
        n_steps, ins, names = N_NEWTON_SEEDED, [u, p, seed], ["u", "p", "seed"]
    lam, done = _newton_steps(fns["yaw_newton"], lam0, lo, hi, u, p, n_steps)
    x, res, ok = _finish(fns, lam, u, p)
    ok = ca.logic_and(ok, ca.logic_and(has_root, done))
    name = "samara_trim_fused" if k is None else f"samara_trim_seeded_{k}"
    return ca.Function(name, ins, [x, lam, res, ok], names, ["x", "lam", "residual", "ok"])


@functools.lru_cache(maxsize=256)
def _mapped(n_nodes: int, k, n: int) -> ca.Function:
    return parallel_map(fused_trim(n_nodes, k), n)


@functools.lru_cache(maxsize=None)
def _sensitivity(n_nodes: int) -> ca.Function:
    """``(lam, u, p) -> dlambda/d[u; p]`` of the Eq. 20 root (implicit function theorem)."""
    from .equilibrium import _ref_functions
    lam = ca.SX.sym("lam")
    z = ca.SX.sym("z", len(INPUTS) + len(PARAM_NAMES))
    y = _ref_functions(n_nodes)["yaw"](lam, z[:len(INPUTS)], z[len(INPUTS):])
    return ca.Function("samara_lambda_sensitivity", [lam, z],
                       [-ca.jacobian(y, z) / ca.jacobian(y, lam)])


def _run(n_nodes, k, cols, *args):
    out = _mapped(n_nodes, k, cols)(*args)
    return tuple(np.asarray(o) for o in out)


def trim_one(p: np.ndarray, psi: float, cd0: float, w: float, n_nodes: int):
    """Compiled trim of one specimen: ``(x, u, lam, residual)``, ``x`` None if not accepted."""
    u = np.array([psi, cd0, w])
    x, lam, res, ok = fused_trim(n_nodes)(u, p)
    if not float(ok) > 0:
        return None, u, None, None
    return np.asarray(x).ravel(), u, float(lam), float(res)


def trim_columns(u: np.ndarray, p: np.ndarray, n_nodes: int):
    """Compiled trims of the columns of ``u`` (3, N) and ``p`` (P, N).

    Returns ``(x, lam, residual, ok)``; where ``ok`` is False the column's
    values are meaningless and the caller must use the Python procedure.
    """
    n = p.shape[1]
    if n <= _DIRECT:
        x, lam, res, ok = _run(n_nodes, None, n, u, p)
        return x, lam.ravel(), res.ravel(), ok.ravel() > 0
    x = np.empty((4, n))
    lam, res, ok = np.empty(n), np.empty(n), np.zeros(n, dtype=bool)
    # 1. anchors, full scan
    n_anchors = min(max(n // _ANCHOR_EVERY, _ANCHORS_MIN), _ANCHORS_MAX)
    anchors = np.unique(np.linspace(0, n - 1, n_anchors).round().astype(int))
    xa, la, ra, oka = _run(n_nodes, None, anchors.size, u[:, anchors], p[:, anchors])
    oka = oka.ravel() > 0
    x[:, anchors], lam[anchors], res[anchors], ok[anchors] = xa, la.ravel(), ra.ravel(), oka
    anchors, la = anchors[oka], la.ravel()[oka]
    rest = np.setdiff1d(np.arange(n), anchors)
    if anchors.size and rest.size:
        _seeded(u, p, n_nodes, anchors, la, rest, x, lam, res, ok)
    todo = np.flatnonzero(~ok)
    if todo.size:                            # unseeded or refused seeds: full scan
        xt, lt, rt, okt = _run(n_nodes, None, todo.size, u[:, todo], p[:, todo])
        x[:, todo], lam[todo], res[todo], ok[todo] = xt, lt.ravel(), rt.ravel(), okt.ravel() > 0
    return x, lam, res, ok


def _seeded(u, p, n_nodes, anchors, la, rest, x, lam, res, ok):
    """Seed the columns ``rest`` from the solved ``anchors`` and trim them (in place)."""
    from .equilibrium import LAMBDA_RANGE, _N_SCAN
    z = np.vstack([u, p])
    za = z[:, anchors]
    sens = np.asarray(_sensitivity(n_nodes).map(anchors.size)(la[None, :], za)).reshape(
        anchors.size, -1).T                                   # (nz, n_anchors)
    # distance weights: the mean |dlambda/dz| over the anchors, per row
    wt = np.nan_to_num(np.mean(np.abs(sens), axis=1), nan=0.0, posinf=0.0)
    rows = np.flatnonzero((wt > 0) & (np.ptp(z, axis=1) > 0))
    zr = z[rows][:, rest] * wt[rows, None]
    zar = za[rows] * wt[rows, None]
    best = np.zeros(rest.size, dtype=int)
    if rows.size:
        dist = np.full(rest.size, np.inf)
        for j in range(anchors.size):
            d = np.sum((zr - zar[:, j:j + 1]) ** 2, axis=0)
            closer = d < dist
            best[closer], dist[closer] = j, d[closer]
    dz = z[:, rest] - za[:, best]
    step = np.nan_to_num(np.sum(sens[:, best] * dz, axis=0), nan=0.0, posinf=0.0, neginf=0.0)
    seed = la[best] + step
    seed = np.where(seed > 0, seed, la[best])
    grid = np.geomspace(*LAMBDA_RANGE, _N_SCAN)
    k_of = np.searchsorted(grid, seed, side="right") - 1
    for k in np.unique(k_of):
        if not 0 <= k < _N_SCAN - 1:
            continue
        cols = rest[k_of == k]
        xs, ls, rs, oks = _run(n_nodes, int(k), cols.size, u[:, cols], p[:, cols],
                               seed[k_of == k][None, :])
        x[:, cols], lam[cols], res[cols], ok[cols] = xs, ls.ravel(), rs.ravel(), oks.ravel() > 0
