"""Measured equilibria and the model's trim: predictions, exact sensitivities, least squares.

The one steady-state fit of samara-ctrl.  It serves the steady discovery
problem (:class:`~samara_ctrl.discovery.steady.SteadyProblem`, which
derives from :class:`SteadyRows`) and the paper's Table 1 / Table 4
calibration (:func:`~samara_ctrl.discovery.calibration.fit_steady`).

Model of the data
-----------------
Each row is one measured equilibrium ``y = (theta, phi_dot, v0)`` (any
subset) of one specimen at its commanded ``psi``.  The prediction is the
model's trim (:func:`samara_ctrl.plant.trim_batch`, the one model) and its
sensitivity is exact, by the implicit function theorem at the equilibrium:
``dx/dq = -f_x^{-1} f_q`` with ``f_x``, ``f_q`` the model's AD Jacobians
(``model.jac`` and ``model.jac_p``).  Residuals are relative errors
``(model - measured) / (|measured| sigma)``, optionally weighted.

Fitted values are named ``(symbol, group)``: a calibration tunable of one
specimen (``("f", 0)``), or an effect's parameter shared by every specimen
(``("k_lev", None)``).  Bounds, start values and optimiser scales come from
the registry (:data:`samara_ctrl.plant.effects.CALIBRATION` and the
effects).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from samara_ctrl._checks import real
from samara_ctrl.plant import DEFAULT_NODES, INPUTS, PARAM_NAMES, TrimError, get_model, trim_batch

from .candidates import CALIBRATED, search_bounds, tunable
from .problem import DiscoveryError

__all__ = ["SteadyRows", "STEADY_CHANNELS"]

STEADY_CHANNELS = ("theta", "phi_dot", "v0")
_FAIL = 1e3
#: Smallest |measured value| (SI) that a relative residual divides by: 0.1 deg,
#: 0.1 rad/s, 1 mm/s.
_MIN_ABS = {"theta": math.radians(0.1), "phi_dot": 0.1, "v0": 1e-3}


class SteadyRows:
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
    n_nodes : int, optional
        Quadrature nodes of the model.
    weights : sequence of 3 float, optional
        Channel weights of the squared residuals (default none: all 1).

    Raises
    ------
    DiscoveryError
        Two specimens share a name, a measured value too close to 0, rows
        commanding different ``cd0``, or a bad ``sigma``.
    """

    def __init__(self, rows, specs, sigma=None, n_nodes: int = DEFAULT_NODES, weights=None):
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
            raise DiscoveryError(f"two different specimens share a name in {names}; "
                                 f"name them apart")
        self.group_names = names
        n = len(self.rows)
        self.y = np.full((n, 3), np.nan)
        self.psi = np.zeros(n)
        for i, r in enumerate(self.rows):
            for c, v in r.channels.items():
                if not abs(v) > _MIN_ABS[c]:
                    raise DiscoveryError(
                        f"{r.source}: measured {c} = {v!r} is too close to 0 for a relative "
                        f"error (|{c}| must exceed {_MIN_ABS[c]:g} SI); an autorotating samara "
                        f"cones, spins and sinks")
                self.y[i, STEADY_CHANNELS.index(c)] = v
            self.psi[i] = r.inputs.get("psi", 0.0)
        cd0s = {r.inputs["cd0"] for r in self.rows if "cd0" in r.inputs}
        if len(cd0s) > 1:
            raise DiscoveryError(f"{self.rows[0].source}: rows command different 'cd0' inputs "
                                 f"{sorted(cd0s)}; the discrepancy workflow calibrates C_D0 "
                                 f"itself and cannot use a varying C_D0 command; drop the column")
        self.mask = np.isfinite(self.y)
        self.known_sigma = sigma is not None
        self.sigma = np.ones(3) if sigma is None else self._check_sigma(sigma)   # relative
        self.sqrt_w = None if weights is None else np.sqrt(np.asarray(weights, dtype=float))
        self.truth = None
        if all(r.truth for r in self.rows):
            self.truth = np.array([[r.truth[c] for c in STEADY_CHANNELS] for r in self.rows])

    def _check_sigma(self, sigma):
        unknown = sorted(set(sigma) - set(STEADY_CHANNELS))
        if unknown:
            raise DiscoveryError(f"unknown sigma channel(s) {unknown}; steady channels are "
                                 f"{list(STEADY_CHANNELS)}")
        for c, s in sigma.items():
            try:
                real(f"sigma[{c!r}]", s, gt=0)
            except (TypeError, ValueError):
                raise DiscoveryError(f"sigma[{c!r}] must be a positive relative noise level, "
                                     f"got {s!r}") from None
        missing = [c for c in STEADY_CHANNELS if self.mask[:, STEADY_CHANNELS.index(c)].any()
                   and c not in sigma]
        if missing:
            raise DiscoveryError(f"sigma gives no noise level for measured channel(s) {missing}")
        return np.array([sigma.get(c, 1.0) for c in STEADY_CHANNELS])

    # ------------------------------------------------------------------
    def layout(self, extra, groups, shared=True, tunables=CALIBRATED, start=None):
        """Names, start, bounds and scale of the fitted vector for ``groups``.

        Parameters
        ----------
        extra : Effect or None
            The candidate effect (registry entry), fitted after the tunables.
        groups : sequence of int
            Specimens whose tunables are fitted.
        shared : bool, optional
            One effect parameter for all groups (default) or one each.
        tunables : sequence of str, optional
            Calibration tunables per specimen (default ``("f", "cd0")``;
            ``"psi"`` is the rows' commanded angle).
        start : dict, optional
            Start values by symbol, replacing the specimen's (and the rows'
            ``psi``).

        Returns
        -------
        tuple
            ``(names, start, lower, upper, scale)``.
        """
        names, x0, lo, hi, scale = [], [], [], [], []
        start = start or {}

        def add(nm, t, v, sp):
            b = search_bounds(t, sp)
            names.append(nm)
            x0.append(v)
            lo.append(b[0])
            hi.append(b[1])
            scale.append(t.optimiser_scale(sp))

        for g in groups:
            sp = self.specs[g]
            for sym in tunables:
                nominal = (self.psi[np.flatnonzero(self.groups == g)[0]] if sym == "psi"
                           else getattr(sp, sym))
                add((sym, g), tunable(sym), start.get(sym, nominal), sp)
        if extra is not None:
            for g in ([None] if shared else groups):
                add((extra.symbol, g), extra, extra.neutral, self.specs[0 if g is None else g])
        return names, np.array(x0), np.array(lo), np.array(hi), np.array(scale)

    def predict(self, names, values, rows):
        """Model equilibria of ``rows`` and their sensitivities to ``values``.

        Parameters
        ----------
        names : list of (str, int or None)
            Fitted entries (see :meth:`layout`).
        values : array_like
            Their values.
        rows : array_like of int
            Rows to predict.

        Returns
        -------
        tuple
            ``(Y, dY)`` with ``Y`` of shape (len(rows), 3) and ``dY`` of
            shape (len(rows), 3, len(values)), or ``(None, None)`` if a row
            has no equilibrium at these values.
        """
        rows = np.asarray(rows)
        n = rows.size
        P = np.empty((len(PARAM_NAMES), n))
        U = np.zeros((len(INPUTS), n))
        U[0] = self.psi[rows]
        for k, i in enumerate(rows):
            sp = self.specs[self.groups[i]]
            P[:, k] = sp.vector()
            U[1, k] = sp.cd0_input(None)
        cols = []                                           # (rows, j, kind, index)
        for j, (nm, g) in enumerate(names):
            sel = np.ones(n, bool) if g is None else (self.groups[rows] == g)
            if nm in INPUTS:
                iu = INPUTS.index(nm)
                U[iu, sel] = values[j]
                cols.append((sel, j, "u", iu))
            else:
                ip = PARAM_NAMES.index(nm)
                P[ip, sel] = values[j]
                cols.append((sel, j, "p", ip))
        try:
            bt = trim_batch(P, U[0], U[1], U[2], n_nodes=self.n_nodes)
        except TrimError:
            return None, None
        model = get_model(self.n_nodes)
        A, Bu = (np.asarray(m) for m in model.map("jac", n)(bt.x, U, P)[:2])
        Bp = np.asarray(model.map("jac_p", n)(bt.x, U, P)[0])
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
        """Stacked residuals ``(model - y) / (|y| sigma)`` over measured entries, and Jacobian.

        Parameters
        ----------
        names : list of (str, int or None)
            Fitted entries.
        values : array_like
            Their values.
        rows : array_like of int
            Rows.

        Returns
        -------
        tuple
            ``(r, J)``.
        """
        rows = np.asarray(rows)
        Y, dY = self.predict(names, values, rows)
        m = self.mask[rows]
        den = np.abs(self.y[rows]) * self.sigma
        if Y is None:
            return np.full(int(m.sum()), _FAIL), np.zeros((int(m.sum()), len(names)))
        r = (Y - self.y[rows]) / np.where(m, den, 1.0)
        J = dY / np.where(m, den, 1.0)[:, :, None]
        if self.sqrt_w is not None:
            r, J = r * self.sqrt_w, J * self.sqrt_w[:, None]
        return r[m], J[m]

    def solve(self, extra, rows, *, shared=True, fixed=None, tunables=CALIBRATED, start=None):
        """Least squares of the tunables of the rows' specimens (and ``extra``).

        Parameters
        ----------
        extra : Effect or None
            Candidate effect.
        rows : array_like of int
            Rows fitted.
        shared : bool, optional
            See :meth:`layout`.
        fixed : dict, optional
            Names (tuples) held at the given values (e.g. the shared effect
            parameter in a held-out refit).
        tunables, start : optional
            See :meth:`layout`.

        Returns
        -------
        dict
            ``names``, ``values``, ``free``, ``r``, ``J`` (scaled), ``scale``,
            ``lower``, ``upper``, ``success``, ``message``, ``at_bound``,
            ``rows``, ``nfev``.
        """
        rows = np.asarray(rows)
        groups = sorted(set(self.groups[rows].tolist()))
        names, x0, lo, hi, scale = self.layout(extra, groups, shared, tunables, start)
        fixed = dict(fixed or {})
        free = [j for j, nm in enumerate(names) if nm not in fixed]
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
                r, J = self.residual(names, values(z), rows)
                cache[key] = (r, J[:, free] * scale[free])
            return cache[key]

        z0 = np.clip(x0[free] / scale[free], lo[free] / scale[free] + 1e-9,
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
                "lower": lo, "upper": hi, "success": bool(sol.success), "message": sol.message,
                "at_bound": at_bound, "rows": rows, "nfev": int(sol.nfev)}

    def label(self, nm):
        """Readable parameter name: ``f`` or ``f[norberg]`` with several specimens.

        Parameters
        ----------
        nm : (str, int or None)
            A fitted entry.

        Returns
        -------
        str
        """
        name, g = nm
        if g is None or len(self.specs) == 1:
            return name
        return f"{name}[{self.group_names[g]}]"

    def moves(self, extra, rows):
        """Whether ``extra`` moves any equilibrium of ``rows`` (at the nominal tunables).

        Parameters
        ----------
        extra : Effect
            Candidate effect.
        rows : array_like of int
            Rows.

        Returns
        -------
        bool
        """
        if extra.kind == "sensor":            # a bias on a reading, not on the equilibrium
            return False
        rows = np.asarray(rows)
        groups = sorted(set(self.groups[rows].tolist()))
        names, start, *_, scale = self.layout(extra, groups)
        Y, dY = self.predict(names, start, rows)
        if Y is None:
            return True
        s = np.abs(dY[:, :, -1] * scale[-1] / np.abs(Y))
        return bool(np.nanmax(s) > 1e-9)

    def relative_errors(self, names, values, rows):
        """Relative errors (model - measured) / |measured| (NaN where unmeasured).

        Parameters
        ----------
        names : list of (str, int or None)
            Fitted entries.
        values : array_like
            Their values.
        rows : array_like of int
            Rows.

        Returns
        -------
        tuple
            ``(rel, truth)``: against the measurements, and against the
            clean values when the rows carry them (else None).
        """
        Y, _ = self.predict(names, values, rows)
        if Y is None:
            full = np.full((len(rows), 3), np.nan)
            return full, full
        rel = np.where(self.mask[rows], (Y - self.y[rows]) / np.abs(self.y[rows]), np.nan)
        tru = None
        if self.truth is not None:
            tru = np.where(self.mask[rows], (Y - self.truth[rows]) / np.abs(self.y[rows]),
                           np.nan)
        return rel, tru
