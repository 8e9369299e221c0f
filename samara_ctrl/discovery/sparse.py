"""Unknown effects: a sparse correction to one equation of motion (issue #10, item 4).

When no named candidate is adequate, :func:`sparse_correction` fits a correction
``sum_k xi_k g_k(x)`` to the equation the localisation names (``pitch``, ``yaw``,
``heave``: theta_ddot, phi_ddot, v0_dot) from a small library of physical terms
(:data:`LIBRARY`) with stability selection: a **hypothesis with uncertainty, not a
named effect** (a term's form says what kind of force is missing, not its cause).

*Output error, not a weak form.*  CVODES integrates the corrected plant ``f(x, u,
p) + e_eq sum_k xi_k g_k(x)`` (``f``: the one model's CasADi function) with the
sensitivities to each ``xi_k`` and to the nuisance (``f``, ``C_D0``, each flight's
initial state: refitted alongside and projected out of every linear fit, so a
baseline that absorbed part of the effect does not bias the terms).  The target is
each measured channel's residual ``(y - model) / sigma``: no data are
differentiated, ``theta_dot`` need not be measured, every coupled channel is used.
A weak form was measured and rejected: the pitch mode rings at ~12 Hz and the model
is stiff (Norberg: d theta_ddot/d theta ~ -7000 s^-2), so at 1 % noise and 100 Hz
its windows (Savitzky-Golay states) had ~12 rad/s^2 of noise, as much as a pitch
damping of 20 s^-1, and windows under ~20 samples a quadrature error of a few rad/s^2.

*Selection.*  About the nonlinear fit of the whole library (about the baseline,
``v0 |v0| + 1`` beat a hidden ``v0``), with unit-norm columns (a coefficient is a
term's signature in noise standard deviations), sequentially thresholded least
squares (:class:`pysindy.STLSQ` with the optional extra ``sindy``, else the same
algorithm in numpy) keeps the terms above :data:`THRESHOLD`; each must then have
``|t| >= THRESHOLD`` given the others (collinear terms such as ``v0``, ``v0 |v0|``
and ``1`` pass a coefficient threshold together).  This runs on ``n_resamples``
random halves of the data drawn in blocks of :data:`BLOCK_S` of a flight; the
terms kept in >= :data:`SELECTION_FREQUENCY` of them are refitted on all data:
``stderr`` is the refit's standard error (times ``sqrt(chi2/dof)`` if above 1),
``interval`` the 16-84 % spread of the half-sample refits about the estimate (a
half sample spreads about the full estimate by its standard error).  The unit
is the equation's acceleration per unit of the term; times ``m`` (heave),
``I = f m R^2 / 3`` (pitch) or ``I cos(theta)`` (yaw) it is a force or moment.
"""

from __future__ import annotations

import functools
import importlib.util
import time
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from samara_ctrl.plant.effects import EFFECTS
from samara_ctrl.plant.model import DEFAULT_NODES, INPUTS, STATES_WITH_POSITION, get_model
from samara_ctrl.plant.simulation import UP_NAMES, cvodes
from samara_ctrl.plant.specimens import as_params
from samara_ctrl.results import JSONResult

from .prepared import prepare
from .problem import EQUATIONS, DiscoveryError
from .threads import single_blas_thread

__all__ = ["LibraryTerm", "LIBRARY", "SparseCorrection", "sparse_correction", "THRESHOLD",
           "SELECTION_FREQUENCY", "BLOCK_S"]

#: Stability rule: the hypothesis is the terms kept in at least this fraction of half samples.
SELECTION_FREQUENCY = 0.7
#: Threshold (noise standard deviations) of a half sample's thresholded fit: of a
#: term's coefficient on unit-norm columns, then of its t-statistic.
THRESHOLD = 4.0
#: Length (s) of the blocks that the half samples are drawn in.
BLOCK_S = 0.1
_ROW = {"pitch": 1, "yaw": 2, "heave": 3}
#: Gauss-Newton: most iterations; stop when chi2 would fall by less (a step ~0.1 s.e.).
_GN_ITERATIONS, _GN_TOL = 8, 1e-2
_NUISANCE = ("f", "cd0")
#: Whether the optional extra ``sindy`` (PySINDy) is installed.
_PYSINDY = importlib.util.find_spec("pysindy") is not None
_NOTE = "a hypothesis, not a named effect: a form of force or moment missing in the {eq} equation"
#: Model inputs that input-kind effects set (the updraft ``w``), at their neutral values.
_INPUT_NEUTRAL = {e.symbol: e.neutral for e in EFFECTS.values() if e.kind == "input"}


