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
not on the mass, radius, chord or ``f``.  32 *anchor* columns are trimmed by
the full function (up to one in 32 columns when several rows of ``(u, p)``
move lambda); each other column is seeded with the first-order prediction
from its nearest anchor (the exact implicit derivative
``dlambda/d(u, p) = -Y_(u,p) / Y_lambda``, which is 0 for every parameter
that only scales the loads, so those rows play no part in "nearest").  The
seeded function for grid interval ``k`` evaluates the grid only up to
``k + 1`` and accepts the column only when every grid value up to ``k`` is
negative and the value at ``k + 1`` is not: exactly the condition under
which the full scan picks interval ``k``; then 3 to 5 of the same Newton
steps (by the size of the seed's step from its anchor) run from the seed
inside that interval, and ``tan(theta)`` is the model's value at the last
iterate (within the 1e-13 stopping test of the root).  A column that fails
any check is trimmed by the full function, and after that by Python.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .model import INPUTS, PARAM_NAMES, get_model, parallel_map

#: Newton steps unrolled into the compiled trim; a column that needs more
#: falls back to the Python loop (which allows 60).
N_NEWTON = 10
#: Newton steps of the seeded (batch) variant, which starts next to the root:
#: 3 when the seed's first-order step from its anchor is below 0.5 % of lambda
#: (its error is then of order 1e-5), else 4 (else 5 above 10 %).
N_NEWTON_SEEDED = 4
_STEPS_BY_SIZE = ((0.005, 3), (0.1, 4), (np.inf, 5))
#: Batches up to this size use the full function for every column.
_DIRECT = 64
#: Batches of at least this many seeded columns use one seeded function for
#: every grid interval, compiled to C once (the compiled-code cache of
#: :mod:`samara_ctrl.controllers.codegen`; CasADi's virtual machine, same
#: numbers, when nothing can be compiled).
_COMPILE_MIN = 1000
_COMPILED_STEPS = 5
#: Anchor columns of a larger batch: one in this many, within these bounds.
_ANCHOR_EVERY, _ANCHORS_MIN, _ANCHORS_MAX = 32, 32, 512
_IG = PARAM_NAMES.index("g")


def _finite(v):
    return ca.fabs(v) < ca.inf


def _newton_steps(newton, lam, lo, hi, u, p, n_steps):
    """``n_steps`` of the safeguarded Newton of ``solve_lambda``, frozen once converged."""
    done = ca.SX(0)
    for _ in range(n_steps):
        y, dy, g = newton(lam, u, p)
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
    return lam, done, g


def _finish(fns, lam, u, p, g_ref):
    """State, scaled residual and the lift check at the Eq. 20 root ``lam``.

    ``g_ref`` is ``tan(theta)`` from the model at ``lam`` (or at the last
    Newton iterate, within 1e-13 of it), ``None`` to evaluate it at ``lam``.
    """
    from .equilibrium import _IR, RESIDUAL_TOL
    if g_ref is None:
        g_ref = fns["yaw_newton"](lam, u, p)[2]
    theta = ca.atan(g_ref)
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
def fused_trim(n_nodes: int, k: int | None = None, n_steps: int = N_NEWTON_SEEDED) -> ca.Function:
    """The compiled trim (see module doc).

    ``k=None``: ``(u, p) -> (x, lam, residual, ok)`` with the full scan and
    :data:`N_NEWTON` steps; ``k`` an interval of the scan grid:
    ``(u, p, seed) -> (...)``, seeded, ``n_steps`` Newton steps; ``k=-1``:
    the same for the interval the seed is in (the whole grid evaluated).
    """
    from .equilibrium import LAMBDA_RANGE, _N_SCAN, _ref_functions
    fns = dict(_ref_functions(n_nodes), n_nodes=n_nodes)
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    grid = np.geomspace(*LAMBDA_RANGE, _N_SCAN)
    top = _N_SCAN - 1 if k is None or k < 0 else k + 1
    ys = [fns["yaw"](g, u, p) for g in grid[:top + 1]]
    if k is None:
        lo, hi, has_root = ca.SX(grid[0]), ca.SX(grid[1]), ca.SX(0)
        for j in range(_N_SCAN - 2, -1, -1):          # the lowest sign change wins
            up = ca.logic_and(ys[j] < 0, ys[j + 1] >= 0)
            lo = ca.if_else(up, grid[j], lo)
            hi = ca.if_else(up, grid[j + 1], hi)
            has_root = ca.logic_or(has_root, up)
        lam0, n_steps, ins, names = ca.sqrt(lo * hi), N_NEWTON, [u, p], ["u", "p"]
    elif k < 0:
        seed = ca.SX.sym("seed")
        lo, hi, has_root, below = ca.SX(grid[0]), ca.SX(grid[1]), ca.SX(0), ca.SX(1)
        for j in range(_N_SCAN - 1):                  # j: grid[j] <= seed < grid[j + 1]
            here = ca.logic_and(seed >= grid[j], seed < grid[j + 1])
            below = ca.logic_and(below, ys[j] < 0)    # every grid value up to j is < 0
            lo = ca.if_else(here, grid[j], lo)
            hi = ca.if_else(here, grid[j + 1], hi)
            has_root = ca.logic_or(has_root, ca.logic_and(here, ca.logic_and(below,
                                                                            ys[j + 1] >= 0)))
        lam0 = ca.fmin(ca.fmax(seed, lo), hi)
        ins, names = [u, p, seed], ["u", "p", "seed"]
    else:
        seed = ca.SX.sym("seed")
        has_root = ys[k + 1] >= 0
        for y in ys[:k + 1]:
            has_root = ca.logic_and(has_root, y < 0)
        lo, hi = ca.SX(grid[k]), ca.SX(grid[k + 1])
        lam0 = ca.fmin(ca.fmax(seed, lo), hi)
        ins, names = [u, p, seed], ["u", "p", "seed"]
    lam, done, g_last = _newton_steps(fns["yaw_newton"], lam0, lo, hi, u, p, n_steps)
    # the full trim evaluates tan(theta) at the root, as the Python loop does
    x, res, ok = _finish(fns, lam, u, p, None if k is None else g_last)
    ok = ca.logic_and(ok, ca.logic_and(has_root, done))
    name = ("samara_trim_fused" if k is None else
            f"samara_trim_seeded_{'any' if k < 0 else k}_{n_steps}")
    return ca.Function(name, ins, [x, lam, res, ok], names, ["x", "lam", "residual", "ok"])


@functools.lru_cache(maxsize=256)
def _mapped(n_nodes: int, k, n: int, n_steps: int = N_NEWTON_SEEDED,
            compiled: bool = False) -> ca.Function:
    fun = fused_trim(n_nodes, k, n_steps)
    return parallel_map(compiled_function(fun, "batch trim") if compiled else fun, n)


@functools.lru_cache(maxsize=None)
def _compiled(fun: ca.Function, what: str) -> ca.Function:
    from samara_ctrl.controllers import codegen
    name = fun.name()
    return codegen.compile_source(name, codegen.generate_source([fun], name), fun,
                                  cflags="-O1", what=what)


def compiled_function(fun: ca.Function, what: str) -> ca.Function:
    """``fun`` compiled to C through the verified compiled-code cache (``fun`` itself
    when nothing can be compiled: same numbers, slower)."""
    return _compiled(fun, what)


@functools.lru_cache(maxsize=None)
def _sensitivity(n_nodes: int) -> ca.Function:
    """``(lam, u, p) -> dlambda/d[u; p]`` of the Eq. 20 root (implicit function theorem)."""
    from .equilibrium import _ref_functions
    lam = ca.SX.sym("lam")
    z = ca.SX.sym("z", len(INPUTS) + len(PARAM_NAMES))
    y = _ref_functions(n_nodes)["yaw"](lam, z[:len(INPUTS)], z[len(INPUTS):])
    return ca.Function("samara_lambda_sensitivity", [lam, z],
                       [-ca.jacobian(y, z) / ca.jacobian(y, lam)])


def _run(n_nodes, k, cols, *args, n_steps=N_NEWTON_SEEDED, compiled=False):
    out = _mapped(n_nodes, k, cols, n_steps, compiled)(*args)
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
    out = (np.empty((4, n)), np.empty(n), np.empty(n), np.zeros(n, dtype=bool))

    def full(cols):                           # full scan for these columns, in place
        if not cols.size:
            return cols
        got = _run(n_nodes, None, cols.size, u[:, cols], p[:, cols])
        for o, g in zip(out, got):
            o[..., cols] = g if o.ndim == 2 else (g.ravel() > 0 if o.dtype == bool else g.ravel())
        return cols[out[3][cols]]

    z = np.vstack([u, p])
    # 1. anchors (full scan), and the rows of (u, p) that move lambda and vary here
    anchors = full(_spread(n, _ANCHORS_MIN, ()))
    if anchors.size:
        sens = _sens(n_nodes, out[1][anchors], z[:, anchors])
        wt = np.nan_to_num(np.mean(np.abs(sens), axis=1), nan=0.0, posinf=0.0)
        # rows whose spread moves lambda (not those that only scale the loads: round-off)
        rows = np.flatnonzero(wt * np.ptp(z, axis=1) > 1e-8 * np.median(out[1][anchors]))
        if rows.size > 1 and n - anchors.size < _COMPILE_MIN:
            # several directions and the few seeded Newton steps of the interpreted
            # functions: more anchors (the compiled one takes 5 steps from a 32-anchor seed)
            more = full(_spread(n, min(max(n // _ANCHOR_EVERY, _ANCHORS_MIN), _ANCHORS_MAX),
                                anchors))
            sens = np.hstack([sens, _sens(n_nodes, out[1][more], z[:, more])])
            anchors = np.concatenate([anchors, more])
        rest = np.flatnonzero(~out[3])
        rest = rest[~np.isin(rest, anchors)]
        if rest.size:
            _seeded(u, p, z, n_nodes, anchors, out[1][anchors], sens, wt, rows, rest, out)
    todo = np.flatnonzero(~out[3])
    if todo.size:                             # unseeded or refused seeds: full scan
        full(todo)
    return out


def _spread(n, m, taken):
    """About ``m`` column indices spread evenly over ``range(n)``, not in ``taken``."""
    idx = np.unique(np.linspace(0, n - 1, m).round().astype(int))
    return idx[~np.isin(idx, taken)]


def _sens(n_nodes, lam, za):
    """dlambda/dz at solved columns, shape (nz, n)."""
    if not lam.size:
        return np.zeros((za.shape[0], 0))
    out = _sensitivity(n_nodes).map(lam.size)(lam[None, :], za)
    return np.asarray(out).reshape(lam.size, -1).T


def _nearest(zr, zar, chunk=2048):
    """Index of the nearest column of ``zar`` for each column of ``zr``."""
    best = np.empty(zr.shape[1], dtype=int)
    a2 = np.sum(zar ** 2, axis=0)
    for s in range(0, zr.shape[1], chunk):
        blk = zr[:, s:s + chunk]
        best[s:s + chunk] = np.argmin(a2[None, :] - 2.0 * (blk.T @ zar), axis=1)
    return best


def _seeded(u, p, z, n_nodes, anchors, la, sens, wt, rows, rest, out):
    """Seed the columns ``rest`` from the solved ``anchors`` and trim them (in place)."""
    from .equilibrium import LAMBDA_RANGE, _N_SCAN
    za = z[:, anchors]
    best = (_nearest(z[rows][:, rest] * wt[rows, None], za[rows] * wt[rows, None])
            if rows.size else np.zeros(rest.size, dtype=int))
    step = np.sum(sens[:, best] * (z[:, rest] - za[:, best]), axis=0)
    seed = la[best] + np.nan_to_num(step, nan=0.0, posinf=0.0, neginf=0.0)
    seed = np.where(seed > 0, seed, la[best])
    if rest.size >= _COMPILE_MIN:            # one compiled call for every interval
        got = _run(n_nodes, -1, rest.size, u[:, rest], p[:, rest], seed[None, :],
                   n_steps=_COMPILED_STEPS, compiled=True)
        out[0][:, rest] = got[0]
        out[1][rest], out[2][rest], out[3][rest] = got[1].ravel(), got[2].ravel(), got[3].ravel() > 0
        return
    k_of = np.searchsorted(np.geomspace(*LAMBDA_RANGE, _N_SCAN), seed, side="right") - 1
    size = np.abs(seed - la[best]) / la[best]
    steps = np.select([size < lim for lim, _ in _STEPS_BY_SIZE], [n for _, n in _STEPS_BY_SIZE])
    for k, n_steps in {(int(a), int(b)) for a, b in zip(k_of, steps)}:
        if not 0 <= k < _N_SCAN - 1:
            continue
        sel = (k_of == k) & (steps == n_steps)
        cols = rest[sel]
        got = _run(n_nodes, k, cols.size, u[:, cols], p[:, cols], seed[sel][None, :],
                   n_steps=n_steps)
        out[0][:, cols] = got[0]
        out[1][cols], out[2][cols], out[3][cols] = got[1].ravel(), got[2].ravel(), got[3].ravel() > 0
