"""Steady-state path of the discrepancy workflow (measured equilibria).

Used by :meth:`samara_ctrl.discovery.Discovery.fit` when the data are steady
rows (a CSV without a ``t`` column, :func:`~samara_ctrl.flightdata.read_steady_csv`).

Model of the data
-----------------
Each row is one measured equilibrium ``y = (theta, phi_dot, v0)`` (any
subset) of one specimen at its commanded ``psi``.  The prediction is the
model's trim (:func:`samara_ctrl.plant.trim_batch`, the one model) and its
sensitivity is exact, by the implicit function theorem at the equilibrium:
``dx/dq = -f_x^{-1} f_q`` with ``f_x``, ``f_q`` the model's AD Jacobians.

Rows may come from several specimens (``specimens=``): every specimen has its
own tunables ``f`` and ``C_D0`` (the paper's per-specimen calibration), and a
candidate's parameter is shared by all of them (a common missing effect).

Residuals and likelihood
------------------------
Residuals are relative errors ``(model - measured) / |measured|`` (the
paper's percent errors).  With ``sigma`` given (relative noise per channel),
``chi2 = sum (r / sigma)^2`` and ``BIC = chi2 + k ln n``.  Without it the
noise level is unknown and profiled out: ``BIC = n ln(RSS / n) + k ln n``.

Held-out data
-------------
One specimen: leave one row out (fit on the others, predict it).  Several
specimens: leave one specimen out -- the shared effect parameter is fitted
on the others, and the held-out specimen's own ``f`` and ``C_D0`` are
refitted on its rows with that parameter fixed; its remaining misfit is the
held-out residual.  A candidate with no sensitivity at equilibrium
(``added_mass``: nothing accelerates) is reported as not identifiable from
steady data and is not scored.
"""

from __future__ import annotations

import functools
import math
import numbers

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from samara_ctrl.plant import DEFAULT_NODES, INPUTS, PARAM_NAMES, TrimError, get_model, trim_batch

__all__ = ["SteadyProblem", "STEADY_CHANNELS"]

STEADY_CHANNELS = ("theta", "phi_dot", "v0")
_STATE_INDEX = {"theta": 0, "phi_dot": 2, "v0": 3}
_FAIL = 1e3
#: Smallest |measured value| (SI) that a relative residual divides by: 0.1 deg,
#: 0.1 rad/s, 1 mm/s.
_MIN_ABS = {"theta": math.radians(0.1), "phi_dot": 0.1, "v0": 1e-3}


@functools.lru_cache(maxsize=8)
def _steady_jac(n_nodes: int, n: int) -> ca.Function:
    """``(x, u, p) -> (f_x, f_u, f_p)`` of the model, mapped over ``n`` columns."""
    model = get_model(n_nodes)
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    xd = model.f(x, u, p)
    fun = ca.Function("samara_steady_jac", [x, u, p],
                      [ca.jacobian(xd, x), ca.jacobian(xd, u), ca.jacobian(xd, p)])
    return fun.map(n, "serial")