@dataclass(frozen=True, eq=False)
class LibraryTerm:
    """One candidate term ``g(x)`` of a correction.

    Parameters
    ----------
    name, symbol : str
        What the term stands for, in words, and as a formula of the states.
    unit : str
        SI unit of its coefficient (the equation's acceleration per unit of ``g``).
    expression : callable
        ``expression(x) -> g`` on the CasADi state ``x = (theta, theta_dot, phi_dot, v0)``.
    """

    name: str
    symbol: str
    unit: str
    expression: object = field(repr=False)


_T = LibraryTerm
#: The default library of each equation (corrections of theta_ddot, phi_ddot, v0_dot).
LIBRARY = {
    "pitch": (
        _T("pitch damping", "theta_dot", "1/s", lambda x: x[1]),
        _T("centrifugal pitch moment", "phi_dot^2 sin(theta) cos(theta)", "-",
           lambda x: x[2] ** 2 * ca.sin(x[0]) * ca.cos(x[0])),
        _T("pitch stiffness", "sin(theta)", "1/s^2", lambda x: ca.sin(x[0])),
        _T("spin-coupled pitch moment", "phi_dot", "1/s", lambda x: x[2]),
        _T("heave-coupled pitch moment", "v0", "rad/(m s)", lambda x: x[3]),
        _T("pitch moment bias", "1", "rad/s^2", lambda x: 1.0 + 0.0 * x[0])),
    "yaw": (
        _T("spin damping", "phi_dot", "1/s", lambda x: x[2]),
        _T("quadratic spin drag", "phi_dot^2", "-", lambda x: x[2] ** 2),
        _T("heave-spin coupling", "v0 phi_dot", "1/m", lambda x: x[3] * x[2]),
        _T("yaw torque bias", "1", "rad/s^2", lambda x: 1.0 + 0.0 * x[0])),
    "heave": (
        _T("linear drag", "v0", "1/s", lambda x: x[3]),
        _T("quadratic drag", "v0 |v0|", "1/m", lambda x: x[3] * ca.fabs(x[3])),
        _T("rotor thrust change", "phi_dot^2", "m", lambda x: x[2] ** 2),
        _T("constant force (weight, vertical wind)", "1", "m/s^2", lambda x: 1.0 + 0.0 * x[0])),
}


@dataclass
class SparseCorrection(JSONResult):
    """A sparse correction to one equation of motion: a hypothesis with uncertainty.

    Attributes
    ----------
    equation : str
        ``"pitch"``, ``"yaw"`` or ``"heave"``.
    terms : list of dict
        Per library term: ``name``, ``symbol``, ``unit``, ``frequency`` (of
        the half samples that kept it), ``selected``, and ``coefficient``,
        ``stderr``, ``interval`` (16-84 %) when selected, else None.
    selected : list of str
        Names of the terms in the hypothesis.
    rule : dict
        ``threshold`` (noise sd), ``frequency``, ``n_resamples``, ``block_s``, ``optimiser``.
    residual_rms_before, residual_rms_after : float
        In-sample residual RMS per degree of freedom in noise units (~1: noise
        only) of the baseline refit and of the refit with the hypothesis.
    note : str
        What the result is: a hypothesis, not a named effect.
    elapsed_s : float
        Wall time (s).
    """

    equation: str
    terms: list
    selected: list
    rule: dict
    residual_rms_before: float
    residual_rms_after: float
    note: str
    elapsed_s: float

    def __str__(self):
        r = self.rule
        lines = [f"sparse correction of the {self.equation} equation ({self.note})",
                 f"  rule: threshold {r['threshold']:g} noise sd, kept in >= {r['frequency']:.0%}"
                 f" of {r['n_resamples']} half samples ({r['optimiser']})"]
        for t in self.terms:
            est = t["selected"] and (f"{t['coefficient']:+.4g} +- {t['stderr']:.2g} {t['unit']}"
                                     " (16-84 %: {:.4g} to {:.4g})".format(*t["interval"]))
            lines.append(f"  {'*' if t['selected'] else ' '} {t['name']:<39s} {t['symbol']:<32s}"
                         f" freq {t['frequency']:4.2f}  {est or ''}")
        rms = f"{self.residual_rms_before:.3g} -> {self.residual_rms_after:.3g}"
        return "\n".join(lines + [f"  in-sample residual RMS (noise units): {rms}"])


