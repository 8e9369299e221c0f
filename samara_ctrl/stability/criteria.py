"""Stability criteria and the paper's C_D0 bounds (Secs. 4 and 5).

Part of :mod:`samara_ctrl.stability`:

* the C_D0 bounds: the necessary condition Eq. 25/26
  (:func:`cd0_bound_eq26`), the per-station bound Eq. 42
  (:func:`cd0_bound_eq42`) and its conservative tip value Eq. 44
  (:func:`cd0_bound_eq44`);
* :class:`Criterion`, one criterion as a signed margin (> 0 holds);
* :func:`evaluate_criteria`, the list of criteria of one equilibrium (Eq. 33, Eq. 36,
  Eq. 41, Eq. 26, Eq. 44, the eigenvalues of ``A_e`` and of the blocks of
  Eqs. 32 and 35, the Routh first column), and :func:`cd0_bounds`, the
  bounds evaluated at the equilibrium's own lambda.  :func:`analyse
  <samara_ctrl.stability.analysis.analyse>` calls both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from samara_ctrl.results import JSONResult

__all__ = ["Criterion", "evaluate_criteria", "cd0_bounds",
           "cd0_bound_eq26", "cd0_bound_eq42", "cd0_bound_eq44", "ROLES", "PSI0_NOTE"]

#: The role of a criterion: what it is evidence of.
PSI0_ROLE = "psi = 0 argument"
ROLES = ("stability test", PSI0_ROLE, "existence condition")
#: The note of a psi = 0 argument evaluated at psi != 0.
PSI0_NOTE = "derived for ψ = 0; not a stability test at this ψ"


# ----------------------------------------------------------------------
# the paper's bounds
# ----------------------------------------------------------------------
def cd0_bound_eq26(lam: float, r0_frac: float) -> float:
    """Necessary condition Eq. 26: ``C_D0 < pi lambda^2 R^2 / (2 r0^2)``.

    ``r0_frac = r0 / R``; e.g. 2.45 at lambda = 0.25 and 3.08 at 0.28 for
    ``r0 = 0.2 R``.

    Parameters
    ----------
    lam : float
        Tip-speed ratio lambda.
    r0_frac : float
        Blade root station ``r0 / R``.

    Returns
    -------
    float
    """
    return math.pi * lam**2 / (2.0 * r0_frac**2)


def _eq42(k):
    k2 = np.asarray(k, dtype=float) ** 2
    return 4.0 * np.pi * (np.sqrt(1.0 + k2) + k2 / (2.0 * (1.0 + k2)) - 1.0)


def cd0_bound_eq42(lam: float, chi) -> np.ndarray:
    """Per-station bound Eq. 42 with ``v0/(r phi_dot) = lambda / chi``.

    ``C_D0 <= 4 pi (sqrt(1 + k^2) + k^2 / (2 (1 + k^2)) - 1)``, ``k = lambda/chi``;
    it makes the integrand of Eq. 41 (hence A34) negative at that station.

    Parameters
    ----------
    lam : float
        Tip-speed ratio lambda.
    chi : float or array_like
        Blade stations ``r / R``.

    Returns
    -------
    ndarray
        The bound at each station.
    """
    return _eq42(lam / np.asarray(chi, dtype=float))


def cd0_bound_eq44(lam: float, rf_frac: float = 0.9) -> float:
    """Conservative bound Eq. 44: Eq. 42 at the tip station ``chi = rf / R``.

    The Eq. 42 bound grows with ``k = lambda/chi``, so its smallest value on
    the blade is at ``chi = rf`` (0.9 in the paper): 0.93 at lambda = 0.25
    and 1.15 at 0.28 (the paper prints 1.14).

    Parameters
    ----------
    lam : float
        Tip-speed ratio lambda.
    rf_frac : float, optional
        Blade tip station ``rf / R``.

    Returns
    -------
    float
    """
    return float(_eq42(lam / rf_frac))


# ----------------------------------------------------------------------
# criteria
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class Criterion(JSONResult):
    """One stability criterion as a signed margin.

    Attributes
    ----------
    name : str
    equation : str
        Where the paper states it.
    statement : str
        The inequality, in words.
    holds : bool
    margin : float
        Signed distance from failing, in the criterion's own units
        (> 0 holds, < 0 fails).
    relative : float
        ``margin`` divided by a natural scale of the compared terms, so that
        criteria can be compared (dimensionless).
    role : str
        What the criterion is evidence of (:data:`ROLES`):
        ``"stability test"`` (the eigenvalues of ``A_e``, the Routh array:
        conclusive at any psi), ``"psi = 0 argument"`` (the paper's Sec. 5
        argument on the decoupled ``A_e*``, Eqs. 32-36 and 41-44, derived
        for psi = 0) or ``"existence condition"`` (Eq. 26, necessary for an
        equilibrium to exist; not about stability).
    applies : bool
        False for a ``"psi = 0 argument"`` evaluated at psi != 0: its
        value is computed, but it is not a stability test there.
    note : str
        Why it does not apply (:data:`PSI0_NOTE`), else empty.
    """

    name: str
    equation: str
    statement: str
    holds: bool
    margin: float
    relative: float
    role: str = "stability test"
    applies: bool = True
    note: str = ""

    @classmethod
    def of(cls, name, equation, statement, margin, scale, role="stability test", psi=0.0,
           inclusive=False):
        """The criterion ``margin > 0`` (``>= 0`` if inclusive) with relative margin ``margin / |scale|``.

        Parameters
        ----------
        name, equation, statement : str
            Key, where the paper states it, and the inequality in words.
        margin : float
            Signed margin (> 0 holds).
        scale : float
            Natural scale of the compared terms (0 or None: 1).
        role : str, optional
            One of :data:`ROLES`.
        psi : float, optional
            Feathering angle (rad) of the equilibrium; a ``"psi = 0
            argument"`` at ``psi != 0`` gets ``applies=False`` and the note
            :data:`PSI0_NOTE`.
        inclusive : bool, optional
            The paper's inequality is ``<=`` (Eq. 44): a zero margin holds.

        Returns
        -------
        Criterion
        """
        scale = abs(scale) if scale else 1.0
        applies = role != PSI0_ROLE or psi == 0.0
        holds = margin >= 0 if inclusive else margin > 0
        return cls(name, equation, statement, bool(holds), float(margin),
                   float(margin / scale), role, applies, "" if applies else PSI0_NOTE)


def stations(r0, rf, n_nodes: int) -> np.ndarray:
    """Gauss-Legendre blade stations ``chi = r / R`` on ``[r0, rf]``.

    Parameters
    ----------
    r0, rf : float or ndarray, shape (N,)
        Root and tip stations (fractions of the radius).
    n_nodes : int
        Number of stations.

    Returns
    -------
    ndarray, shape (n_nodes,) or (n_nodes, N)
    """
    xi, _ = np.polynomial.legendre.leggauss(n_nodes)
    xi = xi if np.ndim(r0) == 0 else xi[:, None]
    return r0 + 0.5 * (rf - r0) * (xi + 1.0)


def _stations(params, n_nodes: int) -> np.ndarray:
    return stations(params.r0, params.rf, n_nodes)


def cd0_bounds(tr, n_nodes: int) -> dict:
    """The C_D0 bounds of Eqs. 26, 42 and 44 at the equilibrium's own lambda.

    Parameters
    ----------
    tr : TrimResult
        The equilibrium (its ``lam``, ``cd0`` and ``params`` are used).
    n_nodes : int
        Number of blade stations of the Eq. 42 bound (the quadrature nodes).

    Returns
    -------
    dict
        ``lambda``, ``cd0`` and, for ``eq26``, ``eq44`` and ``eq42`` (per
        station ``chi``), the bound, the margin ``bound - cd0`` and whether it
        holds.
    """
    p, lam, cd0 = tr.params, tr.lam, tr.cd0
    b26 = cd0_bound_eq26(lam, p.r0)
    b44 = cd0_bound_eq44(lam, p.rf)
    chi = _stations(p, n_nodes)
    b42 = cd0_bound_eq42(lam, chi)
    return {
        "lambda": lam, "cd0": cd0,
        "eq26": {"bound": b26, "margin": b26 - cd0, "holds": bool(cd0 < b26)},
        "eq44": {"bound": b44, "margin": b44 - cd0, "holds": bool(cd0 <= b44)},
        "eq42": {"chi": chi.tolist(), "bound": b42.tolist(), "min_bound": float(b42.min()),
                 "margin": float(b42.min() - cd0),
                 "stations_holding": int(np.sum(cd0 <= b42)), "stations": int(chi.size)},
    }


def evaluate_criteria(A: np.ndarray, blocks: dict, eig_A: list, routh, bounds: dict, *,
                      psi: float = 0.0) -> dict:
    """The stability criteria of one equilibrium, each as a :class:`Criterion`.

    The paper's Sec. 5 argument (Eqs. 32-36 on the decoupled ``A_e*``, and
    the ``A34 < 0`` bounds of Eqs. 41-44) is derived for psi = 0; at any
    other psi those criteria are still evaluated but marked
    ``applies=False`` with the note :data:`PSI0_NOTE`.  Only the eigenvalues
    of ``A_e`` and the Routh array (``role="stability test"``) decide
    stability at every psi.

    Parameters
    ----------
    A : ndarray, shape (4, 4)
        ``A_e`` (states ``theta, theta_dot, phi_dot, v0``).
    blocks : dict
        At least ``A_star_1`` and ``A_star_2``, as from :func:`decompose
        <samara_ctrl.stability.analysis.decompose>`.
    eig_A : list of Eigenvalue
        Eigenvalues of ``A_e``.
    routh : RouthResult
        The Routh array of the characteristic polynomial.
    bounds : dict
        The C_D0 bounds, as from :func:`cd0_bounds`.
    psi : float, optional
        Feathering angle (rad) of the equilibrium.

    Returns
    -------
    dict
        ``{key: Criterion}`` in the order ``eq33_A21``, ``eq33_A22``,
        ``eq36_trace``, ``eq36_det``, ``a34_negative``, ``eq26_necessary``,
        ``eq44_cd0``, ``eig_A``, ``routh``, ``eig_A_star_1``,
        ``eig_A_star_2``.
    """
    cd0 = bounds["cd0"]
    b26, b44 = bounds["eq26"]["bound"], bounds["eq44"]["bound"]
    arg = {"role": PSI0_ROLE, "psi": float(psi)}
    crit = {}
    crit["eq33_A21"] = Criterion.of("eq33_A21", "Eq. 33", "A21 < 0", -A[1, 0], A[1, 0], **arg)
    crit["eq33_A22"] = Criterion.of("eq33_A22", "Eq. 33", "A22 < 0", -A[1, 1], A[1, 1], **arg)
    tr2 = A[2, 2] + A[3, 3]
    crit["eq36_trace"] = Criterion.of("eq36_trace", "Eq. 36", "A33 + A44 < 0", -tr2,
                                      abs(A[2, 2]) + abs(A[3, 3]), **arg)
    det2 = A[2, 2] * A[3, 3] - A[2, 3] * A[3, 2]
    crit["eq36_det"] = Criterion.of("eq36_det", "Eq. 36", "A33 A44 > A34 A43", det2,
                                    abs(A[2, 2] * A[3, 3]) + abs(A[2, 3] * A[3, 2]), **arg)
    crit["a34_negative"] = Criterion.of("a34_negative", "Eq. 41", "A34 < 0 (sufficient for "
                                        "the Eq. 36 determinant condition)", -A[2, 3], A[2, 3],
                                        **arg)
    crit["eq26_necessary"] = Criterion.of(
        "eq26_necessary", "Eq. 25/26", f"C_D0 < pi lambda^2 R^2/(2 r0^2) = {b26:.4g}",
        b26 - cd0, b26, role="existence condition")
    crit["eq44_cd0"] = Criterion.of("eq44_cd0", "Eq. 44",
                                    f"C_D0 <= {b44:.4g} (A34 < 0 at every station)",
                                    b44 - cd0, b44, inclusive=True, **arg)
    max_re = max(e.value.real for e in eig_A)
    crit["eig_A"] = Criterion.of("eig_A", "Eq. 29", "all eigenvalues of A_e in the left "
                                 "half plane", -max_re, max(e.omega_n for e in eig_A))
    # Routh: smallest first-column entry; relative to the largest entry of its own row
    rows = [np.abs(np.asarray(r, dtype=float)).max() or 1.0 for r in routh.table]
    rel_routh = min(c / s for c, s in zip(routh.first_column, rows))
    crit["routh"] = Criterion(
        "routh", "Eq. 30", "Routh first column of Eq. 30 all positive", bool(routh.stable),
        float(min(routh.first_column)), float(rel_routh))
    for key, sub in (("eig_A_star_1", blocks["A_star_1"]), ("eig_A_star_2", blocks["A_star_2"])):
        re = max(np.linalg.eigvals(sub).real)
        crit[key] = Criterion.of(key, "Eq. 32" if key.endswith("1") else "Eq. 35",
                                 f"{'A*_e,1' if key.endswith('1') else 'A*_e,2'} stable",
                                 -re, np.max(np.abs(np.linalg.eigvals(sub))), **arg)
    return crit
