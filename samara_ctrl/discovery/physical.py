"""The physical sense of a selected effect, checked before it is named (issue #10).

A candidate can reproduce the measured outputs with a value its physics
does not allow in sense: a LEV gain below 1 fits a *lift loss* (a Prandtl
tip loss fits the LEV forms with ``k_lev`` 0.6-0.94 and a positive
inboard slope).  Its residual is at the noise, yet naming "LEV" would be a
confident wrong name.  Each registry entry may carry a
:attr:`~samara_ctrl.plant.effects.Effect.sense`; for ``"adds_lift"`` the
check is the ratio of the blade's out-of-plane aerodynamic force (the
model's ``loads``, component ``fz``) at the fitted model's trim with the
fitted values of the candidate's ``adds_lift`` entries over the same with
them neutral.  The quantity weights the spanwise forms as the blade does
(a LEV stronger inboard with ``k_lev`` slightly below 1 still adds lift).
The sense is violated when ``ratio + SENSE_Z * stderr < 1``, the standard
error from the sandwich covariance of the fit (delta method, central
differences).  The toolbox's one model supplies every number; nothing of
the equations is written here.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.plant.effects import SENSES

from .candidates import candidate_effects

__all__ = ["SENSE_Z", "sense_check", "sense_words", "sense_judgement"]

#: Standard errors by which the ratio must fall short of 1 to violate the sense.
SENSE_Z = 3.0


def _covariance(fit, syms):
    se = [fit.stderr_robust.get(s) or fit.stderr.get(s) or 0.0 for s in syms]
    c = np.diag(np.square(se))
    for i, a in enumerate(syms):
        for j, b in enumerate(syms):
            if i < j:
                r = fit.correlation.get(f"{a}~{b}", fit.correlation.get(f"{b}~{a}", 0.0)) or 0.0
                c[i, j] = c[j, i] = r * se[i] * se[j]
    return c


def _lift_ratio(prob, fit, group):
    """Out-of-plane blade force at the fitted trim, fitted / neutral, and its standard error."""
    from samara_ctrl.plant import trim
    from samara_ctrl.plant.model import get_model
    params = prob.augmented(fit)
    w = float(fit.parameters.get("w", 0.0))
    tr = trim(params, float(prob.data[0].psi), None, w, n_nodes=prob.n_nodes)
    loads = get_model(prob.n_nodes).loads
    syms = [e.symbol for e in group]
    neutral = params.replace(**{e.symbol: e.neutral for e in group}).vector()
    fz0 = float(loads(tr.x, tr.u, neutral)[1])

    def ratio(vals):
        p = params.replace(**dict(zip(syms, vals))).vector()
        return float(loads(tr.x, tr.u, p)[1]) / fz0

    v = np.array([float(fit.parameters[s]) for s in syms])
    r = ratio(v)
    grad = np.zeros(v.size)
    for i in range(v.size):
        h = 1e-6 * max(abs(v[i]), 1.0)
        up, dn = v.copy(), v.copy()
        up[i] += h
        dn[i] -= h
        grad[i] = (ratio(up) - ratio(dn)) / (2 * h)
    var = float(grad @ _covariance(fit, syms) @ grad)
    return r, math.sqrt(max(var, 0.0))


def sense_check(prob, fit, name: str) -> list:
    """The senses ``name``'s fit violates (``[]`` when it may be named).

    Parameters
    ----------
    prob : Problem
        The discovery problem (transient flights; steady rows are not
        checked and give ``[]``).
    fit : FitResult
        The candidate's fit on the estimation data.
    name : str
        The candidate (``"a+b"`` for several effects).

    Returns
    -------
    list of dict
        Per violated sense: ``sense``, ``effects``, ``quantity``, ``value``,
        ``stderr``, ``why``.
    """
    from samara_ctrl.plant import TrimError
    effs = [e for e in candidate_effects(name) if e.sense]
    if not effs or prob.kind != "transient":
        return []
    out = []
    for sense in dict.fromkeys(e.sense for e in effs):
        group = [e for e in effs if e.sense == sense]
        try:
            r, sd = _lift_ratio(prob, fit, group)
        except TrimError:                       # no trim of the fitted model: not judged
            continue
        if r + SENSE_Z * sd < 1.0:
            out.append({"sense": sense, "effects": [e.name for e in group],
                        "quantity": "out-of-plane blade force at the fitted trim, fitted / "
                                    "neutral " + ", ".join(e.symbol for e in group),
                        "value": r, "stderr": sd, "why": SENSES[sense]})
    return out


def sense_words(name: str, fit, off: list) -> str:
    """The sentence that says why ``name`` is not named although it fits.

    Parameters
    ----------
    name : str
        The candidate.
    fit : FitResult
        Its fit.
    off : list of dict
        :func:`sense_check` of it (non-empty).

    Returns
    -------
    str
    """
    parts = []
    for o in off:
        vals = ", ".join(f"{e.symbol} = {fit.parameters[e.symbol]:.3g}"
                         for e in candidate_effects(name) if e.name in o["effects"])
        parts.append(f"{'+'.join(o['effects'])} fits only with {vals} (out-of-plane blade "
                     f"force at trim {100 * (o['value'] - 1):+.1f} % +- "
                     f"{100 * o['stderr']:.1f} %), whereas {o['why']}")
    seen = "; ".join(dict.fromkeys(_SEEN[o["sense"]] for o in off))
    return "; ".join(parts) + f": no listed effect explains the data; {seen}"


#: What a violated sense shows about the data.
_SEEN = {"adds_lift": "the blade makes less lift than the model, an effect outside the library "
                      "(tip loss, a stall or a lift loss of another form?)"}


def sense_judgement(j: dict, name: str, fit, off: list, localisation: dict) -> dict:
    """The verdict when the selected model fits only against its physical sense.

    The verdict is ``unexplained`` (no listed effect explains the data), the
    effect ``none``, the candidate the ``hypothesis``, and ``where`` the
    baseline's worst channel, phase and equation.

    Parameters
    ----------
    j : dict
        :func:`~samara_ctrl.discovery.adequacy.judge` of the selection.
    name : str
        The selected candidate.
    fit : FitResult
        Its fit.
    off : list of dict
        :func:`sense_check` of it (non-empty).
    localisation : dict
        Where the recalibrated baseline misses
        (:func:`~samara_ctrl.discovery.adequacy.localise_flights`).

    Returns
    -------
    dict
        As ``j``.
    """
    where = {"channel": localisation["worst_channel"], "phase": localisation["worst_phase"],
             "equation": localisation["worst_equation"],
             "channels": [localisation["worst_channel"]]}
    fits_well = j["verdict"] == "explained"
    text = (f"unexplained: the best model, with {name}, "
            + ("leaves a held-out residual at the noise" if fits_well else
               "leaves structure in the held-out residual")
            + f", but {sense_words(name, fit, off)}; the baseline misses most in channel "
              f"{where['channel']}, phase '{where['phase']}', {where['equation']} equation")
    return {"verdict": "unexplained", "effect": "none", "hypothesis": name, "where": where,
            "text": text, "unphysical": off}