@functools.lru_cache(maxsize=32)
def _integrator(grid, row, terms, n_nodes, with_position):
    """``F(x0, th = [xi; f; cd0], up) -> (X, S)``, ``S[:, k] = vec(dx(t_k) / d[th; x0])``."""
    model = get_model(n_nodes, with_position)
    nx, nu, k = model.nx, len(INPUTS), len(terms)
    x, up = ca.SX.sym("x", nx), ca.SX.sym("up", len(UP_NAMES))
    th = ca.SX.sym("th", k + len(_NUISANCE))
    upf = ca.vertcat(*[th[k + _NUISANCE.index(n)] if n in _NUISANCE else up[i]
                       for i, n in enumerate(UP_NAMES)])
    rhs = model.f(x, upf[:nu], upf[nu:]) + ca.DM(np.eye(nx)[row]) * ca.dot(
        th[:k], ca.vertcat(*[t.expression(x) for t in terms]))
    S = ca.SX.sym("S", nx, th.numel() + nx)
    dS = ca.jacobian(rhs, x) @ S + ca.horzcat(ca.jacobian(rhs, th), ca.SX(nx, nx))
    F = cvodes("samara_sparse", {"x": ca.vertcat(x, ca.vec(S)), "p": ca.vertcat(th, up),
                                 "ode": ca.vertcat(rhs, ca.vec(dS))},
               grid[1:], t0=grid[0], rtol=1e-7, atol=1e-9, max_num_steps=100000)
    S0 = np.hstack([np.zeros((nx, th.numel())), np.eye(nx)])
    x0m, thm, upm = ca.MX.sym("x0", nx), ca.MX.sym("th", th.numel()), ca.MX.sym("up", up.numel())
    z0 = ca.vertcat(x0m, ca.DM(S0.ravel(order="F")))
    Z = ca.horzcat(z0, F(x0=z0, p=ca.vertcat(thm, upm))["xf"])
    return ca.Function("samara_sparse_grid", [x0m, thm, upm], [Z[:nx, :], Z[nx:, :]])


class _Design:
    """The flights as one least-squares problem in ``z = [xi; f; cd0; x0 per flight]``."""

    def __init__(self, data, x0s, params, terms, row, n_nodes):
        self.data, self.k = data, len(terms)
        self.nx = [4 + 2 * fd.with_position for fd in data]
        self.offsets = np.cumsum([self.k + len(_NUISANCE)] + self.nx[:-1])
        self.ncol = self.k + len(_NUISANCE) + sum(self.nx)
        self.funcs = [_integrator(tuple(float(v) for v in fd.t), row, terms, n_nodes,
                                  fd.with_position) for fd in data]
        self.up = [np.concatenate([[{"psi": fd.psi, "cd0": params.cd0_input(None),
                                     **_INPUT_NEUTRAL}[n] for n in INPUTS], params.vector()])
                   for fd in data]
        self.blocks = np.concatenate([np.tile(np.floor((fd.t - fd.t[0]) / BLOCK_S) + 1e5 * j,
                                              len(fd.channels)) for j, fd in enumerate(data)])
        self.z0 = np.concatenate([np.zeros(self.k), [params.f, params.cd0_input(None)]]
                                 + [x0[:n] for x0, n in zip(x0s, self.nx)])

    def evaluate(self, z):
        """Residual ``(y - model) / sigma`` and its Jacobian by ``z``, or None (CVODES failed)."""
        rs, js, th = [], [], z[:self.k + 2]
        for fd, F, up, off, n in zip(self.data, self.funcs, self.up, self.offsets, self.nx):
            try:
                X, S = F(z[off:off + n], th, up)
            except RuntimeError:
                return None
            X = np.asarray(X)
            S = np.asarray(S).reshape(self.k + 2 + n, n, -1).transpose(1, 0, 2)
            for c, y in fd.channels.items():
                i = STATES_WITH_POSITION.index(c)
                J = np.zeros((y.size, self.ncol))
                J[:, :self.k + 2], J[:, off:off + n] = S[i, :self.k + 2].T, S[i, self.k + 2:].T
                rs.append((y - X[i]) / fd.sigma[c])
                js.append(J / fd.sigma[c])
        r, J = np.concatenate(rs), np.vstack(js)
        return (r, J) if np.all(np.isfinite(r)) and np.all(np.isfinite(J)) else None


