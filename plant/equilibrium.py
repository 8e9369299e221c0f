"""Steady autorotation (trim) of the samara model.

Two solvers share the one model definition of :mod:`samara_ctrl.plant.model`:

``method="paper"`` (default)
    The procedure of Sec. 2.3, valid for any constant ``psi``.  At a steady
    state (``theta_dot = 0``) every aerodynamic load is proportional to
    ``phi_dot^2 cos(theta)^2`` times a function of the tip-speed ratio
    ``lambda`` alone (Eq. 15), so

    1. ``lambda`` is the root of the yaw balance Eq. 20,
       ``M_z cos(psi) + M_y sin(psi) = 0``, which is the model's
       ``phi_ddot`` evaluated at the reference state
       ``(theta, theta_dot, phi_dot, v) = (0, 0, 1, -lambda R)``;
    2. ``tan(theta)`` equals the model's ``theta_ddot`` at that same
       reference state (Eq. 16/17 solved explicitly for theta);
    3. ``phi_dot`` follows from the heave balance Eq. 18, which is
       ``a + b phi_dot^2 = 0`` along ``v = -lambda R phi_dot``;
    4. ``v0 = w - lambda phi_dot R`` (Eq. 14, with the wind ``w``).

    All four steps evaluate the model's own right-hand side; no equation
    is written here again.  Vectorised over specimens by
    :func:`trim_batch`.  Both run as compiled CasADi calls
    (:mod:`._trim_fused`: the scan, a fixed number of the same Newton
    steps and the residual check in one function; batches seeded from a
    few solved columns, and from 1,000 columns compiled to C once through
    the verified compiled-code cache); a column the compiled path does not
    accept is decided by the step-by-step Python procedure, which gives the
    same result or raises the same :class:`TrimError`.
``method="newton"``
    Damped Newton on the full residual ``f(x, u) = 0`` for
    ``(theta, phi_dot, v0)`` with the exact AD Jacobian, from ``x0`` or by
    adaptive continuation in ``psi`` from the ``psi = 0`` solution: each
    step is predicted along the tangent ``dz/dpsi = -J_z^{-1} J_psi`` (the
    model's AD Jacobians), corrected by Newton, halved when the corrector
    fails and doubled when it succeeds.  For C_D0 <= 0, which has no
    ``psi = 0`` trim (Eq. 27), the path runs in psi at a positive C_D0 and
    then in C_D0.  It is an independent check of the paper's procedure and
    the path for a model whose loads are not homogeneous.

Every returned point has had its residual checked; when no equilibrium
exists or none is found, :class:`TrimError` says which inputs, which
condition and what was tried.  The paper's *bounds* (Eq. 26, Eq. 44) are
evaluated at the equilibrium's own lambda by the stability analysis, not
here.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .model import DEFAULT_NODES, INPUTS, PARAM_NAMES, STATES, get_model, parallel_map
from .params import SamaraParams
from .specimens import as_params
from samara_ctrl._checks import real
from samara_ctrl.results import JSONResult
from samara_ctrl.errors import InputError, InputTypeError, SolverError

__all__ = ["TrimError", "TrimResult", "BatchTrim", "trim", "trim_batch", "solve_lambda",
           "scaled_residual", "LAMBDA_RANGE", "LAMBDA_RANGE_WIDE"]

#: The tip-speed-ratio interval searched for the Eq. 20 root ...
LAMBDA_RANGE = (1e-3, 10.0)
#: ... and, for a column without a root there, the wider one scanned before giving up
#: (an equilibrium exists beyond 10 at very large C_D0 or psi near -90 deg).
LAMBDA_RANGE_WIDE = (1e-6, 1e4)
_N_SCAN, _N_SCAN_WIDE = 12, 61
#: Scaled residual accepted as an equilibrium (see :func:`scaled_residual`).
RESIDUAL_TOL = 1e-9
_IR = PARAM_NAMES.index("radius")
_TIP_REF = 100.0   # m/s, reference tip speed of the scale-free evaluation


class TrimError(SolverError):
    """No steady autorotation exists or none was found (the message says why)."""


@functools.lru_cache(maxsize=None)
def _ref_functions(n_nodes: int) -> dict:
    """Scale-free evaluations of the model's f used by the paper's procedure.

    With ``phi_dot`` the reference spin and ``v = -lam R phi_dot``:

    ``yaw(lam, u, p) -> Y``
        phi_ddot / phi_dot^2 at (0, 0, phi_dot, v): the Eq. 20 residual / I.
    ``yaw_newton(lam, u, p) -> (Y, dY/dlam, G)``
        with G = theta_ddot / phi_dot^2 there, i.e. tan(theta) at trim.
    ``heave(lam, theta, u, p) -> (a, b)``
        a = v0_dot at (theta, 0, 0, 0) and b its increase per unit
        phi_dot^2 along v = -lam R phi_dot: the heave balance is
        a + b phi_dot^2 = 0.

    The reference spin gives a 100 m/s tip speed so the |U| regularisation
    (EPS_U) is at round-off.
    """
    model = get_model(n_nodes)
    lam = ca.SX.sym("lam")
    theta = ca.SX.sym("theta")
    u = ca.SX.sym("u", len(INPUTS))
    p = ca.SX.sym("p", len(PARAM_NAMES))
    u_air = ca.vertcat(u[0], u[1], 0)          # loads depend on v - w only
    radius = p[_IR]
    w_ref = _TIP_REF / radius
    ref = model.f(ca.vertcat(0, 0, w_ref, -lam * radius * w_ref), u_air, p) / w_ref**2
    y, g = ref[2], ref[1]
    a = model.f(ca.vertcat(theta, 0, 0, 0), u_air, p)[3]
    b = (model.f(ca.vertcat(theta, 0, w_ref, -lam * radius * w_ref), u_air, p)[3] - a) / w_ref**2
    return {
        "yaw": ca.Function("samara_trim_yaw", [lam, u, p], [y]),
        "yaw_newton": ca.Function("samara_trim_yaw_newton", [lam, u, p],
                                  [y, ca.jacobian(y, lam), g]),
        "heave": ca.Function("samara_trim_heave", [lam, theta, u, p], [a, b]),
    }


@functools.lru_cache(maxsize=None)
def _ref_mapped(n_nodes: int, name: str, n: int) -> ca.Function:
    return parallel_map(_ref_functions(n_nodes)[name], n)


def scaled_residual(xdot: np.ndarray, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Dimensionless equilibrium residual of each column.

    ``max(|theta_dot|/phi_dot, |theta_ddot|/phi_dot^2, |phi_ddot|/phi_dot^2,
    |v0_dot|/g)``; 0 at an exact equilibrium.
    """
    xdot = np.asarray(xdot, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        xdot, x = xdot.reshape(-1, 1), x.reshape(-1, 1)
    w2 = np.maximum(x[2] ** 2, 1e-300)
    g = p[PARAM_NAMES.index("g")]
    return np.max(np.vstack([
        np.abs(xdot[0]) / np.sqrt(w2), np.abs(xdot[1]) / w2,
        np.abs(xdot[2]) / w2, np.abs(xdot[3]) / g]), axis=0)


@dataclass(frozen=True)
class TrimResult(JSONResult):
    """A verified steady autorotation.

    Attributes
    ----------
    specimen : str
        Specimen name.
    x : ndarray, shape (4,)
        Equilibrium state ``(theta, theta_dot=0, phi_dot, v0)`` (SI).
    u : ndarray, shape (3,)
        Inputs ``(psi, cd0, w)`` at which it holds.
    lam : float
        Tip-speed ratio ``lambda = -(v0 - w) / (phi_dot R)`` (Eq. 14).
    residual : float
        Scaled residual (see :func:`scaled_residual`), <= ``RESIDUAL_TOL``.
    method : str
        ``"paper"`` or ``"newton"``.
    params : SamaraParams
        The parameters it was computed for.
    n_nodes : int
        Quadrature node count of the model it satisfies.
    """

    specimen: str
    x: np.ndarray
    u: np.ndarray
    lam: float
    residual: float
    method: str
    params: SamaraParams = field(repr=False)
    n_nodes: int = field(default=DEFAULT_NODES, repr=False)

    theta = property(lambda self: float(self.x[0]), doc="Pitch (coning) angle (rad).")
    phi_dot = property(lambda self: float(self.x[2]), doc="Yaw rate (rad/s).")
    v0 = property(lambda self: float(self.x[3]), doc="Vertical velocity (m/s, < 0 descending).")
    psi = property(lambda self: float(self.u[0]), doc="Feathering angle (rad).")
    cd0 = property(lambda self: float(self.u[1]), doc="Drag coefficient C_D0.")
    w = property(lambda self: float(self.u[2]), doc="Vertical wind (m/s).")

    @property
    def theta_deg(self) -> float:
        """Pitch angle (deg)."""
        return math.degrees(self.theta)

    @property
    def phi_dot_rev_s(self) -> float:
        """Yaw rate (rev/s)."""
        return self.phi_dot / (2 * math.pi)

    @property
    def x_dict(self) -> dict:
        """Equilibrium state by name (for python-control ``find_operating_point``)."""
        return dict(zip(STATES, map(float, self.x)))

    def to_dict(self) -> dict:
        """JSON-ready dict with SI values and degree / rev/s views."""
        return {
            "specimen": self.specimen,
            "theta": self.theta, "theta_deg": self.theta_deg,
            "theta_dot": float(self.x[1]),
            "phi_dot": self.phi_dot, "phi_dot_rev_s": self.phi_dot_rev_s,
            "v0": self.v0, "lambda": float(self.lam),
            "psi": self.psi, "psi_deg": math.degrees(self.psi),
            "cd0": self.cd0, "w": self.w,
            "residual": float(self.residual), "method": self.method,
        }

    def __str__(self) -> str:
        return (f"Trim of {self.specimen!r} at psi={math.degrees(self.psi):.3f} deg, "
                f"cd0={self.cd0:.4g}, w={self.w:.3g} m/s ({self.method}):\n"
                f"  theta         = {self.theta:.6f} rad\n"
                f"  theta_deg     = {self.theta_deg:.3f} deg\n"
                f"  phi_dot       = {self.phi_dot:.5f} rad/s\n"
                f"  phi_dot_rev_s = {self.phi_dot_rev_s:.4f} rev/s\n"
                f"  v0            = {self.v0:.5f} m/s\n"
                f"  lambda        = {self.lam:.5f}\n"
                f"  residual      = {self.residual:.1e}")


@dataclass(frozen=True)
class BatchTrim:
    """Trims of many specimens, as arrays (columns are specimens).

    Attributes
    ----------
    x : ndarray, shape (4, N)
    u : ndarray, shape (3, N)
    p : ndarray, shape (len(PARAM_NAMES), N)
    lam : ndarray, shape (N,)
    residual : ndarray, shape (N,)
    """

    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    lam: np.ndarray
    residual: np.ndarray

    def __len__(self):
        return self.x.shape[1]


def _describe(p_col, u_col, names=None):
    psi, cd0, w = u_col
    return f"psi={math.degrees(psi):.4g} deg, cd0={cd0:.4g}, w={w:.4g} m/s"


def trim_batch(p, psi=0.0, cd0=None, w=0.0, *, n_nodes: int = DEFAULT_NODES,
               names=None) -> BatchTrim:
    """Trim many specimens at once by the paper's procedure (vectorised).

    Parameters
    ----------
    p : array_like, shape (len(PARAM_NAMES), N) or (len(PARAM_NAMES),)
        Parameter vectors as columns (see :meth:`SamaraParams.vector`).
    psi, cd0, w : float or array_like (N,)
        Inputs.  ``cd0`` is required for the batch form.
    n_nodes : int, optional
        Quadrature node count.
    names : list of str, optional
        Specimen names, used in error messages.

    Returns
    -------
    BatchTrim

    Raises
    ------
    TrimError
        If any column has no equilibrium; the message names the first such
        column, its inputs and the failed condition, and counts the others.
    """
    p = np.asarray(p, dtype=float)
    if p.ndim == 1:
        p = p[:, None]
    n = p.shape[1]
    if cd0 is None:
        raise InputTypeError("trim_batch needs cd0 (scalar or one per specimen)")
    u = np.vstack([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in (psi, cd0, w)])
    from ._trim_fused import trim_columns
    x, lam, res, ok = trim_columns(u, p, n_nodes)
    if not ok.all():
        # the Python procedure decides every column the compiled one did not accept;
        # if it fails, it fails on the whole batch so the error names the same column
        bad = np.flatnonzero(~ok)
        try:
            sub = _paper_python(p[:, bad], u[:, bad], n_nodes, None)
        except Exception:                  # noqa: BLE001 - the full run raises it again
            return _paper_python(p, u, n_nodes, names)
        x[:, bad], lam[bad], res[bad] = sub.x, sub.lam, sub.residual
    return BatchTrim(x=x, u=u, p=p, lam=lam, residual=res)


def _paper_python(p, u, n_nodes, names) -> BatchTrim:
    """The paper's procedure step by step in Python (the compiled path's reference and fallback).

    Gives every error message of :func:`trim_batch`.
    """
    n = p.shape[1]
    lam, g_ref = solve_lambda(p, u, n_nodes=n_nodes, names=names, return_g=True)
    radius = p[_IR]
    zeros = np.zeros(n)
    theta = np.arctan(g_ref)
    out = _ref_mapped(n_nodes, "heave", n)(lam[None, :], theta[None, :], u, p)
    a, b = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
    lift_ok = (b > 0) & (a < 0)
    if not lift_ok.all():
        bad = int(np.flatnonzero(~lift_ok)[0])
        raise TrimError(
            f"no steady autorotation for {_name(bad, names)} at {_describe(p[:, bad], u[:, bad])}: "
            f"at the yaw-balance tip-speed ratio lambda={lam[bad]:.4g} (Eq. 20) the blade gives "
            f"no upward force to balance the weight (Eq. 18 needs a positive phi_dot^2; "
            f"got phi_dot^2 = {-a[bad] / b[bad] if b[bad] != 0 else float('inf'):.4g})")
    phi_dot = np.sqrt(-a / b)
    v0 = u[2] - lam * phi_dot * radius
    x = np.vstack([theta, zeros, phi_dot, v0])
    f = get_model(n_nodes).map("f", n)
    res = scaled_residual(np.asarray(f(x, u, p)), x, p)
    if not np.all(res <= RESIDUAL_TOL):
        bad = int(np.flatnonzero(~(res <= RESIDUAL_TOL))[0])
        raise TrimError(
            f"trim of {_name(bad, names)} at {_describe(p[:, bad], u[:, bad])} did not reach an "
            f"equilibrium: scaled residual {res[bad]:.3g} > {RESIDUAL_TOL:g} after the paper's "
            f"procedure (Eq. 20 root lambda={lam[bad]:.6g}); try method='newton'")
    return BatchTrim(x=x, u=u, p=p, lam=lam, residual=res)


def solve_lambda(p, u, *, n_nodes: int = DEFAULT_NODES, names=None, return_g: bool = False):
    """Tip-speed ratio of the yaw balance Eq. 20 for each column (vectorised).

    The stable root (where the yaw moment changes from decelerating to
    accelerating as lambda grows) is bracketed on a log grid of
    :data:`LAMBDA_RANGE` (then, for a column without a root there, of
    :data:`LAMBDA_RANGE_WIDE`) and refined by safeguarded Newton with the
    exact AD derivative.  Independent of a constant chord.

    Parameters
    ----------
    p : ndarray, shape (len(PARAM_NAMES), N)
    u : ndarray, shape (3, N)
    return_g : bool, optional
        Also return ``tan(theta)`` at the root.

    Raises
    ------
    TrimError
        If a column has no such root.
    """
    n = p.shape[1]
    newton = _ref_mapped(n_nodes, "yaw_newton", n)
    # 1. bracket the Eq. 20 root: first sign change - to + on a log grid
    grid = np.geomspace(*LAMBDA_RANGE, _N_SCAN)
    scan = _ref_mapped(n_nodes, "yaw", n * _N_SCAN)
    ys = np.asarray(scan(np.repeat(grid, n)[None, :], np.tile(u, _N_SCAN),
                         np.tile(p, _N_SCAN))).reshape(_N_SCAN, n)
    up = (ys[:-1] < 0) & (ys[1:] >= 0)
    has_root = up.any(axis=0)
    k = np.argmax(up, axis=0)
    lo = grid[k].copy()
    hi = grid[k + 1].copy()
    if not has_root.all():                 # widen the scan for those columns only
        miss = np.flatnonzero(~has_root)
        m = miss.size
        wide = np.geomspace(*LAMBDA_RANGE_WIDE, _N_SCAN_WIDE)
        scan_w = _ref_mapped(n_nodes, "yaw", m * _N_SCAN_WIDE)
        yw = np.asarray(scan_w(np.repeat(wide, m)[None, :], np.tile(u[:, miss], _N_SCAN_WIDE),
                               np.tile(p[:, miss], _N_SCAN_WIDE))).reshape(_N_SCAN_WIDE, m)
        upw = (yw[:-1] < 0) & (yw[1:] >= 0)
        found = upw.any(axis=0)
        if not found.all():
            bad = int(miss[np.flatnonzero(~found)[0]])
            j = int(np.flatnonzero(miss == bad)[0])
            raise TrimError(_no_root_message(bad, names, u[:, bad], yw[:, j],
                                             int((~found).sum())))
        kw = np.argmax(upw, axis=0)
        lo[miss], hi[miss] = wide[kw], wide[kw + 1]
    # 2. safeguarded Newton (bisection fallback) inside the bracket, on log(lambda)
    lam = np.sqrt(lo * hi)
    for _ in range(60):
        out = newton(lam[None, :], u, p)
        y, dy, g = (np.asarray(o).ravel() for o in out)
        neg = y < 0
        lo = np.where(neg, lam, lo)
        hi = np.where(neg, hi, lam)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            step = lam * np.exp(-y / (dy * lam))
        close = np.isfinite(step) & (np.abs(step - lam) <= 1e-13 * lam)
        ok = close | (np.isfinite(step) & (step >= lo) & (step <= hi))
        lam = np.where(ok, step, np.sqrt(lo * hi))
        if np.all(close):
            break
    if return_g:
        out = newton(lam[None, :], u, p)
        return lam, np.asarray(out[2]).ravel()
    return lam


def _name(i, names):
    return f"specimen {names[i]!r}" if names is not None else f"specimen #{i}"


def _no_root_message(i, names, u_col, ys, n_bad):
    psi, cd0, _ = u_col
    lo, hi = LAMBDA_RANGE_WIDE
    span = f"lambda in [{lo:g}, {hi:g}]"
    if abs(psi) < 1e-12 and cd0 <= 0:
        # proven: no root at any lambda, not only in the scanned range
        head = f"no steady autorotation for {_name(i, names)} at {_describe(None, u_col)}: "
        why = ("C_D0 <= 0 admits no autorotation at psi = 0 (Eq. 27): every blade element "
               "accelerates the spin at any tip-speed ratio, so the yaw balance Eq. 20 has no root")
    else:
        # only the scanned range is known: say so, do not claim none exists
        head = (f"no steady autorotation found for {_name(i, names)} at "
                f"{_describe(None, u_col)}: none found for {span}: ")
        if np.all(ys > 0):
            why = ("the yaw moment of Eq. 20 accelerates the spin at every scanned tip-speed "
                   f"ratio {span}")
        elif np.all(ys < 0):
            why = ("the yaw moment of Eq. 20 decelerates the spin at every scanned tip-speed "
                   f"ratio {span} (drag too large for this feathering angle)")
        else:
            why = f"the yaw moment of Eq. 20 has no stable (- to +) sign change for {span}"
    tried = (f"; tried a {_N_SCAN}-point log scan of lambda in [{LAMBDA_RANGE[0]:g}, "
             f"{LAMBDA_RANGE[1]:g}], then a {_N_SCAN_WIDE}-point scan of {span}")
    more = f" ({n_bad - 1} more specimen(s) failed)" if n_bad > 1 else ""
    return head + why + tried + more


def _check_inputs(psi, cd0, w):
    for name, val in (("psi", psi), ("cd0", cd0), ("w", w)):
        real(name, val, what="trim input")
    if abs(psi) >= math.pi / 2:
        raise InputError(f"trim input 'psi' must be in (-90, 90) deg (radians: |psi| < pi/2), "
                         f"got {psi!r} rad")


def trim(params: SamaraParams, psi: float = 0.0, cd0: float | None = None, w: float = 0.0, *,
         method: str = "paper", x0=None, n_nodes: int = DEFAULT_NODES) -> TrimResult:
    """Steady autorotation of one specimen.

    Parameters
    ----------
    params : str, Path or SamaraParams
        The specimen: a catalogue name, a TOML path or parameters (see
        :func:`samara_ctrl.plant.as_params`).
    psi : float, optional
        Feathering/roll angle (rad), default 0.
    cd0 : float, optional
        Drag coefficient input; default the specimen's ``params.cd0``.
    w : float, optional
        Vertical wind (m/s, positive up), default 0.
    method : {"paper", "newton"}, optional
        Solver (see module docstring).
    x0 : array_like, optional
        Initial guess ``(theta, theta_dot, phi_dot, v0)`` for ``"newton"``.
    n_nodes : int, optional
        Quadrature node count.

    Returns
    -------
    TrimResult

    Raises
    ------
    TrimError
        If no equilibrium exists or none is found.

    Examples
    --------
    >>> from samara_ctrl.plant import specimen, trim
    >>> t = trim(specimen("norberg"))
    >>> round(t.theta_deg, 1)
    20.0
    """
    params = as_params(params)
    cd0 = params.cd0_input(cd0)
    _check_inputs(psi, cd0, w)
    if method == "paper":
        from ._trim_fused import trim_one
        x, u, lam, res = trim_one(params.vector(), float(psi), float(cd0), float(w), n_nodes)
        if x is None:         # not accepted by the compiled trim: the Python procedure decides
            bt = _paper_python(params.vector()[:, None], u[:, None], n_nodes, [params.name])
            x, lam, res = bt.x[:, 0], float(bt.lam[0]), float(bt.residual[0])
    elif method == "newton":
        from ._newton import newton_trim
        x, u, res = newton_trim(params, float(psi), float(cd0), float(w), x0, n_nodes)
        lam = -(x[3] - w) / (x[2] * params.radius)
    else:
        raise InputError(f"unknown trim method {method!r}; use 'paper' or 'newton'")
    return TrimResult(params.name, np.array(x, dtype=float), np.array(u, dtype=float),
                      float(lam), float(res), method, params, int(n_nodes))
