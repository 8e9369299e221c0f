"""Transient flights as a discovery problem: CVODES with forward sensitivities.

Each flight is predicted by the one model from its release state at its
constant ``psi``; the fitted vector is the calibration tunables ``f``,
``C_D0`` (and the candidate's parameter or input, from the effect registry),
plus every initial state of every flight as a nuisance offset.  The
integrator and its forward sensitivities come from
:func:`samara_ctrl.plant.simulation.sensitivity_integrator`.

Held out: each flight in turn (:class:`~.splitters.LeaveOneFlightOut`): the
globals of the fold are one Gauss-Newton step from the all-data fit without
the held-out flight's rows (:func:`~.structure.loo_values`; ``holdout_refit``
refits the fold instead), then the held-out flight's initial states are
refitted with the globals fixed.  A single flight: its last 40 %
(:class:`~.splitters.TimeSplit`).
"""

from __future__ import annotations

import math
import numpy as np
from scipy.optimize import least_squares

from samara_ctrl.plant import DEFAULT_NODES, INPUTS, PARAM_NAMES, STATES_WITH_POSITION
from samara_ctrl.plant.effects import EFFECTS
from samara_ctrl.plant.sensitivity import sensitivity_integrator

from .candidates import bound_hits, fitted_symbols, is_sensor, search_bounds, tunable
from .noise import ar1_noise_model, noise_estimate, whitened_chi2
from .prepared import prepare
from .problem import Problem
from .results import FitResult
from .adequacy import localise_flights
from .structure import equivalences_problem, loo_values, robust_covariance, screen_problem
from .selection import bic
from .splitters import LeaveOneFlightOut, TimeSplit

__all__ = ["TransientProblem", "noise_estimate", "PHASES"]

#: Optimiser scale of each fitted initial-state offset (rad, rad/s, rad/s, m/s, rad, m).
_X0_SCALE = {0: 0.3, 1: 5.0, 2: 30.0, 3: 0.5, 4: 1.0, 5: 0.1}
#: Phases of a flight (label, start, end; s after the first sample).
PHASES = (("first transient", 0.0, 0.4), ("settling", 0.4, 1.0), ("steady state", 1.0, np.inf))
_FAIL = 1e3
#: Input-kind effects (an updraft) and their neutral values, from the registry.
_INPUT_NEUTRAL = {e.symbol: e.neutral for e in EFFECTS.values() if e.kind == "input"}
#: Row of each channel in the integrator's state output.
_CHANNEL_ROW = {c: i for i, c in enumerate(STATES_WITH_POSITION)}


