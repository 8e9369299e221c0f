"""Selection: the stated rule that names an effect, or ``none``.

A candidate must improve on the recalibrated baseline on BOTH criteria: the
information criterion (``BIC = chi2 + k ln n``, or ``n ln(RSS/n) + k ln n``
with the noise level profiled) by less than ``delta_bic_max``, and the
held-out chi2 by more than ``holdout_improvement_min`` (relative).  Of the
qualifying candidates the one with the lowest held-out chi2 is named; the
others within ``indistinguishable_within`` (held-out chi2, relative) or
``indistinguishable_bic`` (BIC, less than "strong" evidence on the
Kass-Raftery scale) are reported as indistinguishable from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["SELECTION_RULE", "Selection", "compare_to_baseline", "select", "select_added",
           "bic", "bic_profiled", "at_bound_caution"]

#: The selection rule, stated: a candidate must improve BOTH criteria.
#: Two qualifying candidates are reported as indistinguishable when their
#: held-out chi2 are within ``indistinguishable_within`` (relative) or their
#: BIC within ``indistinguishable_bic`` (less than "strong" evidence on the
#: Kass-Raftery scale).
SELECTION_RULE = {"delta_bic_max": -10.0, "holdout_improvement_min": 0.25,
                  "indistinguishable_within": 0.10, "indistinguishable_bic": 6.0,
                  "added_excess_min": 0.25}


def bic(chi2: float, k: int, n: int) -> float:
    """BIC with a known noise level: ``chi2 + k ln n``.

    Parameters
    ----------
    chi2 : float
        Sum of squared normalised residuals.
    k : int
        Number of fitted values.
    n : int
        Number of residuals.

    Returns
    -------
    float
    """
    return chi2 + k * math.log(max(n, 1))


def bic_profiled(rss: float, k: int, n: int) -> float:
    """BIC with the noise level profiled out: ``n ln(RSS / n) + k ln n``.

    Parameters
    ----------
    rss : float
        Residual sum of squares.
    k : int
        Number of fitted values.
    n : int
        Number of residuals.

    Returns
    -------
    float
    """
    return n * math.log(max(rss, 1e-300) / n) + k * math.log(n)


@dataclass
class Selection:
    """The outcome of the rule.

    Attributes
    ----------
    effect : str
        The named effect, or ``"none"``.
    indistinguishable : list of str
        Qualifying candidates the data cannot tell apart from ``effect``.
    verdict : str
        The outcome in words.
    """

    effect: str
    indistinguishable: list = field(default_factory=list)
    verdict: str = ""


#: Held-out chi2 within this (relative) are a tie: equivalent effects predict the same
#: (their fits differ only by the optimiser tolerance and the one-step folds).
_TIE = 1e-3


def _ranked(ok: list, scores: dict) -> list:
    """``ok`` by held-out chi2; exact ties (equivalent effects) in the registry's order."""
    from samara_ctrl.plant.effects import EFFECT_NAMES
    from .candidates import SEP
    ok = sorted(ok, key=lambda n: scores[n]["holdout_chi2"])
    if len(ok) > 1:
        best = scores[ok[0]]["holdout_chi2"]
        tied = [n for n in ok if scores[n]["holdout_chi2"] <= best * (1 + _TIE)]
        first = min(tied, key=lambda n: [EFFECT_NAMES.index(e) for e in n.split(SEP)])
        ok.remove(first)
        ok.insert(0, first)
    return ok


def compare_to_baseline(scores: dict) -> None:
    """Add ``delta_bic`` and ``holdout_improvement`` (against ``none``) to every score.

    Parameters
    ----------
    scores : dict
        Per candidate: ``bic``, ``holdout_chi2`` (and ``identifiable``);
        updated in place (None for a candidate that is not identifiable).
    """
    b = scores["none"]
    for sc in scores.values():
        if sc.get("identifiable", True) and sc.get("bic") is not None:
            sc["delta_bic"] = sc["bic"] - b["bic"]
            sc["holdout_improvement"] = (1.0 - sc["holdout_chi2"] / b["holdout_chi2"]
                                         if b["holdout_chi2"] > 0 else 0.0)
        else:
            sc["delta_bic"] = sc["holdout_improvement"] = None


def select(scores: dict, rule: dict = SELECTION_RULE) -> Selection:
    """Apply the rule to scores compared with the baseline.

    Parameters
    ----------
    scores : dict
        As after :func:`compare_to_baseline`.
    rule : dict, optional
        Default :data:`SELECTION_RULE`.

    Returns
    -------
    Selection
    """
    ok = [n for n, s in scores.items() if n != "none" and s.get("delta_bic") is not None
          and s["delta_bic"] < rule["delta_bic_max"]
          and s["holdout_improvement"] > rule["holdout_improvement_min"]]
    ok = _ranked(ok, scores)
    effect = ok[0] if ok else "none"
    same = []
    if len(ok) >= 2:
        best, b = scores[ok[0]]["holdout_chi2"], scores[ok[0]]["bic"]
        same = [n for n in ok[1:]
                if scores[n]["holdout_chi2"] <= best * (1 + rule["indistinguishable_within"])
                or abs(scores[n]["bic"] - b) < rule["indistinguishable_bic"]]
    weak = [n for n, s in scores.items() if n != "none" and n not in ok
            and s.get("delta_bic") is not None
            and (s["delta_bic"] < 0 or s["holdout_improvement"] > 0.02)]
    return Selection(effect, same, _verdict(ok, weak, same, rule))


