"""Stability analysis of the autorotation equilibrium (paper Secs. 4 and 5).

Everything here starts from ``A_e``, the exact AD Jacobian of the one model
definition at the trim (Eq. 29), and derives:

* the decoupled substitutes ``A_e*`` and ``A_bar_e`` of Eq. 31 and the
  sub-blocks ``A*_e,1`` (Eq. 32) and ``A*_e,2`` (Eq. 35);
* eigenvalues with damping ratios and time constants, and the rise-time
  estimate ``1.8 / omega_n`` of the dominant eigenvalue (end of Sec. 5);
* the characteristic polynomial, both from Eq. 30's closed form and from
  the matrix;
* the Routh-Hurwitz array (:mod:`samara_ctrl.routh`);
* criteria, each as a signed margin (> 0 holds): Eq. 33, Eq. 36, the
  necessary condition Eq. 25/26 and the C_D0 bounds Eq. 42 (per blade
  station) and Eq. 44, evaluated at the equilibrium's own lambda.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from samara_ctrl.plant import DEFAULT_NODES, TrimResult, linearize, trim
from samara_ctrl.plant.params import SamaraParams

__all__ = [
    "Eigenvalue", "Criterion", "StabilityAnalysis", "analyse",
    "decompose", "charpoly_eq30", "eigen_table", "rise_time",
    "cd0_bound_eq26", "cd0_bound_eq42", "cd0_bound_eq44",
    "EigenSweep", "eigen_sweep", "eig_distance", "PsiSweep", "psi_sweep",
]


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
        return {"real": self.value.real, "imag": self.value.imag, "damping": self.damping,
                "omega_n": self.omega_n,
                "time_constant": self.time_constant if math.isfinite(self.time_constant) else None}


def eigen_table(M: np.ndarray) -> list:
    """Eigenvalues of ``M`` as :class:`Eigenvalue`, slowest (largest real part) first."""
    lam = np.linalg.eigvals(np.asarray(M, dtype=float))
    lam = lam[np.lexsort((-lam.imag, -lam.real))]
    return [Eigenvalue.of(v) for v in lam]


def rise_time(eigs: list) -> tuple:
    """Rise-time estimate ``1.8 / omega_n`` of the dominant eigenvalue (Sec. 5).

    Returns
    -------
    (t_r, dominant) : (float, Eigenvalue)
    """
    dom = max(eigs, key=lambda e: e.value.real)
    return 1.8 / dom.omega_n, dom


# ----------------------------------------------------------------------
# the paper's bounds
# ----------------------------------------------------------------------
def cd0_bound_eq26(lam: float, r0_frac: float) -> float:
    """Necessary condition Eq. 26: ``C_D0 < pi lambda^2 R^2 / (2 r0^2)``.

    ``r0_frac = r0 / R``; e.g. 2.45 at lambda = 0.25 and 3.08 at 0.28 for
    ``r0 = 0.2 R``.
    """
    return math.pi * lam**2 / (2.0 * r0_frac**2)


def _eq42(k):
    k2 = np.asarray(k, dtype=float) ** 2
    return 4.0 * np.pi * (np.sqrt(1.0 + k2) + k2 / (2.0 * (1.0 + k2)) - 1.0)


def cd0_bound_eq42(lam: float, chi) -> np.ndarray:
    """Per-station bound Eq. 42 with ``v0/(r phi_dot) = lambda / chi``.

    ``C_D0 <= 4 pi (sqrt(1 + k^2) + k^2 / (2 (1 + k^2)) - 1)``, ``k = lambda/chi``;
    it makes the integrand of Eq. 41 (hence A34) negative at that station.
    """
    return _eq42(lam / np.asarray(chi, dtype=float))


def cd0_bound_eq44(lam: float, rf_frac: float = 0.9) -> float:
    """Conservative bound Eq. 44: Eq. 42 at the tip station ``chi = rf / R``.

    The Eq. 42 bound grows with ``k = lambda/chi``, so its smallest value on
    the blade is at ``chi = rf`` (0.9 in the paper): 0.93 at lambda = 0.25
    and 1.15 at 0.28 (the paper prints 1.14).
    """
    return float(_eq42(lam / rf_frac))


# ----------------------------------------------------------------------
# criteria and the analysis object
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class Criterion:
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
    """

    name: str
    equation: str
    statement: str
    holds: bool
    margin: float
    relative: float

    @classmethod
    def of(cls, name, equation, statement, margin, scale):
        scale = abs(scale) if scale else 1.0
        return cls(name, equation, statement, bool(margin > 0), float(margin),
                   float(margin / scale))

    def to_dict(self) -> dict:
        return {"name": self.name, "equation": self.equation, "statement": self.statement,
                "holds": self.holds, "margin": self.margin, "relative": self.relative}


