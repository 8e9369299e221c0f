"""Forward selection's screening: which candidate additions get a full fit (issue #10).

Each stage fits in full only the :data:`SCREEN_KEEP` additions the score test
(:func:`~samara_ctrl.discovery.structure.screen`) ranks best; an addition that
imitates another exactly is scored as its twin instead of being fitted.
"""

from __future__ import annotations

from .candidates import combine

__all__ = ["SCREEN_KEEP", "SCREEN_KEEP_ADDED", "SCREEN_MIN_DROP", "screened", "copy_twins"]

#: Candidates fitted in full at the first stage, the best by the score test, and at
#: each later stage (adding to a model that already explains most of the misfit) ...
SCREEN_KEEP, SCREEN_KEEP_ADDED = 4, 3
#: ... among those whose predicted chi2 drop is at least this (the BIC
#: penalty of one parameter is ln n, about 7.5 for 1,800 samples).
SCREEN_MIN_DROP = 1.0


def screened(prob, fit, names, scores, parent="none", log=None):
    """The candidates worth a full fit at ``fit`` (score test; all of them for steady rows).

    An addition exactly equivalent to an earlier one (a v0 bias and an updraft) is not
    fitted again: it gets its twin's scores, as it predicts the same.
    """
    if prob.kind != "transient" or len(names) <= SCREEN_KEEP:
        return list(names), {}
    sc = prob.screen(fit, names)
    drop, dup = sc["drop"], sc["duplicates"]
    n_keep = SCREEN_KEEP if parent == "none" else SCREEN_KEEP_ADDED
    keep = sorted((n for n in names if drop[n] >= SCREEN_MIN_DROP and n not in dup),
                  key=lambda n: -drop[n])[:n_keep]
    twins = {combine(parent, n): combine(parent, t) for n, t in dup.items() if t in keep}
    for n in names:
        if n in keep or combine(parent, n) in twins:
            continue
        why = (f"screened out with {dup[n]}, which it imitates exactly here" if n in dup else
               f"screened out: adding {n} to {parent} would lower chi2 by {drop[n]:.3g} "
               f"(score test), less than the {n_keep} best")
        scores[combine(parent, n)] = {"identifiable": True, "screened_out": True, "bic": None,
                                      "holdout_chi2": None, "gap": None, "parameters": None,
                                      "predicted_chi2_drop": drop[n], "note": why}
    if log:
        log(f"  screened ({parent}): " + ", ".join(
            f"{n} {drop[n]:.3g}" + (f" (= {dup[n]})" if n in dup else "")
            for n in sorted(drop, key=lambda n: -drop[n])))
    return keep, twins


def copy_twins(twins, fits, scores):
    """Scores of exact equivalents, copied from the fitted twin (marked as such).

    Parameters
    ----------
    twins : dict
        ``{model: fitted twin model}`` (:func:`screened`).
    fits : dict
        Fitted models.
    scores : dict
        Scores by model, updated.
    """
    for n, t in twins.items():
        if t in scores and t in fits:
            scores[n] = {**scores[t], "twin_of": t,
                         "note": f"predicts exactly what {t} predicts here (equivalent); "
                                 f"scored as {t}"}
