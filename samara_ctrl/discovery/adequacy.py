"""Adequacy: is the chosen model's held-out residual consistent with the noise? (issue #10, item 1)

After the selection rule (:mod:`~samara_ctrl.discovery.selection`) has chosen
a model (an effect or the recalibrated baseline), its held-out residual is
prewhitened with the noise model (:mod:`~samara_ctrl.discovery.noise`) and
tested (:data:`ADEQUACY_RULE`):

* **chi2/N** overall and per channel against its sampling distribution: the
  ``1 - level`` point of chi2_N / N, widened for the noise level being
  estimated from the data (the squared MAD of second differences of ``n_s``
  samples has a relative variance of ``7.9 / n_s``, measured on white noise
  of 151 samples: the differences are correlated):
  ``threshold = 1 + sqrt((q - 1)^2 + z^2 7.9 / n_s)``;
* **whiteness** per channel: a Ljung-Box test of the whitened residual over
  ``lags`` lags; per phase the lag-1 autocorrelation and its z value.

Channel tests are at ``level / channels`` (Bonferroni).  Verdicts:
``explained`` (every test passes: the effect, or ``none``, is named),
``partially explained`` (some channels are at the noise, others keep
structure: the channel, phase and equation are named) and ``unexplained``
(no channel is at the noise).  Only an adequate model's effect is named;
otherwise the result's ``effect`` is ``none`` and the best candidate is
reported as a ``hypothesis``.  Steady rows: chi2/N against the given
sigma; with sigma profiled out adequacy cannot be judged from the residual
and the held-out comparison decides alone.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2 as chi2_dist
from scipy.stats import norm

from .noise import whiten
from .problem import EQUATIONS

__all__ = ["ADEQUACY_RULE", "chi2_threshold", "ljung_box", "transient_adequacy",
           "steady_adequacy", "judge", "VERDICTS", "localise_flights"]

#: The adequacy test, stated.
ADEQUACY_RULE = {"level": 0.01, "lags": 10, "sigma2_rel_var_per_sample": 7.9}
#: The three verdicts.
VERDICTS = ("explained", "partially explained", "unexplained")


def chi2_threshold(n: int, n_sigma=None, level: float = ADEQUACY_RULE["level"]) -> float:
    """Upper ``1 - level`` point of chi2/N for ``n`` samples (see the module docstring).

    Parameters
    ----------
    n : int
        Number of whitened residuals.
    n_sigma : int, optional
        Samples the noise level was estimated from (None: sigma known).
    level : float, optional
        One-sided test level.

    Returns
    -------
    float
    """
    q = float(chi2_dist.ppf(1.0 - level, max(n, 1))) / max(n, 1)
    widen = 0.0
    if n_sigma:
        widen = norm.ppf(1.0 - level) ** 2 * ADEQUACY_RULE["sigma2_rel_var_per_sample"] / n_sigma
    return 1.0 + math.sqrt((q - 1.0) ** 2 + widen)


def _acf(segments, k):
    num = sum(float(u[k:] @ u[:-k]) for u in segments if u.size > k)
    den = sum(float(u @ u) for u in segments)
    return num / den if den > 0 else 0.0


def ljung_box(segments, lags: int = ADEQUACY_RULE["lags"]) -> tuple:
    """Ljung-Box statistic and p-value of whitened residual segments (pooled).

    Parameters
    ----------
    segments : list of ndarray
        Contiguous whitened residuals (one per flight).
    lags : int, optional
        Number of lags.

    Returns
    -------
    tuple
        ``(Q, p, lag1)``.
    """
    n = sum(u.size for u in segments)
    r = [_acf(segments, k) for k in range(1, lags + 1)]
    q = n * (n + 2) * sum(rk * rk / max(n - k, 1) for k, rk in enumerate(r, 1))
    return float(q), float(chi2_dist.sf(q, lags)), float(r[0])


def _heldout_whitened(prob, name, fit, model):
    """Per flight ``{channel: u}`` whitened held-out residuals, and columns projected out.

    With the all-data fit's design (flights held out whole, the same samples
    trained on and tested), each held-out flight's whitened residual is
    projected off the whitened directions its predictions move along with
    the fitted global values (and its own initial states, refitted on it):
    an estimate from the other flights is off by its sampling error, which
    shows as a smooth, correlated residual that is not structure (AR(1)
    noise with rho near 1 makes that error several times the white-noise
    standard error).  Without a design nothing is projected.
    """
    D = getattr(fit, "design", None)
    same = D is not None and all(np.array_equal(a, b) for a, b in zip(prob.train, prob.test))
    out, start = [], 0
    for k, (rr, fd, m) in enumerate(zip(prob.predictions[name], prob.data, prob.test)):
        chans = [c for c in fd.channels if c in rr]
        us = {c: whiten(rr[c], fd.sigma[c], model[c]["rho"])[m] for c in chans}
        p = 0
        if same and D["rows"][k] == sum(u.size for u in us.values()):
            Jk = D["J"][start:start + D["rows"][k]]
            cols = [j for j in range(Jk.shape[1]) if j < D["ng"] or np.any(Jk[:, j] != 0.0)]
            off, blocks = 0, []
            for c in chans:
                nc, s2, rho = us[c].size, fd.sigma[c], model[c]["rho"]
                blocks.append(np.column_stack([whiten(Jk[off:off + nc, j] * s2, s2, rho)
                                               for j in cols]))
                off += nc
            G = np.vstack(blocks)
            u = np.concatenate([us[c] for c in chans])
            coef, _, p, _ = np.linalg.lstsq(G, u, rcond=1e-10)
            u = u - G @ coef
            off = 0
            for c in chans:
                us[c], off = u[off:off + us[c].size], off + us[c].size
        if D is not None:
            start += D["rows"][k]
        out.append((us, int(p), sum(u.size for u in us.values())))
    return out


def transient_adequacy(prob, name: str, model: dict, rule: dict = ADEQUACY_RULE,
                       fit=None) -> dict:
    """The adequacy test of ``name``'s held-out residual on flights.

    Parameters
    ----------
    prob : TransientProblem
        After :meth:`~TransientProblem.score` of ``name`` (its predictions).
    name : str
        The chosen model.
    model : dict
        The noise model (:func:`~samara_ctrl.discovery.noise.ar1_noise_model`).
    rule : dict, optional
        Default :data:`ADEQUACY_RULE`.
    fit : FitResult, optional
        ``name``'s all-data fit: with its design, each held-out flight's
        residual is projected off the directions of the fitted values (their
        sampling error is not structure) and chi2/N counts the freedoms
        lost (``projected`` in the result gives the number per flight).

    Returns
    -------
    dict
        ``judged``, ``adequate``, ``chi2_per_n``, ``threshold``, ``n``,
        ``level``, ``projected`` and per channel ``chi2_per_n``,
        ``threshold``, ``ljung_box_q``, ``p_value``, ``lag1``, ``white``,
        ``adequate`` and ``phases`` (``chi2_per_n``, ``lag1``, ``z``).
    """
    from .transient import PHASES
    white = _heldout_whitened(prob, name, fit, model)
    per = {}
    for (us, p, nk), fd, m in zip(white, prob.data, prob.test):
        tt = (fd.t - fd.t[0])[m]
        keep = 1.0 - p / max(nk, 1)               # expected share of chi2 left per sample
        for c, u in us.items():
            per.setdefault(c, []).append((u, tt, fd.t.size - 2, keep))
    lvl = rule["level"] / max(len(per), 1)
    channels = {}
    for c, segs in per.items():
        us = [u for u, _, _, _ in segs]
        n = sum(u.size * kp for u, _, _, kp in segs)
        x = sum(float(u @ u) for u in us) / n
        thr = chi2_threshold(int(round(n)), sum(s for _, _, s, _ in segs), lvl)
        q, p, lag1 = ljung_box(us, rule["lags"])
        phases = {}
        for label, a, b in PHASES:
            ps = [u[(tt >= a) & (tt < b)] for u, tt, _, _ in segs]
            npz = sum(u.size for u in ps)
            if npz > 2:
                r1 = _acf(ps, 1)
                phases[label] = {"chi2_per_n": sum(float(u @ u) for u in ps) / npz,
                                 "lag1": r1, "z": r1 * math.sqrt(npz)}
        channels[c] = {"chi2_per_n": x, "threshold": thr, "ljung_box_q": q, "p_value": p,
                       "lag1": lag1, "white": p > lvl, "adequate": x <= thr and p > lvl,
                       "phases": phases}
    n_all = sum(u.size * kp for segs in per.values() for u, _, _, kp in segs)
    x_all = sum(float(u @ u) for segs in per.values() for u, _, _, _ in segs) / n_all
    thr_all = chi2_threshold(int(round(n_all)), sum(s for segs in per.values()
                                                    for _, _, s, _ in segs), rule["level"])
    projected = [p for _, p, _ in white]
    return {"judged": True, "model": name, "adequate": x_all <= thr_all and
            all(ch["adequate"] for ch in channels.values()), "chi2_per_n": x_all,
            "threshold": thr_all, "n": int(round(n_all)), "level": rule["level"],
            "projected": projected,
            "test": "held-out residual, prewhitened with the noise model"
                    + (", each flight's projected off the directions of the fitted values "
                       "(their sampling error is not structure)" if any(projected) else "")
                    + ": chi2/N against the "
                    f"{100 * (1 - rule['level']):.0f} % point of chi2_N/N (widened for the "
                    f"estimated noise level); Ljung-Box over {rule['lags']} lags per channel "
                    f"(channel tests at level {rule['level']:g}/{len(per)})",
            "channels": channels}


def steady_adequacy(prob, name: str, rule: dict = ADEQUACY_RULE) -> dict:
    """The adequacy test of ``name``'s held-out relative errors on steady rows.

    Parameters
    ----------
    prob : SteadyProblem
        After :meth:`~SteadyProblem.score` of ``name``.
    name : str
        The chosen model.
    rule : dict, optional
        Default :data:`ADEQUACY_RULE`.

    Returns
    -------
    dict
        As :func:`transient_adequacy` without whiteness; ``judged`` False
        (and a ``note``) when sigma is profiled out.
    """
    from .equilibria import STEADY_CHANNELS
    if not prob.known_sigma:
        return {"judged": False, "model": name, "adequate": None, "chi2_per_n": None,
                "threshold": None, "level": rule["level"], "channels": {},
                "note": "sigma is profiled out: adequacy cannot be judged from the residual "
                        "alone; the held-out comparison decides"}
    std = getattr(prob, "heldout_standardised", {}).get(name)
    # held-out errors over their predictive spread (noise and the fit's own uncertainty at
    # that row) where available (one specimen), else over the noise alone
    z = std if std is not None else prob.heldout_relative[name] / np.asarray(prob.sigma)
    cols = [k for k in range(len(STEADY_CHANNELS)) if np.isfinite(z[:, k]).any()]
    lvl = rule["level"] / max(len(cols), 1)
    channels = {}
    for k in cols:
        v = z[np.isfinite(z[:, k]), k]
        thr = chi2_threshold(v.size, None, lvl)
        x = float(v @ v) / v.size
        channels[STEADY_CHANNELS[k]] = {"chi2_per_n": x, "threshold": thr, "white": None,
                                        "adequate": x <= thr, "phases": {}}
    v = z[np.isfinite(z)]
    thr = chi2_threshold(v.size, None, rule["level"])
    x = float(v @ v) / v.size
    return {"judged": True, "model": name, "chi2_per_n": x, "threshold": thr, "n": int(v.size),
            "level": rule["level"], "adequate": x <= thr and all(
                ch["adequate"] for ch in channels.values()),
            "test": "held-out relative errors / their predictive spread (given sigma and the "
                    "training fit's uncertainty at the row): chi2/N against the "
                    f"{100 * (1 - rule['level']):.0f} % point of chi2_N/N", "channels": channels}


def localise_flights(prob, fit) -> dict:
    """Baseline residual / noise RMS by channel, phase and equation (training samples).

    Parameters
    ----------
    prob : TransientProblem
        The flights.
    fit : FitResult
        The recalibrated baseline.

    Returns
    -------
    dict
        ``unit``, ``channels``, ``phases``, ``equations``, ``worst_channel``,
        ``worst_phase``, ``worst_equation``.
    """
    from .problem import equation_summary
    from .transient import PHASES
    masks = prob.train
    res = prob.residuals(fit)
    prob.localisation_residuals = res
    chan = {}
    for rr, fd, m in zip(res, prob.data, masks):
        for c, r in rr.items():
            chan.setdefault(c, []).append(r[m] / fd.sigma[c])
    channels = {c: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for c, v in chan.items()}
    phases = {}
    for label, a, b in PHASES:
        vals = []
        for rr, fd, m in zip(res, prob.data, masks):
            tt = fd.t - fd.t[0]
            sel = m & (tt >= a) & (tt < b)
            for c, r in rr.items():
                vals.append(r[sel] / fd.sigma[c])
        v = np.concatenate(vals) if vals else np.array([])
        phases[label] = float(np.sqrt(np.mean(v ** 2))) if v.size else None
    equations, worst = equation_summary(channels)
    return {"unit": "RMS of the baseline residual / noise RMS (1 = at the noise floor)",
            "channels": channels, "phases": phases, "equations": equations,
            "worst_channel": max(channels, key=channels.get),
            "worst_phase": max((p for p in phases if phases[p] is not None),
                               key=lambda p: phases[p]),
            "worst_equation": worst}


def _equation(c):
    return next((e for e, cs in EQUATIONS.items() if c in cs), "?")


def _hypothesis(sel, scores):
    if sel.effect != "none":
        return sel.effect
    ok = [n for n, s in scores.items() if n != "none" and s.get("holdout_improvement")
          is not None and s["holdout_improvement"] > 0]
    return min(ok, key=lambda n: scores[n]["holdout_chi2"]) if ok else None


def judge(sel, adequacy: dict, scores: dict) -> dict:
    """The verdict: which of :data:`VERDICTS`, its sentence, the named effect and hypothesis.

    Parameters
    ----------
    sel : Selection
        The selection rule's outcome.
    adequacy : dict
        :func:`transient_adequacy` or :func:`steady_adequacy` of ``sel.effect``.
    scores : dict
        Scores by candidate (after :func:`~.selection.compare_to_baseline`).

    Returns
    -------
    dict
        ``verdict``, ``text``, ``effect`` (named only when adequate, else
        ``"none"``), ``hypothesis`` (the best candidate when not named) and
        ``where`` (channel, phase, equation of the remaining structure).
    """
    who = "the recalibrated baseline" if sel.effect == "none" else f"the model with {sel.effect}"
    if not adequacy["judged"]:
        return {"verdict": "explained", "effect": sel.effect, "hypothesis": None, "where": None,
                "text": f"explained by the held-out comparison: {sel.verdict} ({adequacy['note']})"}
    x, thr = adequacy["chi2_per_n"], adequacy["threshold"]
    ch = adequacy["channels"]
    if adequacy["adequate"]:
        white = ", white in every channel" if any(c["white"] is not None for c in ch.values()) \
            else ""
        return {"verdict": "explained", "effect": sel.effect, "hypothesis": None, "where": None,
                "text": f"explained: {sel.verdict}; the held-out residual of {who} is at the "
                        f"noise (chi2/N {x:.3g} <= {thr:.3g}{white})"}
    bad = [c for c, v in ch.items() if not v["adequate"]] or \
        [max(ch, key=lambda c: ch[c]["chi2_per_n"] / ch[c]["threshold"])]
    worst = max(bad, key=lambda c: ch[c]["chi2_per_n"] / ch[c]["threshold"])
    w = ch[worst]
    phase = max(w["phases"], key=lambda p: w["phases"][p]["chi2_per_n"]) if w["phases"] else None
    verdict = "partially explained" if len(bad) < len(ch) else "unexplained"
    where = {"channel": worst, "phase": phase, "equation": _equation(worst), "channels": bad}
    seen = f"chi2/N {w['chi2_per_n']:.3g} against {w['threshold']:.3g}"
    if w["white"] is False:
        seen += f", not white: Ljung-Box p = {w['p_value']:.1e}, lag-1 {w['lag1']:+.2f}"
    hyp = _hypothesis(sel, scores)
    text = (f"{verdict}: the held-out residual of {who} is {math.sqrt(x):.2g}x the noise RMS "
            f"(chi2/N {x:.3g} against {thr:.3g}); structure remains in {', '.join(bad)}, "
            f"worst in channel {worst} ({seen})" + (f", phase '{phase}'" if phase else "")
            + f", {where['equation']} equation")
    good = [c for c in ch if c not in bad]
    if good:
        text += f"; {', '.join(good)} at the noise"
    if hyp is not None:
        s = scores[hyp]
        text += (f"; best hypothesis {hyp} (held-out chi2 {100 * s['holdout_improvement']:.0f} % "
                 f"below the baseline's, delta BIC {s['delta_bic']:.0f}) is not named: "
                 + ("it fails the selection rule" if hyp != sel.effect else
                    "it beats the baseline on held-out data and BIC but leaves this structure"))
    else:
        text += "; no candidate reduces it"
    return {"verdict": verdict, "effect": "none", "hypothesis": hyp, "where": where, "text": text}