class SteadyProblem:
    """Rows of measured equilibria, grouped by specimen.

    Parameters
    ----------
    rows : list of Flight
        Steady rows (``t is None``).
    specs : list of SamaraParams
        One per row.
    sigma : dict, optional
        Relative noise standard deviation per channel (e.g. ``{"v0": 0.03}``);
        None: unknown, profiled.
    """

    def __init__(self, rows, specs, sigma=None, n_nodes: int = DEFAULT_NODES):
        self.rows = list(rows)
        self.n_nodes = n_nodes
        keys, self.groups, self.specs = {}, [], []
        for sp in specs:
            key = (sp.name, tuple(sp.vector()))
            if key not in keys:
                keys[key] = len(self.specs)
                self.specs.append(sp)
            self.groups.append(keys[key])
        self.groups = np.array(self.groups)
        names = [s.name for s in self.specs]
        if len(set(names)) != len(names):
            raise ValueError(f"two different specimens share a name in {names}; name them apart")
        self.group_names = names
        n = len(self.rows)
        self.y = np.full((n, 3), np.nan)
        self.psi = np.zeros(n)
        for i, r in enumerate(self.rows):
            for c, v in r.channels.items():
                if not abs(v) > _MIN_ABS[c]:
                    raise ValueError(
                        f"{r.source}: measured {c} = {v!r} is too close to 0 for a relative "
                        f"error (|{c}| must exceed {_MIN_ABS[c]:g} SI); an autorotating samara "
                        f"cones, spins and sinks")
                self.y[i, STEADY_CHANNELS.index(c)] = v
            self.psi[i] = r.inputs.get("psi", 0.0)
        cd0s = {r.inputs["cd0"] for r in self.rows if "cd0" in r.inputs}
        if len(cd0s) > 1:
            raise ValueError(f"{self.rows[0].source}: rows command different 'cd0' inputs "
                             f"{sorted(cd0s)}; the discrepancy workflow calibrates C_D0 itself "
                             f"and cannot use a varying C_D0 command; drop the column")
        self.mask = np.isfinite(self.y)
        self.known_sigma = sigma is not None
        sig = np.ones(3)
        if sigma is not None:
            unknown = sorted(set(sigma) - set(STEADY_CHANNELS))
            if unknown:
                raise ValueError(f"unknown sigma channel(s) {unknown}; steady channels are "
                                 f"{list(STEADY_CHANNELS)}")
            for c, s in sigma.items():
                if isinstance(s, bool) or not isinstance(s, numbers.Real) \
                        or not (math.isfinite(s) and s > 0):
                    raise ValueError(f"sigma[{c!r}] must be a positive relative noise level, "
                                     f"got {s!r}")
            missing = [c for c in STEADY_CHANNELS if self.mask[:, STEADY_CHANNELS.index(c)].any()
                       and c not in sigma]
            if missing:
                raise ValueError(f"sigma gives no noise level for measured channel(s) {missing}")
            sig = np.array([sigma.get(c, 1.0) for c in STEADY_CHANNELS])
        self.sigma = sig                                    # relative
        self.truth = None
        if all(r.truth for r in self.rows):
            self.truth = np.array([[r.truth[c] for c in STEADY_CHANNELS] for r in self.rows])

    # ------------------------------------------------------------------
    def layout(self, extra, groups, shared=True):
        """Names, start, bounds and scale of the fitted vector for ``groups``."""
        names, start, lo, hi, scale = [], [], [], [], []
        for g in groups:
            sp = self.specs[g]
            for nm, v, b in (("f", sp.f, (0.02 * sp.f, 20 * sp.f)), ("cd0", sp.cd0, (1e-4, 10.0))):
                names.append((nm, g))
                start.append(v)
                lo.append(b[0])
                hi.append(b[1])
                scale.append(v)
        if extra is not None:
            for g in ([None] if shared else groups):
                names.append((extra.name, g))
                start.append(extra.neutral)
                lo.append(extra.bounds[0])
                hi.append(extra.bounds[1])
                scale.append(extra.scale)
        return names, np.array(start), np.array(lo), np.array(hi), np.array(scale)

    def predict(self, names, values, rows):
        """Model equilibria of ``rows`` and their sensitivities to ``values``.

        Returns ``(Y, dY)`` with ``Y`` of shape (len(rows), 3) and ``dY`` of
        shape (len(rows), 3, len(values)), or ``(None, None)`` if a row has no
        equilibrium at these values.
        """
        rows = np.asarray(rows)
        n = rows.size
        P = np.empty((len(PARAM_NAMES), n))
        U = np.zeros((len(INPUTS), n))
        U[0] = self.psi[rows]
        cols = []                                           # (row k, j, kind, index)
        for k, i in enumerate(rows):
            g = self.groups[i]
            P[:, k] = self.specs[g].vector()
        for j, (nm, g) in enumerate(names):
            sel = np.ones(n, bool) if g is None else (self.groups[rows] == g)
            if nm == "cd0":
                U[1, sel] = values[j]
                cols.append((sel, j, "u", 1))
            elif nm == "w":
                U[2, sel] = values[j]
                cols.append((sel, j, "u", 2))
            else:
                ip = PARAM_NAMES.index(nm)
                P[ip, sel] = values[j]
                cols.append((sel, j, "p", ip))
        try:
            bt = trim_batch(P, U[0], U[1], U[2], n_nodes=self.n_nodes)
        except TrimError:
            return None, None
        A, Bu, Bp = (np.asarray(m) for m in _steady_jac(self.n_nodes, n)(bt.x, U, P))
        # mapped outputs are column blocks per row: (4, w n) -> (n, 4, w)
        A, Bu, Bp = (m.reshape(4, n, -1).transpose(1, 0, 2) for m in (A, Bu, Bp))
        rhs = np.zeros((n, 4, len(names)))
        for sel, j, kind, idx in cols:
            rhs[sel, :, j] = (Bu if kind == "u" else Bp)[sel, :, idx]
        try:
            dx = -np.linalg.solve(A, rhs)                  # implicit function theorem
        except np.linalg.LinAlgError:
            return None, None
        return bt.x[[0, 2, 3]].T, dx[:, [0, 2, 3], :]

    def residual(self, names, values, rows):
        """Stacked residuals ``(model - y) / (|y| sigma)`` over measured entries, and Jacobian."""
        rows = np.asarray(rows)
        Y, dY = self.predict(names, values, rows)
        m = self.mask[rows]
        den = np.abs(self.y[rows]) * self.sigma
        if Y is None:
            return np.full(int(m.sum()), _FAIL), np.zeros((int(m.sum()), len(names)))
        r = ((Y - self.y[rows]) / np.where(m, den, 1.0))[m]
        J = (dY / np.where(m, den, 1.0)[:, :, None])[m]
        return r, J

    def fit(self, extra, rows, *, shared=True, fixed=None):
        """Least squares of the tunables of the rows' specimens (and ``extra``).

        ``fixed`` maps names (tuples) to values held constant (e.g. the shared
        effect parameter in a held-out refit).
        """
        rows = np.asarray(rows)
        groups = sorted(set(self.groups[rows].tolist()))
        names, start, lo, hi, scale = self.layout(extra, groups, shared)
        fixed = dict(fixed or {})
        free = [j for j, nm in enumerate(names) if nm not in fixed]
        all_names = names
        full = np.array([fixed.get(nm, 0.0) for nm in names], dtype=float)

        def values(z):
            v = full.copy()
            v[free] = z * scale[free]
            return v

        cache = {}

        def ev(z):
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                r, J = self.residual(all_names, values(z), rows)
                cache[key] = (r, J[:, free] * scale[free])
            return cache[key]

        z0 = np.clip(start[free] / scale[free], lo[free] / scale[free] + 1e-9,
                     hi[free] / scale[free] - 1e-9)
        sol = least_squares(lambda z: ev(z)[0], z0, jac=lambda z: ev(z)[1],
                            bounds=(lo[free] / scale[free], hi[free] / scale[free]),
                            method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                            max_nfev=200)
        r, J = ev(sol.x)
        v = values(sol.x)
        at_bound = [names[free[j]] for j in range(len(free))
                    if sol.x[j] <= lo[free[j]] / scale[free[j]] + 1e-6
                    or sol.x[j] >= hi[free[j]] / scale[free[j]] - 1e-6]
        return {"names": names, "values": v, "free": free, "r": r, "J": J, "scale": scale[free],
                "success": bool(sol.success), "message": sol.message, "at_bound": at_bound,
                "rows": rows}

    def label(self, nm):
        """Readable parameter name: ``f`` or ``f[norberg]`` with several specimens."""
        name, g = nm
        if g is None or len(self.specs) == 1:
            return name
        return f"{name}[{self.group_names[g]}]"

    def identifiable(self, extra, rows):
        """Whether ``extra`` moves any equilibrium (at the nominal tunables)."""
        rows = np.asarray(rows)
        groups = sorted(set(self.groups[rows].tolist()))
        names, start, *_ = self.layout(extra, groups)
        Y, dY = self.predict(names, start, rows)
        if Y is None:
            return True
        s = np.abs(dY[:, :, -1] * extra.scale / np.abs(Y))
        return bool(np.nanmax(s) > 1e-9)
