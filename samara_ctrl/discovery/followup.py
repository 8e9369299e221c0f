"""What discovery does after its verdict when it cannot name an effect (issue #10, items 4, 6).

* :func:`correction` -- when the verdict is not ``explained``, a sparse
  correction of the equation the adequacy test (or the localisation) names,
  on top of the selected model (:func:`~samara_ctrl.discovery.sparse.sparse_correction`):
  reported as a hypothesis with uncertainty, never as a named effect.
* :func:`hypotheses` and :func:`suggestion` -- the models to tell apart
  (an equivalence class, indistinguishable candidates, or the best fitted
  models when nothing is adequate) and the flight that separates them best
  (:func:`~samara_ctrl.discovery.experiment.suggest_experiment`).
"""

from __future__ import annotations

__all__ = ["correction", "hypotheses", "suggestion", "calibration_shift", "MAX_HYPOTHESES"]

#: At most this many hypotheses are handed to the experiment design.
MAX_HYPOTHESES = 3


def correction(d):
    """Sparse correction of the named equation for a fitted :class:`Discovery` (or None).

    Parameters
    ----------
    d : Discovery
        After :meth:`~Discovery.fit` on flights.

    Returns
    -------
    dict or None
        The :class:`~samara_ctrl.discovery.sparse.SparseCorrection` as a dict
        of the equation whose correction leaves the smallest residual (each
        of pitch, yaw and heave is tried: a missing moment in one shows in
        the channels of all), with ``on_top_of`` (the
        model it corrects) and ``tried`` (each equation's residual and
        terms; an equation whose refit leaves the model's domain is listed with its
        ``error``); only ``on_top_of`` and ``error`` when no equation could be
        corrected (the verdict stands either way); None when the verdict is
        ``explained`` or the data are steady.
    """
    from .problem import EQUATIONS, DiscoveryError
    from .sparse import sparse_correction
    prob = d.problem_
    if prob.kind != "transient" or d.verdict_ == "explained":
        return None
    # a missing force or moment shows in every channel it drives, not only in its own
    # equation's: correct each equation and keep the one that removes the most structure
    equations = list(EQUATIONS)
    model = d.selected_
    params = prob.augmented(d.candidates_[model])
    flights = [fd.flight for fd in prob.data]
    tried, failed = {}, {}
    for eq in equations:      # a follow-up hypothesis: its failure never stops the verdict
        try:
            tried[eq] = sparse_correction(flights, params, eq)
        except DiscoveryError as exc:
            failed[eq] = str(exc)
    if not tried:
        return {"on_top_of": model, "error": "; ".join(f"{eq}: {m}" for eq, m in failed.items())}
    best = min(tried, key=lambda eq: tried[eq].residual_rms_after)
    out = tried[best].to_dict()
    out["on_top_of"] = model
    out["tried"] = {eq: {"residual_rms_after": r.residual_rms_after, "selected": r.selected}
                    for eq, r in tried.items()}
    out["tried"].update({eq: {"error": m} for eq, m in failed.items()})
    return out


def hypotheses(d) -> list:
    """The models a next flight should tell apart (names of fitted candidates).

    Parameters
    ----------
    d : Discovery
        After :meth:`~Discovery.fit`.

    Returns
    -------
    list of str
        An equivalence class of the named effect, else the named effect and
        those indistinguishable from it, else (nothing adequate) the best
        fitted models by held-out chi2; empty when there is nothing to separate.
    """
    from .candidates import SEP, candidate_effects
    named = d.effect_ if d.effect_ != "none" else d.hypothesis_
    out = []
    if named:
        out.append(named)
        parts = [e.name for e in candidate_effects(named)]
        for q in d.equivalences_:
            a, b = q["effects"]
            out.append(SEP.join(b if p == a else p for p in parts))
        out += list(d.indistinguishable_)
    if d.verdict_ != "explained":
        ranked = sorted((n for n, s in d.scores_.items() if n in d.candidates_
                         and s.get("holdout_chi2") is not None),
                        key=lambda n: d.scores_[n]["holdout_chi2"])
        out += ranked
    seen = []
    for n in out:
        if n not in seen and (n in d.candidates_ or n in d.scores_):
            seen.append(n)
    return seen[:MAX_HYPOTHESES] if len(seen) >= 2 else []


def suggestion(d, **kw):
    """The next flight for a fitted :class:`Discovery`, or None if nothing needs separating.

    Parameters
    ----------
    d : Discovery
        After :meth:`~Discovery.fit` on flights.
    **kw
        Passed to :func:`~samara_ctrl.discovery.experiment.suggest_experiment`.

    Returns
    -------
    ExperimentSuggestion or None
    """
    from .candidates import SEP, candidate_effects
    from .experiment import suggest_experiment
    names = hypotheses(d)
    if not names or d.problem_.kind != "transient":
        return None
    hyps = []
    for n in names:
        fit = d.candidates_.get(n)
        if fit is None:                     # an equivalent never fitted: its partner's values
            continue
        hyps.append({"name": n, "values": dict(fit.parameters)})
    for q in d.equivalences_:              # the equivalent model, with the partner's size
        a, b = q["effects"]
        have = {h["name"] for h in hyps}
        for h in list(hyps):
            parts = [e.name for e in candidate_effects(h["name"])]
            if a in parts:
                alt = SEP.join(b if p == a else p for p in parts)
                if alt in have:
                    continue
                vals = dict(h["values"])
                vals[tunable_symbol(b)] = vals.pop(tunable_symbol(a))
                hyps.append({"name": alt, "values": vals})
                have.add(alt)
    if len(hyps) < 2:
        return None
    measured = sorted(d.problem_.measured)
    noise = {c: m["sigma"] for c, m in (d.noise_model_ or {}).items() if c in measured}
    return suggest_experiment(d.base, hyps[:MAX_HYPOTHESES], noise, measured=measured, **kw)


def tunable_symbol(name: str) -> str:
    """The model symbol of effect ``name``.

    Parameters
    ----------
    name : str
        Effect name.

    Returns
    -------
    str
    """
    from samara_ctrl.plant.effects import EFFECTS
    return EFFECTS[name].symbol


def calibration_shift(d) -> dict:
    """How ``f`` and ``C_D0`` move from the baseline to the selected (or best) model.

    Calibration and discrepancy are confounded: a missing effect is partly
    absorbed by the recalibrated tunables, which move back when it is added.

    Parameters
    ----------
    d : Discovery
        After :meth:`~Discovery.fit`.

    Returns
    -------
    dict
        ``model`` and per tunable ``baseline``, ``with_effects``, ``change``,
        ``relative_change`` and ``change_in_stderr`` (robust standard error
        where computed); empty when no model has effects.
    """
    about = d.effect_ if d.effect_ != "none" else d.hypothesis_
    if about is None or about not in d.candidates_:
        return {}
    b, a = d.baseline_, d.candidates_[about]
    out = {"model": about}
    for k in ("f", "cd0"):
        if k not in b.parameters or k not in a.parameters:
            continue
        se = a.stderr_robust.get(k) or a.stderr.get(k)
        delta = a.parameters[k] - b.parameters[k]
        out[k] = {"baseline": b.parameters[k], "with_effects": a.parameters[k],
                  "change": delta, "relative_change": delta / b.parameters[k],
                  "change_in_stderr": delta / se if se else None}
    return out