class TransientProblem(Problem):
    """Flights of one specimen (see the module docstring).

    Parameters
    ----------
    base : SamaraParams
        The nominal specimen (its ``f`` and ``cd0`` are the start values).
    flights : list of Flight
        Transient flights (checked with
        :func:`samara_ctrl.flightdata.check_flights` before they are used).
    n_nodes : int, optional
        Quadrature nodes of the model.
    """

    kind = "transient"

    def __init__(self, base, flights, n_nodes: int = DEFAULT_NODES):
        from samara_ctrl.flightdata import check_flights
        self.base, self.n_nodes = base, n_nodes
        check_flights(flights, base)
        self.data = [prepare(fl) for fl in flights]
        self.every = [np.ones(len(fd.t), bool) for fd in self.data]
        if len(self.data) >= 2:
            # leave one flight out, every flight in turn (a near-steady flight alone can
            # hide a transient effect such as added mass)
            self.splitter = LeaveOneFlightOut(len(self.data))
            self.train = self.every
            self.test = self.every
        else:
            self.splitter = TimeSplit(self.data[0].t)
            ((self.train, self.test),) = [([a], [b]) for a, b in self.splitter.split()]
        self.holdout = self.splitter.description
        self.measured = {c for fd in self.data for c in fd.channels}
        #: refit every fold (True) or take one Gauss-Newton step from the all-data fit
        self.holdout_refit = False
        if isinstance(self.splitter, LeaveOneFlightOut):
            self.holdout += ("; each fold one Gauss-Newton step from the all-data fit without "
                             "the held-out flight, whose initial states are then refitted")
        self.predictions = {}
        self._residual_cache = {}

    # ------------------------------------------------------------------
    def folds(self) -> list:
        """Held-out splits (see :class:`Problem`).

        Returns
        -------
        list
            ``(training flight indices, held-out index)`` per flight, or one
            ``(training mask, held-out mask)`` for a single flight.
        """
        return self.splitter.split()

    def _simulate(self, fd, fit_names, values, nuis_values, sens=True, position=False):
        """States (+ sensor biases) and sensitivities ``S[state, column, sample]`` (one
        column per ``fit_names`` entry, a sensor bias 1 on its channel, and per fitted
        initial state) at the samples, or ``(None, None)``; ``position`` adds phi, z."""
        model_names = [n for n in fit_names if not is_sensor(n)]
        u = {"psi": fd.psi, "cd0": self.base.cd0_input(None), **_INPUT_NEUTRAL}
        u.update({k: v for k, v in values.items() if k in INPUTS})
        up = np.concatenate([[u[nm] for nm in INPUTS],
                             self.base.replace(**{k: v for k, v in values.items()
                                                  if k in PARAM_NAMES}).vector()])
        wp = fd.with_position or position
        x0 = np.zeros(6 if wp else 4)
        x0[:fd.x0.size] = fd.x0
        nuisance = tuple(fd.nuisance) + ((4, 5) if position and not fd.with_position else ())
        for i, v in zip(fd.nuisance, nuis_values):
            x0[i] += v
        names, nuis = (tuple(model_names), nuisance) if sens else ((), ())
        F = sensitivity_integrator(tuple(fd.t), names, nuis, n_nodes=self.n_nodes,
                                   with_position=wp)
        try:
            out = F(x0, up)
        except RuntimeError:
            return None, None
        X = np.array(out[0])
        for n, v in values.items():
            if is_sensor(n):
                X[_CHANNEL_ROW[tunable(n).channel]] += v
        if not sens:
            return X, None
        S = np.zeros((x0.size, len(fit_names) + len(nuis), X.shape[1]))
        model_cols = [c for c, n in enumerate(fit_names) if not is_sensor(n)]
        S[:, model_cols + list(range(len(fit_names), S.shape[1])), :] = np.asarray(
            out[1]).reshape(len(names) + len(nuis), x0.size, -1).transpose(1, 0, 2)
        for c, n in enumerate(fit_names):
            if is_sensor(n):
                S[_CHANNEL_ROW[tunable(n).channel], c, :] = 1.0
        return X, S

    def fit(self, name, train=None, init=None) -> FitResult:
        """Least squares of candidate ``name`` over the flights ``train``.

        Parameters
        ----------
        name : str
            Candidate.
        train : list of int, optional
            Training flights (default all, with the training masks).
        init : tuple, optional
            ``(values, nuisance)`` warm start (a fold from the all-data fit).

        Returns
        -------
        FitResult
        """
        from samara_ctrl.flightdata import CHANNELS
        if train is None:
            data, masks = self.data, self.train
        else:
            data, masks = [self.data[j] for j in train], [self.every[j] for j in train]
        names = fitted_symbols(name)                 # fitted entries of [u; p]
        ng = len(names)
        nuis_sizes = [len(fd.nuisance) for fd in data]
        tun = [tunable(n) for n in names]
        start = [self.base.f, self.base.cd0] + [t.neutral for t in tun[2:]]
        g_scale = np.array([t.optimiser_scale(self.base) for t in tun])
        bounds = [search_bounds(t, self.base) for t in tun]
        n_nu = sum(nuis_sizes)
        z0 = np.concatenate([np.asarray(start) / g_scale, np.zeros(n_nu)])
        lb = np.concatenate([np.array([b[0] for b in bounds]) / g_scale, np.full(n_nu, -np.inf)])
        ub = np.concatenate([np.array([b[1] for b in bounds]) / g_scale, np.full(n_nu, np.inf)])
        if init is not None:
            vals0, nus0 = init
            z0[:ng] = [vals0[n] / g if n in vals0 else z for n, g, z in zip(names, g_scale, z0)]
            off = ng
            for fd, nv in zip(data, nus0):
                for j, i in enumerate(fd.nuisance):
                    z0[off + j] = nv[j] / _X0_SCALE[i]
                off += len(fd.nuisance)
        z0 = np.clip(z0, lb + 1e-9, ub - 1e-9)
        # a warm-started fold needs its cost to ~1e-6 (held-out chi2 to a fraction of one
        # unit); the all-data fit gives the estimates and BIC and is solved tighter
        tol = 1e-6 if train is not None else 1e-9
        cache = {}

        def unpack(z):
            vals = dict(zip(names, z[:ng] * g_scale))
            nu, off = [], ng
            for fd, m in zip(data, nuis_sizes):
                nu.append([z[off + j] * _X0_SCALE[fd.nuisance[j]] for j in range(m)])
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
                    rs.append(np.full(int(mask.sum()), _FAIL) if X is None else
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
                    rs.append(np.full(n, _FAIL))
                    js.append(np.zeros((n, z.size)))
                    off += m
                    continue
                for c, y in fd.channels.items():
                    i = CHANNELS.index(c)
                    r = (X[i] - y)[mask] / fd.sigma[c]
                    J = np.zeros((r.size, z.size))
                    J[:, :ng] = (S[i, :ng, :].T[mask] * g_scale) / fd.sigma[c]
                    for j in range(m):
                        J[:, off + j] = (S[i, ng + j, :][mask] * _X0_SCALE[fd.nuisance[j]]
                                         / fd.sigma[c])
                    rs.append(r)
                    js.append(J)
                off += m
            out = (np.concatenate(rs), np.vstack(js), [x.size for x in rs])
            cache.clear()
            cache[key] = out
            return out

        # residual-only trial points integrate the plain ODE; the sensitivity ODE runs
        # only where the optimiser asks for a Jacobian
        sol = least_squares(residual_only, z0, jac=lambda z: evaluate(z)[1],
                            bounds=(lb, ub), method="trf", x_scale="jac", max_nfev=60,
                            xtol=tol, ftol=tol)
        r, J, segs = evaluate(sol.x)
        chi2 = float(r @ r)
        n, k = r.size, sol.x.size
        vals, nu = unpack(sol.x)
        # covariance of the global parameters (scaled by chi2/dof when > 1), and the
        # sandwich that assumes neither the model nor white noise (:mod:`.structure`)
        try:
            cov = np.linalg.pinv(J.T @ J) * max(1.0, chi2 / max(n - k, 1))
            rob = (np.sqrt(np.maximum(np.diag(robust_covariance(J, r, segs))[:ng], 0))
                   * g_scale if train is None else np.full(ng, np.nan))
        except np.linalg.LinAlgError:
            cov, rob = np.full((k, k), np.nan), np.full(ng, np.nan)
        sd = np.sqrt(np.maximum(np.diag(cov)[:ng], 0)) * g_scale
        corr = {}
        for a in range(ng):
            for b in range(a + 1, ng):
                den = math.sqrt(max(cov[a, a] * cov[b, b], 1e-300))
                corr[f"{names[a]}~{names[b]}"] = float(cov[a, b] / den)
        hits = bound_hits(names, [vals[nm] for nm in names], bounds)
        design = None if train is not None else {
            "z": sol.x, "J": J, "r": r, "ng": ng, "g_scale": g_scale, "lb": lb[:ng],
            "ub": ub[:ng], "names": names,
            "rows": [sum(int(mk.sum()) for _ in fd.channels) for fd, mk in zip(data, masks)]}
        return FitResult(name, {kk: float(v) for kk, v in vals.items()},
                         {nm: float(s) for nm, s in zip(names, sd)}, corr, chi2, n, k,
                         bic(chi2, k, n), bool(sol.success), sol.message, nu, hits,
                         {nm: float(s) for nm, s in zip(names, rob)}, design)

    #: The score test and the exact equivalences (:mod:`~.structure`), on these flights.
    screen = screen_problem
    equivalences = equivalences_problem

    def residuals(self, fit, test=None) -> list:
        """Per-flight, per-channel residual arrays (model - data) of a fitted model.

        Parameters
        ----------
        fit : FitResult
            Its ``nuisance`` gives the initial-state offsets of these flights.
        test : list of int, optional
            Flights (default all).

        Returns
        -------
        list of dict

        Raises
        ------
        SolverError
            If CVODES cannot simulate a flight with the fitted values.
        """
        from samara_ctrl.errors import SolverError
        from samara_ctrl.flightdata import CHANNELS
        data = self.data if test is None else [self.data[j] for j in test]
        names = fitted_symbols(fit.name)
        out = []
        for fd, nv in zip(data, fit.nuisance):
            X, _ = self._simulate(fd, names, fit.parameters, nv, sens=False)
            if X is None:
                raise SolverError(
                    f"{fd.flight.source}: the {fit.name!r} model fitted with "
                    f"{fit.parameters} cannot be simulated over this flight (CVODES failed); "
                    f"check the flight's units and initial state")
            out.append({c: (X[CHANNELS.index(c)] - y) for c, y in fd.channels.items()})
        return out

    def _refit_nuisance(self, fit, k):
        """Fit only flight ``k``'s initial states, globals fixed (Gauss-Newton with the
        exact sensitivities of the states to the initial state)."""
        from samara_ctrl.flightdata import CHANNELS
        fd = self.data[k]
        sc = np.array([_X0_SCALE[i] for i in fd.nuisance])
        n_res = sum(len(y) for y in fd.channels.values())
        cache = {}

        def ev(z):
            key = z.tobytes()
            if key not in cache:
                cache.clear()
                X, S = self._simulate(fd, (), fit.parameters, list(z * sc))
                if X is None:
                    cache[key] = (np.full(n_res, _FAIL), np.zeros((n_res, z.size)))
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
        return list(sol.x * sc)

    def gap(self, residuals, test=None) -> dict:
        """Normalised RMS gap per channel (and over all channels) on the held-out samples.

        Parameters
        ----------
        residuals : list of dict
            Per flight (all flights), per channel.
        test : list of ndarray, optional
            Sample masks (default the held-out masks).

        Returns
        -------
        dict
        """
        masks = self.test if test is None else test
        acc = {}
        for res, fd, mask in zip(residuals, self.data, masks):
            for c, r in res.items():
                acc.setdefault(c, []).append(r[mask] / fd.scale[c])
        gap = {c: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for c, v in acc.items()}
        gap["all"] = float(np.sqrt(np.mean(np.concatenate([np.concatenate(v)
                                                           for v in acc.values()]) ** 2)))
        return gap

    def _has_truth(self):
        return all(getattr(fd.flight, "truth", None) for fd in self.data)

    def score(self, name, fit) -> dict:
        """Held-out score of ``name`` (see :class:`Problem`); keeps the predictions.

        Parameters
        ----------
        name : str
            Candidate.
        fit : FitResult
            Its fit on the estimation data.

        Returns
        -------
        dict
        """
        if isinstance(self.splitter, TimeSplit):
            res = self.residuals(fit)
        else:
            res = [None] * len(self.data)
            for tr_idx, k in self.folds():
                values = None          # one Gauss-Newton step without flight k, or a refit
                if not self.holdout_refit and fit.design is not None:
                    values = loo_values(fit.design, k)
                if values is None:
                    values = self.fit(name, tr_idx, init=(fit.parameters, [
                        fit.nuisance[j] for j in tr_idx])).parameters
                held = FitResult(name, values, {}, {}, 0, 0, 0, 0, True, "", [])
                held.nuisance = [self._refit_nuisance(held, k)]
                res[k] = self.residuals(held, [k])[0]
        self.predictions[name] = res
        chi2_ho = float(sum(np.sum((r[m] / fd.sigma[c]) ** 2) for rr, fd, m in
                            zip(res, self.data, self.test) for c, r in rr.items()))
        n_ho = sum(int(m.sum()) for rr, m in zip(res, self.test) for _ in rr)
        out = {"bic": fit.bic, "holdout_chi2": chi2_ho, "holdout_n": n_ho, "gap": self.gap(res),
               "parameters": fit.parameters}
        if self._has_truth():
            # model - clean signal = (model - data) + (data - truth)
            tres = [{c: r + (fd.channels[c] - np.asarray(fd.flight.truth[c]))
                     for c, r in rr.items()} for rr, fd in zip(res, self.data)]
            out["truth_gap"] = self.gap(tres)
        return out

    def noise_model(self, fit) -> dict:
        """Per channel AR(1) noise model from ``fit``'s residual (:mod:`~.noise`).

        Parameters
        ----------
        fit : FitResult
            A fit on the estimation data.

        Returns
        -------
        dict
        """
        return ar1_noise_model([{c: r[m] for c, r in rr.items()} for rr, m in
                                zip(self.residuals(fit), self.train)],
                               [fd.sigma for fd in self.data])

    def rescore(self, fits, scores, model) -> None:
        """Whitened BIC and held-out chi2 of every fitted candidate (``scores`` in place).

        Parameters
        ----------
        fits : dict of FitResult
            Fits on the estimation data.
        scores : dict
            Their scores (:meth:`score`), updated.
        model : dict
            The noise model (:meth:`noise_model`).
        """
        sig = [fd.sigma for fd in self.data]
        for name, fit in fits.items():
            if name not in self._residual_cache:
                self._residual_cache[name] = self.residuals(fit)
            res = self._residual_cache[name]
            scores[name]["bic"] = bic(whitened_chi2(res, sig, model, self.train), fit.k, fit.n)
            scores[name]["holdout_chi2"] = whitened_chi2(self.predictions[name], sig, model,
                                                         self.test)

    def noise_floor(self, final=None) -> dict:
        """The noise estimate of each channel, in the unit of :meth:`gap`.

        Parameters
        ----------
        final : FitResult, optional
            Unused (transient noise is estimated from the samples).

        Returns
        -------
        dict
        """
        return self.gap([{c: np.full(len(fd.t), fd.sigma[c]) for c in fd.channels}
                         for fd in self.data])

    #: Baseline residual / noise RMS by channel, phase and equation (:mod:`~.adequacy`).
    localise = localise_flights

    def truth_gap(self, scores, effect):
        """``{"before", "after"}`` gaps against the clean signal, or None.

        Parameters
        ----------
        scores : dict
            Scores by candidate.
        effect : str
            The selected candidate.

        Returns
        -------
        dict or None
        """
        if not self._has_truth():
            return None
        return {"before": scores["none"].get("truth_gap"), "after": scores[effect].get("truth_gap")}

    def augmented(self, final):
        """The specimen with the selected fit's ``f``, ``cd0`` and effect parameter.

        Parameters
        ----------
        final : FitResult
            The selected fit.

        Returns
        -------
        SamaraParams
        """
        p = {k: v for k, v in final.parameters.items() if k in PARAM_NAMES}
        return self.base.replace(**p, cd0=final.parameters["cd0"])