def _gauss_newton(design, z, active, out=None):
    """Gauss-Newton (step halving) over the ``active`` entries of ``z``: ``(z, (r, J))``."""
    out = design.evaluate(z) if out is None else out
    if out is None:
        raise DiscoveryError("CVODES failed on the baseline: check the flights and the specimen")
    for _ in range(_GN_ITERATIONS):
        r, J = out
        A, s = _unit_columns(J[:, active])
        d = np.linalg.lstsq(A, r, rcond=1e-10)[0]
        if r @ r - np.sum((r - A @ d) ** 2) < _GN_TOL:
            break
        step = np.zeros_like(z)
        step[active] = d / s
        for lam in (1.0, 0.5, 0.25, 0.125):
            trial = design.evaluate(z + lam * step)
            if trial is not None and trial[0] @ trial[0] < r @ r:
                break
        else:
            break
        z, out = z + lam * step, trial
    return z, out


# Linear problems: Gram matrices of [J / column norms, r] per block, summed over a half sample
def _unit_columns(A):
    s = np.linalg.norm(A, axis=0)
    s[s == 0] = 1.0
    return A / s, s


def _grams(J, r, blocks):
    """Gram matrix of ``[J / column norms, r]`` per block; the norms; rows per block."""
    Ju, scale = _unit_columns(J)
    W = np.column_stack([Ju, r])
    _, where = np.unique(blocks, return_inverse=True)
    grams = np.zeros((where.max() + 1, W.shape[1], W.shape[1]))
    np.add.at(grams, where, W[:, :, None] * W[:, None, :])
    return grams, scale, np.bincount(where).astype(float)


_pinv = functools.partial(np.linalg.pinv, rcond=1e-12, hermitian=True)


def _schur(G, keep, out, target):
    """Normal equations of the columns ``keep`` on ``target``, the columns ``out`` projected out."""
    P = G[np.ix_(keep, out)] @ _pinv(G[np.ix_(out, out)])
    return G[np.ix_(keep, keep)] - P @ G[np.ix_(out, keep)], G[keep, target] - P @ G[out, target]


def _stlsq(A, b, threshold, use_pysindy):
    """STLSQ support from normal equations ``(A, b)`` on unit-norm columns; PySINDy gets
    ``X`` with ``X^T X = A``, ``X^T y = b`` (the same least-squares problems)."""
    d = 1.0 / np.sqrt(np.maximum(np.diag(A), 1e-300))
    A, b = A * np.outer(d, d), b * d
    if use_pysindy:
        from pysindy import STLSQ
        lam, V = np.linalg.eigh(A)
        ok = lam > 1e-12 * max(lam.max(), 1e-300)
        X, y = np.sqrt(lam[ok])[:, None] * V[:, ok].T, (V[:, ok].T @ b) / np.sqrt(lam[ok])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # "eliminated all coefficients"
            return STLSQ(threshold=threshold, alpha=0.0, max_iter=20).fit(X, y).coef_[0] != 0
    keep = np.ones(b.size, bool)
    for _ in range(20):
        new = keep.copy()
        new[keep] = np.abs(np.linalg.solve(A[np.ix_(keep, keep)], b[keep])) >= threshold
        if not new.any() or (new == keep).all():
            return new
        keep = new
    return keep