@dataclass(frozen=True)
class StabilityAnalysis:
    """The linearised stability analysis of one equilibrium.

    Build with :func:`analyse`.  ``to_dict()`` is the JSON form used by the
    report.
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

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), **kw)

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
            lines.append(f"  [{'ok' if c.holds else 'FAIL'}] {c.equation:10s} {c.statement}: "
                         f"margin {c.margin:.4g} (relative {c.relative:+.3f})")
        return "\n".join(lines)


def analyse(spec, psi: float = 0.0, cd0: float | None = None, w: float = 0.0, *,
            n_nodes: int | None = None) -> StabilityAnalysis:
    """Analyse the stability of a specimen's autorotation equilibrium.

    Parameters
    ----------
    spec : TrimResult, SamaraParams or str
        A trim, or a specimen (catalogue name or TOML path) to trim at
        ``(psi, cd0, w)``.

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
    from samara_ctrl.routh import routh_array

    if isinstance(spec, TrimResult):
        tr = spec
        n_nodes = tr.n_nodes if n_nodes is None else n_nodes
    else:
        n_nodes = DEFAULT_NODES if n_nodes is None else n_nodes
        params = spec if isinstance(spec, SamaraParams) else None
        if params is None:
            from samara_ctrl.plant import specimen
            params = specimen(spec)
        tr = trim(params, psi, cd0, w, n_nodes=n_nodes)
    A = np.asarray(linearize(tr, n_nodes=n_nodes).A)
    parts = decompose(A)
    eig_A = eigen_table(A)
    tr_time, dom = rise_time(eig_A)
    cp = np.real(np.poly(A))
    cp30 = charpoly_eq30(A)
    p = tr.params
    lam = tr.lam
    # --- criteria -----------------------------------------------------
    crit = {}
    crit["eq33_A21"] = Criterion.of("eq33_A21", "Eq. 33", "A21 < 0", -A[1, 0], A[1, 0])
    crit["eq33_A22"] = Criterion.of("eq33_A22", "Eq. 33", "A22 < 0", -A[1, 1], A[1, 1])
    tr2 = A[2, 2] + A[3, 3]
    crit["eq36_trace"] = Criterion.of("eq36_trace", "Eq. 36", "A33 + A44 < 0", -tr2,
                                      abs(A[2, 2]) + abs(A[3, 3]))
    det2 = A[2, 2] * A[3, 3] - A[2, 3] * A[3, 2]
    crit["eq36_det"] = Criterion.of("eq36_det", "Eq. 36", "A33 A44 > A34 A43", det2,
                                    abs(A[2, 2] * A[3, 3]) + abs(A[2, 3] * A[3, 2]))
    crit["a34_negative"] = Criterion.of("a34_negative", "Eq. 41", "A34 < 0 (sufficient for "
                                        "the Eq. 36 determinant condition)", -A[2, 3], A[2, 3])
    b26 = cd0_bound_eq26(lam, p.r0)
    crit["eq26_necessary"] = Criterion.of(
        "eq26_necessary", "Eq. 25/26", f"C_D0 < pi lambda^2 R^2/(2 r0^2) = {b26:.4g}",
        b26 - tr.cd0, b26)
    b44 = cd0_bound_eq44(lam, p.rf)
    crit["eq44_cd0"] = Criterion.of("eq44_cd0", "Eq. 44",
                                    f"C_D0 <= {b44:.4g} (A34 < 0 at every station)",
                                    b44 - tr.cd0, b44)
    xi, _ = np.polynomial.legendre.leggauss(n_nodes)
    chi = p.r0 + 0.5 * (p.rf - p.r0) * (xi + 1.0)
    b42 = cd0_bound_eq42(lam, chi)
    max_re = max(e.value.real for e in eig_A)
    crit["eig_A"] = Criterion.of("eig_A", "Eq. 29", "all eigenvalues of A_e in the left "
                                 "half plane", -max_re, max(e.omega_n for e in eig_A))
    routh = routh_array(cp)
    # Routh: smallest first-column entry; relative to the largest entry of its own row
    rows = [np.abs(np.asarray(r, dtype=float)).max() or 1.0 for r in routh.table]
    rel_routh = min(c / s for c, s in zip(routh.first_column, rows))
    crit["routh"] = Criterion(
        "routh", "Eq. 30", "Routh first column of Eq. 30 all positive", bool(routh.stable),
        float(min(routh.first_column)), float(rel_routh))
    for key, sub in (("eig_A_star_1", parts["A_star_1"]), ("eig_A_star_2", parts["A_star_2"])):
        re = max(np.linalg.eigvals(sub).real)
        crit[key] = Criterion.of(key, "Eq. 32" if key.endswith("1") else "Eq. 35",
                                 f"{'A*_e,1' if key.endswith('1') else 'A*_e,2'} stable",
                                 -re, np.max(np.abs(np.linalg.eigvals(sub))))
    bounds = {
        "lambda": lam, "cd0": tr.cd0,
        "eq26": {"bound": b26, "margin": b26 - tr.cd0, "holds": bool(tr.cd0 < b26)},
        "eq44": {"bound": b44, "margin": b44 - tr.cd0, "holds": bool(tr.cd0 <= b44)},
        "eq42": {"chi": chi.tolist(), "bound": b42.tolist(), "min_bound": float(b42.min()),
                 "margin": float(b42.min() - tr.cd0),
                 "stations_holding": int(np.sum(tr.cd0 <= b42)), "stations": int(chi.size)},
    }
    return StabilityAnalysis(
        trim=tr, A=A, A_star=parts["A_star"], A_bar=parts["A_bar"],
        A_star_1=parts["A_star_1"], A_star_2=parts["A_star_2"],
        eig_A=eig_A, eig_A_star=eigen_table(parts["A_star"]), eig_A_bar=eigen_table(parts["A_bar"]),
        eig_A_star_1=eigen_table(parts["A_star_1"]), eig_A_star_2=eigen_table(parts["A_star_2"]),
        charpoly=cp, charpoly_eq30=cp30, routh=routh, criteria=crit, cd0_bounds=bounds,
        rise_time=tr_time, dominant=dom, n_nodes=n_nodes)


