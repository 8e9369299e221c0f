"""Linearised stability analysis of the autorotation equilibrium (paper Secs. 4, 5).

Part of :mod:`samara_ctrl.stability`.  Everything here starts from ``A_e``,
the exact AD Jacobian of the one model definition at the trim (Eq. 29), and
derives:

* the decoupled substitutes ``A_e*`` and ``A_bar_e`` of Eq. 31 and the
  sub-blocks ``A*_e,1`` (Eq. 32) and ``A*_e,2`` (Eq. 35)
  (:func:`decompose`);
* eigenvalues with damping ratios and time constants (:class:`Eigenvalue`,
  :func:`eigen_table`), and the rise-time estimate ``1.8 / omega_n`` of the
  dominant eigenvalue (:func:`rise_time`, end of Sec. 5);
* the characteristic polynomial, both from Eq. 30's closed form
  (:func:`charpoly_eq30`) and from the matrix;
* :func:`analyse`, which gathers all of it, the Routh-Hurwitz array
  (:mod:`samara_ctrl.stability.routh`) and the criteria and C_D0 bounds
  (:mod:`samara_ctrl.stability.criteria`) into a :class:`StabilityAnalysis`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from samara_ctrl.plant import DEFAULT_NODES, TrimResult, as_params, trim
from samara_ctrl.results import JSONResult

from .criteria import cd0_bounds, evaluate_criteria
from .routh import routh_array

__all__ = ["Eigenvalue", "StabilityAnalysis", "analyse", "decompose", "charpoly_eq30",
           "eigen_table", "rise_time"]


# ----------------------------------------------------------------------
# matrices
# ----------------------------------------------------------------------
def decompose(A: np.ndarray) -> dict:
    """The decoupled substitutes of Eq. 31 and the blocks of Eqs. 32 and 35.

    Parameters
    ----------
    A : ndarray, shape (4, 4) or (N, 4, 4)
        ``A_e`` with states ordered ``theta, theta_dot, phi_dot, v0``.

    Returns
    -------
    dict
        ``A_star`` (pitch block and yaw-heave block), ``A_bar``
        (pitch-heave 3x3 and the scalar yaw ``A33``), ``A_star_1``
        (2x2, Eq. 32), ``A_star_2`` (2x2, Eq. 35).
    """
    A = np.asarray(A, dtype=float)
    A_star = np.zeros_like(A)
    A_star[..., :2, :2] = A[..., :2, :2]
    A_star[..., 2:, 2:] = A[..., 2:, 2:]
    A_bar = np.zeros_like(A)
    keep = [0, 1, 3]
    for i in keep:
        for j in keep:
            A_bar[..., i, j] = A[..., i, j]
    A_bar[..., 2, 2] = A[..., 2, 2]
    return {"A_star": A_star, "A_bar": A_bar,
            "A_star_1": A[..., :2, :2].copy(), "A_star_2": A[..., 2:, 2:].copy()}


def charpoly_eq30(A: np.ndarray) -> np.ndarray:
    """Characteristic polynomial coefficients ``[1, c3, c2, c1, c0]`` by Eq. 30.

    The closed form is written in the entries ``A_ij`` of Eq. 29 (first
    row ``[0, 1, 0, 0]``).  It was re-derived from the principal minors and
    agrees with the transcription.

    Parameters
    ----------
    A : ndarray, shape (4, 4)
        ``A_e`` with states ordered ``theta, theta_dot, phi_dot, v0``.

    Returns
    -------
    ndarray, shape (5,)
    """
    a = {f"{i}{j}": A[i - 1, j - 1] for i in range(1, 5) for j in range(1, 5)}
    A21, A22, A23, A24 = a["21"], a["22"], a["23"], a["24"]
    A31, A32, A33, A34 = a["31"], a["32"], a["33"], a["34"]
    A41, A42, A43, A44 = a["41"], a["42"], a["43"], a["44"]
    c3 = -(A22 + A33 + A44)
    c2 = A22 * A33 + A33 * A44 + A44 * A22 - A23 * A32 - A34 * A43 - A42 * A24 - A21
    c1 = (-A22 * A33 * A44 - A23 * A34 * A42 - A43 * A32 * A24 + A22 * A34 * A43
          + A33 * A24 * A42 + A44 * A23 * A32 + A21 * A33 - A23 * A31 + A21 * A44 - A24 * A41)
    c0 = (A21 * A34 * A43 - A21 * A33 * A44 + A23 * A31 * A44 - A23 * A34 * A41
          + A24 * A41 * A33 - A24 * A31 * A43)
    return np.array([1.0, c3, c2, c1, c0])


@dataclass(frozen=True)
class Eigenvalue:
    """One eigenvalue with its damping ratio and time constant.

    Attributes
    ----------
    value : complex
        The eigenvalue (1/s).
    damping : float
        Damping ratio ``-Re / |value|`` (1 for a stable real pole).
    omega_n : float
        Natural frequency ``|value|`` (rad/s).
    time_constant : float
        ``1 / |Re|`` (s); ``inf`` on the imaginary axis.
    """

    value: complex
    damping: float
    omega_n: float
    time_constant: float

    @classmethod
    def of(cls, lam: complex) -> "Eigenvalue":
        lam = complex(lam)
        wn = abs(lam)
        zeta = -lam.real / wn if wn > 0 else 1.0
        tau = 1.0 / abs(lam.real) if lam.real != 0 else math.inf
        return cls(lam, zeta, wn, tau)

    def to_dict(self) -> dict:
        """JSON-ready dict (``time_constant`` ``None`` when infinite)."""
        return {"real": self.value.real, "imag": self.value.imag, "damping": self.damping,
                "omega_n": self.omega_n,
                "time_constant": self.time_constant if math.isfinite(self.time_constant) else None}


def eigen_table(M: np.ndarray) -> list:
    """Eigenvalues of ``M`` as :class:`Eigenvalue`, slowest (largest real part) first.

    Parameters
    ----------
    M : array_like, shape (n, n)
        A square real matrix.

    Returns
    -------
    list of Eigenvalue
    """
    lam = np.linalg.eigvals(np.asarray(M, dtype=float))
    lam = lam[np.lexsort((-lam.imag, -lam.real))]
    return [Eigenvalue.of(v) for v in lam]


def rise_time(eigs: list) -> tuple:
    """Rise-time estimate ``1.8 / omega_n`` of the dominant eigenvalue (Sec. 5).

    Parameters
    ----------
    eigs : list of Eigenvalue
        The dominant one is that with the largest real part.

    Returns
    -------
    (t_r, dominant) : (float, Eigenvalue)
    """
    dom = max(eigs, key=lambda e: e.value.real)
    return 1.8 / dom.omega_n, dom


# ----------------------------------------------------------------------
# the analysis object
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class StabilityAnalysis(JSONResult):
    """The linearised stability analysis of one equilibrium.

    Build with :func:`analyse`.  ``to_dict()`` is the JSON form used by the
    report.

    Attributes
    ----------
    trim : TrimResult
        The equilibrium.
    A : ndarray, shape (4, 4)
        ``A_e`` (Eq. 29), states ``theta, theta_dot, phi_dot, v0``.
    A_star, A_bar : ndarray, shape (4, 4)
        The substitutes ``A_e*`` and ``A_bar_e`` of Eq. 31.
    A_star_1, A_star_2 : ndarray, shape (2, 2)
        The pitch block (Eq. 32) and the yaw-heave block (Eq. 35).
    eig_A, eig_A_star, eig_A_bar, eig_A_star_1, eig_A_star_2 : list of Eigenvalue
        Eigenvalues of each matrix, slowest first.
    charpoly : ndarray, shape (5,)
        Characteristic polynomial of ``A_e`` from the matrix.
    charpoly_eq30 : ndarray, shape (5,)
        The same by the closed form of Eq. 30.
    routh : RouthResult
        Routh array of `charpoly`.
    criteria : dict of Criterion
        The criteria, as from :func:`evaluate_criteria
        <samara_ctrl.stability.criteria.evaluate_criteria>`.
    cd0_bounds : dict
        The C_D0 bounds at the equilibrium's own lambda.
    rise_time : float
        ``1.8 / omega_n`` of the dominant eigenvalue (s).
    dominant : Eigenvalue
        The eigenvalue of ``A_e`` with the largest real part.
    n_nodes : int
        Quadrature nodes used.
    """

    trim: TrimResult
    A: np.ndarray
    A_star: np.ndarray
    A_bar: np.ndarray
    A_star_1: np.ndarray
    A_star_2: np.ndarray
    eig_A: list
    eig_A_star: list
    eig_A_bar: list
    eig_A_star_1: list
    eig_A_star_2: list
    charpoly: np.ndarray
    charpoly_eq30: np.ndarray
    routh: object
    criteria: dict
    cd0_bounds: dict
    rise_time: float
    dominant: Eigenvalue
    n_nodes: int = field(default=DEFAULT_NODES, repr=False)

    @property
    def stable(self) -> bool:
        """Whether every eigenvalue of ``A_e`` has a negative real part."""
        return all(e.value.real < 0 for e in self.eig_A)

    def to_dict(self) -> dict:
        """JSON-ready dict (the report's form)."""
        def eigs(lst):
            return [e.to_dict() for e in lst]

        return {
            "trim": self.trim.to_dict(),
            "states": ["theta", "theta_dot", "phi_dot", "v0"],
            "A": self.A.tolist(), "A_star": self.A_star.tolist(), "A_bar": self.A_bar.tolist(),
            "A_star_1": self.A_star_1.tolist(), "A_star_2": self.A_star_2.tolist(),
            "eig_A": eigs(self.eig_A), "eig_A_star": eigs(self.eig_A_star),
            "eig_A_bar": eigs(self.eig_A_bar), "eig_A_star_1": eigs(self.eig_A_star_1),
            "eig_A_star_2": eigs(self.eig_A_star_2),
            "charpoly": {"matrix": self.charpoly.tolist(), "eq30": self.charpoly_eq30.tolist()},
            "routh": self.routh.to_dict(),
            "criteria": {k: c.to_dict() for k, c in self.criteria.items()},
            "cd0_bounds": self.cd0_bounds,
            "rise_time": self.rise_time,
            "dominant_eigenvalue": self.dominant.to_dict(),
            "stable": self.stable,
        }

    def __str__(self) -> str:
        lines = [f"Stability of {self.trim.specimen!r} at psi={self.trim.psi:.4g} rad, "
                 f"lambda={self.trim.lam:.4f}: {'STABLE' if self.stable else 'UNSTABLE'}"]
        for label, lst in (("A_e", self.eig_A), ("A_e*", self.eig_A_star),
                           ("A_bar_e", self.eig_A_bar)):
            lines.append(f"  eig({label}): " + ", ".join(
                f"{e.value.real:.3f}{e.value.imag:+.3f}j" for e in lst))
        lines.append(f"  dominant {self.dominant.value.real:.3f}: rise time ~ "
                     f"1.8/{self.dominant.omega_n:.3f} = {self.rise_time:.3f} s")
        for c in self.criteria.values():
            mark = ("ok" if c.holds else "FAIL") if c.applies else "n/a"
            lines.append(f"  [{mark}] {c.equation:10s} {c.statement}: "
                         f"margin {c.margin:.4g} (relative {c.relative:+.3f})"
                         + (f" [{c.note}]" if c.note else ""))
        return "\n".join(lines)


def analyse(spec, psi: float = 0.0, cd0: float | None = None, w: float = 0.0, *,
            n_nodes: int | None = None) -> StabilityAnalysis:
    """Analyse the stability of a specimen's autorotation equilibrium.

    Parameters
    ----------
    spec : TrimResult, SamaraParams or str
        A trim, or a specimen (catalogue name or TOML path) to trim at
        ``(psi, cd0, w)``.
    psi : float, optional
        Feathering angle (rad); ignored when `spec` is a trim.
    cd0 : float, optional
        Profile drag coefficient C_D0 (the drag input); default the
        specimen's own.  Ignored when `spec` is a trim.
    w : float, optional
        Updraft (m/s); ignored when `spec` is a trim.
    n_nodes : int, optional
        Quadrature nodes (default the trim's, or ``DEFAULT_NODES``).

    Returns
    -------
    StabilityAnalysis

    Raises
    ------
    samara_ctrl.plant.TrimError
        If the specimen has no equilibrium at these inputs.

    Examples
    --------
    >>> from samara_ctrl.stability import analyse
    >>> sa = analyse("norberg")
    >>> sa.stable, round(sa.dominant.value.real, 2)
    (True, -8.07)
    """
    if isinstance(spec, TrimResult):
        tr = spec
        n_nodes = tr.n_nodes if n_nodes is None else n_nodes
    else:
        n_nodes = DEFAULT_NODES if n_nodes is None else n_nodes
        tr = trim(as_params(spec), psi, cd0, w, n_nodes=n_nodes)
    from samara_ctrl.plant import jacobians      # the A of linearize(tr), without a StateSpace
    A = jacobians(tr.x, tr.u, tr.params, n_nodes=n_nodes)[0]
    parts = decompose(A)
    eig_A = eigen_table(A)
    tr_time, dom = rise_time(eig_A)
    cp = np.real(np.poly(A))
    cp30 = charpoly_eq30(A)
    routh = routh_array(cp)
    bounds = cd0_bounds(tr, n_nodes)
    # the blade's roll is the psi input plus the specimen's roll offset psi0
    crit = evaluate_criteria(A, parts, eig_A, routh, bounds, psi=tr.psi + tr.params.psi0)
    return StabilityAnalysis(
        trim=tr, A=A, A_star=parts["A_star"], A_bar=parts["A_bar"],
        A_star_1=parts["A_star_1"], A_star_2=parts["A_star_2"],
        eig_A=eig_A, eig_A_star=eigen_table(parts["A_star"]), eig_A_bar=eigen_table(parts["A_bar"]),
        eig_A_star_1=eigen_table(parts["A_star_1"]), eig_A_star_2=eigen_table(parts["A_star_2"]),
        charpoly=cp, charpoly_eq30=cp30, routh=routh, criteria=crit, cd0_bounds=bounds,
        rise_time=tr_time, dominant=dom, n_nodes=n_nodes)


