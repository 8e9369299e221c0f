"""Fit the paper's tunable parameters to measured steady autorotation.

Sec. 3.2 of McConnell & Das (2023) tunes the inertia factor ``f`` (Eq. 10,
``I = f m R^2 / 3``) and the drag coefficient ``C_D0`` (Eq. 19) of each
specimen so that the modelled steady state ``(theta, phi_dot, v0)`` matches
the measured one (Table 1 / Table 2); Sec. 3.3 also frees the feathering
angle ``psi`` (Table 4).  The paper used steepest descent and does not state
its objective; here the objective is stated and minimised with
:func:`scipy.optimize.least_squares` by the one steady-state fit of the
toolbox (:class:`samara_ctrl.discovery.equilibria.SteadyRows`, exact
implicit-function sensitivities), within the bounds of the registry
(:data:`samara_ctrl.plant.effects.CALIBRATION`) -- the same fit the steady
discrepancy workflow uses for its baseline.  (It was ``samara_ctrl.fitting``
before the package layout.)

Objective
---------
With ``y = (theta, phi_dot, v0)`` the model's trim and ``y_exp`` the
measurement, the channel residuals are relative errors

    r_k = (y_k - y_exp,k) / |y_exp,k|,        k in {theta, phi_dot, v0}

and the objective is their weighted sum of squares

    J = sum_k w_k r_k^2          (default w_k = 1 for every channel).

Every evaluation of ``y`` is a call of :func:`samara_ctrl.plant.trim`, the
one model definition; nothing of the physics is written here.

Identifiability (structure of the trim)
---------------------------------------
At a steady state (Sec. 2.3) the tip-speed ratio
``lambda = -v0 / (phi_dot R)`` is the root of the yaw balance Eq. 20, which
depends on ``C_D0`` and ``psi`` (and ``r0/R``, ``rf/R``) only: neither ``f``
nor the chord nor ``m`` nor ``R`` enters it.  ``f`` enters only the pitch
balance (``tan(theta)`` is proportional to ``chord / f`` at that lambda), and
the heave balance Eq. 18 then gives ``phi_dot`` (it involves the chord but
not ``f``).  So, with the chord fixed:

* ``C_D0`` is set by the measured ratio ``v0 / phi_dot`` (through lambda),
  ``f`` by the measured ``theta``; both are locally identifiable (the
  Jacobian of the two-parameter fit has rank 2), but three measurements
  with two parameters leave one residual degree of freedom: once
  ``theta`` and ``lambda`` are matched, ``phi_dot`` and ``v0`` are no
  longer free, and the fit trades their errors.
* ``f`` and the chord are *not* separately identifiable from ``theta``
  alone (only ``chord / f``); the catalogue chord was itself inferred from
  the paper's modelled theta with Table 1's ``f``, so a fitted ``f`` is
  meaningful only together with that chord.
* With ``psi`` also free (Table 4) there are as many parameters as
  measurements; ``psi`` and ``C_D0`` both move lambda, and the fit can
  usually match all three channels.  :attr:`SteadyFit.jacobian` and
  :attr:`SteadyFit.condition` quantify how well each fit is determined.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from samara_ctrl.errors import InputError, InputTypeError
from samara_ctrl.flightdata.paper import experimental_rows, experimental_steady
from samara_ctrl.plant import (CATALOGUE, SamaraParams, TrimError, TrimResult, specimen,
                               specimen_info, trim)
from samara_ctrl.plant.effects import CALIBRATION

from .equilibria import STEADY_CHANNELS, SteadyRows

__all__ = ["FIT_NAMES", "CHANNELS", "PSI_BOUND", "SteadyFit", "fit_steady", "fit_catalogue",
           "relative_residuals", "steady_objective", "experimental_steady", "experimental_rows",
           "paper_steady", "paper_objective"]

#: Parameters :func:`fit_steady` can fit.
FIT_NAMES = ("f", "cd0", "psi")
#: Measured channels of a steady state, in residual order.
CHANNELS = STEADY_CHANNELS
#: Bound on a fitted feathering angle (rad): |psi| < 15 deg, the range of Sec. 3.3
#: (the registry's, :data:`samara_ctrl.plant.effects.CALIBRATION`).
PSI_BOUND = CALIBRATION["psi"].upper
#: Residual returned to the optimiser where no trim exists (each channel).
_FAIL_RESIDUAL = 1e3


# ---------------------------------------------------------------------------
# objective
# ---------------------------------------------------------------------------

def _weights(weights) -> np.ndarray:
    if weights is None:
        return np.ones(len(CHANNELS))
    if isinstance(weights, dict):
        unknown = sorted(set(weights) - set(CHANNELS))
        if unknown:
            raise InputError(f"unknown weight channel(s) {unknown}; channels are {list(CHANNELS)}")
        w = np.array([weights.get(k, 1.0) for k in CHANNELS], dtype=float)
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if w.shape != (len(CHANNELS),):
            raise InputError(f"weights must be 3 numbers for {list(CHANNELS)} or a dict, "
                             f"got {weights!r}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise InputError(f"weights must be finite and >= 0 with at least one > 0, got {weights!r}")
    return w


def relative_residuals(model, experimental) -> np.ndarray:
    """Relative errors ``(model - exp) / |exp|`` of ``(theta, phi_dot, v0)`` (SI)."""
    m = np.asarray(model, dtype=float)
    e = np.asarray(experimental, dtype=float)
    return (m - e) / np.abs(e)


def steady_objective(model, experimental, weights=None) -> float:
    """The fitting objective ``J = sum_k w_k r_k^2`` (see the module docstring).

    Parameters
    ----------
    model, experimental : sequence of 3 floats
        ``(theta [rad], phi_dot [rad/s], v0 [m/s])``.
    weights : sequence of 3 or dict, optional
        Channel weights (default all 1).
    """
    r = relative_residuals(model, experimental)
    return float(np.sum(_weights(weights) * r**2))


def paper_steady(name, which: str = "table2") -> tuple[float, float, float]:
    """The paper's own modelled ``(theta, phi_dot, v0)`` (Table 2 or Table 4), SI.

    These are the printed (rounded) values.
    """
    _check_which(which)
    t = specimen_info(name)[which]
    return (math.radians(t["theta_mod_deg"]), 2 * math.pi * t["phi_dot_mod_rev_s"],
            float(t["v0_mod"]))


def paper_objective(name, which: str = "table2", weights=None) -> float:
    """Objective ``J`` of the paper's printed modelled values against Table 2's measurements."""
    return steady_objective(paper_steady(name, which), experimental_steady(name), weights)


def _check_which(which):
    if which not in ("table2", "table4"):
        raise InputError(f"which must be 'table2' (fit f, C_D0 at psi = 0) or 'table4' "
                         f"(fit f, C_D0 and psi), got {which!r}")


# ---------------------------------------------------------------------------
# result
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SteadyFit:
    """Result of :func:`fit_steady`.

    Attributes
    ----------
    specimen : str
        Specimen name.
    fitted : dict
        Fitted values by name (``f``, ``cd0`` and, if fitted, ``psi`` in rad).
    fixed : dict
        Inputs held fixed (``psi`` when it is not fitted).
    start : dict
        Start values of the fitted parameters.
    trim : TrimResult
        The verified trim at the fitted values (its residual was checked).
    experimental : dict
        Measured ``theta`` (rad), ``phi_dot`` (rad/s), ``v0`` (m/s).
    residuals : dict
        Relative error ``(model - exp) / |exp|`` per channel (unweighted).
    weights : dict
        Channel weights of the objective.
    objective : float
        ``J = sum_k w_k r_k^2`` at the fit.
    success : bool
        The optimiser converged and the final trim is verified.
    message : str
        The optimiser's message.
    n_evaluations : int
        Model (trim) evaluations: the optimiser's (each with its exact
        Jacobian), the start check and the final verified trim.
    jacobian : ndarray, shape (3, n_fit)
        d r_k / d z_j at the fit (exact, implicit-function theorem) in the
        optimiser's scaled variables ``z = value / scale`` (the registry's
        optimiser scale: the specimen's ``f`` and ``C_D0``, i.e. a relative
        change; 0.02 rad for ``psi``).
    scales : dict
        The scale of each fitted variable.
    active_bounds : tuple of str
        Fitted parameters that ended on a bound (e.g. ``psi`` at 15 deg); a
        fit with an active bound is a constrained optimum, not a free one.
    """

    specimen: str
    fitted: dict
    fixed: dict
    start: dict
    trim: TrimResult = field(repr=False)
    experimental: dict
    residuals: dict
    weights: dict
    objective: float
    success: bool
    message: str
    n_evaluations: int
    jacobian: np.ndarray = field(repr=False)
    scales: dict = field(repr=False)
    active_bounds: tuple = ()

    @property
    def params(self) -> SamaraParams:
        """The specimen with the fitted ``f`` and ``cd0``."""
        return self.trim.params

    @property
    def model(self) -> dict:
        """Modelled ``theta`` (rad), ``phi_dot`` (rad/s), ``v0`` (m/s) at the fit."""
        return {"theta": self.trim.theta, "phi_dot": self.trim.phi_dot, "v0": self.trim.v0}

    @property
    def singular_values(self) -> np.ndarray:
        """Singular values of :attr:`jacobian` (descending)."""
        return np.linalg.svd(self.jacobian, compute_uv=False)

    @property
    def condition(self) -> float:
        """Condition number of :attr:`jacobian` (inf if rank deficient)."""
        s = self.singular_values
        return float(s[0] / s[-1]) if s[-1] > 0 else math.inf

    def to_dict(self) -> dict:
        """JSON-ready dict (SI values, plus degree views of angles)."""
        d = {
            "specimen": self.specimen,
            "fitted": dict(self.fitted), "fixed": dict(self.fixed), "start": dict(self.start),
            "experimental": dict(self.experimental), "model": self.model,
            "residuals": dict(self.residuals), "weights": dict(self.weights),
            "objective": self.objective, "success": self.success, "message": self.message,
            "n_evaluations": self.n_evaluations,
            "jacobian": self.jacobian.tolist(), "scales": dict(self.scales),
            "condition": self.condition, "active_bounds": list(self.active_bounds),
            "trim": self.trim.to_dict(),
        }
        psi = self.fitted.get("psi", self.fixed.get("psi"))
        d["psi_deg"] = math.degrees(psi) if psi is not None else None
        return d

    def __str__(self) -> str:
        fit = ", ".join(f"{k}={math.degrees(v):.4f} deg" if k == "psi" else f"{k}={v:.5g}"
                        for k, v in self.fitted.items())
        fixed = ", ".join(f"{k}={math.degrees(v):.4f} deg" if k == "psi" else f"{k}={v:.5g}"
                          for k, v in self.fixed.items())
        e, m, r = self.experimental, self.model, self.residuals
        lines = [
            f"Steady-state fit of {self.specimen!r}: {fit}"
            + (f" (fixed {fixed})" if fixed else ""),
            f"  objective J = sum w_k r_k^2 = {self.objective:.4e}   "
            f"({'converged' if self.success else 'NOT converged'}: {self.message}; "
            f"{self.n_evaluations} trims; cond {self.condition:.3g})"
            + (f"\n  on bound: {', '.join(self.active_bounds)}" if self.active_bounds else ""),
            f"  {'channel':8s} {'experiment':>11s} {'model':>11s} {'rel. error':>11s}",
            f"  {'theta':8s} {math.degrees(e['theta']):11.3f} {math.degrees(m['theta']):11.3f} "
            f"{100 * r['theta']:10.3f}%  (deg)",
            f"  {'phi_dot':8s} {e['phi_dot'] / (2 * math.pi):11.3f} "
            f"{m['phi_dot'] / (2 * math.pi):11.3f} {100 * r['phi_dot']:10.3f}%  (rev/s)",
            f"  {'v0':8s} {e['v0']:11.4f} {m['v0']:11.4f} {100 * r['v0']:10.3f}%  (m/s)",
        ]
        return "\n".join(lines)


# ---------------------------------------------------------------------------
# fitting
# ---------------------------------------------------------------------------

def _check_measurement(theta_exp, phi_dot_exp, v0_exp):
    vals = {"theta_exp": theta_exp, "phi_dot_exp": phi_dot_exp, "v0_exp": v0_exp}
    for key, val in vals.items():
        if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
            raise InputTypeError(f"{key} must be a number, got {val!r}")
        if not math.isfinite(float(val)):
            raise InputError(f"{key} must be finite, got {val!r}")
    if not 0.0 < theta_exp < math.pi / 2:
        raise InputError(f"theta_exp must be in (0, pi/2) rad (a pitch angle of 0-90 deg), "
                         f"got {theta_exp!r} rad")
    if not phi_dot_exp > 0:
        raise InputError(f"phi_dot_exp must be > 0 rad/s (the model's autorotation spins with "
                         f"phi_dot > 0), got {phi_dot_exp!r}")
    if not v0_exp < 0:
        raise InputError(f"v0_exp must be < 0 m/s (a descending samara; v0 is positive up), "
                         f"got {v0_exp!r}")
    return float(theta_exp), float(phi_dot_exp), float(v0_exp)


def _check_fit(fit):
    if isinstance(fit, str):
        fit = (fit,)
    fit = tuple(fit)
    unknown = [k for k in fit if k not in FIT_NAMES]
    if unknown:
        raise InputError(f"unknown fit parameter(s) {unknown}; fit may name {list(FIT_NAMES)}")
    if not fit:
        raise InputError(f"fit must name at least one of {list(FIT_NAMES)}")
    if len(set(fit)) != len(fit):
        raise InputError(f"fit names a parameter twice: {list(fit)}")
    return fit


def _start_values(params, fit, psi, x0):
    base = {"f": params.f, "cd0": params.cd0, "psi": float(psi)}
    if x0 is None:
        start = {k: base[k] for k in fit}
    elif isinstance(x0, dict):
        unknown = sorted(set(x0) - set(fit))
        if unknown:
            raise InputError(f"x0 names {unknown}, which are not fitted (fit={list(fit)})")
        start = {k: float(x0.get(k, base[k])) for k in fit}
    else:
        arr = np.asarray(x0, dtype=float).ravel()
        if arr.shape != (len(fit),):
            raise InputError(f"x0 must give {len(fit)} value(s) for {list(fit)}, got {x0!r}")
        start = dict(zip(fit, map(float, arr)))
    for k, v in start.items():
        if not math.isfinite(v):
            raise InputError(f"start value of {k!r} must be finite, got {v!r}")
        if k in ("f", "cd0") and not v > 0:
            raise InputError(f"start value of {k!r} must be > 0, got {v!r}")
        if k == "psi" and not abs(v) < PSI_BOUND:
            raise InputError(f"start value of 'psi' must satisfy |psi| < 15 deg, "
                             f"got {math.degrees(v):.4g} deg")
    return start


def fit_steady(params: SamaraParams, theta_exp: float, phi_dot_exp: float, v0_exp: float, *,
               fit=("f", "cd0"), psi: float = 0.0, weights=None, x0=None,
               n_nodes: int | None = None) -> SteadyFit:
    """Fit ``f``, ``C_D0`` (and optionally ``psi``) to a measured steady state.

    Objective: the weighted sum of squared relative errors

        J = w_theta r_theta^2 + w_phi r_phi^2 + w_v r_v^2,
        r_k = (y_k(model) - y_k,exp) / |y_k,exp|,

    over ``y = (theta, phi_dot, v0)``, with equal weights by default; the
    model values are :func:`samara_ctrl.plant.trim` at ``(psi, cd0)`` for
    the specimen with ``f`` replaced.  Minimised by
    :func:`scipy.optimize.least_squares` (trust-region reflective with the
    exact implicit-function Jacobian of the trim,
    :class:`~samara_ctrl.discovery.equilibria.SteadyRows`) in scaled
    variables ``value / scale`` (scales and bounds from
    :data:`samara_ctrl.plant.effects.CALIBRATION`: the specimen's ``f`` and
    ``C_D0`` as scale, ``0.02 f <= f <= 20 f``, the registry's ``C_D0``
    range, ``|psi| <= 15 deg``).  Where no trim exists (e.g. ``C_D0`` too
    large for autorotation) the optimiser sees a large residual; the
    returned fit is always a verified trim.

    Parameters
    ----------
    params : SamaraParams
        Specimen; its chord, mass, radius, r0/R, rf/R are held fixed.
    theta_exp : float
        Measured pitch angle (rad), in (0, pi/2).
    phi_dot_exp : float
        Measured yaw rate (rad/s), > 0.
    v0_exp : float
        Measured vertical velocity (m/s), < 0 (descending).
    fit : sequence of {"f", "cd0", "psi"}, optional
        Parameters to fit (default ``("f", "cd0")``, the paper's Table 1 fit;
        add ``"psi"`` for the Table 4 fit).
    psi : float, optional
        Feathering angle (rad): held fixed, or the start value if fitted.
    weights : sequence of 3 floats or dict, optional
        Channel weights ``w_theta, w_phi, w_v`` (default all 1).
    x0 : dict or sequence, optional
        Start values of the fitted parameters (default: ``params.f``,
        ``params.cd0``, ``psi``).
    n_nodes : int, optional
        Quadrature node count passed to :func:`trim`.

    Returns
    -------
    SteadyFit

    Raises
    ------
    InputError, InputTypeError
        (ValueError, TypeError) Bad measurement (not finite, theta outside (0, 90) deg,
        ``phi_dot_exp <= 0``, ``v0_exp >= 0``), unknown fit name, bad
        weights or start values.
    TrimError
        If no trim exists at the start values or at the optimum.
    """
    if not isinstance(params, SamaraParams):
        raise InputTypeError(f"params must be a SamaraParams (see samara_ctrl.plant.specimen), "
                             f"got {type(params).__name__}")
    y_exp = np.array(_check_measurement(theta_exp, phi_dot_exp, v0_exp))
    fit = _check_fit(fit)
    w = _weights(weights)
    if isinstance(psi, bool) or not isinstance(psi, (int, float, np.floating, np.integer)) \
            or not math.isfinite(float(psi)):
        raise InputError(f"psi must be a finite number (rad), got {psi!r}")
    if "psi" not in fit and not abs(psi) < math.pi / 2:
        raise InputError(f"psi must be in (-90, 90) deg, got {psi!r} rad")
    start = _start_values(params, fit, psi, x0)
    trim_kw = {} if n_nodes is None else {"n_nodes": int(n_nodes)}

    def model_trim(vals):
        p = params.replace(f=vals["f"], cd0=vals["cd0"])
        return trim(p, vals["psi"], vals["cd0"], **trim_kw)

    nominal = {"f": params.f, "cd0": params.cd0, "psi": float(psi)}
    model_trim({**nominal, **start})   # the start must trim: a clear error beats a failed fit
    row = _flight(t=None, channels=dict(zip(CHANNELS, map(float, y_exp))),
                 inputs={"psi": float(psi)}, source=params.name)
    rows = SteadyRows([row], [params], n_nodes=trim_kw.get("n_nodes", _default_nodes()),
                      weights=w)
    sol = rows.solve(None, [0], tunables=[k for k in FIT_NAMES if k in fit], start=start)
    names, free = sol["names"], sol["free"]
    vals = dict(nominal)
    vals.update({nm: float(v) for (nm, _), v in zip(names, sol["values"])})
    try:
        tr = model_trim(vals)       # the final, verified trim
    except TrimError as exc:
        raise TrimError(f"steady-state fit of {params.name!r} ended at "
                        f"{ {k: vals[k] for k in fit} } where no trim exists: {exc}") from exc
    y = np.array([tr.theta, tr.phi_dot, tr.v0])
    r = relative_residuals(y, y_exp)
    # the unweighted Jacobian d r_k / d z_j (exact) in the order of ``fit``
    _, dY = rows.predict(names, sol["values"], [0])
    scale = dict(zip([names[j][0] for j in free], sol["scale"]))
    cols = {names[j][0]: dY[0][:, j] * scale[names[j][0]] / np.abs(y_exp) for j in free}
    return SteadyFit(
        specimen=params.name,
        fitted={k: vals[k] for k in fit},
        fixed={} if "psi" in fit else {"psi": float(psi)},
        start=start,
        trim=tr,
        experimental=dict(zip(CHANNELS, map(float, y_exp))),
        residuals=dict(zip(CHANNELS, map(float, r))),
        weights=dict(zip(CHANNELS, map(float, w))),
        objective=float(np.sum(w * r**2)),
        success=bool(sol["success"] and np.all(np.abs(sol["r"]) < _FAIL_RESIDUAL)),
        message=str(sol["message"]),
        n_evaluations=sol["nfev"] + 2,
        jacobian=np.column_stack([cols[k] for k in fit]),
        scales={k: float(scale[k]) for k in fit},
        active_bounds=tuple(nm for nm, _ in sol["at_bound"]),
    )


def _flight(**kw):
    """A steady :class:`~samara_ctrl.flightdata.Flight` row (imported lazily)."""
    from samara_ctrl.flightdata import Flight
    return Flight(**kw)


def _default_nodes():
    from samara_ctrl.plant import DEFAULT_NODES
    return DEFAULT_NODES


def fit_catalogue(which: str = "table2", *, weights=None) -> list[SteadyFit]:
    """Fit every catalogue specimen to its Table 2 experimental steady state.

    Parameters
    ----------
    which : {"table2", "table4"}
        ``"table2"``: fit ``f`` and ``C_D0`` at ``psi = 0`` (the paper's
        Table 1 values).  ``"table4"``: fit ``f``, ``C_D0`` and ``psi``
        (Table 4).  Both start from Table 1's ``f`` and ``C_D0`` (and
        ``psi = 0``), as the paper did.
    weights : optional
        Channel weights (see :func:`fit_steady`).

    Returns
    -------
    list of SteadyFit
        In :data:`samara_ctrl.plant.CATALOGUE` order.
    """
    _check_which(which)
    fit = ("f", "cd0") if which == "table2" else ("f", "cd0", "psi")
    out = []
    for name in CATALOGUE:
        theta, phi_dot, v0 = experimental_steady(name)
        out.append(fit_steady(specimen(name), theta, phi_dot, v0, fit=fit, psi=0.0,
                              weights=weights))
    return out