# ----------------------------------------------------------------------
# Fig. 10: eigenvalues under parameter perturbations
# ----------------------------------------------------------------------
_PERMS4 = np.array([[a, b, c, d] for a in range(4) for b in range(4) for c in range(4)
                    for d in range(4) if len({a, b, c, d}) == 4])


def eig_distance(ref: np.ndarray, approx: np.ndarray, relative: bool = False) -> np.ndarray:
    """Largest distance between matched eigenvalue sets (optimal matching).

    Parameters
    ----------
    ref, approx : ndarray, shape (..., 4), complex
        Eigenvalues of ``A_e`` and of an approximation.
    relative : bool
        Divide each matched distance by ``|ref|``.

    Returns
    -------
    ndarray, shape (...)
        ``min over matchings of max_i |ref_i - approx_pi(i)|`` (a bottleneck
        distance over the 24 matchings of four eigenvalues).
    """
    ref = np.asarray(ref)
    approx = np.asarray(approx)
    d = np.abs(ref[..., :, None] - approx[..., None, :])          # (..., 4, 4)
    if relative:
        d = d / np.abs(ref)[..., :, None]
    rows = np.arange(4)
    per = d[..., rows, _PERMS4]                                    # (..., 24, 4)
    return per.max(axis=-1).min(axis=-1)


@dataclass(frozen=True)
class EigenSweep:
    """Eigenvalues of ``A_e``, ``A_e*`` and ``A_bar_e`` over +-span perturbations (Fig. 10).

    Attributes
    ----------
    specimen : str
    parameters : tuple of str
        Perturbed parameters (``mass``, ``radius``, ``f``, ``cd0``).
    factors : ndarray, shape (n,)
        Multipliers of the nominal value (``1 - span`` ... ``1 + span``).
    eig : dict
        ``{"A": ..., "A_star": ..., "A_bar": ...}``, each complex
        ``(len(parameters), n, 4)``.
    distance : dict
        ``{"A_star": ..., "A_bar": ...}`` bottleneck distance to ``eig(A_e)``,
        each ``(len(parameters), n)`` (1/s); ``relative`` the same divided by
        ``|eig(A_e)|``.
    """

    specimen: str
    parameters: tuple
    factors: np.ndarray
    eig: dict
    distance: dict
    relative: dict

    def summary(self) -> dict:
        """Largest absolute and relative distances of each approximation."""
        out = {}
        for key in ("A_star", "A_bar"):
            out[key] = {"max_distance": float(self.distance[key].max()),
                        "max_relative": float(self.relative[key].max()),
                        "median_relative": float(np.median(self.relative[key]))}
        out["A_star_better_everywhere"] = bool(np.all(self.distance["A_star"]
                                                      <= self.distance["A_bar"]))
        out["fraction_A_star_better"] = float(np.mean(self.distance["A_star"]
                                                      < self.distance["A_bar"]))
        return out

    def to_dict(self) -> dict:
        def c(a):
            return {"real": np.real(a).tolist(), "imag": np.imag(a).tolist()}

        return {"specimen": self.specimen, "parameters": list(self.parameters),
                "factors": self.factors.tolist(),
                "eig": {k: c(v) for k, v in self.eig.items()},
                "summary": self.summary()}


