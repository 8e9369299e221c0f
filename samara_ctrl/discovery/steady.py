"""Steady rows (measured equilibria) as a discovery problem.

Used by :meth:`samara_ctrl.discovery.Discovery.fit` when the data are steady
rows (a CSV without a ``t`` column, :func:`~samara_ctrl.flightdata.read_steady_csv`).
The model of the data, the exact implicit-function sensitivities and the
least squares are :class:`~samara_ctrl.discovery.equilibria.SteadyRows`;
this class adds the discovery interface (:class:`~.problem.Problem`).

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
One specimen: leave one row out (fit on the others, predict it), or
interleaved folds of more than ``MAX_STEADY_FOLDS`` rows
(:class:`~.splitters.LeaveOneRowOut`).  Several specimens: leave one
specimen out (:class:`~.splitters.LeaveOneSpecimenOut`) -- the shared
effect parameter is fitted on the others, and the held-out specimen's own
``f`` and ``C_D0`` are refitted on its rows with that parameter fixed; its
remaining misfit is the held-out residual.  A candidate with no sensitivity
at equilibrium (``added_mass``: nothing accelerates) is reported as not
identifiable from steady data and is not scored.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.plant import DEFAULT_NODES, PARAM_NAMES

from .candidates import CANDIDATES, bound_hits, candidate_effect
from .equilibria import STEADY_CHANNELS, SteadyRows
from .problem import DiscoveryError, Problem, equation_summary
from .results import FitResult
from .selection import bic, bic_profiled
from .splitters import LeaveOneRowOut, LeaveOneSpecimenOut

__all__ = ["SteadyProblem", "STEADY_CHANNELS"]


class SteadyProblem(SteadyRows, Problem):
    """Rows of measured equilibria, grouped by specimen (see the module docstring).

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
    """

    kind = "steady"

    def __init__(self, rows, specs, sigma=None, n_nodes: int = DEFAULT_NODES):
        super().__init__(rows, specs, sigma, n_nodes)
        self.every = np.arange(len(self.rows))
        if len(self.specs) >= 2:
            self.splitter = LeaveOneSpecimenOut(self.groups)
        else:
            self.splitter = LeaveOneRowOut(len(self.rows))
        self.holdout = self.splitter.description
        self.heldout_relative = {}
        self.heldout_standardised = {}

    def validate(self, base):
        """Check the rows against the specimens and that they can test an effect.

        Parameters
        ----------
        base : SamaraParams
            The nominal specimen (for the unit checks).

        Raises
        ------
        FlightDataError
            Rows in a foreign unit, repeated or far from any equilibrium.
        DiscoveryError
            Too few measured values for the tunables and an effect.
        """
        from samara_ctrl.flightdata import check_flights
        check_flights(self.rows, base, [self.specs[g] for g in self.groups])
        G, n_rows, n_obs = len(self.specs), len(self.rows), int(self.mask.sum())
        if G >= 2:
            rich = [g for g in range(G) if self.mask[self.groups == g].sum() > 2]
            if len(rich) < 2:
                raise DiscoveryError(
                    f"steady data: {len(rich)} specimen(s) have more than 2 measured values; "
                    f"a specimen's own f and C_D0 fit 2 values exactly, so a shared effect "
                    f"parameter needs at least 2 such specimens (one to fit it while another "
                    f"is held out); measure theta, phi_dot and v0")
        elif n_rows < 2 or n_obs - int(self.mask.sum(axis=1).max()) <= 3:
            raise DiscoveryError(
                f"steady data: {n_rows} row(s) with {n_obs} measured values of one specimen "
                f"are too few to test an effect with f, C_D0 and one effect parameter on "
                f"held-out rows; give at least 2 rows (e.g. at several psi) with theta, "
                f"phi_dot and v0")
        if n_obs <= 2 * G + 1:
            raise DiscoveryError(f"steady data: {n_obs} measured values for {2 * G} tunables "
                                 f"(f and C_D0 per specimen) leave no degree of freedom to "
                                 f"test an effect; add rows or channels")

    # ------------------------------------------------------------------
    def folds(self) -> list:
        """Held-out splits: ``(training rows, held-out rows)`` index arrays.

        Returns
        -------
        list
        """
        return self.splitter.split()

    def identifiable(self, name) -> bool:
        """Whether candidate ``name`` moves any equilibrium of the rows.

        Parameters
        ----------
        name : str
            Candidate.

        Returns
        -------
        bool
        """
        extra = candidate_effect(name)
        if extra is not None and extra.kind == "sensor":
            return False                  # sensor biases are tested on flights
        return extra is None or self.moves(extra, self.every)

    def fit(self, name, train=None) -> FitResult:
        """Fit candidate ``name`` on rows ``train`` (default all).

        Parameters
        ----------
        name : str
            Candidate.
        train : array_like of int, optional
            Rows.

        Returns
        -------
        FitResult
        """
        rows = self.every if train is None else train
        return self._result(name, self.solve(candidate_effect(name), rows))

    def _result(self, name, fr):
        """FitResult of one steady fit (labelled parameters, covariance)."""
        names, v, free = fr["names"], fr["values"], fr["free"]
        r, J = fr["r"], fr["J"]
        n, k = r.size, len(free)
        rss = float(r @ r)
        if self.known_sigma:
            b = bic(rss, k, n)
            s2 = max(1.0, rss / max(n - k, 1))
        else:
            b = bic_profiled(rss, k, n)
            s2 = rss / max(n - k, 1)
        cov = np.linalg.pinv(J.T @ J) * s2
        sd = np.sqrt(np.maximum(np.diag(cov), 0)) * fr["scale"]
        labels = [self.label(nm) for nm in names]
        params = {labels[j]: float(v[j]) for j in range(len(names))}
        stderr = {labels[free[j]]: float(sd[j]) for j in range(k)}
        corr = {}
        extra = CANDIDATES[name]
        for a in range(k):
            for c in range(a + 1, k):
                la, lb = labels[free[a]], labels[free[c]]
                if len(self.specs) > 1 and extra not in (la, lb):
                    continue            # several specimens: only the effect's correlations
                den = math.sqrt(max(cov[a, a] * cov[c, c], 1e-300))
                corr[f"{la}~{lb}"] = float(cov[a, c] / den)
        msg = fr["message"] + (f"; at bound: {[self.label(b) for b in fr['at_bound']]}"
                               if fr["at_bound"] else "")
        hits = bound_hits([labels[j] for j in free], [v[j] for j in free],
                          [(fr["lower"][j], fr["upper"][j]) for j in free])
        return FitResult(name, params, stderr, corr, rss, n, k, b, fr["success"], msg,
                         at_bound=hits)

    def residuals(self, fit, test=None) -> list:
        """Relative errors of a fit per row (NaN where unmeasured).

        Parameters
        ----------
        fit : FitResult
            A fit of this problem (all specimens).
        test : array_like of int, optional
            Rows (default all).

        Returns
        -------
        ndarray, shape (rows, 3)
        """
        extra = candidate_effect(fit.name)
        names, *_ = self.layout(extra, list(range(len(self.specs))))
        vals = np.array([fit.parameters[self.label(nm)] for nm in names])
        return self.relative_errors(names, vals, self.every if test is None else test)[0]

    @staticmethod
    def gap(residuals, test=None) -> dict:
        """RMS relative error per channel and over all channels.

        Parameters
        ----------
        residuals : ndarray, shape (rows, 3)
            Relative errors (NaN where unmeasured).
        test : optional
            Unused (the rows are those of ``residuals``).

        Returns
        -------
        dict
        """
        rel = residuals
        gap = {c: float(np.sqrt(np.nanmean(rel[:, k] ** 2)))
               for k, c in enumerate(STEADY_CHANNELS) if np.isfinite(rel[:, k]).any()}
        gap["all"] = float(np.sqrt(np.nanmean(rel ** 2)))
        return gap

    def score(self, name, fit) -> dict:
        """Held-out score of ``name`` over the folds (keeps the held-out relative errors).

        Parameters
        ----------
        name : str
            Candidate.
        fit : FitResult
            Its fit on all rows.

        Returns
        -------
        dict
        """
        extra = candidate_effect(name)
        n_rows, several = len(self.rows), len(self.specs) >= 2
        rel = np.full((n_rows, 3), np.nan)
        tru = np.full((n_rows, 3), np.nan)
        std = np.full((n_rows, 3), np.nan)
        r_ho = []
        for train, fold in self.folds():
            if several:
                fixed = None
                if extra is not None:
                    ft = self.solve(extra, train)
                    fixed = {(extra.symbol, None): ft["values"][-1]}
                fh = self.solve(extra, fold, fixed=fixed)
            else:
                fh = self.solve(extra, train)
            r_f, J_f = self.residual(fh["names"], fh["values"], fold)
            r_ho.append(r_f)
            if not several:
                std[fold] = self._standardised(fh, fold, r_f, J_f)
            rl, tr = self.relative_errors(fh["names"], fh["values"], fold)
            rel[fold] = rl
            if tr is not None:
                tru[fold] = tr
        r_ho = np.concatenate(r_ho)
        self.heldout_relative[name] = rel
        self.heldout_standardised[name] = None if several else std
        out = {"identifiable": True, "bic": fit.bic, "holdout_chi2": float(r_ho @ r_ho),
               "gap": self.gap(rel), "parameters": fit.parameters}
        if self.truth is not None:
            out["truth_gap"] = self.gap(tru)
        return out

    def _standardised(self, fh, fold, r_f, J_f):
        """Held-out residuals of ``fold`` divided by their predictive spread.

        A row predicted by a fit to the other rows errs by its noise *and* by the
        fit's own uncertainty there: ``var = sigma^2 (1 + diag(J_f C J_f^T))`` with
        ``C = (J_t^T J_t)^+`` of the training fit (normalised units).  Dividing by it
        makes a right model's held-out values N(0, 1), as the adequacy test assumes;
        without it a few rows spanning psi fail it (high leverage at the ends).
        """
        free = fh["free"]
        Jt = fh["J"] / fh["scale"]
        C = np.linalg.pinv(Jt.T @ Jt)
        Jh = J_f[:, free]
        var = 1.0 + np.einsum("ij,jk,ik->i", Jh, C, Jh)
        out = np.full((len(fold), 3), np.nan)
        out[self.mask[fold]] = r_f / np.sqrt(np.maximum(var, 1.0))
        return out

    def not_identifiable(self, name) -> dict:
        """The score entry of a candidate that moves no equilibrium.

        Parameters
        ----------
        name : str
            Candidate.

        Returns
        -------
        dict
        """
        if candidate_effect(name).kind == "sensor":
            note = f"{name}: sensor biases are tested on flights, not on steady rows"
        else:
            note = (f"{CANDIDATES[name]} does not move any equilibrium: not identifiable "
                    f"from steady data")
        return {"identifiable": False, "bic": None, "holdout_chi2": None, "gap": None,
                "parameters": None, "note": note}

    def noise_floor(self, final) -> dict:
        """The relative noise per channel (given), or the selected fit's scatter.

        Parameters
        ----------
        final : FitResult
            The selected fit.

        Returns
        -------
        dict
        """
        if self.known_sigma:
            out = {c: float(self.sigma[k]) for k, c in enumerate(STEADY_CHANNELS)
                   if self.mask[:, k].any()}
            out["all"] = float(np.sqrt(np.mean(
                (np.broadcast_to(self.sigma, self.mask.shape)[self.mask]) ** 2)))
            return out
        return {"all": float(math.sqrt(final.chi2 / max(final.n - final.k, 1))),
                "note": "estimated from the selected fit's residual scatter (no sigma given)"}

    def truth_gap(self, scores, effect):
        """``{"before", "after"}`` gaps against the clean values, or None.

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
        if self.truth is None:
            return None
        return {"before": scores["none"]["truth_gap"], "after": scores[effect]["truth_gap"]}

    def localise(self, fit) -> dict:
        """The baseline's relative errors by channel, row and equation.

        Parameters
        ----------
        fit : FitResult
            The recalibrated baseline.

        Returns
        -------
        dict
        """
        rel = self.residuals(fit)
        unit_scale = self.sigma if self.known_sigma else np.ones(3)
        measured = [(k, c) for k, c in enumerate(STEADY_CHANNELS) if self.mask[:, k].any()]
        channels = {c: float(np.sqrt(np.nanmean((rel[:, k] / unit_scale[k]) ** 2)))
                    for k, c in measured}
        mean_rel = {c: float(np.nanmean(rel[:, k])) for k, c in measured}
        keys = [r.source for r in self.rows]
        if len(set(keys)) < len(keys):              # repeated sources: make the keys unique
            keys = [f"{src} (row {i})" for i, src in enumerate(keys)]
        rows = {key: {c: (None if not np.isfinite(rel[i, k]) else float(rel[i, k]))
                      for k, c in enumerate(STEADY_CHANNELS)}
                for i, key in enumerate(keys)}
        equations, worst = equation_summary(channels)
        allv = float(np.sqrt(np.nanmean((rel / unit_scale) ** 2)))
        return {"unit": ("RMS of the baseline relative error / sigma (1 = at the noise floor)"
                         if self.known_sigma else
                         "RMS of the baseline relative error (model - measured) / |measured|"),
                "channels": channels, "mean_relative_error": mean_rel, "rows": rows,
                "phases": {"first transient": None, "settling": None, "steady state": allv},
                "equations": equations, "worst_channel": max(channels, key=channels.get),
                "worst_phase": "steady state", "worst_equation": worst}

    def augmented(self, final):
        """The specimen(s) with the selected fit's ``f``, ``cd0`` and effect parameter.

        Parameters
        ----------
        final : FitResult
            The selected fit.

        Returns
        -------
        SamaraParams or dict of SamaraParams
            One specimen: its params; several: a dict by specimen name.
        """
        extra, fp, G = CANDIDATES[final.name], final.parameters, len(self.specs)

        def plant(g):
            sp = self.specs[g]
            kw = {nm: fp[self.label((nm, g))] for nm in ("f", "cd0")}
            if extra in PARAM_NAMES:
                kw[extra] = fp[extra]
            return sp.replace(**kw)

        return plant(0) if G == 1 else {sp.name: plant(g) for g, sp in enumerate(self.specs)}

    def required_effect(self, candidate_names) -> dict:
        """Per specimen, the size of each candidate that would explain its rows alone.

        Parameters
        ----------
        candidate_names : sequence of str
            Candidates to solve for.

        Returns
        -------
        dict
            See :meth:`samara_ctrl.discovery.Discovery.required_effect`.

        Raises
        ------
        DiscoveryError
            If a specimen has fewer than 3 measured values.
        """
        out = {}
        for g, sp in enumerate(self.specs):
            sel = np.flatnonzero(self.groups == g)
            n_val = int(self.mask[sel].sum())
            if n_val < 3:
                raise DiscoveryError(f"specimen {sp.name!r}: {n_val} measured value(s) cannot "
                                     f"determine f, C_D0 and an effect parameter; give theta, "
                                     f"phi_dot and v0")
            res = {}
            for name in candidate_names:
                extra = candidate_effect(name)
                if extra is not None and not self.moves(extra, sel):
                    continue
                fr = self.solve(extra, sel)
                rel, _ = self.relative_errors(fr["names"], fr["values"], sel)
                entry = {"residual_rms": float(np.sqrt(np.nanmean(rel ** 2))),
                         "f": float(fr["values"][0]), "cd0": float(fr["values"][1])}
                if extra is not None:
                    entry.update(parameter=extra.symbol, value=float(fr["values"][-1]),
                                 at_bound=(extra.symbol, None) in fr["at_bound"]
                                 or (extra.symbol, g) in fr["at_bound"])
                res[name] = entry
            out[sp.name] = res
        return out
