"""Parameter and input sweeps of the equilibrium's eigenvalues (Figs. 5, 6 and 10).

Part of :mod:`samara_ctrl.stability`:

* :func:`eigen_sweep` (Fig. 10): eigenvalues of ``A_e``, ``A_e*`` and
  ``A_bar_e`` under one-at-a-time perturbations of the mass, radius, ``f``
  and ``C_D0``, with :func:`eig_distance`, the bottleneck distance between
  matched eigenvalue sets, to say which substitute approximates ``A_e``
  better (:class:`EigenSweep`);
* :func:`psi_sweep` (Figs. 5-6): the steady state and its stability over the
  feathering angle (:class:`PsiSweep`).

Both are vectorised: one batched trim and one batched Jacobian for the whole
sweep.  Each result records the inputs it was computed at (``psi``,
``cd0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from samara_ctrl.plant import DEFAULT_NODES

from .analysis import decompose
from samara_ctrl.errors import InputError

__all__ = ["eig_distance", "EigenSweep", "eigen_sweep", "PsiSweep", "psi_sweep"]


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
        each ``(len(parameters), n)`` (1/s).
    relative : dict
        The same as `distance` divided by ``|eig(A_e)|``.
    psi : float
        Feathering angle of every trim of the sweep (rad).
    cd0 : float
        Nominal C_D0 (the drag input) that the factors multiply; the other
        parameters' sweeps are at this value.
    """

    specimen: str
    parameters: tuple
    factors: np.ndarray
    eig: dict
    distance: dict
    relative: dict
    psi: float = 0.0
    cd0: float = math.nan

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
        """JSON-ready dict: eigenvalues as real and imaginary parts, and the summary."""
        def c(a):
            return {"real": np.real(a).tolist(), "imag": np.imag(a).tolist()}

        return {"specimen": self.specimen, "parameters": list(self.parameters),
                "psi": self.psi, "cd0": self.cd0, "factors": self.factors.tolist(),
                "eig": {k: c(v) for k, v in self.eig.items()},
                "summary": self.summary()}


def eigen_sweep(spec="norberg", parameters=("mass", "radius", "f", "cd0"), span: float = 0.3,
                n: int = 61, *, psi: float = 0.0, cd0: float | None = None,
                n_nodes: int = DEFAULT_NODES) -> EigenSweep:
    """Fig. 10: eigenvalues of ``A_e``, ``A_e*``, ``A_bar_e`` under one-at-a-time
    perturbations of each parameter by ``+-span`` (vectorised trims and Jacobians).

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Catalogue name, specimen TOML path or parameters.
    parameters : tuple of str
        Any of ``PARAM_NAMES`` and ``"cd0"`` (the drag input).
    span : float
        Relative half-width (0.3 = +-30 %).
    n : int
        Points per parameter (61 in the benchmark).
    psi : float, optional
        Feathering angle of every trim (rad); the paper's Fig. 10 is at 0.
    cd0 : float, optional
        Nominal C_D0 (the drag input); default the specimen's own.
    n_nodes : int, optional
        Quadrature nodes.

    Returns
    -------
    EigenSweep

    Raises
    ------
    ValueError
        If `span` is not in (0, 1) or a parameter name is unknown.
    samara_ctrl.plant.TrimError
        If a perturbed specimen has no equilibrium.
    """
    from samara_ctrl.plant import PARAM_NAMES, as_params, linearize_batch, trim_batch

    p = as_params(spec)
    if not (0 < span < 1):
        raise InputError(f"span must be in (0, 1), got {span!r}")
    factors = np.linspace(1 - span, 1 + span, int(n))
    cd0_nom = p.cd0_input(cd0)
    cols, cd0s = [], []
    for name in parameters:
        if name != "cd0" and name not in PARAM_NAMES:
            raise InputError(f"unknown parameter {name!r}; use 'cd0' or one of {PARAM_NAMES}")
        P = np.repeat(p.vector()[:, None], factors.size, axis=1)
        c = np.full(factors.size, cd0_nom)
        if name == "cd0":
            c = c * factors
        else:
            P[PARAM_NAMES.index(name)] *= factors
        cols.append(P)
        cd0s.append(c)
    P = np.hstack(cols)
    bt = trim_batch(P, psi, np.concatenate(cd0s), n_nodes=n_nodes,
                    names=[f"{p.name} {nm} x{f:.3f}" for nm in parameters for f in factors])
    A, _ = linearize_batch(bt, n_nodes=n_nodes)
    parts = decompose(A)
    shape = (len(parameters), factors.size, 4)
    eig = {"A": np.linalg.eigvals(A).reshape(shape),
           "A_star": np.linalg.eigvals(parts["A_star"]).reshape(shape),
           "A_bar": np.linalg.eigvals(parts["A_bar"]).reshape(shape)}
    dist = {k: eig_distance(eig["A"], eig[k]) for k in ("A_star", "A_bar")}
    rel = {k: eig_distance(eig["A"], eig[k], relative=True) for k in ("A_star", "A_bar")}
    return EigenSweep(p.name, tuple(parameters), factors, eig, dist, rel, float(psi),
                      float(cd0_nom))