def eigen_sweep(spec="norberg", parameters=("mass", "radius", "f", "cd0"), span: float = 0.3,
                n: int = 61, *, n_nodes: int = DEFAULT_NODES) -> EigenSweep:
    """Fig. 10: eigenvalues of ``A_e``, ``A_e*``, ``A_bar_e`` under one-at-a-time
    perturbations of each parameter by ``+-span`` (vectorised trims and Jacobians).

    Parameters
    ----------
    spec : str or SamaraParams
    parameters : tuple of str
        Any of ``PARAM_NAMES`` and ``"cd0"`` (the drag input).
    span : float
        Relative half-width (0.3 = +-30 %).
    n : int
        Points per parameter (61 in the benchmark).

    Returns
    -------
    EigenSweep
    """
    from samara_ctrl.plant import PARAM_NAMES, linearize_batch, specimen, trim_batch

    p = spec if isinstance(spec, SamaraParams) else specimen(spec)
    if not (0 < span < 1):
        raise ValueError(f"span must be in (0, 1), got {span!r}")
    factors = np.linspace(1 - span, 1 + span, int(n))
    cols, cd0s = [], []
    for name in parameters:
        if name != "cd0" and name not in PARAM_NAMES:
            raise ValueError(f"unknown parameter {name!r}; use 'cd0' or one of {PARAM_NAMES}")
        P = np.repeat(p.vector()[:, None], factors.size, axis=1)
        c = np.full(factors.size, p.cd0)
        if name == "cd0":
            c = c * factors
        else:
            P[PARAM_NAMES.index(name)] *= factors
        cols.append(P)
        cd0s.append(c)
    P = np.hstack(cols)
    bt = trim_batch(P, 0.0, np.concatenate(cd0s), n_nodes=n_nodes,
                    names=[f"{p.name} {nm} x{f:.3f}" for nm in parameters for f in factors])
    A, _ = linearize_batch(bt, n_nodes=n_nodes)
    parts = decompose(A)
    shape = (len(parameters), factors.size, 4)
    eig = {"A": np.linalg.eigvals(A).reshape(shape),
           "A_star": np.linalg.eigvals(parts["A_star"]).reshape(shape),
           "A_bar": np.linalg.eigvals(parts["A_bar"]).reshape(shape)}
    dist = {k: eig_distance(eig["A"], eig[k]) for k in ("A_star", "A_bar")}
    rel = {k: eig_distance(eig["A"], eig[k], relative=True) for k in ("A_star", "A_bar")}
    return EigenSweep(p.name, tuple(parameters), factors, eig, dist, rel)


# ----------------------------------------------------------------------
# Figs. 5-6: steady state over the feathering angle
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class PsiSweep:
    """Steady autorotation over a range of feathering angles (Figs. 5-6).

    Attributes are arrays over ``psi`` (rad): ``theta`` (rad), ``phi_dot``
    (rad/s), ``v0`` (m/s), ``lam``, and ``stable`` (bool, eigenvalues of
    ``A_e``).
    """

    specimen: str
    psi: np.ndarray
    theta: np.ndarray
    phi_dot: np.ndarray
    v0: np.ndarray
    lam: np.ndarray
    stable: np.ndarray

    def to_dict(self) -> dict:
        return {"specimen": self.specimen, "psi_deg": np.degrees(self.psi).tolist(),
                "theta_deg": np.degrees(self.theta).tolist(),
                "phi_dot_rev_s": (self.phi_dot / (2 * np.pi)).tolist(),
                "v0": self.v0.tolist(), "lambda": self.lam.tolist(),
                "stable": self.stable.tolist()}


def psi_sweep(spec="norberg", psi_deg=(-15.0, 15.0), n: int = 61, cd0: float | None = None, *,
              n_nodes: int = DEFAULT_NODES) -> PsiSweep:
    """Steady phi_dot, theta, v0 and lambda for ``psi`` in ``psi_deg`` (Figs. 5-6)."""
    from samara_ctrl.plant import linearize_batch, specimen, trim_batch

    p = spec if isinstance(spec, SamaraParams) else specimen(spec)
    psi = np.radians(np.linspace(psi_deg[0], psi_deg[1], int(n)))
    P = np.repeat(p.vector()[:, None], psi.size, axis=1)
    bt = trim_batch(P, psi, p.cd0 if cd0 is None else cd0, n_nodes=n_nodes,
                    names=[f"{p.name} at psi={math.degrees(v):.2f} deg" for v in psi])
    A, _ = linearize_batch(bt, n_nodes=n_nodes)
    stable = np.all(np.linalg.eigvals(A).real < 0, axis=1)
    return PsiSweep(p.name, psi, bt.x[0], bt.x[2], bt.x[3], bt.lam, stable)
