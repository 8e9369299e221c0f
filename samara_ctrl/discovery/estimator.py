"""The discovery estimator: construct with settings, ``fit(data)``, results as attributes.

:class:`Discovery` delegates everything that depends on the kind of data
to a problem (:class:`~samara_ctrl.discovery.transient.TransientProblem`
for flights, :class:`~samara_ctrl.discovery.steady.SteadyProblem` for
steady rows) and applies the one selection rule
(:mod:`samara_ctrl.discovery.selection`) to their scores.
"""

from __future__ import annotations

import sys
import time

from samara_ctrl.plant import DEFAULT_NODES, as_params
from samara_ctrl.plant.effects import EFFECTS

from .candidates import SEP, candidate_effects, check_candidates, combine
from .problem import DiscoveryError
from .results import DiscoveryResult
from .adequacy import ADEQUACY_RULE, judge, steady_adequacy, transient_adequacy
from .noise import is_white
from .selection import (SELECTION_RULE, at_bound_caution, compare_to_baseline, select,
                        select_added)
from .structure import equivalence_words
from .physical import sense_check, sense_judgement
from .forward import SCREEN_KEEP, SCREEN_MIN_DROP, copy_twins, screened
from .threads import single_blas_thread
from . import followup

__all__ = ["Discovery", "MAX_EFFECTS", "SCREEN_KEEP", "SCREEN_MIN_DROP"]