# ----------------------------------------------------------------------
# Figs. 5-6: steady state over the feathering angle
# ----------------------------------------------------------------------
@dataclass(frozen=True)
class PsiSweep:
    """Steady autorotation over a range of feathering angles (Figs. 5-6).

    Attributes
    ----------
    specimen : str
    psi : ndarray, shape (n,)
        Feathering angles (rad).
    theta : ndarray, shape (n,)
        Steady pitch (rad).
    phi_dot : ndarray, shape (n,)
        Steady yaw rate (rad/s).
    v0 : ndarray, shape (n,)
        Steady vertical velocity (m/s, < 0 descending).
    lam : ndarray, shape (n,)
        Tip-speed ratio.
    stable : ndarray of bool, shape (n,)
        Whether every eigenvalue of ``A_e`` has a negative real part.
    cd0 : float
        C_D0 (the drag input) of every trim.
    """

    specimen: str
    psi: np.ndarray
    theta: np.ndarray
    phi_dot: np.ndarray
    v0: np.ndarray
    lam: np.ndarray
    stable: np.ndarray
    cd0: float = math.nan

    def to_dict(self) -> dict:
        """JSON-ready dict, in the units of the edges (deg, rev/s)."""
        return {"specimen": self.specimen, "psi_deg": np.degrees(self.psi).tolist(),
                "theta_deg": np.degrees(self.theta).tolist(),
                "phi_dot_rev_s": (self.phi_dot / (2 * np.pi)).tolist(),
                "v0": self.v0.tolist(), "lambda": self.lam.tolist(),
                "stable": self.stable.tolist()}


def psi_sweep(spec="norberg", psi_deg=(-15.0, 15.0), n: int = 61, cd0: float | None = None, *,
              n_nodes: int = DEFAULT_NODES) -> PsiSweep:
    """Steady phi_dot, theta, v0 and lambda for ``psi`` in ``psi_deg`` (Figs. 5-6).

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Catalogue name, specimen TOML path or parameters.
    psi_deg : (float, float)
        First and last feathering angle (deg).
    n : int
        Number of angles.
    cd0 : float, optional
        C_D0 (the drag input) of every trim; default the specimen's own.
    n_nodes : int, optional
        Quadrature nodes.

    Returns
    -------
    PsiSweep
    """
    from samara_ctrl.plant import as_params, linearize_batch, trim_batch

    p = as_params(spec)
    psi = np.radians(np.linspace(psi_deg[0], psi_deg[1], int(n)))
    P = np.repeat(p.vector()[:, None], psi.size, axis=1)
    cd0 = p.cd0_input(cd0)
    bt = trim_batch(P, psi, cd0, n_nodes=n_nodes,
                    names=[f"{p.name} at psi={math.degrees(v):.2f} deg" for v in psi])
    A, _ = linearize_batch(bt, n_nodes=n_nodes)
    stable = np.all(np.linalg.eigvals(A).real < 0, axis=1)
    return PsiSweep(p.name, psi, bt.x[0], bt.x[2], bt.x[3], bt.lam, stable, float(cd0))
