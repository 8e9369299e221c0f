"""Trim by damped Newton with adaptive continuation (``trim(method="newton")``).

Private to :mod:`samara_ctrl.plant.equilibrium`.  Newton runs on the full
residual ``f(x, u) = 0`` for ``(theta, phi_dot, v0)`` with the model's exact
AD Jacobian.  Without a start ``x0`` it follows the equilibrium from the
paper method's ``psi = 0`` trim: each step is predicted along the tangent
``dz/ds = -J_z^-1 J_u du/ds`` and corrected by Newton; a failed step is
halved, a successful one doubled (capped at a quarter of the path).  For
``C_D0 <= 0`` the path first runs in ``psi`` at a positive ``C_D0``, then in
``C_D0``.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.errors import InputError

from .equilibrium import RESIDUAL_TOL, TrimError, _describe, scaled_residual, trim
from .model import STATES, get_model


#: First continuation step in psi (rad); steps then halve on failure and
#: double on success.
_PSI_STEP = math.radians(2.5)
#: Largest continuation step, as a fraction of a leg of the input path.
_MAX_FRACTION = 0.25
#: Smallest continuation step, as a fraction of a leg, before giving up.
_MIN_FRACTION = 1e-9
#: Newton iterations allowed to the corrector of one continuation step.
_CORRECTOR_ITERS = 12
#: C_D0 of a continuation start when the requested one has no psi = 0 trim
#: (C_D0 <= 0, Eq. 27) and the specimen's own nominal value has none either.
_CD0_START = 0.1


def _fmt(values) -> str:
    """``[a, b, ...]`` with plain ``.6g`` numbers (never ``np.float64(...)``)."""
    return "[" + ", ".join(f"{float(v):.6g}" for v in np.ravel(values)) + "]"


def _full(z):
    return np.array([z[0], 0.0, z[1], z[2]])


def newton_trim(params, psi, cd0, w, x0, n_nodes):
    """Newton trim at ``(psi, cd0, w)``: from ``x0`` or by adaptive continuation.

    Without ``x0`` the path starts at the paper's ``psi = 0`` trim (which
    Eq. 20 gives without any guess) and follows the equilibrium to the
    requested inputs by predictor-corrector continuation: the predictor is
    the tangent ``dz/ds = -J_z^{-1} J_u du/ds`` from the model's exact AD
    Jacobian, the corrector is damped Newton, and a step that fails is
    halved (one that succeeds is doubled, up to ``_MAX_FRACTION`` of the
    leg).  When the requested C_D0 has no ``psi = 0`` trim (C_D0 <= 0,
    Eq. 27) the path goes first in psi at a positive C_D0 and then in C_D0.
    """
    model = get_model(n_nodes)
    p = params.vector()
    target = np.array([psi, cd0, w])
    asked = f"specimen {params.name!r} at {_describe(p, target)}"
    if x0 is not None:
        start = np.asarray(x0, dtype=float).ravel()
        if start.shape != (4,) or not np.all(np.isfinite(start)):
            raise InputError(f"x0 must be 4 finite numbers {STATES}, got {x0!r}")
        z, res = _newton_solve(model, start[[0, 2, 3]], target, p)
        if not res <= RESIDUAL_TOL:
            raise TrimError(
                f"no steady autorotation found for {asked}: Newton from x0={_fmt(start)} stalled "
                f"at {_fmt(_full(z))} with scaled residual {res:.3g} > {RESIDUAL_TOL:g}; "
                f"try without x0 (continuation from the psi = 0 trim)")
        return _full(z), target, res
    if psi == 0.0:
        # the paper's procedure gives the start (or proves there is none, Eq. 27)
        z = trim(params, 0.0, cd0, w, method="paper", n_nodes=n_nodes).x[[0, 2, 3]]
        z, res = _newton_solve(model, z, target, p)
        if not res <= RESIDUAL_TOL:
            raise TrimError(f"no steady autorotation found for {asked}: Newton from the paper's "
                            f"trim stalled with scaled residual {res:.3g} > {RESIDUAL_TOL:g}")
        return _full(z), target, res
    z, legs, first_error, first_error_cd0 = None, None, None, None
    # C_D0 <= 0 has no psi = 0 trim (Eq. 27): start at a positive C_D0 instead
    starts = [cd0] if cd0 > 0 else [c for c in (params.cd0, abs(cd0), _CD0_START) if c > 0]
    for c_start in dict.fromkeys(starts):
        try:
            z = trim(params, 0.0, c_start, w, method="paper", n_nodes=n_nodes).x[[0, 2, 3]]
        except TrimError as exc:
            if first_error is None:
                first_error, first_error_cd0 = exc, c_start
            continue
        mid = np.array([psi, c_start, w])
        legs = [(np.array([0.0, c_start, w]), mid)] + ([(mid, target)] if c_start != cd0 else [])
        break
    if z is None:
        reason = str(first_error).split(": ", 1)[-1]
        raise TrimError(
            f"no steady autorotation found for {asked}: Newton continuation in psi starts from "
            f"the psi = 0 trim at cd0={first_error_cd0:.4g}, and there is none ({reason}); "
            f"give x0 to start Newton elsewhere")
    for ua, ub in legs:
        z, reached, res, stall_u = _continue(model, z, ua, ub, p)
        if not reached:
            leg = (f"in psi from 0 to {math.degrees(psi):.4g} deg at cd0={ua[1]:.4g}"
                   if ua[0] != ub[0] else
                   f"in cd0 from {ua[1]:.4g} to {ub[1]:.4g} at psi={math.degrees(psi):.4g} deg")
            raise TrimError(
                f"no steady autorotation found for {asked}: Newton continuation {leg} stalled at "
                f"psi={math.degrees(stall_u[0]):.4g} deg, cd0={stall_u[1]:.4g} (the step was "
                f"halved to below {_MIN_FRACTION:g} of the path; last corrector residual "
                f"{res:.3g} > {RESIDUAL_TOL:g})")
    z, res = _newton_solve(model, z, target, p)
    return _full(z), target, res


def _tangent(model, z, u, p, du):
    """``dz`` along the input change ``du``: ``-J_z^{-1} J_u du`` (exact AD Jacobian)."""
    a, b = (np.asarray(m) for m in model.jac(_full(z), u, p)[:2])
    try:
        dz = np.linalg.solve(a[1:][:, [0, 2, 3]], -(b[1:] @ du))
    except np.linalg.LinAlgError:
        return np.zeros(3)
    return dz if np.all(np.isfinite(dz)) else np.zeros(3)


def _continue(model, z, ua, ub, p):
    """Follow the equilibrium ``z`` at inputs ``ua`` to inputs ``ub``.

    Returns ``(z, reached, residual, u_stall)``; ``u_stall`` is the last
    input at which an equilibrium was found when ``reached`` is False.
    """
    du = ub - ua
    # the first step is at most _PSI_STEP of psi (and a quarter of the way); compared, not
    # divided, so a tiny psi change does not overflow
    h = (_MAX_FRACTION if abs(du[0]) <= _PSI_STEP / _MAX_FRACTION
         else _PSI_STEP / abs(du[0]))
    s, res = 0.0, 0.0
    dz = _tangent(model, z, ua, p, du)
    while s < 1.0:
        h = min(h, 1.0 - s)
        s_new = 1.0 if h >= 1.0 - s else s + h
        u = ua + s_new * du
        zn, resn = _newton_solve(model, z + h * dz, u, p, max_iter=_CORRECTOR_ITERS)
        if resn <= RESIDUAL_TOL:
            s, z = s_new, zn
            dz = _tangent(model, z, u, p, du)
            h = min(2 * h, _MAX_FRACTION)
        else:
            res = resn
            h *= 0.5
            if h < _MIN_FRACTION:
                return z, False, res, ua + s * du
    return z, True, res, ub


def _newton_solve(model, z, u, p, max_iter=50):
    """Damped Newton on ``(theta_ddot, phi_ddot, v0_dot) = 0`` for ``z = (theta, phi_dot, v0)``.

    Returns ``(z, scaled residual)``; the residual is ``inf`` when ``z``
    starts outside the model's domain (``phi_dot <= 0`` or ``|theta| >= 90
    deg``).
    """
    def inside(z):
        return bool(np.all(np.isfinite(z)) and z[1] > 0 and abs(z[0]) < math.pi / 2)

    def resid(z):
        xd = np.asarray(model.f(_full(z), u, p)).ravel()
        return xd[1:], scaled_residual(xd, _full(z), p)[0]

    if not inside(z):
        return z, math.inf
    r, res = resid(z)
    for _ in range(max_iter):
        if res <= RESIDUAL_TOL * 1e-3:
            break
        jac = np.asarray(model.jac(_full(z), u, p)[0])[1:][:, [0, 2, 3]]
        try:
            dz = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            break
        t = 1.0
        while t > 1e-4:
            zn = z + t * dz
            if inside(zn):
                rn, resn = resid(zn)
                if np.isfinite(resn) and resn < res:
                    break
            t *= 0.5
        else:
            break
        z, r, res = zn, rn, resn
    return z, (res if np.isfinite(res) else math.inf)
