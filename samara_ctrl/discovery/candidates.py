"""The candidate effects, as views of the one effect registry.

Nothing about an effect is written here: names, symbols, whether it is a
model parameter or an input, neutral values, bounds and optimiser scales are
all read from :mod:`samara_ctrl.plant.effects` (:data:`~samara_ctrl.plant.effects.EFFECTS`
and the calibration tunables :data:`~samara_ctrl.plant.effects.CALIBRATION`).
"""

from __future__ import annotations

from samara_ctrl.plant.effects import CALIBRATION, EFFECTS

from .problem import DiscoveryError

__all__ = ["CANDIDATES", "CALIBRATED", "candidate_effect", "candidate_effects", "combine",
           "fitted_symbols", "tunable", "search_bounds", "check_candidates", "AT_BOUND_TOL",
           "bound_hits", "SEP", "is_sensor"]

#: Candidate effects and the model parameter (or input) each one adds
#: (``"none"``: the recalibrated baseline).  Derived from the registry.
CANDIDATES = {"none": None, **{e.name: e.symbol for e in EFFECTS.values()}}
#: The calibration tunables every candidate refits (the paper's f and C_D0).
CALIBRATED = ("f", "cd0")
#: A fitted parameter within this fraction of its search range of a bound is
#: reported at the bound (``at_bound`` in the result and words in the verdict).
AT_BOUND_TOL = 1e-6

_BY_SYMBOL = {**CALIBRATION, **{e.symbol: e for e in EFFECTS.values()}}
#: Joins the effects of a model with several effects (forward selection): ``"a+b"``.
SEP = "+"


def candidate_effects(name: str) -> list:
    """The registry entries of a (possibly combined, ``"a+b"``) candidate; ``[]`` for none.

    Parameters
    ----------
    name : str
        ``"none"``, an effect name, or effect names joined by :data:`SEP`.

    Returns
    -------
    list of Effect
    """
    return [] if name == "none" else [EFFECTS[n] for n in name.split(SEP)]


def combine(name: str, effect: str) -> str:
    """The candidate ``name`` with ``effect`` added (``"none"`` + e is e).

    Parameters
    ----------
    name : str
        A candidate.
    effect : str
        An effect name.

    Returns
    -------
    str
    """
    return effect if name == "none" else f"{name}{SEP}{effect}"


def is_sensor(symbol: str) -> bool:
    """Whether a fitted symbol is a sensor bias (not a model parameter or input).

    Parameters
    ----------
    symbol : str
        A fitted symbol.

    Returns
    -------
    bool
    """
    t = _BY_SYMBOL.get(symbol)
    return getattr(t, "kind", None) == "sensor"


def candidate_effect(name: str):
    """The registry entry of candidate ``name`` (None for ``"none"``).

    Parameters
    ----------
    name : str
        A key of :data:`CANDIDATES`.

    Returns
    -------
    Effect or None
    """
    return None if name == "none" else EFFECTS[name]


def fitted_symbols(name: str) -> list:
    """The fitted symbols of candidate ``name``: ``f``, ``cd0`` and each effect's symbol.

    Parameters
    ----------
    name : str
        A key of :data:`CANDIDATES`, or effect names joined by :data:`SEP`.

    Returns
    -------
    list of str
        Entries of ``[u; p]``, and sensor biases (:func:`is_sensor`).
    """
    return list(CALIBRATED) + [e.symbol for e in candidate_effects(name)]


def tunable(symbol: str):
    """The registry entry (calibration tunable or effect) of a fitted symbol.

    Parameters
    ----------
    symbol : str
        ``"f"``, ``"cd0"``, ``"psi"`` or an effect's symbol.

    Returns
    -------
    Tunable
    """
    return _BY_SYMBOL[symbol]


def search_bounds(t, params) -> tuple:
    """The search range ``(lower, upper)`` of a fitted tunable or effect for a specimen.

    Parameters
    ----------
    t : Tunable
        Registry entry (:func:`tunable`).
    params : SamaraParams
        The specimen (bounds relative to it are scaled by it).

    Returns
    -------
    tuple of float
    """
    return t.bounds(params)


def check_candidates(candidates) -> list:
    """The candidate names to test, ``"none"`` first.

    Parameters
    ----------
    candidates : sequence of str or None
        Effects to test (None: all of :data:`CANDIDATES`).

    Returns
    -------
    list of str

    Raises
    ------
    DiscoveryError
        If a name is not a candidate.
    """
    names = list(candidates) if candidates is not None else list(CANDIDATES)
    unknown = [c for c in names if c not in CANDIDATES]
    if unknown:
        raise DiscoveryError(f"unknown candidate(s) {unknown}; use {list(CANDIDATES)}")
    if "none" not in names:
        names.insert(0, "none")
    return names


def bound_hits(names, values, bounds) -> list:
    """Entries of ``values`` within :data:`AT_BOUND_TOL` of the search range of a bound.

    Parameters
    ----------
    names : sequence of str
        Labels of the parameters.
    values : sequence of float
        Their estimates (SI).
    bounds : sequence of (float, float)
        Their ``(lower, upper)`` search ranges (SI).

    Returns
    -------
    list of dict
        ``{"parameter", "estimate", "bound": "lower" | "upper", "limit"}``.
    """
    hits = []
    for nm, v, (lo, hi) in zip(names, values, bounds):
        tol = AT_BOUND_TOL * (hi - lo)
        for side, lim in (("lower", lo), ("upper", hi)):
            if abs(v - lim) <= tol:
                hits.append({"parameter": nm, "estimate": float(v), "bound": side,
                             "limit": float(lim)})
    return hits
