"""The paper's Appendix (Eqs. A1-A12) checked against the exact AD Jacobian.

Part of :mod:`samara_ctrl.stability`.

McConnell & Das (2023) give the entries ``A_ij = d f_i / d x_j`` of the
linearised ``psi = 0`` dynamics (Eq. 29) as closed-form blade integrals.
This module implements them twice, both as *analytic formulas* evaluated
by Gauss-Legendre quadrature over ``r in [r0 R, rf R]`` with the constant
chord ``w(r) = chord``:

:func:`printed_entries`
    Eqs. A1-A12 exactly as printed (OCR transcription), slips included.
:func:`corrected_entries`
    The entries re-derived by hand from the state-space form Eq. 28 with
    the loads of Eqs. 8, 9, 12 and 19; the entries found right are the
    printed ones, passed through.

and :func:`check_appendix` compares both with the exact CasADi Jacobian of
the one model (:func:`samara_ctrl.plant.jacobians`).  These
formulas are the one allowed second copy of the dynamics, used only to
check; nothing here calls or re-implements the model's right-hand side.

Notation (all at the trim ``e``): ``v = v0_e - w`` (air-relative vertical
speed, < 0 when descending), ``phi_dot_e``, ``theta_e``, ``C_D0`` the
``cd0`` input, ``I = f m R^2 / 3`` and ``S(r) = sqrt(r^2 phi_dot_e^2 + v^2)``.
Every integral is one of ``J(k, e) = int r^k w S^e dr`` with
``e in {0, 1, -1, -3}``.

Derivation sketch (psi = 0)
---------------------------
With ``p = r phi_dot cos(theta)`` and ``q = v cos(theta) + r theta_dot``
(Eq. 12: ``|U|^2 = p^2 + q^2``, ``sin(alpha) = -q/|U|``,
``cos(alpha) = p/|U|``) and Eq. 19, the element loads of Eq. 8 are
``dF_y = rho w/2 g_y dr``, ``dF_z = -rho w/2 g_z dr`` with::

    g_y = 2 pi q^2 - 2 pi p q^2/|U| - C_D0 p |U|
    g_z = 2 pi p q + 2 pi q^3/|U| + C_D0 q |U|

so that (Eq. 9) ``M_y = rho/2 int r w g_z``, ``M_z = rho/2 int r w g_y``,
``F_z = -rho/2 int w g_z``.  Both are homogeneous of degree 2 in
``(p, q)``; at ``theta_dot = 0``, ``d(p, q)/d theta = -tan(theta) (p, q)``
so every ``d load / d theta = -2 tan(theta) load``.  The remaining
derivatives are ``dp/dphi_dot = r cos``, ``dq/dtheta_dot = r``,
``dq/dv0 = cos`` with, at the trim (``|U| = cos(theta) S``)::

    dg_z/dp = cos [2 pi v - 2 pi r phi_dot v^3/S^3 + C_D0 r phi_dot v/S]
    dg_z/dq = cos [2 pi r phi_dot + 6 pi v^2/S - 2 pi v^4/S^3 + C_D0 (S + v^2/S)]
    dg_y/dp = cos [-2 pi v^2/S + 2 pi r^2 phi_dot^2 v^2/S^3 - C_D0 (S + r^2 phi_dot^2/S)]
    dg_y/dq = cos [4 pi v - 4 pi r phi_dot v/S + 2 pi r phi_dot v^3/S^3 - C_D0 r phi_dot v/S]

Chain rule through ``f2 = -M_y/I - phi_dot^2 sin cos``,
``f3 = M_z/(I cos) + 2 phi_dot theta_dot tan`` and
``f4 = -g + F_z cos/m`` gives all twelve entries (see
``docs/appendix_errata.md``).  Two printed entries disagree with it
(:data:`ERRATA`): the ``C_D0`` term of A21 carries a spurious factor
``phi_dot_e``, and the ``C_D0`` term of A23 has ``S`` in the numerator
where ``1/S`` belongs.  A42 is correct but labelled ``d f4/d theta``
instead of ``d f4/d theta_dot``.

Two consequences of the trim conditions (Eq. 13) are noted but *not*
used here, so that every formula stays an explicit Jacobian valid
independently of the trim residual: ``A21 = -phi_dot_e^2`` and
``A41 = -3 g tan(theta_e)`` exactly at the trim.

Relative error
--------------
``rel = |value - ad| / max(|ad|, ZERO_FLOOR * max_j |ad_ij|)``: relative to
the entry itself, except that an entry whose true value is below
``ZERO_FLOOR = 1e-3`` of the largest entry of its row of ``A`` (only A31,
which is 0 at the trim and ~1e-10 in AD from the trim residual) is
measured against that fraction of the row scale.  An entry is an erratum
when the printed form's ``rel > ERRATUM_TOL = 1e-6``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from samara_ctrl.plant import DEFAULT_NODES, TrimResult
from samara_ctrl.errors import InputError, InputTypeError
from samara_ctrl.results import JSONResult

__all__ = [
    "ENTRIES", "ERRATA", "NOTES", "ZERO_FLOOR", "ERRATUM_TOL",
    "printed_entries", "corrected_entries", "check_appendix",
    "EntryCheck", "AppendixCheck",
]

#: Entry names, in row-major order (row 1 of A is [0, 1, 0, 0]).
ENTRIES = ("A21", "A22", "A23", "A24", "A31", "A32", "A33", "A34",
           "A41", "A42", "A43", "A44")
#: Index (row, column) of each entry in the 4x4 A (0-based).
INDEX = {name: (int(name[1]) - 1, int(name[2]) - 1) for name in ENTRIES}
#: The entries whose printed formula is wrong (found by this check).
ERRATA = ("A21", "A23")
#: Fraction of the row's largest |entry| used as the floor of the scale.
ZERO_FLOOR = 1e-3
#: Printed relative error above which an entry is called an erratum.
ERRATUM_TOL = 1e-6

#: What is wrong (or right) in print, per entry.
NOTES = {
    "A21": "erratum: C_D0 term has a spurious factor phi_dot_e; should be "
           "C_D0 rho v sin(2 theta)/(2I) int r w S dr (dimensionally wrong as printed)",
    "A22": "correct as printed",
    "A23": "erratum: C_D0 term integrand printed r^3 w S; should be r^3 w / S "
           "(sqrt in the denominator; dimensionally wrong as printed)",
    "A24": "correct as printed",
    "A31": "correct as printed (0: M_z = 0 and d M_z/d theta = -2 tan M_z = 0 at the trim)",
    "A32": "correct as printed",
    "A33": "correct as printed",
    "A34": "correct as printed",
    "A41": "correct as printed (equals -3 g tan(theta_e) at the trim)",
    "A42": "correct value; label slip: printed as d f4/d theta, it is d f4/d theta_dot",
    "A43": "correct as printed",
    "A44": "correct as printed",
}


# ----------------------------------------------------------------------
# equilibrium quantities and the blade integrals
# ----------------------------------------------------------------------
class _Eq:
    """Equilibrium scalars and ``J(k, e) = int r^k w S^e dr`` by quadrature."""

    def __init__(self, tr: TrimResult, n_nodes: int):
        if not isinstance(tr, TrimResult):
            raise InputTypeError(f"expected a TrimResult, got {type(tr).__name__}")
        if int(n_nodes) != n_nodes or n_nodes < 1:
            raise InputError(f"n_nodes must be a positive integer, got {n_nodes!r}")
        p = tr.params
        psi_eff = tr.psi + p.psi0
        if abs(psi_eff) > 0.0:
            raise InputError(
                f"the Appendix (Eqs. A1-A12) is for psi = 0; this trim has psi = "
                f"{math.degrees(tr.psi):.6g} deg (psi + psi0 = {math.degrees(psi_eff):.6g} deg)")
        for key, neutral, what in (("k_lev", 1.0, "LEV lift gain"), ("cds", 0.0, "seed drag"),
                                   ("m_a", 0.0, "added mass")):
            if getattr(p, key) != neutral:
                raise InputError(
                    f"the Appendix assumes the paper's model; parameter {key!r} ({what}) must be "
                    f"{neutral:g}, got {getattr(p, key)!r}")
        if abs(float(tr.x[1])) > 0.0:
            raise InputError(f"the Appendix linearises about theta_dot = 0, got {tr.x[1]!r}")
        self.theta = tr.theta
        self.phid = tr.phi_dot
        self.v = tr.v0 - tr.w                       # air-relative, < 0 descending
        self.cd0 = tr.cd0
        self.rho = p.rho
        self.I = p.inertia
        self.m = p.mass
        self.c = math.cos(self.theta)
        self.s = math.sin(self.theta)
        xi, wi = np.polynomial.legendre.leggauss(int(n_nodes))
        a, b = p.r0 * p.radius, p.rf * p.radius
        half = 0.5 * (b - a)
        self.r = a + half * (xi + 1.0)
        self.wq = half * wi * p.chord               # constant chord w(r)
        self.S = np.sqrt(self.r**2 * self.phid**2 + self.v**2)
        self._cache = {}

    def J(self, k: int, e: int) -> float:
        """``int_{r0 R}^{rf R} r^k w(r) S^e dr``."""
        key = (k, e)
        if key not in self._cache:
            self._cache[key] = float(np.dot(self.wq, self.r**k * self.S**e))
        return self._cache[key]


def _printed(q: _Eq) -> dict:
    """Eqs. A1-A12 exactly as printed."""
    pi, rho, v, ph, cd0, I, m = math.pi, q.rho, q.v, q.phid, q.cd0, q.I, q.m
    c, s, J = q.c, q.s, q.J
    s2, c2t = math.sin(2 * q.theta), math.cos(2 * q.theta)
    return {
        # (A1)
        "A21": (pi * rho * v * ph * s2 / I * J(2, 0)
                + pi * rho * v**3 * s2 / I * J(1, -1)
                + cd0 * rho * v * ph * s2 / (2 * I) * J(1, 1)
                - ph**2 * c2t),
        # (A2)
        "A22": (-pi * rho * ph * c / I * J(3, 0)
                + pi * rho * v**4 * c / I * J(2, -3)
                - cd0 * rho * c / (2 * I) * J(2, 1)
                - rho * v**2 * c * (6 * pi + cd0) / (2 * I) * J(2, -1)),
        # (A3)
        "A23": (-pi * rho * v * c**2 / I * J(2, 0)
                + pi * rho * v**3 * ph * c**2 / I * J(3, -3)
                - cd0 * rho * v * ph * c**2 / (2 * I) * J(3, 1)
                - ph * s2),
        # (A4)
        "A24": (-pi * rho * ph * c**2 / I * J(2, 0)
                + pi * rho * v**4 * c**2 / I * J(1, -3)
                - cd0 * rho * c**2 / (2 * I) * J(1, 1)
                - rho * v**2 * c**2 * (6 * pi + cd0) / (2 * I) * J(1, -1)),
        # (A5)
        "A31": 0.0,
        # (A6)
        "A32": (2 * pi * rho * v / I * J(2, 0)
                + pi * rho * v**3 * ph / I * J(3, -3)
                - rho * v * ph * (4 * pi + cd0) / (2 * I) * J(3, -1)
                + 2 * ph * math.tan(q.theta)),
        # (A7)
        "A33": (-pi * rho * v**2 * c / I * J(2, -1)
                + pi * rho * v**2 * ph**2 * c / I * J(4, -3)
                - cd0 * rho * c / (2 * I) * J(2, 1)
                - cd0 * rho * ph**2 * c / (2 * I) * J(4, -1)),
        # (A8)
        "A34": (2 * pi * rho * v * c / I * J(1, 0)
                + pi * rho * v**3 * ph * c / I * J(2, -3)
                - rho * v * ph * c * (4 * pi + cd0) / (2 * I) * J(2, -1)),
        # (A9)
        "A41": (3 * pi * rho * v * ph * s * c**2 / m * J(1, 0)
                + 3 * pi * rho * v**3 * s * c**2 / m * J(0, -1)
                + 3 * cd0 * rho * v * s * c**2 / (2 * m) * J(0, 1)),
        # (A10), labelled d f4/d theta in print; it is d f4/d theta_dot
        "A42": (-pi * rho * ph * c**2 / m * J(2, 0)
                + pi * rho * v**4 * c**2 / m * J(1, -3)
                - rho * v**2 * c**2 * (6 * pi + cd0) / (2 * m) * J(1, -1)
                - cd0 * rho * c**2 / (2 * m) * J(1, 1)),
        # (A11)
        "A43": (-pi * rho * v * c**3 / m * J(1, 0)
                + pi * rho * v**3 * ph * c**3 / m * J(2, -3)
                - cd0 * rho * v * ph * c**3 / (2 * m) * J(2, -1)),
        # (A12)
        "A44": (-pi * rho * ph * c**3 / m * J(1, 0)
                - rho * v**2 * c**3 * (6 * pi + cd0) / (2 * m) * J(0, -1)
                - cd0 * rho * c**3 / (2 * m) * J(0, 1)
                + pi * rho * v**4 * c**3 / m * J(0, -3)),
    }


def _corrections(q: _Eq) -> dict:
    """Hand-derived replacements for the entries in :data:`ERRATA`.

    A21 = -(1/I) dM_y/dtheta - phi_dot^2 cos(2 theta) with
    dM_y/dtheta = -2 tan(theta) M_y and
    M_y = rho cos^2/2 int r w [2 pi r phi_dot v + 2 pi v^3/S + C_D0 v S].

    A23 = -(1/I) dM_y/dphi_dot - phi_dot sin(2 theta) with
    dM_y/dphi_dot = rho/2 int r w (dg_z/dp) r cos,
    dg_z/dp = cos [2 pi v - 2 pi r phi_dot v^3/S^3 + C_D0 r phi_dot v/S].
    """
    pi, rho, v, ph, cd0, I = math.pi, q.rho, q.v, q.phid, q.cd0, q.I
    c, J = q.c, q.J
    s2, c2t = math.sin(2 * q.theta), math.cos(2 * q.theta)
    return {
        "A21": (pi * rho * v * ph * s2 / I * J(2, 0)
                + pi * rho * v**3 * s2 / I * J(1, -1)
                + cd0 * rho * v * s2 / (2 * I) * J(1, 1)       # no phi_dot
                - ph**2 * c2t),
        "A23": (-pi * rho * v * c**2 / I * J(2, 0)
                + pi * rho * v**3 * ph * c**2 / I * J(3, -3)
                - cd0 * rho * v * ph * c**2 / (2 * I) * J(3, -1)  # 1/S, not S
                - ph * s2),
    }


def printed_entries(tr: TrimResult, n_nodes: int = DEFAULT_NODES) -> dict:
    """Entries A21..A44 of Eqs. A1-A12 exactly as printed.

    Parameters
    ----------
    tr : TrimResult
        A ``psi = 0`` trim of the paper's model (neutral ``k_lev``, ``cds``,
        ``m_a``, ``psi0``).
    n_nodes : int, optional
        Gauss-Legendre nodes for the integrals over ``[r0 R, rf R]``.

    Returns
    -------
    dict
        ``{"A21": float, ..., "A44": float}`` (SI units).

    Raises
    ------
    ValueError
        If ``psi != 0`` (the message names psi), or an optional model
        effect is switched on.
    """
    return {k: float(v) for k, v in _printed(_Eq(tr, n_nodes)).items()}


def corrected_entries(tr: TrimResult, n_nodes: int = DEFAULT_NODES) -> dict:
    """Entries A21..A44 with the :data:`ERRATA` replaced by hand-derived forms.

    Same arguments and errors as :func:`printed_entries`.  Entries found
    right are the printed formulas, passed through.

    Parameters
    ----------
    tr : TrimResult
        An equilibrium at ``psi = 0``.
    n_nodes : int, optional
        Gauss-Legendre nodes of the blade integrals.

    Returns
    -------
    dict
        ``{name: value}`` for ``A21`` ... ``A44``.
    """
    q = _Eq(tr, n_nodes)
    out = _printed(q)
    out.update(_corrections(q))
    return {k: float(v) for k, v in out.items()}


# ----------------------------------------------------------------------
# the check
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class EntryCheck(JSONResult):
    """One Appendix entry compared with AD.

    Attributes
    ----------
    name : str
        ``"A21"`` ... ``"A44"``.
    printed, corrected, ad : float
        Printed formula, hand-corrected formula, exact AD Jacobian entry.
    scale : float
        Denominator of the relative errors (see module docstring).
    rel_error_printed, rel_error_corrected : float
    is_erratum : bool
        ``rel_error_printed > ERRATUM_TOL``.
    note : str
        What is wrong in print (or that it is right).
    """

    name: str
    printed: float
    corrected: float
    ad: float
    scale: float
    rel_error_printed: float
    rel_error_corrected: float
    is_erratum: bool
    note: str

@dataclass(frozen=True)
class AppendixCheck(JSONResult):
    """The Appendix checked against AD at one trim.

    Attributes
    ----------
    specimen : str
    n_nodes : int
    trim : dict
        ``TrimResult.to_dict()`` of the equilibrium.
    entries : tuple of EntryCheck
        In the order of :data:`ENTRIES`.
    """

    specimen: str
    n_nodes: int
    trim: dict
    entries: tuple

    def __getitem__(self, name: str) -> EntryCheck:
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(f"no entry {name!r}; entries are {list(ENTRIES)}")

    @property
    def errata(self) -> tuple:
        """Names of the entries whose printed form is wrong."""
        return tuple(e.name for e in self.entries if e.is_erratum)

    @property
    def max_rel_error_corrected(self) -> float:
        return max(e.rel_error_corrected for e in self.entries)

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {
            "specimen": self.specimen, "n_nodes": self.n_nodes, "trim": self.trim,
            "zero_floor": ZERO_FLOOR, "erratum_tol": ERRATUM_TOL,
            "errata": list(self.errata),
            "max_rel_error_corrected": self.max_rel_error_corrected,
            "entries": [e.to_dict() for e in self.entries],
        }

    def __str__(self) -> str:
        head = (f"Appendix A1-A12 vs exact AD Jacobian: {self.specimen!r} "
                f"(theta={self.trim['theta_deg']:.3f} deg, phi_dot={self.trim['phi_dot']:.4f} rad/s, "
                f"v0={self.trim['v0']:.4f} m/s, {self.n_nodes} nodes)")
        cols = (f"{'entry':5s} {'printed':>14s} {'corrected':>14s} {'AD':>14s} "
                f"{'rel(printed)':>12s} {'rel(corr.)':>10s}  note")
        lines = [head, cols, "-" * len(cols)]
        for e in self.entries:
            flag = "*" if e.is_erratum else " "
            lines.append(f"{e.name:5s} {e.printed:14.6e} {e.corrected:14.6e} {e.ad:14.6e} "
                         f"{e.rel_error_printed:12.2e} {e.rel_error_corrected:10.1e} {flag}{e.note}")
        lines.append(f"errata: {', '.join(self.errata) or 'none'}; "
                     f"max corrected rel error {self.max_rel_error_corrected:.1e}")
        return "\n".join(lines)


def check_appendix(tr: TrimResult, n_nodes: int = DEFAULT_NODES) -> AppendixCheck:
    """Compare printed and corrected Appendix entries with the AD Jacobian.

    The AD Jacobian is
    ``samara_ctrl.plant.jacobians(tr.x, tr.u, tr.params)[0]``
    with the same ``n_nodes``, so both sides integrate on the same nodes.
    Relative errors use ``max(|ad|, ZERO_FLOOR * max_j |ad_ij|)`` (see the
    module docstring).

    Parameters
    ----------
    tr : TrimResult
        An equilibrium at ``psi = 0``.
    n_nodes : int, optional
        Gauss-Legendre nodes of the blade integrals.

    Returns
    -------
    AppendixCheck

    Raises
    ------
    ValueError
        If ``psi != 0`` (the message names psi).
    """
    printed = printed_entries(tr, n_nodes)
    corrected = corrected_entries(tr, n_nodes)
    from samara_ctrl.plant import jacobians
    A = jacobians(tr.x, tr.u, tr.params, n_nodes=n_nodes)[0]
    rows = []
    for name in ENTRIES:
        i, j = INDEX[name]
        ad = float(A[i, j])
        scale = max(abs(ad), ZERO_FLOOR * float(np.max(np.abs(A[i]))), 1e-300)
        rp = abs(printed[name] - ad) / scale
        rc = abs(corrected[name] - ad) / scale
        rows.append(EntryCheck(name=name, printed=printed[name], corrected=corrected[name],
                               ad=ad, scale=scale, rel_error_printed=rp,
                               rel_error_corrected=rc, is_erratum=bool(rp > ERRATUM_TOL),
                               note=NOTES[name]))
    return AppendixCheck(specimen=tr.specimen, n_nodes=int(n_nodes), trim=tr.to_dict(),
                         entries=tuple(rows))