def select_added(scores: dict, parent: str, names: list, rule: dict = SELECTION_RULE) -> Selection:
    """Forward selection: the rule applied to models that add one effect to ``parent``.

    A model ``parent+e`` qualifies when it beats ``parent`` on both criteria
    and the baseline as well.  Against the parent: BIC lower by more than
    ``-delta_bic_max``, and the held-out chi2 lower by more than
    ``added_excess_min`` of the parent's *excess* over the noise (its
    held-out chi2 minus the number of held-out values, the part a right model
    removes) and by more than ``-delta_bic_max``.  (A relative improvement of
    the whole chi2, the first stage's test, would demand of a second effect
    more than the first left: after a first effect explains most of the
    misfit the noise dominates the chi2.)  Forward selection is entered only
    when the parent fails the adequacy test.
    The comparison with the parent is stored in each score
    (``delta_bic_vs_parent``, ``holdout_improvement_vs_parent``).

    Parameters
    ----------
    scores : dict
        As after :func:`compare_to_baseline`.
    parent : str
        The model selected so far.
    names : list of str
        The scored models that add one effect to it.
    rule : dict, optional
        Default :data:`SELECTION_RULE`.

    Returns
    -------
    Selection
        ``effect`` is the best qualifying model, or ``parent`` if none.
    """
    p = scores[parent]
    ok = []
    for n in names:
        s = scores[n]
        if s.get("bic") is None:
            continue
        s["parent"] = parent
        s["delta_bic_vs_parent"] = s["bic"] - p["bic"]
        s["holdout_improvement_vs_parent"] = (1.0 - s["holdout_chi2"] / p["holdout_chi2"]
                                              if p["holdout_chi2"] > 0 else 0.0)
        gain = p["holdout_chi2"] - s["holdout_chi2"]
        excess = max(p["holdout_chi2"] - p.get("holdout_n", 0), 0.0)
        s["excess_removed_vs_parent"] = gain / excess if excess > 0 else 0.0
        if (s["delta_bic_vs_parent"] < rule["delta_bic_max"]
                and gain > rule["added_excess_min"] * excess and gain > -rule["delta_bic_max"]
                and s["delta_bic"] < rule["delta_bic_max"]
                and s["holdout_improvement"] > rule["holdout_improvement_min"]):
            ok.append(n)
    ok = _ranked(ok, scores)
    if not ok:
        return Selection(parent, [], f"{parent} beats the baseline on held-out data and BIC; "
                                     f"adding a further effect does not improve on it by the "
                                     f"stated margins")
    best, b = scores[ok[0]]["holdout_chi2"], scores[ok[0]]["bic"]
    same = [n for n in ok[1:]
            if scores[n]["holdout_chi2"] <= best * (1 + rule["indistinguishable_within"])
            or abs(scores[n]["bic"] - b) < rule["indistinguishable_bic"]]
    s = scores[ok[0]]
    msg = (f"{ok[0]} beats the baseline, and {parent} alone (held-out chi2 "
           f"{100 * s['holdout_improvement_vs_parent']:.0f} % lower, "
           f"{100 * s['excess_removed_vs_parent']:.0f} % of its excess over the noise "
           f"removed, delta BIC {s['delta_bic_vs_parent']:.0f}), on held-out data and BIC")
    if same:
        msg += f"; cannot be told apart from {', '.join(same)} on this data"
    return Selection(ok[0], same, msg)


def _verdict(ok, weak, same, rule):
    if ok:
        msg = f"{ok[0]} beats the baseline on held-out data and BIC"
        if same:
            msg += (f"; cannot be told apart from {', '.join(same)} on "
                    f"this data (held-out chi2 within "
                    f"{100 * rule['indistinguishable_within']:.0f} % or BIC within "
                    f"{rule['indistinguishable_bic']:g})")
        return msg
    if weak:
        return (f"no effect confirmed; {', '.join(weak)} improve(s) the fit a little but not "
                f"by the stated margins")
    return "no effect: no candidate improves on the recalibrated baseline"


def at_bound_caution(hits: list) -> str:
    """Words appended to the verdict when the selected fit ends at a bound ("" if none).

    Parameters
    ----------
    hits : list of dict
        :func:`~samara_ctrl.discovery.candidates.bound_hits` of the selected fit.

    Returns
    -------
    str
    """
    if not hits:
        return ""
    what = ", ".join(f"{h['parameter']} = {h['estimate']:.4g} (its {h['bound']} bound "
                     f"{h['limit']:g})" for h in hits)
    return (f"; caution: estimate(s) at a bound of the search range: {what}; "
            f"the data ask for more than the model allows there (wrong units, "
            f"wrong specimen or missing physics?), so these are not "
            f"measurements")