#: At most this many effects in one model (forward selection).
MAX_EFFECTS = 3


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
    correct : bool, optional
        When the verdict is not ``explained`` (flights), fit a sparse
        correction of the named equation (:attr:`correction_`; default True).
    refit_folds : bool, optional
        Flights: refit every held-out fold instead of one Gauss-Newton step
        from the all-data fit (default False; the step is 2-3x cheaper and
        its held-out chi2 agrees to ~0.3 %).

    Attributes
    ----------
    effect_ : str
        Selected effect, or ``"none"`` (after :meth:`fit`, like every
        attribute ending in ``_``); several effects joined by ``+``.
    effects_ : list of str
        The named effects (forward selection adds effects, each by the same
        rule, while the model is not adequate; at most :data:`MAX_EFFECTS`).
    equivalences_ : list of dict
        Candidates that predict exactly what the named (or best) effects
        predict, and the measurement that would separate them.
    path_ : list of dict
        The forward-selection stages.
    correction_ : dict or None
        The sparse correction (a hypothesis, not a named effect) when the
        verdict is not ``explained``.
    suggestion_ : ExperimentSuggestion or None
        After :meth:`suggest_experiment`.
    verdict_ : str
        ``"explained"``, ``"partially explained"`` or ``"unexplained"``
        (:mod:`~samara_ctrl.discovery.adequacy`).
    verdict_text_ : str
        The verdict in words: what the selection and the adequacy test saw.
    selected_ : str
        The selection rule's choice (named as ``effect_`` only if adequate).
    hypothesis_ : str or None
        The best candidate when the verdict is not ``explained``.
    adequacy_ : dict
        The adequacy test of the selected model's held-out residual.
    noise_model_ : dict or None
        Flights: per channel ``sigma`` and ``rho`` (AR(1)); None for steady rows.
    indistinguishable_ : list of str
        Qualifying candidates the data cannot tell apart from ``effect_``.
    baseline_ : FitResult
        The recalibrated baseline (``f`` and ``C_D0`` refitted).
    candidates_ : dict of FitResult
        Every scored candidate's fit on the estimation data.
    final_ : FitResult
        The selected fit.
    scores_ : dict
        Per candidate: ``bic``, ``delta_bic``, ``holdout_chi2``,
        ``holdout_improvement`` and the held-out ``gap``.
    localisation_ : dict
        Where the baseline misses (channel, phase, equation of motion).
    gap_before_, gap_after_ : dict
        Held-out normalised RMS per channel (and ``all``).
    noise_floor_ : dict
        The noise level in the unit of the gap.
    truth_gap_ : dict or None
        Gaps against the clean signal (generated data only).
    holdout_ : str
        How data were held out.
    params_ : SamaraParams or dict
        The augmented (or recalibrated baseline) plant parameters; for steady
        rows of several specimens a dict of them by specimen name.
    inputs_ : dict
        Fitted values of input-kind effects (the updraft ``w``), neutral
        when not selected; ``updraft_`` is ``inputs_["w"]``.
    at_bound_ : list of dict
        The selected fit's parameters at a bound of the search range.
    problem_ : Problem
        The problem the data made (transient or steady).
    result_ : DiscoveryResult
        Everything above as one JSON-ready result (:meth:`report`).
    heldout_relative_errors_ : dict
        Steady rows only: held-out relative errors per candidate.
    elapsed_ : float
        Run time of :meth:`fit` (s).
    """

    def __init__(self, spec, candidates=None, *, progress: bool = False,
                 n_nodes: int = DEFAULT_NODES, correct: bool = True,
                 refit_folds: bool = False):
        self.base = as_params(spec)
        self.correct, self.refit_folds = correct, refit_folds
        self.candidate_names = check_candidates(candidates)
        self.progress = progress
        self.n_nodes = n_nodes

    def _log(self, msg):
        if self.progress:
            print(f"[discover] {msg}", file=sys.stderr, flush=True)

    def _problem(self, flights, specimens, sigma):
        flights = list(flights)
        if not flights:
            raise DiscoveryError("no flights given")
        steady = [fl.is_steady for fl in flights]
        if any(steady) and not all(steady):
            raise DiscoveryError("give either transient flights or steady rows, not a mix "
                                 f"({sum(steady)} steady, {len(steady) - sum(steady)} "
                                 f"transient)")
        if all(steady):
            prob = self._steady_problem(flights, specimens, sigma)
            prob.validate(self.base)
            self._log(f"{len(flights)} steady row(s) of {len(prob.specs)} specimen(s); "
                      f"{prob.holdout}")
            return prob
        if specimens is not None or sigma is not None:
            raise DiscoveryError("specimens= and sigma= apply to steady rows only; transient "
                                 "flights are of the one specimen given to Discovery and "
                                 "their noise is estimated from the data")
        from .transient import TransientProblem
        prob = TransientProblem(self.base, flights, self.n_nodes)
        prob.holdout_refit = self.refit_folds
        self._log(f"{len(flights)} flight(s); {prob.holdout}")
        return prob

    def _steady_problem(self, rows, specimens, sigma):
        from .steady import SteadyProblem
        if specimens is None:
            specs = [self.base] * len(rows)
        else:
            specimens = list(specimens)
            if len(specimens) != len(rows):
                raise DiscoveryError(f"specimens has {len(specimens)} entries for {len(rows)} "
                                     f"rows; give one specimen per row")
            specs = [as_params(s) for s in specimens]
        return SteadyProblem(rows, specs, sigma, self.n_nodes)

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
            parameter is shared (see :mod:`samara_ctrl.discovery.steady`).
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
        DiscoveryError
            (a ValueError) No flights; a mix of steady and transient data;
            too few steady values to test an effect; ``specimens`` or
            ``sigma`` with transient flights; a time-varying ``psi`` or a
            ``cd0`` input.
        FlightDataError
            (a ValueError) A channel whose magnitude against the specimen's
            trim shows a foreign unit, a frozen channel, a flight or row
            given twice, a steady row far from any equilibrium
            (:func:`samara_ctrl.flightdata.check_flights`).
        """
        t0 = time.perf_counter()
        # one BLAS thread: the fits' small SVDs are slower with threads on few cores
        with single_blas_thread():
            self._fit(flights, specimens, sigma)
            self.correction_ = followup.correction(self) if self.correct else None
        self.suggestion_ = None
        self.elapsed_ = time.perf_counter() - t0
        self.result_ = self._result()
        self._log(f"selected: {self.effect_} ({self.verdict_text_}); {self.elapsed_:.1f} s")
        return self

    def _score(self, prob, name, fits, scores, warm=None):
        tc = time.perf_counter()
        fits[name] = prob.fit(name) if warm is None else prob.fit(
            name, init=(warm.parameters, warm.nuisance))
        scores[name] = prob.score(name, fits[name])
        # the white-noise scores, restored before every rescoring with a noise model
        scores[name]["raw"] = (scores[name]["bic"], scores[name]["holdout_chi2"])
        what = ("chi2", "held-out chi2", ".1f", "10") if prob.kind == "transient" else \
            ("RSS", "held-out", ".4g", "10")
        self._log(f"  {name:24s} {what[0]} {fits[name].chi2:{what[3]}{what[2]}}  {what[1]} "
                  f"{scores[name]['holdout_chi2']:{what[3]}{what[2]}}  "
                  f"({time.perf_counter() - tc:.1f} s)")

    def _fit(self, flights, specimens, sigma):
        prob = self._problem(flights, specimens, sigma)
        fits, scores = {}, {}
        self._twin_map = {}
        self._score(prob, "none", fits, scores)
        singles = []
        for name in self.candidate_names[1:]:
            if prob.identifiable(name):
                singles.append(name)
            else:
                scores[name] = prob.not_identifiable(name)
                self._log(f"  {name:24s} not identifiable from this data")
        keep, twins = screened(prob, fits["none"], singles, scores, log=self._log)
        warm = fits["none"] if prob.kind == "transient" else None
        for name in keep:       # flights: from the baseline's calibration and initial states
            self._score(prob, name, fits, scores, warm=warm)
        self._twin_map.update(twins)
        copy_twins(self._twin_map, fits, scores)
        compare_to_baseline(scores)
        sel, self.noise_model_ = self._noise(prob, fits, scores, select)
        adequacy = self._adequacy(prob, sel.effect, fits)
        off = sense_check(prob, fits[sel.effect], sel.effect) if sel.effect != "none" else []
        self.path_ = [{"model": sel.effect, "adequate": adequacy["adequate"]}]
        # forward selection: add effects while the model is not adequate (flights); a model
        # that fits only against its physics (a LEV gain < 1) is not built on
        while (prob.kind == "transient" and not adequacy["adequate"] and sel.effect != "none"
               and not off
               and len(candidate_effects(sel.effect)) < MAX_EFFECTS):
            parent = sel.effect
            have = {e.name for e in candidate_effects(parent)}
            others = [n for n in singles if n not in have]
            keep, twins = screened(prob, fits[parent], others, scores, parent, log=self._log)
            added = [combine(parent, n) for n in keep]
            for name in added:
                self._score(prob, name, fits, scores, warm=fits[parent])
            self._twin_map.update(twins)
            copy_twins(self._twin_map, fits, scores)
            compare_to_baseline(scores)
            new, model = self._noise(prob, fits, scores,
                                     lambda sc: select_added(sc, parent, added))
            if new.effect == parent:
                self.path_[-1]["next"] = new.verdict
                break
            sel, self.noise_model_ = new, model
            adequacy = self._adequacy(prob, sel.effect, fits)
            off = sense_check(prob, fits[sel.effect], sel.effect)
            self.path_.append({"model": sel.effect, "adequate": adequacy["adequate"]})
        if off and not adequacy["adequate"]:
            self.path_[-1]["next"] = "not built on: it fits only against its physical sense"
        self.adequacy_ = adequacy
        j = judge(sel, self.adequacy_, scores)
        self.localisation_ = prob.localise(fits["none"])
        if off:       # fits only against its physics (a LEV gain < 1): not named
            j = sense_judgement(j, sel.effect, fits[sel.effect], off, self.localisation_)
        self.adequacy_["unphysical"] = off
        self.problem_, self.selected_, self.hypothesis_ = prob, sel.effect, j["hypothesis"]
        self.effect_ = j["effect"]
        self.effects_ = [e.name for e in candidate_effects(self.effect_)]
        self.indistinguishable_ = sel.indistinguishable if self.effect_ != "none" else []
        self.baseline_, self.candidates_, self.scores_ = fits["none"], fits, scores
        self.final_ = fits[self.effect_]
        self.at_bound_ = list(self.final_.at_bound)
        about = self.effect_ if self.effect_ != "none" else self.hypothesis_
        self.equivalences_ = (prob.equivalences(fits[about], singles) if about else [])
        self.verdict_ = j["verdict"]
        self.verdict_text_ = (j["text"] + equivalence_words(self.equivalences_)
                              + at_bound_caution(self.at_bound_))
        self.adequacy_["where"] = j["where"]
        self.gap_before_ = scores["none"]["gap"]
        self.gap_after_ = scores[self.effect_]["gap"]
        self.holdout_ = prob.holdout
        self.noise_floor_ = prob.noise_floor(self.final_)
        self.truth_gap_ = prob.truth_gap(scores, self.effect_)
        self.params_ = prob.augmented(self.final_)
        self.inputs_ = {e.symbol: self.final_.parameters.get(e.symbol, e.neutral)
                        for e in EFFECTS.values() if e.kind == "input"}
        self.updraft_ = self.inputs_["w"]
        if prob.kind == "steady":
            self.heldout_relative_errors_ = prob.heldout_relative

    def _adequacy(self, prob, name, fits):
        if prob.kind == "transient":
            return transient_adequacy(prob, name, self.noise_model_, fit=fits[name])
        return steady_adequacy(prob, name)

    def _noise(self, prob, fits, scores, choose):
        """Select with the noise model of the selected model's residual, until it is stable.

        The noise model comes from the residual of the model the rule
        (``choose``) selects (the baseline unless an effect wins): a baseline
        residual that holds an effect is smooth and would pass for strongly
        coloured noise.  Scores are rescored (whitened) and the rule applied
        again while the selection changes; white noise leaves every score as
        it was.
        """
        def rescored(name):
            model = prob.noise_model(fits[name])
            if model is not None:
                for n in fits:
                    scores[n]["bic"], scores[n]["holdout_chi2"] = scores[n]["raw"]
                if not is_white(model):
                    prob.rescore(fits, scores, model)
                copy_twins(self._twin_map, fits, scores)
                compare_to_baseline(scores)
            return model

        sel, tried = choose(scores), []
        while sel.effect not in tried:
            tried.append(sel.effect)
            model = rescored(sel.effect)
            if model is None:
                return sel, model
            sel = choose(scores)
        if sel.effect != tried[-1]:           # a cycle: score under the chosen model's noise
            model = rescored(sel.effect)
        self._log(f"noise model from the {sel.effect} residual: "
                  + ", ".join(f"{c} rho {m['rho']:.2f}" for c, m in model.items()))
        return sel, model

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
        DiscoveryError
            (a ValueError) If a specimen has fewer than 3 measured values
            (then f, C_D0 and the effect parameter are not determined by its
            rows).
        """
        prob = self._steady_problem(list(rows), specimens, None)
        return prob.required_effect(self.candidate_names)

    # ------------------------------------------------------------------
    def _result(self) -> DiscoveryResult:
        fr = self.final_
        params = {k: {"estimate": v, "stderr": fr.stderr.get(k),
                      "stderr_robust": fr.stderr_robust.get(k)} for k, v in fr.parameters.items()}
        cands = [{"name": n, "score": s["holdout_chi2"], "delta_bic": s.get("delta_bic"),
                  "holdout_improvement": s.get("holdout_improvement"), "gap": s["gap"],
                  "parameters": s["parameters"],
                  "at_bound": [h["parameter"] for h in self.candidates_[n].at_bound]
                  if n in self.candidates_ else [],
                  **{k: s[k] for k in ("parent", "delta_bic_vs_parent",
                                       "holdout_improvement_vs_parent",
                                       "excess_removed_vs_parent",
                                       "predicted_chi2_drop", "screened_out", "twin_of",
                                       "note") if k in s},
                  **({"identifiable": False} if s.get("identifiable") is False else {})}
                 for n, s in self.scores_.items()]
        noise = self.noise_model_ or {c: {"sigma": v, "rho": None} for c, v in
                                      self.noise_floor_.items() if c not in ("all", "note")}
        syms = [e.symbol for e in candidate_effects(self.effect_)]
        return DiscoveryResult(
            effect=self.effect_, effects=self.effects_, verdict=self.verdict_,
            verdict_text=self.verdict_text_,
            hypothesis=self.hypothesis_, selected=self.selected_, adequacy=self.adequacy_,
            adequacy_rule=ADEQUACY_RULE, noise_model=noise,
            indistinguishable_from=self.indistinguishable_, equivalences=self.equivalences_,
            at_bound=self.at_bound_, parameters=params,
            effect_parameter=SEP.join(syms) if syms else None,
            calibration_shift=followup.calibration_shift(self),
            correlation=fr.correlation, gap_before=self.gap_before_, gap_after=self.gap_after_,
            gap_shrink=(self.gap_before_["all"] / self.gap_after_["all"]
                        if self.gap_after_["all"] > 0 else None),
            noise_floor=self.noise_floor_, gap_vs_truth=self.truth_gap_,
            holdout=self.holdout_, selection_rule=SELECTION_RULE, data=self.problem_.kind,
            candidates=cands, path=self.path_, localisation=self.localisation_,
            elapsed_s=self.elapsed_, correction=self.correction_)

    def suggest_experiment(self, **kw):
        """The next flight that best separates the hypotheses still open.

        The hypotheses are an equivalence class of the named effect, the
        candidates indistinguishable from it, or (when nothing is adequate)
        the best fitted models (:func:`~samara_ctrl.discovery.followup.hypotheses`).

        Parameters
        ----------
        **kw
            Passed to :func:`~samara_ctrl.discovery.experiment.suggest_experiment`
            (``psi_range``, ``cd0_factors``, ``durations``, ``channels``).

        Returns
        -------
        ExperimentSuggestion or None
            None when there is nothing to separate (one adequate effect, no
            equivalent or indistinguishable candidate).
        """
        with single_blas_thread():
            self.suggestion_ = followup.suggestion(self, **kw)
        self.result_.suggestion = None if self.suggestion_ is None else self.suggestion_.to_dict()
        return self.suggestion_

    def report(self) -> dict:
        """JSON-ready summary: :attr:`result_` as a dict.

        Keys ``effect``, ``verdict`` (one of the three verdicts), ``verdict_text``,
        ``adequacy``, ``noise_model``, ``hypothesis``, ``at_bound``, ``parameters``,
        ``gap_before``, ``gap_after``, ``candidates``, ``localisation`` and
        more (the fields of :class:`DiscoveryResult`).  ``at_bound`` lists
        the selected fit's parameters at a bound of the search range
        (``parameter``, ``estimate``, ``bound`` "lower"/"upper", ``limit``);
        each candidate's entry lists the names of its own.

        Returns
        -------
        dict
        """
        return self.result_.to_dict()

    def plot(self, fig=None, flight: int = 0):
        """Before/after overlay on held-out data: measured, baseline, augmented.

        Parameters
        ----------
        fig : matplotlib Figure, optional
            With one axis per channel; default a new figure.
        flight : int, optional
            Which flight to show (transient data; each is predicted while it
            is held out).  Steady data show every row.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from . import plotting
        if self.problem_.kind == "steady":
            return plotting.plot_steady(self, fig)
        return plotting.plot_transient(self, fig, flight)

    def plot_localisation(self, fig=None):
        """Where the recalibrated baseline misses: residual / noise RMS against time.

        One panel per channel, every flight overlaid, the three phases shaded and the
        +-1 noise band drawn; the legend gives each channel's RMS ratio and the title the
        worst equation of motion.  Steady data: the baseline bars of :meth:`plot`.

        Parameters
        ----------
        fig : matplotlib Figure, optional
            With one axis per channel; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from . import plotting
        if self.problem_.kind == "steady":
            return plotting.plot_steady(self, fig)
        return plotting.plot_localisation(self, fig)
