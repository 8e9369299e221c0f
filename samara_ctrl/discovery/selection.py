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

__all__ = ["SELECTION_RULE", "Selection", "compare_to_baseline", "select", "bic",
           "bic_profiled", "at_bound_caution"]

#: The selection rule, stated: a candidate must improve BOTH criteria.
#: Two qualifying candidates are reported as indistinguishable when their
#: held-out chi2 are within ``indistinguishable_within`` (relative) or their
#: BIC within ``indistinguishable_bic`` (less than "strong" evidence on the
#: Kass-Raftery scale).
SELECTION_RULE = {"delta_bic_max": -10.0, "holdout_improvement_min": 0.25,
                  "indistinguishable_within": 0.10, "indistinguishable_bic": 6.0}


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
        if sc.get("identifiable", True):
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
    ok.sort(key=lambda n: scores[n]["holdout_chi2"])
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
