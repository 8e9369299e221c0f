"""Model-discrepancy workflow: find where the model and measured flights
disagree, name the missing physical effect, add it, and show the gap shrink.

``Discovery(spec).fit(flights)`` takes transient flights (CSV with ``t``) or
steady rows (measured equilibria, CSV without ``t``; see
:mod:`samara_ctrl.discovery_steady`, also for rows of several specimens), and

1. **calibrates the baseline**: fits the paper's two tunables ``f`` and
   ``C_D0`` (and every unmeasured initial state, as a nuisance per flight);
2. **localises** the baseline's residual by channel, by phase (first
   transient, settling, steady state) and by equation of motion (pitch,
   yaw, heave), each as an RMS ratio to the channel's noise estimate;
3. **tests the named candidates** (:data:`CANDIDATES`), each an option of the
   one model fitted together with ``f`` and ``C_D0``;
4. **selects** with held-out data (the last flight, or the last 40 % of a
   single flight; for steady rows, leave one row or one specimen out) *and*
   an information criterion (BIC), and reports ``none`` unless a candidate
   wins on both by the stated margins (:data:`SELECTION_RULE`); qualifying
   candidates that the data cannot separate are reported together;
5. returns the **augmented plant** parameters with the effect's estimate,
   its standard error and its correlation with ``f`` and ``C_D0``;
6. reports the **gap** (normalised RMS per channel, held-out) before and
   after.

Before any fit the data are checked against the specimen
(:func:`samara_ctrl.flightdata.check_flights`): a channel in a foreign unit
(rev/s, rpm, degrees, cm/s ... by its magnitude against the specimen's trim),
a frozen channel, a flight or row given twice, or steady rows that are not
equilibria are refused with a :class:`~samara_ctrl.flightdata.FlightDataError`.
A fitted parameter that ends at a bound of its search range is listed in
``at_bound`` (result and report) and named in the verdict.  More than
:data:`MAX_STEADY_FOLDS` steady rows of one specimen are held out in that many
interleaved folds (leave one row out would cost folds x rows trims).

Fits use the compiled model in CVODES with forward sensitivities built from
the model's own AD Jacobians (``dS/dt = f_x S + f_p``), not finite
differences.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from samara_ctrl.plant import DEFAULT_NODES, INPUTS, PARAM_NAMES, get_model

__all__ = ["CANDIDATES", "Discovery", "noise_estimate", "SELECTION_RULE", "AT_BOUND_TOL",
           "MAX_STEADY_FOLDS"]

#: Candidate effects and the model parameter (or input) each one adds.
CANDIDATES = {"none": None, "lev_lift": "k_lev", "roll_offset": "psi0", "seed_drag": "cds",
              "added_mass": "m_a", "updraft": "w"}
#: The selection rule, stated: a candidate must improve BOTH criteria.
#: Two qualifying candidates are reported as indistinguishable when their
#: held-out chi2 are within ``indistinguishable_within`` (relative) or their
#: BIC within ``indistinguishable_bic`` (less than "strong" evidence on the
#: Kass-Raftery scale).
SELECTION_RULE = {"delta_bic_max": -10.0, "holdout_improvement_min": 0.25,
                  "indistinguishable_within": 0.10, "indistinguishable_bic": 6.0}
#: A fitted parameter within this fraction of its search range of a bound is
#: reported at the bound (``at_bound`` in the result and words in the verdict).
AT_BOUND_TOL = 1e-6
#: Steady rows: leave one row out up to this many rows; more rows are split
#: into this many interleaved folds (the cost grows as folds x rows).
MAX_STEADY_FOLDS = 20
_UP_NAMES = tuple(INPUTS) + tuple(PARAM_NAMES)
#: Optimiser scale of each fitted initial-state offset (rad, rad/s, rad/s, m/s).
_X0_SCALE = {0: 0.3, 1: 5.0, 2: 30.0, 3: 0.5}
_PHASES = (("first transient", 0.0, 0.4), ("settling", 0.4, 1.0), ("steady state", 1.0, np.inf))
_EQUATIONS = {"pitch": ("theta", "theta_dot"), "yaw": ("phi_dot", "phi"), "heave": ("v0", "z")}


def noise_estimate(y: np.ndarray) -> float:
    """Robust white-noise RMS of a sampled channel from its second differences.

    ``1.4826 MAD(y[k+1] - 2 y[k] + y[k-1]) / sqrt(6)``: smooth signal
    content cancels in the second difference, white noise of RMS s gives a
    difference of RMS s sqrt(6).

    Parameters
    ----------
    y : array_like
        Samples of one channel (uniformly spaced).

    Returns
    -------
    float
        Noise RMS, in the unit of ``y``.
    """
    d2 = np.diff(np.asarray(y, dtype=float), 2)
    mad = np.median(np.abs(d2 - np.median(d2)))
    return float(1.4826 * mad / math.sqrt(6.0))


def _bound_hits(names, values, bounds):
    """Entries of ``values`` within :data:`AT_BOUND_TOL` of the search range of a bound.

    ``names`` are labels, ``bounds`` ``(lower, upper)`` pairs (SI)."""
    hits = []
    for nm, v, (lo, hi) in zip(names, values, bounds):
        tol = AT_BOUND_TOL * (hi - lo)
        for side, lim in (("lower", lo), ("upper", hi)):
            if abs(v - lim) <= tol:
                hits.append({"parameter": nm, "estimate": float(v), "bound": side,
                             "limit": float(lim)})
    return hits


@functools.lru_cache(maxsize=64)
def _sens_integrator(grid: tuple, fit: tuple, nuisance: tuple, with_position: bool,
                     n_nodes: int) -> ca.Function:
    """CVODES of the model with forward sensitivities to the fitted entries
    ``fit`` of ``[u; p]`` and to the initial states ``nuisance``."""
    model = get_model(n_nodes, with_position)
    nx = model.nx
    x = ca.SX.sym("x", nx)
    up = ca.SX.sym("up", len(_UP_NAMES))
    th = ca.SX.sym("th", len(fit))
    entries = [up[i] for i in range(len(_UP_NAMES))]
    for k, name in enumerate(fit):
        entries[_UP_NAMES.index(name)] = th[k]
    upf = ca.vertcat(*entries)
    f = model.f(x, upf[:len(INPUTS)], upf[len(INPUTS):])
    ncol = len(fit) + len(nuisance)
    S = ca.SX.sym("S", nx, ncol)
    fp = ca.jacobian(f, th) if fit else ca.SX(nx, 0)
    dS = ca.jacobian(f, x) @ S + ca.horzcat(fp, ca.SX(nx, len(nuisance)))
    z = ca.vertcat(x, ca.vec(S))
    return ca.integrator("samara_sens", "cvodes",
                         {"x": z, "p": ca.vertcat(th, up), "ode": ca.vertcat(f, ca.vec(dS))},
                         grid[0], list(grid[1:]),
                         {"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 100000})


@dataclass
class _FlightData:
    flight: object
    t: np.ndarray
    channels: dict           # name -> measured values
    sigma: dict              # name -> noise RMS estimate
    scale: dict              # name -> channel scale (std) for the normalised gap
    x0: np.ndarray           # initial state (measured or default)
    nuisance: tuple          # indices of unmeasured initial states
    psi: float
    with_position: bool
    mask: np.ndarray = None  # samples used (time split)


@dataclass
class FitResult:
    """One fitted model (baseline or a candidate)."""

    name: str
    parameters: dict
    stderr: dict
    correlation: dict
    chi2: float
    n: int
    k: int
    bic: float
    success: bool
    message: str
    nuisance: list = field(default_factory=list)
    #: Fitted parameters at (within :data:`AT_BOUND_TOL` of) a bound of the search
    #: range: ``[{"parameter", "estimate", "bound": "lower"|"upper", "limit"}]``.
    at_bound: list = field(default_factory=list)

    def to_dict(self):
        return {"name": self.name, "parameters": self.parameters, "stderr": self.stderr,
                "correlation": self.correlation, "chi2": self.chi2, "n": self.n, "k": self.k,
                "bic": self.bic, "success": self.success, "message": self.message,
                "at_bound": self.at_bound}


class Discovery:
    """Find the physical effect the model misses (scikit-learn style).

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Nominal specimen (its ``f`` and ``cd0`` are recalibrated).
    candidates : sequence of str, optional
        Effects to test (default all of :data:`CANDIDATES`).
    progress : bool
        Print progress to stderr.
    n_nodes : int, optional
        Quadrature nodes of the model along the wing (default the plant's).

    Attributes (after :meth:`fit`)
    ------------------------------
    effect_ : str
        Selected effect, or ``"none"``.
    baseline_ : FitResult
    candidates_ : dict of FitResult (fit on the training data)
    scores_ : dict
        Per candidate: ``bic``, ``delta_bic``, ``holdout_chi2``,
        ``holdout_improvement`` and the held-out ``gap``.
    localisation_ : dict
    gap_before_, gap_after_ : dict
        Held-out normalised RMS per channel (and ``all``).
    params_ : SamaraParams or dict
        The augmented (or recalibrated baseline) plant parameters; for steady
        rows of several specimens a dict of them by specimen name.
    at_bound_ : list of dict
        The selected fit's parameters at a bound of the search range (see
        :meth:`report`); empty when every estimate is inside.
    """

    def __init__(self, spec, candidates=None, *, progress: bool = False,
                 n_nodes: int = DEFAULT_NODES):
        from samara_ctrl.plant.system import resolve_params
        self.base = resolve_params(spec)
        names = list(candidates) if candidates is not None else list(CANDIDATES)
        unknown = [c for c in names if c not in CANDIDATES]
        if unknown:
            raise ValueError(f"unknown candidate(s) {unknown}; use {list(CANDIDATES)}")
        if "none" not in names:
            names.insert(0, "none")
        self.candidate_names = names
        self.progress = progress
        self.n_nodes = n_nodes
        b = self.base
        self._scale = {"f": b.f, "cd0": b.cd0, "k_lev": 0.2, "psi0": 0.02, "cds": 1e-4,
                       "m_a": 0.2 * b.mass, "w": 0.1}
        self._bounds = {"f": (0.02 * b.f, 20 * b.f), "cd0": (1e-4, 10.0), "k_lev": (0.2, 4.0),
                        "psi0": (-0.4, 0.4), "cds": (0.0, 0.01), "m_a": (0.0, 20 * b.mass),
                        "w": (-3.0, 3.0)}
        self._neutral = {"k_lev": 1.0, "psi0": 0.0, "cds": 0.0, "m_a": 0.0, "w": 0.0}

    # ------------------------------------------------------------------
    def _log(self, msg):
        if self.progress:
            print(f"[discover] {msg}", file=sys.stderr, flush=True)

    def _prepare(self, flights):
        from samara_ctrl.flightdata import CHANNELS
        data = []
        for fl in flights:
            if fl.t is None:
                raise ValueError(f"{fl.source}: steady data is not supported by Discovery.fit "
                                 f"yet; give transient flights (a CSV with a 't' column)")
            chans = {c: np.asarray(v, dtype=float) for c, v in fl.channels.items() if c in CHANNELS}
            wp = any(c in chans for c in ("phi", "z"))
            nx = 6 if wp else 4
            x0 = np.zeros(nx)
            x0[:4] = fl.x0
            meas = [c in chans for c in CHANNELS[:nx]]
            if wp:
                x0[4] = chans["phi"][0] if "phi" in chans else 0.0
                x0[5] = chans["z"][0] if "z" in chans else 0.0
            # every initial state is estimated per flight (an offset from the measured
            # value, or from the stated default where the channel is not measured):
            # a noisy first sample would otherwise bias the whole transient
            nuis = tuple(range(4))
            sigma = {}
            for c, y in chans.items():
                s = noise_estimate(y)
                sigma[c] = max(s, 1e-6 * (np.std(y) + 1e-12))
            # channel scale for the normalised gap: its RMS (the generator's noise scale)
            scale = {c: float(np.sqrt(np.mean(y ** 2))) or 1.0 for c, y in chans.items()}
            if "cd0" in fl.inputs and np.ptp(fl.inputs["cd0"]) > 0:
                raise ValueError(f"{fl.source}: a time-varying 'cd0' input is not supported by "
                                 f"the discrepancy workflow (C_D0 is the tunable it calibrates); "
                                 f"drop the column")
            if "psi" in fl.inputs and np.ptp(fl.inputs["psi"]) > 1e-12:
                raise ValueError(f"{fl.source}: a time-varying 'psi' input is not supported by "
                                 f"the discrepancy workflow yet; give flights at constant psi")
            psi = float(fl.inputs["psi"][0]) if "psi" in fl.inputs else 0.0
            data.append(_FlightData(fl, np.asarray(fl.t, dtype=float), chans, sigma, scale, x0,
                                    nuis, psi, wp, np.ones(len(fl.t), bool)))
        return data

    def _simulate(self, fd, fit_names, values, nuis_values, sens=True):
        """States and sensitivities at the flight's samples (``sens=False``: states only,
        from the plain model ODE; ``S`` is then None)."""
        up = np.concatenate([[fd.psi, values.get("cd0", self.base.cd0), values.get("w", 0.0)],
                             self.base.replace(**{k: v for k, v in values.items()
                                                  if k in PARAM_NAMES}).vector()])
        x0 = fd.x0.copy()
        for i, v in zip(fd.nuisance, nuis_values):
            x0[i] += v
        if not sens:
            F = _sens_integrator(tuple(fd.t), (), (), fd.with_position, self.n_nodes)
            try:
                Z = np.asarray(F(x0=x0, p=up)["xf"])
            except RuntimeError:
                return None, None
            return np.hstack([x0[:, None], Z]), None
        F = _sens_integrator(tuple(fd.t), tuple(fit_names), fd.nuisance, fd.with_position,
                             self.n_nodes)
        nx = x0.size
        ncol = len(fit_names) + len(fd.nuisance)
        S0 = np.zeros((nx, ncol))
        for j, i in enumerate(fd.nuisance):
            S0[i, len(fit_names) + j] = 1.0
        z0 = np.concatenate([x0, S0.ravel(order="F")])
        th = [values[n] for n in fit_names]
        try:
            Z = np.asarray(F(x0=z0, p=np.concatenate([th, up]))["xf"])
        except RuntimeError:
            return None, None
        Z = np.hstack([z0[:, None], Z])
        X = Z[:nx]
        S = Z[nx:].reshape(ncol, nx, -1).transpose(1, 0, 2)      # (nx, ncol, N)
        return X, S

    def _fit(self, name, data, masks=None, init=None):
        """Least squares for one model over ``data`` (samples where ``mask``).

        ``init = (values, nuisance)`` warm-starts it (e.g. a fold from the all-data fit)."""
        from samara_ctrl.flightdata import CHANNELS
        extra = CANDIDATES[name]
        names = ["f", "cd0"] + ([extra] if extra else [])   # fitted entries of [u; p]
        masks = masks or [fd.mask for fd in data]
        ng = len(names)
        nuis_sizes = [len(fd.nuisance) for fd in data]
        start = [self.base.f, self.base.cd0] + ([self._neutral[extra]] if extra else [])
        g_scale = np.array([self._scale[n] for n in names])
        z0 = [np.asarray(start) / g_scale]
        lb = [np.array([self._bounds[n][0] for n in names]) / g_scale]
        ub = [np.array([self._bounds[n][1] for n in names]) / g_scale]
        for fd in data:
            for i in fd.nuisance:
                z0.append([0.0])
                lb.append([-np.inf])
                ub.append([np.inf])
        z0, lb, ub = np.concatenate(z0), np.concatenate(lb), np.concatenate(ub)
        nuis_scale = _X0_SCALE
        if init is not None:
            vals0, nus0 = init
            z0[:ng] = np.array([vals0[n] for n in names]) / g_scale
            off = ng
            for fd, nv in zip(data, nus0):
                for j, i in enumerate(fd.nuisance):
                    z0[off + j] = nv[j] / nuis_scale[i]
                off += len(fd.nuisance)
        z0 = np.clip(z0, lb + 1e-9, ub - 1e-9)
        # a warm-started fold needs its cost to ~1e-6 (held-out chi2 to a fraction of one
        # unit); the all-data fit gives the estimates and BIC and is solved tighter
        tol = 1e-6 if init is not None else 1e-9
        cache = {}

        def unpack(z):
            vals = dict(zip(names, z[:ng] * g_scale))
            nu, off = [], ng
            for fd, m in zip(data, nuis_sizes):
                nu.append([z[off + j] * nuis_scale[fd.nuisance[j]] for j in range(m)])
                off += m
            return vals, nu

        def residual_only(z):
            key = z.tobytes()
            if key in cache:
                return cache[key][0]
            vals, nu = unpack(z)
            rs = []
            for fd, nv, mask in zip(data, nu, masks):
                X, _ = self._simulate(fd, names, vals, nv, sens=False)
                for c, y in fd.channels.items():
                    rs.append(np.full(int(mask.sum()), 1e3) if X is None else
                              (X[CHANNELS.index(c)] - y)[mask] / fd.sigma[c])
            return np.concatenate(rs)

        def evaluate(z):
            key = z.tobytes()
            if key in cache:
                return cache[key]
            vals, nu = unpack(z)
            rs, js = [], []
            off = ng
            for fd, m, nv, mask in zip(data, nuis_sizes, nu, masks):
                X, S = self._simulate(fd, names, vals, nv)
                if X is None:
                    n = sum(int(mask.sum()) for _ in fd.channels)
                    r = np.full(n, 1e3)
                    J = np.zeros((n, z.size))
                    rs.append(r)
                    js.append(J)
                    off += m
                    continue
                for c, y in fd.channels.items():
                    i = CHANNELS.index(c)
                    r = (X[i] - y)[mask] / fd.sigma[c]
                    J = np.zeros((r.size, z.size))
                    J[:, :ng] = (S[i, :ng, :].T[mask] * g_scale) / fd.sigma[c]
                    for j in range(m):
                        J[:, off + j] = S[i, ng + j, :][mask] * nuis_scale[fd.nuisance[j]] / fd.sigma[c]
                    rs.append(r)
                    js.append(J)
                off += m
            out = (np.concatenate(rs), np.vstack(js))
            cache.clear()
            cache[key] = out
            return out

        # residual-only trial points integrate the plain ODE; the sensitivity ODE runs
        # only where the optimiser asks for a Jacobian
        sol = least_squares(residual_only, z0, jac=lambda z: evaluate(z)[1],
                            bounds=(lb, ub), method="trf", x_scale="jac", max_nfev=60,
                            xtol=tol, ftol=tol)
        r, J = evaluate(sol.x)
        chi2 = float(r @ r)
        n = r.size
        k = sol.x.size
        vals, nu = unpack(sol.x)
        # covariance of the global parameters (scaled by chi2/dof when > 1)
        try:
            cov = np.linalg.pinv(J.T @ J) * max(1.0, chi2 / max(n - k, 1))
        except np.linalg.LinAlgError:
            cov = np.full((k, k), np.nan)
        sd = np.sqrt(np.maximum(np.diag(cov)[:ng], 0)) * g_scale
        corr = {}
        for a in range(ng):
            for b in range(a + 1, ng):
                den = math.sqrt(max(cov[a, a] * cov[b, b], 1e-300))
                corr[f"{names[a]}~{names[b]}"] = float(cov[a, b] / den)
        hits = _bound_hits(names, [vals[nm] for nm in names],
                           [self._bounds[nm] for nm in names])
        return FitResult(name, {kk: float(v) for kk, v in vals.items()},
                         {nm: float(s) for nm, s in zip(names, sd)}, corr, chi2, n, k,
                         chi2 + k * math.log(max(n, 1)), bool(sol.success), sol.message, nu,
                         hits)

    def _residuals(self, fit, data, masks):
        """Per-flight, per-channel residual arrays (model - data) of a fitted model."""
        from samara_ctrl.flightdata import CHANNELS
        extra = CANDIDATES[fit.name]
        names = ["f", "cd0"] + ([extra] if extra else [])
        out = []
        for fd, nv, mask in zip(data, fit.nuisance, masks):
            X, _ = self._simulate(fd, names, fit.parameters, nv, sens=False)
            if X is None:
                raise RuntimeError(
                    f"{fd.flight.source}: the {fit.name!r} model fitted with "
                    f"{fit.parameters} cannot be simulated over this flight (CVODES failed); "
                    f"check the flight's units and initial state")
            out.append({c: (X[CHANNELS.index(c)] - y) for c, y in fd.channels.items()})
        return out

    def _refit_nuisance(self, fit, data):
        """Fit only the held-out flights' initial states, globals fixed (Gauss-Newton with
        the exact sensitivities of the states to the initial state)."""
        from samara_ctrl.flightdata import CHANNELS
        nus = []
        for fd in data:
            if not fd.nuisance:
                nus.append([])
                continue
            sc = np.array([_X0_SCALE[i] for i in fd.nuisance])
            n_res = sum(len(y) for y in fd.channels.values())
            cache = {}

            def ev(z, fd=fd, sc=sc, cache=cache, n_res=n_res):
                key = z.tobytes()
                if key not in cache:
                    cache.clear()
                    X, S = self._simulate(fd, (), fit.parameters, list(z * sc))
                    if X is None:
                        cache[key] = (np.full(n_res, 1e3), np.zeros((n_res, z.size)))
                    else:
                        rs, js = [], []
                        for c, y in fd.channels.items():
                            i = CHANNELS.index(c)
                            rs.append((X[i] - y) / fd.sigma[c])
                            js.append(S[i].T * sc / fd.sigma[c])
                        cache[key] = (np.concatenate(rs), np.vstack(js))
                return cache[key]

            sol = least_squares(lambda z: ev(z)[0], np.zeros(len(fd.nuisance)),
                                jac=lambda z: ev(z)[1], method="lm", max_nfev=50)
            nus.append(list(sol.x * sc))
        return nus

    @staticmethod
    def _gap(residuals, data, masks):
        """Normalised RMS gap per channel (and over all channels)."""
        acc, den = {}, {}
        for res, fd, mask in zip(residuals, data, masks):
            for c, r in res.items():
                acc.setdefault(c, []).append(r[mask] / fd.scale[c])
        gap = {c: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for c, v in acc.items()}
        gap["all"] = float(np.sqrt(np.mean(np.concatenate([np.concatenate(v) for v in acc.values()]) ** 2)))
        return gap

    # ------------------------------------------------------------------
    def fit(self, flights, *, specimens=None, sigma=None):
        """Run the workflow on a list of :class:`~samara_ctrl.flightdata.Flight`.

        Parameters
        ----------
        flights : list of Flight
            Transient flights, or steady rows (``t is None``, from
            :func:`~samara_ctrl.flightdata.read_steady_csv`); not a mix.
        specimens : list, optional
            Steady rows only: the specimen of each row (names, TOML paths or
            :class:`SamaraParams`), when rows come from several specimens.
            Each specimen gets its own ``f`` and ``C_D0``; a candidate's
            parameter is shared (see :mod:`samara_ctrl.discovery_steady`).
            Default: every row is of ``spec``.
        sigma : dict, optional
            Steady rows only: relative noise level per channel (e.g.
            ``{"theta": 0.01, "phi_dot": 0.02, "v0": 0.03}``); default
            unknown, profiled out of the likelihood.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            No flights; a mix of steady and transient data; too few steady
            values to test an effect; ``specimens`` or ``sigma`` with
            transient flights; a time-varying ``psi`` or a ``cd0`` input.
        FlightDataError
            (a ValueError) A channel whose magnitude against the specimen's
            trim shows a foreign unit, a frozen channel, a flight or row
            given twice, a steady row far from any equilibrium
            (:func:`samara_ctrl.flightdata.check_flights`).
        """
        t0 = time.perf_counter()
        self._pred = {}
        self._steady = None
        flights = list(flights)
        if not flights:
            raise ValueError("no flights given")
        steady = [fl.is_steady for fl in flights]
        if any(steady) and not all(steady):
            raise ValueError("give either transient flights or steady rows, not a mix "
                             f"({sum(steady)} steady, {len(steady) - sum(steady)} transient)")
        if all(steady):
            return self._fit_steady(flights, specimens, sigma, t0)
        if specimens is not None or sigma is not None:
            raise ValueError("specimens= and sigma= apply to steady rows only; transient "
                             "flights are of the one specimen given to Discovery and their "
                             "noise is estimated from the data")
        from samara_ctrl.flightdata import check_flights
        check_flights(flights, self.base)
        data = self._prepare(flights)
        all_masks = [np.ones(len(fd.t), bool) for fd in data]
        if len(data) >= 2:
            # leave one flight out, every flight in turn (a near-steady flight alone can hide
            # a transient effect such as added mass)
            folds = [([j for j in range(len(data)) if j != k], k) for k in range(len(data))]
            test, test_masks = data, all_masks
            self.holdout_ = f"leave one flight out ({len(data)} folds)"
        else:
            fd = data[0]
            cut = fd.t[0] + 0.6 * (fd.t[-1] - fd.t[0])
            folds = None
            test, test_masks = data, [fd.t > cut]
            train_masks = [fd.t <= cut]
            self.holdout_ = f"time split: last 40 % (t > {cut:.3g} s) held out"
        self._log(f"{len(flights)} flight(s); {self.holdout_}")
        fits, scores = {}, {}
        for name in self.candidate_names:
            tc = time.perf_counter()
            if folds is None:
                fr = self._fit(name, data, train_masks)
                res = self._residuals(fr, test, test_masks)
            else:
                fr = self._fit(name, data, all_masks)          # all data: BIC and estimate
                res = [None] * len(data)
                for tr_idx, k in folds:
                    ft = self._fit(name, [data[j] for j in tr_idx], [all_masks[j] for j in tr_idx],
                                   init=(fr.parameters, [fr.nuisance[j] for j in tr_idx]))
                    nus = self._refit_nuisance(ft, [data[k]])
                    held = FitResult(name, ft.parameters, {}, {}, 0, 0, 0, 0, True, "", nus)
                    res[k] = self._residuals(held, [data[k]], [all_masks[k]])[0]
            fits[name] = fr
            self._pred[name] = (res, test, test_masks)
            chi2_ho = float(sum(np.sum((r[m] / fd.sigma[c]) ** 2) for rr, fd, m in
                                zip(res, test, test_masks) for c, r in rr.items()))
            scores[name] = {"bic": fr.bic, "holdout_chi2": chi2_ho,
                            "gap": self._gap(res, test, test_masks),
                            "parameters": fr.parameters}
            if all(getattr(fd.flight, "truth", None) for fd in test):
                # model - clean signal = (model - data) + (data - truth)
                tres = [{c: r + (fd.channels[c] - np.asarray(fd.flight.truth[c]))
                         for c, r in rr.items()} for rr, fd in zip(res, test)]
                scores[name]["truth_gap"] = self._gap(tres, test, test_masks)
            self._log(f"  {name:12s} chi2 {fr.chi2:10.1f}  held-out chi2 {chi2_ho:10.1f}  "
                      f"({time.perf_counter() - tc:.1f} s)")
        self._conclude(scores, fits)
        self.noise_floor_ = self._gap([{c: np.full(len(fd.t), fd.sigma[c]) for c in fd.channels}
                                       for fd in test], test, test_masks)
        # against the clean signal, when the flights carry it (generated data)
        self.truth_gap_ = None
        if all(getattr(fd.flight, "truth", None) for fd in test):
            self.truth_gap_ = {"before": scores["none"].get("truth_gap"),
                               "after": scores[self.effect_].get("truth_gap")}
        train = data
        if folds is not None:
            train_masks = all_masks
        self.localisation_ = self._localise(fits["none"], train, train_masks)
        p = {k: v for k, v in self.final_.parameters.items() if k in PARAM_NAMES}
        self.params_ = self.base.replace(**p, cd0=self.final_.parameters["cd0"])
        self.updraft_ = self.final_.parameters.get("w", 0.0)
        self.elapsed_ = time.perf_counter() - t0
        self._data = data
        self._log(f"selected: {self.effect_} ({self.verdict_}); {self.elapsed_:.1f} s")
        return self

    # ------------------------------------------------------------------
    # steady rows (measured equilibria)
    def _extra(self, name):
        from types import SimpleNamespace
        pn = CANDIDATES[name]
        if pn is None:
            return None
        return SimpleNamespace(name=pn, neutral=self._neutral[pn], bounds=self._bounds[pn],
                               scale=self._scale[pn])

    def _steady_problem(self, rows, specimens, sigma):
        from samara_ctrl.discovery_steady import SteadyProblem
        from samara_ctrl.plant.system import resolve_params
        if specimens is None:
            specs = [self.base] * len(rows)
        else:
            specimens = list(specimens)
            if len(specimens) != len(rows):
                raise ValueError(f"specimens has {len(specimens)} entries for {len(rows)} rows; "
                                 f"give one specimen per row")
            specs = [resolve_params(s) for s in specimens]
        return SteadyProblem(rows, specs, sigma, self.n_nodes)

    def _steady_rel(self, prob, names, values, rows):
        """Relative errors (model - measured) / |measured| (NaN where unmeasured), and the
        same against the clean values when known."""
        Y, _ = prob.predict(names, values, rows)
        if Y is None:
            full = np.full((len(rows), 3), np.nan)
            return full, full
        rel = np.where(prob.mask[rows], (Y - prob.y[rows]) / np.abs(prob.y[rows]), np.nan)
        tru = None
        if prob.truth is not None:
            tru = np.where(prob.mask[rows], (Y - prob.truth[rows]) / np.abs(prob.y[rows]), np.nan)
        return rel, tru

    @staticmethod
    def _steady_gap(rel):
        from samara_ctrl.discovery_steady import STEADY_CHANNELS
        gap = {c: float(np.sqrt(np.nanmean(rel[:, k] ** 2)))
               for k, c in enumerate(STEADY_CHANNELS) if np.isfinite(rel[:, k]).any()}
        gap["all"] = float(np.sqrt(np.nanmean(rel ** 2)))
        return gap

    def _steady_result(self, prob, name, fr):
        """FitResult of one steady fit (labelled parameters, covariance)."""
        names, v, free = fr["names"], fr["values"], fr["free"]
        r, J = fr["r"], fr["J"]
        n, k = r.size, len(free)
        rss = float(r @ r)
        if prob.known_sigma:
            bic = rss + k * math.log(n)
            s2 = max(1.0, rss / max(n - k, 1))
        else:
            bic = n * math.log(max(rss, 1e-300) / n) + k * math.log(n)
            s2 = rss / max(n - k, 1)
        cov = np.linalg.pinv(J.T @ J) * s2
        sd = np.sqrt(np.maximum(np.diag(cov), 0)) * fr["scale"]
        labels = [prob.label(nm) for nm in names]
        params = {labels[j]: float(v[j]) for j in range(len(names))}
        stderr = {labels[free[j]]: float(sd[j]) for j in range(k)}
        corr = {}
        extra = CANDIDATES[name]
        for a in range(k):
            for b in range(a + 1, k):
                la, lb = labels[free[a]], labels[free[b]]
                if len(prob.specs) > 1 and extra not in (la, lb):
                    continue            # several specimens: only the effect's correlations
                den = math.sqrt(max(cov[a, a] * cov[b, b], 1e-300))
                corr[f"{la}~{lb}"] = float(cov[a, b] / den)
        msg = fr["message"] + (f"; at bound: {[prob.label(b) for b in fr['at_bound']]}"
                               if fr["at_bound"] else "")
        _, _, lo, hi, _ = prob.layout(self._extra(name), sorted(set(prob.groups.tolist())))
        hits = _bound_hits([labels[j] for j in free], [v[j] for j in free],
                           [(lo[j], hi[j]) for j in free])
        return FitResult(name, params, stderr, corr, rss, n, k, bic, fr["success"], msg,
                         at_bound=hits)

    def _fit_steady(self, rows, specimens, sigma, t0):
        from samara_ctrl.flightdata import check_flights
        prob = self._steady_problem(rows, specimens, sigma)
        row_specs = [prob.specs[g] for g in prob.groups]
        check_flights(rows, self.base, row_specs)
        G, n_rows = len(prob.specs), len(rows)
        every = np.arange(n_rows)
        n_obs = int(prob.mask.sum())
        if G >= 2:
            folds = [np.flatnonzero(prob.groups == g) for g in range(G)]
            self.holdout_ = f"leave one specimen out ({G} specimens)"
            rich = [g for g, f in enumerate(folds) if prob.mask[f].sum() > 2]
            if len(rich) < 2:
                raise ValueError(
                    f"steady data: {len(rich)} specimen(s) have more than 2 measured values; "
                    f"a specimen's own f and C_D0 fit 2 values exactly, so a shared effect "
                    f"parameter needs at least 2 such specimens (one to fit it while another "
                    f"is held out); measure theta, phi_dot and v0")
        else:
            if n_rows <= MAX_STEADY_FOLDS:
                folds = [np.array([i]) for i in range(n_rows)]
                self.holdout_ = f"leave one row out ({n_rows} rows)"
            else:
                folds = [every[k::MAX_STEADY_FOLDS] for k in range(MAX_STEADY_FOLDS)]
                self.holdout_ = (f"{MAX_STEADY_FOLDS} interleaved folds of {n_rows} rows "
                                 f"(leave one fold out)")
            if n_rows < 2 or n_obs - int(prob.mask.sum(axis=1).max()) <= 3:
                raise ValueError(
                    f"steady data: {n_rows} row(s) with {n_obs} measured values of one specimen "
                    f"are too few to test an effect with f, C_D0 and one effect parameter on "
                    f"held-out rows; give at least 2 rows (e.g. at several psi) with theta, "
                    f"phi_dot and v0")
        if n_obs <= 2 * G + 1:
            raise ValueError(f"steady data: {n_obs} measured values for {2 * G} tunables "
                             f"(f and C_D0 per specimen) leave no degree of freedom to test an "
                             f"effect; add rows or channels")
        self._log(f"{n_rows} steady row(s) of {G} specimen(s); {self.holdout_}")
        fits, scores, cv_rel = {}, {}, {}
        for name in self.candidate_names:
            tc = time.perf_counter()
            extra = self._extra(name)
            if extra is not None and not prob.identifiable(extra, every):
                scores[name] = {"identifiable": False, "bic": None, "holdout_chi2": None,
                                "gap": None, "parameters": None,
                                "note": f"{extra.name} does not move any equilibrium: not "
                                        f"identifiable from steady data"}
                self._log(f"  {name:12s} not identifiable from steady data")
                continue
            fr = prob.fit(extra, every)
            fits[name] = self._steady_result(prob, name, fr)
            rel = np.full((n_rows, 3), np.nan)
            tru = np.full((n_rows, 3), np.nan)
            r_ho = []
            for fold in folds:
                train = np.setdiff1d(every, fold)
                if G >= 2:
                    fixed = None
                    if extra is not None:
                        ft = prob.fit(extra, train)
                        fixed = {(extra.name, None): ft["values"][-1]}
                    fh = prob.fit(extra, fold, fixed=fixed)
                else:
                    fh = prob.fit(extra, train)
                r_ho.append(prob.residual(fh["names"], fh["values"], fold)[0])
                rl, tr = self._steady_rel(prob, fh["names"], fh["values"], fold)
                rel[fold] = rl
                if tr is not None:
                    tru[fold] = tr
            r_ho = np.concatenate(r_ho)
            chi2_ho = float(r_ho @ r_ho)
            cv_rel[name] = rel
            scores[name] = {"identifiable": True, "bic": fits[name].bic, "holdout_chi2": chi2_ho,
                            "gap": self._steady_gap(rel), "parameters": fits[name].parameters}
            if prob.truth is not None:
                scores[name]["truth_gap"] = self._steady_gap(tru)
            self._log(f"  {name:12s} RSS {fits[name].chi2:10.4g}  held-out {chi2_ho:10.4g}  "
                      f"({time.perf_counter() - tc:.1f} s)")
        self._conclude(scores, fits)
        rss = self.final_.chi2
        if prob.known_sigma:
            from samara_ctrl.discovery_steady import STEADY_CHANNELS
            self.noise_floor_ = {c: float(prob.sigma[k]) for k, c in enumerate(STEADY_CHANNELS)
                                 if prob.mask[:, k].any()}
            self.noise_floor_["all"] = float(np.sqrt(np.mean(
                (np.broadcast_to(prob.sigma, prob.mask.shape)[prob.mask]) ** 2)))
        else:
            self.noise_floor_ = {"all": float(math.sqrt(rss / max(self.final_.n - self.final_.k,
                                                                   1))),
                                 "note": "estimated from the selected fit's residual scatter "
                                         "(no sigma given)"}
        self.truth_gap_ = None
        if prob.truth is not None:
            self.truth_gap_ = {"before": scores["none"]["truth_gap"],
                               "after": scores[self.effect_]["truth_gap"]}
        self.localisation_ = self._localise_steady(prob, fits["none"])
        extra = CANDIDATES[self.effect_]
        fp = self.final_.parameters

        def plant(g):
            sp = prob.specs[g]
            lab = (lambda n: n) if G == 1 else (lambda n: f"{n}[{sp.name}]")
            kw = {"f": fp[lab("f")], "cd0": fp[lab("cd0")]}
            if extra in PARAM_NAMES:
                kw[extra] = fp[extra]
            return sp.replace(**kw)

        self.params_ = plant(0) if G == 1 else {sp.name: plant(g) for g, sp in enumerate(prob.specs)}
        self.updraft_ = fp.get("w", 0.0)
        self.elapsed_ = time.perf_counter() - t0
        self._data = prob
        self._steady = {"problem": prob}
        self.heldout_relative_errors_ = cv_rel
        self._log(f"selected: {self.effect_} ({self.verdict_}); {self.elapsed_:.1f} s")
        return self

    def _localise_steady(self, prob, fit):
        from samara_ctrl.discovery_steady import STEADY_CHANNELS
        extra = None
        names, *_ = prob.layout(extra, list(range(len(prob.specs))))
        vals = np.array([fit.parameters[prob.label(nm)] for nm in names])
        rel, _ = self._steady_rel(prob, names, vals, np.arange(len(prob.rows)))
        unit_scale = prob.sigma if prob.known_sigma else np.ones(3)
        channels = {c: float(np.sqrt(np.nanmean((rel[:, k] / unit_scale[k]) ** 2)))
                    for k, c in enumerate(STEADY_CHANNELS) if prob.mask[:, k].any()}
        mean_rel = {c: float(np.nanmean(rel[:, k])) for k, c in enumerate(STEADY_CHANNELS)
                    if prob.mask[:, k].any()}
        keys = [r.source for r in prob.rows]
        if len(set(keys)) < len(keys):              # repeated sources: make the keys unique
            keys = [f"{src} (row {i})" for i, src in enumerate(keys)]
        rows = {key: {c: (None if not np.isfinite(rel[i, k]) else float(rel[i, k]))
                      for k, c in enumerate(STEADY_CHANNELS)}
                for i, key in enumerate(keys)}
        equations = {eq: max([channels[c] for c in cs if c in channels], default=None)
                     for eq, cs in _EQUATIONS.items()}
        worst = max((e for e in equations if equations[e] is not None), key=lambda e: equations[e])
        allv = float(np.sqrt(np.nanmean((rel / unit_scale) ** 2)))
        return {"unit": ("RMS of the baseline relative error / sigma (1 = at the noise floor)"
                         if prob.known_sigma else
                         "RMS of the baseline relative error (model - measured) / |measured|"),
                "channels": channels, "mean_relative_error": mean_rel, "rows": rows,
                "phases": {"first transient": None, "settling": None, "steady state": allv},
                "equations": equations, "worst_channel": max(channels, key=channels.get),
                "worst_phase": "steady state", "worst_equation": worst}

    def _conclude(self, scores, fits):
        """Scores against the baseline, the selection, and the fitted results."""
        b = scores["none"]
        for sc in scores.values():
            if sc.get("identifiable", True):
                sc["delta_bic"] = sc["bic"] - b["bic"]
                sc["holdout_improvement"] = (1.0 - sc["holdout_chi2"] / b["holdout_chi2"]
                                             if b["holdout_chi2"] > 0 else 0.0)
            else:
                sc["delta_bic"] = sc["holdout_improvement"] = None
        self._select(scores)
        self.baseline_ = fits["none"]
        self.candidates_ = fits
        self.scores_ = scores
        self.final_ = fits[self.effect_]
        self.at_bound_ = list(self.final_.at_bound)
        if self.at_bound_:
            what = ", ".join(f"{h['parameter']} = {h['estimate']:.4g} (its {h['bound']} bound "
                             f"{h['limit']:g})" for h in self.at_bound_)
            self.verdict_ += (f"; caution: estimate(s) at a bound of the search range: {what}; "
                              f"the data ask for more than the model allows there (wrong units, "
                              f"wrong specimen or missing physics?), so these are not "
                              f"measurements")
        self.gap_before_ = scores["none"]["gap"]
        self.gap_after_ = scores[self.effect_]["gap"]

    def _select(self, scores):
        rule = SELECTION_RULE
        ok = [n for n, s in scores.items() if n != "none" and s.get("delta_bic") is not None
              and s["delta_bic"] < rule["delta_bic_max"]
              and s["holdout_improvement"] > rule["holdout_improvement_min"]]
        ok.sort(key=lambda n: scores[n]["holdout_chi2"])
        self.effect_ = ok[0] if ok else "none"
        self.indistinguishable_ = []
        if len(ok) >= 2:
            best, bic = scores[ok[0]]["holdout_chi2"], scores[ok[0]]["bic"]
            self.indistinguishable_ = [
                n for n in ok[1:]
                if scores[n]["holdout_chi2"] <= best * (1 + rule["indistinguishable_within"])
                or abs(scores[n]["bic"] - bic) < rule["indistinguishable_bic"]]
        weak = [n for n, s in scores.items() if n != "none" and n not in ok
                and s.get("delta_bic") is not None
                and (s["delta_bic"] < 0 or s["holdout_improvement"] > 0.02)]
        self.verdict_ = self._verdict(ok, weak)

    def required_effect(self, rows, specimens=None):
        """Per specimen, the size of each candidate that would explain its steady rows.

        For every specimen separately, fits ``f``, ``C_D0`` and the candidate's
        parameter to that specimen's rows (with one row of ``theta``,
        ``phi_dot`` and ``v0`` this is an exact solve: 3 values, 3 unknowns).
        A candidate that can explain the data only beyond its physical range
        (for example a negative seed drag) ends at its bound and leaves a
        residual.

        Parameters
        ----------
        rows : list of Flight
            Steady rows.
        specimens : list, optional
            Specimen of each row (default all ``spec``).

        Returns
        -------
        dict
            ``{specimen: {"none": {"residual_rms": ...}, candidate:
            {"parameter", "value", "residual_rms", "at_bound", "f", "cd0"}}}``;
            residuals are RMS relative errors.  Candidates with no steady
            effect are left out.

        Raises
        ------
        ValueError
            If a specimen has fewer than 3 measured values (then f, C_D0 and
            the effect parameter are not determined by its rows).
        """
        prob = self._steady_problem(list(rows), specimens, None)
        out = {}
        for g, sp in enumerate(prob.specs):
            sel = np.flatnonzero(prob.groups == g)
            n_val = int(prob.mask[sel].sum())
            if n_val < 3:
                raise ValueError(f"specimen {sp.name!r}: {n_val} measured value(s) cannot "
                                 f"determine f, C_D0 and an effect parameter; give theta, "
                                 f"phi_dot and v0")
            res = {}
            for name in self.candidate_names:
                extra = self._extra(name)
                if extra is not None and not prob.identifiable(extra, sel):
                    continue
                fr = prob.fit(extra, sel)
                rel, _ = self._steady_rel(prob, fr["names"], fr["values"], sel)
                entry = {"residual_rms": float(np.sqrt(np.nanmean(rel ** 2))),
                         "f": float(fr["values"][0]), "cd0": float(fr["values"][1])}
                if extra is not None:
                    entry.update(parameter=extra.name, value=float(fr["values"][-1]),
                                 at_bound=(extra.name, None) in fr["at_bound"]
                                 or (extra.name, g) in fr["at_bound"])
                res[name] = entry
            out[sp.name] = res
        return out

    def _verdict(self, ok, weak):
        if ok:
            msg = f"{ok[0]} beats the baseline on held-out data and BIC"
            if self.indistinguishable_:
                msg += (f"; cannot be told apart from {', '.join(self.indistinguishable_)} on "
                        f"this data (held-out chi2 within "
                        f"{100 * SELECTION_RULE['indistinguishable_within']:.0f} % or BIC within "
                        f"{SELECTION_RULE['indistinguishable_bic']:g})")
            return msg
        if weak:
            return (f"no effect confirmed; {', '.join(weak)} improve(s) the fit a little but not "
                    f"by the stated margins (too weak to confirm against the noise)")
        return "no effect: no candidate improves on the recalibrated baseline"

    def _localise(self, fit, data, masks):
        res = self._residuals(fit, data, masks)
        self._loc_res = (res, data, masks)
        chan = {}
        for rr, fd, m in zip(res, data, masks):
            for c, r in rr.items():
                chan.setdefault(c, []).append(r[m] / fd.sigma[c])
        channels = {c: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for c, v in chan.items()}
        phases = {}
        for label, a, b in _PHASES:
            vals = []
            for rr, fd, m in zip(res, data, masks):
                tt = fd.t - fd.t[0]
                sel = m & (tt >= a) & (tt < b)
                for c, r in rr.items():
                    vals.append(r[sel] / fd.sigma[c])
            v = np.concatenate(vals) if vals else np.array([])
            phases[label] = float(np.sqrt(np.mean(v ** 2))) if v.size else None
        equations = {eq: max([channels[c] for c in cs if c in channels], default=None)
                     for eq, cs in _EQUATIONS.items()}
        worst = max((e for e in equations if equations[e] is not None), key=lambda e: equations[e])
        return {"unit": "RMS of the baseline residual / noise RMS (1 = at the noise floor)",
                "channels": channels, "phases": phases, "equations": equations,
                "worst_channel": max(channels, key=channels.get),
                "worst_phase": max((p for p in phases if phases[p] is not None), key=lambda p: phases[p]),
                "worst_equation": worst}

    # ------------------------------------------------------------------
    def report(self) -> dict:
        """JSON-ready summary (keys ``effect``, ``verdict``, ``at_bound``,
        ``parameters``, ``gap_before``, ``gap_after``, ``candidates``,
        ``localisation`` and more).

        ``at_bound`` lists the selected fit's parameters at a bound of the
        search range (``parameter``, ``estimate``, ``bound`` "lower"/"upper",
        ``limit``); each candidate's entry lists the names of its own."""
        extra = CANDIDATES[self.effect_]
        fr = self.final_
        params = {k: {"estimate": v, "stderr": fr.stderr.get(k)} for k, v in fr.parameters.items()}
        return {
            "effect": self.effect_, "verdict": self.verdict_,
            "indistinguishable_from": self.indistinguishable_,
            "at_bound": self.at_bound_,
            "parameters": params, "effect_parameter": extra,
            "correlation": fr.correlation,
            "gap_before": self.gap_before_, "gap_after": self.gap_after_,
            "gap_shrink": (self.gap_before_["all"] / self.gap_after_["all"]
                           if self.gap_after_["all"] > 0 else None),
            "noise_floor": self.noise_floor_,
            "gap_vs_truth": self.truth_gap_,
            "holdout": self.holdout_, "selection_rule": SELECTION_RULE,
            "data": "steady" if self._steady else "transient",
            "candidates": [{"name": n, "score": s["holdout_chi2"], "delta_bic": s["delta_bic"],
                            "holdout_improvement": s["holdout_improvement"], "gap": s["gap"],
                            "parameters": s["parameters"],
                            "at_bound": [h["parameter"] for h in self.candidates_[n].at_bound]
                            if n in self.candidates_ else [],
                            **({"identifiable": False, "note": s["note"]}
                               if s.get("identifiable") is False else {})}
                           for n, s in self.scores_.items()],
            "localisation": self.localisation_, "elapsed_s": self.elapsed_,
        }

    def plot(self, fig=None, flight: int = 0):
        """Before/after overlay on held-out data: measured, baseline, augmented.

        Parameters
        ----------
        fig : matplotlib Figure, optional
            With one axis per channel; default a new figure.
        flight : int, optional
            Which flight to show (transient data; each is predicted while it
            is held out).  Steady data show every row.
        """
        import matplotlib.pyplot as plt

        if self._steady:
            return self._plot_steady(fig)
        res_b, test, masks = self._pred["none"]
        res_a, _, _ = self._pred[self.effect_]
        if not -len(test) <= flight < len(test):
            raise ValueError(f"flight={flight} is out of range: there are {len(test)} flights")
        fd, rb, ra, m = test[flight], res_b[flight], res_a[flight], masks[flight]
        chans = list(fd.channels)
        if fig is None:
            fig, axes = plt.subplots(len(chans), 1, figsize=(9, 2.3 * len(chans)), sharex=True)
        axes = np.atleast_1d(np.asarray(fig.axes))
        units = {"theta": "rad", "theta_dot": "rad/s", "phi_dot": "rad/s", "v0": "m/s",
                 "phi": "rad", "z": "m"}
        for ax, c in zip(axes, chans):
            y = fd.channels[c]
            ax.plot(fd.t, y, ".", ms=2, color="0.5", label="measured")
            ax.plot(fd.t, y + rb[c], "--", color="tab:red", label="baseline (f, C_D0 refit)")
            if self.effect_ != "none":
                ax.plot(fd.t, y + ra[c], "-", color="tab:blue", label=f"with {self.effect_}")
            if not np.all(m):
                ax.axvspan(fd.t[m][0], fd.t[m][-1], color="y", alpha=0.1, label="held out")
            ax.set_ylabel(f"{c} ({units[c]})")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("time t (s)")
        gb, ga = self.gap_before_["all"], self.gap_after_["all"]
        fig.suptitle(f"{self.base.name}, {fd.flight.source} predicted while held out "
                     f"({self.holdout_})\neffect: {self.effect_}; held-out gap, all flights: "
                     f"{gb:.4f} -> {ga:.4f}", fontsize=10)
        fig.tight_layout()
        return fig

    def _plot_steady(self, fig=None):
        """Held-out relative error per row and channel: baseline against the selection."""
        import matplotlib.pyplot as plt
        from samara_ctrl.discovery_steady import STEADY_CHANNELS

        prob, cv = self._steady["problem"], self.heldout_relative_errors_
        chans = [c for k, c in enumerate(STEADY_CHANNELS) if prob.mask[:, k].any()]
        if fig is None:
            fig, _ = plt.subplots(len(chans), 1, figsize=(9, 2.4 * len(chans)), sharex=True)
        axes = np.atleast_1d(np.asarray(fig.axes))
        labels = [f"{i}: " + r.source.rsplit("/", 1)[-1] + f"\npsi {math.degrees(ps):.1f} deg"
                  for i, (r, ps) in enumerate(zip(prob.rows, prob.psi))]
        xs = np.arange(len(prob.rows))
        for ax, c in zip(axes, chans):
            k = STEADY_CHANNELS.index(c)
            ax.bar(xs - 0.2, 100 * cv["none"][:, k], 0.4, color="tab:red",
                   label="baseline (f, C_D0 refit)")
            if self.effect_ != "none":
                ax.bar(xs + 0.2, 100 * cv[self.effect_][:, k], 0.4, color="tab:blue",
                       label=f"with {self.effect_}")
            ax.axhline(0, color="0.3", lw=0.8)
            ax.set_ylabel(f"{c} error (%)")
            ax.grid(True, axis="y", alpha=0.3)
        axes[0].legend(fontsize=8)
        axes[-1].set_xticks(xs, labels, rotation=30, ha="right", fontsize=8)
        axes[-1].set_xlabel("held-out steady row")
        gb, ga = self.gap_before_["all"], self.gap_after_["all"]
        fig.suptitle(f"steady data ({self.holdout_}); effect: {self.effect_}; "
                     f"gap {gb:.4f} -> {ga:.4f} (RMS relative error)")
        fig.tight_layout()
        return fig

    def plot_localisation(self, fig=None):
        """Where the recalibrated baseline misses: residual / noise RMS against time.

        One panel per channel, every flight overlaid, the three phases shaded and the
        +-1 noise band drawn; the legend gives each channel's RMS ratio and the title the
        worst equation of motion.  Steady data: the baseline bars of :meth:`plot`.

        Parameters
        ----------
        fig : matplotlib Figure, optional
            With one axis per channel; default a new figure.
        """
        import matplotlib.pyplot as plt

        if self._steady:
            return self._plot_steady(fig)
        res, data, masks = self._loc_res
        chans = list(dict.fromkeys(c for rr in res for c in rr))
        if fig is None:
            fig, _ = plt.subplots(len(chans), 1, figsize=(9, 2.2 * len(chans)), sharex=True)
        axes = np.atleast_1d(np.asarray(fig.axes))
        loc = self.localisation_
        shades = ("tab:orange", "tab:green", "tab:purple")
        for ax, c in zip(axes, chans):
            for rr, fd in zip(res, data):
                if c in rr:
                    ax.plot(fd.t - fd.t[0], rr[c] / fd.sigma[c], lw=0.8,
                            label=fd.flight.source.rsplit("/", 1)[-1])
            t_end = max(fd.t[-1] - fd.t[0] for fd in data)
            for (label, a, b), col in zip(_PHASES, shades):
                ax.axvspan(a, min(b, t_end), color=col, alpha=0.07)
            ax.axhspan(-1, 1, color="0.5", alpha=0.15)
            ax.set_ylabel(f"{c}\nresidual / noise")
            ax.set_title(f"{c}: RMS {loc['channels'][c]:.2f} x noise", fontsize=9, loc="left")
            ax.grid(True, alpha=0.3)
        for (label, a, b), col in zip(_PHASES, shades):
            axes[0].text(a + 0.01, 0.92, label, transform=axes[0].get_xaxis_transform(),
                         fontsize=8, color=col, va="top")
        axes[0].legend(fontsize=7, loc="lower right")
        axes[-1].set_xlabel("time since the first sample (s)")
        fig.suptitle(f"{self.base.name}: baseline (f, C_D0 refit) residual; worst: channel "
                     f"{loc['worst_channel']}, phase '{loc['worst_phase']}', equation "
                     f"{loc['worst_equation']}", fontsize=10)
        fig.tight_layout()
        return fig