def _prune(A, b, rr, dof, keep, threshold):
    """Backward elimination of terms with ``|t| < threshold`` (noise ``max(1, chi2/dof)``)."""
    keep = keep.copy()
    while keep.any():
        idx = np.flatnonzero(keep)
        inv = _pinv(A[np.ix_(idx, idx)])
        coef = inv @ b[idx]
        s2 = max(1.0, (rr - b[idx] @ coef) / max(dof - idx.size, 1))
        t = np.abs(coef) / np.sqrt(np.maximum(np.diag(inv), 1e-300) * s2)
        if t.min() >= threshold:
            break
        keep[idx[np.argmin(t)]] = False
    return keep


def _checked(flights, equation, library, fitted):
    """The terms, the prepared flights and their initial states, or a DiscoveryError."""
    if equation not in LIBRARY:
        raise DiscoveryError(f"unknown equation {equation!r}: the equations are "
                             f"{list(LIBRARY)} (give the one the localisation names)")
    known = {k: t for t in LIBRARY[equation] for k in (t.name, t.symbol)}
    library = LIBRARY[equation] if library is None else list(library)
    bad = [i for i in library if not isinstance(i, LibraryTerm) and i not in known]
    if bad or not library:
        raise DiscoveryError(f"unknown {equation} library term(s) {bad} or an empty library: "
                             f"give symbols or names of {[t.symbol for t in LIBRARY[equation]]},"
                             f" or LibraryTerm objects")
    terms = tuple(i if isinstance(i, LibraryTerm) else known[i] for i in library)
    flights = list(flights)
    if not flights:
        raise DiscoveryError("sparse_correction needs at least one transient flight")
    need = EQUATIONS[equation]
    for fl in flights:
        name = fl.source or "a flight"
        if fl.t is None:
            raise DiscoveryError(f"{name}: a steady row (no time axis); the sparse correction "
                                 f"fits transient flights: give flights with a 't' column")
        if not any(c in fl.channels for c in need):
            raise DiscoveryError(f"{name}: no channel of the {equation} equation "
                                 f"({' or '.join(need)}) is measured, so its correction cannot "
                                 f"be seen; measure one, or fit an equation that is measured")
    data = [prepare(fl) for fl in flights]
    x0s = [fd.x0.copy() for fd in data]
    for j, X in enumerate(fitted or []):
        X = np.asarray(X, dtype=float)
        if len(fitted) != len(data) or X.ndim != 2 or X.shape[0] < 4 or (
                X.shape[1] != data[j].t.size):
            raise DiscoveryError(f"fitted needs one (4, n) state array per flight (n samples); "
                                 f"got {len(fitted)} for {len(data)} flights, shape {X.shape}")
        x0s[j][:4] = X[:4, 0]
    return terms, data, x0s


def sparse_correction(flights, params, equation, *, nodes=None, library=None, n_resamples=50,
                      threshold=None, seed=0, fitted=None) -> SparseCorrection:
    """Fit a sparse correction to one equation of motion, with stability selection.

    The formulation, the rule and the uncertainty are described in the module docstring.

    Parameters
    ----------
    flights : list of Flight
        Transient flights at constant ``psi``.
    params : SamaraParams or str
        The recalibrated baseline (``f``, ``cd0`` are refitted alongside).
    equation : str
        ``"pitch"``, ``"yaw"`` or ``"heave"``: the equation the localisation names.
    nodes : int, optional
        Quadrature nodes of the model (default ``DEFAULT_NODES``).
    library : sequence of str or LibraryTerm, optional
        Symbols or names of ``LIBRARY[equation]`` terms, or terms (default all).
    n_resamples : int, optional
        Half-sample fits of the stability selection (default 50).
    threshold : float, optional
        Threshold in noise standard deviations (default :data:`THRESHOLD`).
    seed : int, optional
        Seed of the half-sample draws.
    fitted : list of ndarray, optional
        Per flight, the baseline fit's states (4 x n): the first column starts the
        initial states (default the flights' ``x0``).

    Returns
    -------
    SparseCorrection

    Raises
    ------
    DiscoveryError
        An unknown equation or library term, no flight, a steady row, a flight without
        a channel of the equation, a bad ``fitted`` or ``n_resamples``, or a baseline
        that cannot be integrated.
    """
    t_start = time.perf_counter()
    if int(n_resamples) != n_resamples or n_resamples < 2:
        raise DiscoveryError(f"n_resamples must be a whole number >= 2, got {n_resamples!r}")
    threshold = THRESHOLD if threshold is None else float(threshold)
    params = as_params(params)
    terms, data, x0s = _checked(flights, equation, library, fitted)
    with single_blas_thread():
        design = _Design(data, x0s, params, terms, _ROW[equation], nodes or DEFAULT_NODES)
        k, rc = design.k, design.ncol
        nuis = np.arange(rc) >= k
        z0, (r, J) = _gauss_newton(design, design.z0, nuis)            # the baseline
        base, _, counts = _grams(J, r, design.blocks)
        zf, (rf, Jf) = _gauss_newton(design, z0, np.ones(rc, bool), (r, J))   # whole library
        full, _, _ = _grams(Jf, rf + Jf[:, :k] @ zf[:k], design.blocks)
        lib, nus = list(range(k)), list(range(k, rc))
        n_nuis = np.linalg.matrix_rank(base.sum(axis=0)[np.ix_(nus, nus)], hermitian=True)
        rng, optimiser = np.random.default_rng(seed), "pysindy" if _PYSINDY else "numpy"
        nb, hits = counts.size, np.zeros(k)
        halves = [np.isin(np.arange(nb), rng.choice(nb, nb // 2, replace=False)).astype(float)
                  for _ in range(int(n_resamples))]
        for h in halves:
            R = np.tensordot(h, full, 1)
            A, b = _schur(R, lib, nus, rc)
            rr = _schur(R, [rc], nus, rc)[0][0, 0]
            keep = _stlsq(A, b, threshold, _PYSINDY)
            hits += _prune(A, b, rr, h @ counts - n_nuis, keep, threshold)
        freq = hits / n_resamples
        sel = freq >= SELECTION_FREQUENCY
        chosen = [i for i in lib if sel[i]]
        est, sd, lo, hi = (np.full(k, np.nan) for _ in range(4))
        rms_before = rms_after = np.sqrt(r @ r / max(r.size - n_nuis, 1))
        if chosen:        # refit (nonlinear, all data), then the spread over the half samples
            act = nuis | np.pad(sel, (0, rc - k))
            start = np.where(act, zf, 0.0)      # the library fit without the dropped terms,
            if design.evaluate(start) is None:   # unless that leaves the model's domain:
                start = z0                       # then from the baseline (terms at 0)
            z1, (r1, J1) = _gauss_newton(design, start, act)
            A, s = _unit_columns(J1[:, act])
            var = np.diag(_pinv(A.T @ A))[:len(chosen)] / s[:len(chosen)] ** 2
            dof = max(r1.size - n_nuis - len(chosen), 1)
            est[sel], sd[sel] = z1[chosen], np.sqrt(var * max(1.0, r1 @ r1 / dof))
            rms_after = np.sqrt(r1 @ r1 / dof)
            after, scale1, _ = _grams(J1, r1, design.blocks)
            lin = np.linalg.solve(*_schur(after.sum(axis=0), chosen, nus, rc))
            spread = [np.linalg.solve(*_schur(np.tensordot(h, after, 1), chosen, nus, rc)) - lin
                      for h in halves]
            q = np.percentile(np.array(spread), [16, 84], axis=0) / scale1[chosen]
            lo[sel], hi[sel] = est[sel] + q[0], est[sel] + q[1]
    rows = [{"name": t.name, "symbol": t.symbol, "unit": t.unit, "frequency": float(freq[i]),
             "selected": bool(sel[i]), **{key: (float(v) if sel[i] else None) for key, v in
                                         (("coefficient", est[i]), ("stderr", sd[i]))},
             "interval": [float(lo[i]), float(hi[i])] if sel[i] else None}
            for i, t in enumerate(terms)]
    rule = {"threshold": threshold, "frequency": SELECTION_FREQUENCY, "block_s": BLOCK_S,
            "n_resamples": int(n_resamples), "optimiser": f"{optimiser} STLSQ"}
    return SparseCorrection(equation, rows, [terms[i].name for i in chosen], rule,
                            float(rms_before), float(rms_after), _NOTE.format(eq=equation),
                            time.perf_counter() - t_start)
