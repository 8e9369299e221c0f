"""The trim and stability studies, and :func:`run_chunk`, the one task every engine runs.

Both studies are vectorised over a chunk: one compiled batch trim (the
fused CasADi trim of :func:`samara_ctrl.plant.trim_batch`), one mapped
Jacobian call (:func:`~samara_ctrl.plant.linearize_batch`), and numpy
batches for the eigenvalues, the characteristic polynomial, the Routh first
column and the paper's criteria.  The criteria are the ones of
:func:`samara_ctrl.stability.criteria.evaluate_criteria`, each as its signed
margin (> 0 holds); a test checks every margin against
:func:`~samara_ctrl.stability.analyse` member by member.

A member whose trim fails is a record with its error (the
:class:`~samara_ctrl.plant.TrimError` message) and NaN values: never a crash
of the study, never a silent drop.
"""

from __future__ import annotations

import numpy as np

from samara_ctrl.plant.equilibrium import BatchTrim, TrimError
from samara_ctrl.stability.criteria import _eq42, cd0_bound_eq26, stations

from .chunk import ChunkTrim, StudyOutput
from .registry import Column, Study, get_study, register

__all__ = ["trim_chunk", "run_chunk", "TrimStudy", "StabilityStudy", "CRITERIA"]

#: The criteria of :func:`~samara_ctrl.stability.criteria.evaluate_criteria`
#: computed per member, as ``margin_<key>`` columns (> 0 holds; ``eq44``
#: holds at 0 too).  The Eq. 33/36/41/42/44 and ``A*`` criteria are the
#: paper's psi = 0 argument; at psi != 0 only ``eig_A`` and ``routh`` are
#: stability tests.
CRITERIA = (
    ("eq33_A21", "", "Eq. 33: -A21 (A21 < 0)"),
    ("eq33_A22", "1/s", "Eq. 33: -A22 (A22 < 0)"),
    ("eq36_trace", "1/s", "Eq. 36: -(A33 + A44)"),
    ("eq36_det", "1/s^2", "Eq. 36: A33 A44 - A34 A43"),
    ("a34_negative", "", "Eq. 41: -A34 (A34 < 0)"),
    ("eq26_necessary", "", "Eq. 26: pi lambda^2 R^2/(2 r0^2) - C_D0 (existence)"),
    ("eq42_cd0", "", "Eq. 42: min over stations of the bound - C_D0"),
    ("eq44_cd0", "", "Eq. 44: bound at rf - C_D0"),
    ("eig_A", "1/s", "Eq. 29: -max Re(eig A_e)"),
    ("routh", "", "Eq. 30: smallest Routh first-column entry"),
    ("eig_A_star_1", "1/s", "Eq. 32: -max Re(eig A*_e,1)"),
    ("eig_A_star_2", "1/s", "Eq. 35: -max Re(eig A*_e,2)"),
)


# ----------------------------------------------------------------------
# trim (shared by every study of a chunk)
# ----------------------------------------------------------------------
def trim_chunk(chunk) -> ChunkTrim:
    """The equilibria of a chunk's members; a member without one gets its error.

    Parameters
    ----------
    chunk : Chunk

    Returns
    -------
    ChunkTrim
    """
    from samara_ctrl.plant._trim_fused import trim_columns
    from samara_ctrl.plant.equilibrium import _paper_python
    m = len(chunk)
    x, lam, res, ok = trim_columns(chunk.u, chunk.p, chunk.n_nodes)
    x, lam, res = np.array(x, dtype=float), np.array(lam, dtype=float), np.array(res, dtype=float)
    ok = np.array(ok, dtype=bool)
    errors = [""] * m
    for i in np.flatnonzero(~ok):        # the Python procedure decides (and words the error)
        try:
            sub = _paper_python(chunk.p[:, [i]], chunk.u[:, [i]], chunk.n_nodes,
                                [f"member {chunk.start + i}"])
        except TrimError as exc:
            errors[i] = f"trim: {exc}"
            x[:, i], lam[i], res[i] = np.nan, np.nan, np.nan
        else:
            x[:, i], lam[i], res[i], ok[i] = sub.x[:, 0], sub.lam[0], sub.residual[0], True
    return ChunkTrim(x=x, lam=lam, residual=res, ok=ok, error=errors)


class TrimStudy(Study):
    """Trim of every member: ``theta``, ``phi_dot``, ``v0``, ``lambda`` (and in degrees, rev/s)."""

    name = "trim"
    columns = (
        Column("theta", "rad", "pitch (coning) angle at the equilibrium"),
        Column("theta_deg", "deg", "the same in degrees"),
        Column("phi_dot", "rad/s", "spin rate at the equilibrium"),
        Column("phi_dot_rev_s", "rev/s", "the same in revolutions per second"),
        Column("v0", "m/s", "vertical velocity at the equilibrium (< 0 descending)"),
        Column("descent_speed", "m/s", "-v0"),
        Column("lam", "", "tip-speed ratio lambda = -v0/(phi_dot R) (with wind: -(v0-w))"),
        Column("trim_residual", "", "scaled model residual at the equilibrium"),
    )

    def run(self, chunk, trim):
        """The trim columns (NaN where the member has no equilibrium).

        Parameters
        ----------
        chunk : Chunk
        trim : ChunkTrim

        Returns
        -------
        StudyOutput
        """
        x = trim.x
        return StudyOutput({
            "theta": x[0], "theta_deg": np.degrees(x[0]), "phi_dot": x[2],
            "phi_dot_rev_s": x[2] / (2 * np.pi), "v0": x[3], "descent_speed": -x[3],
            "lam": trim.lam, "trim_residual": trim.residual}, [""] * len(chunk))


# ----------------------------------------------------------------------
# stability
# ----------------------------------------------------------------------
def _charpoly(eig: np.ndarray) -> np.ndarray:
    """``np.poly`` of each row of eigenvalues (the same products in the same order), real part."""
    a = np.zeros((eig.shape[0], eig.shape[1] + 1), dtype=complex)
    a[:, 0] = 1.0
    for k in range(eig.shape[1]):
        a[:, 1:k + 2] = a[:, 1:k + 2] - eig[:, k:k + 1] * a[:, 0:k + 1]
    return a.real


def _routh_first_column(c: np.ndarray) -> np.ndarray:
    """First column of the Routh array of quartics ``c`` (N, 5) with nonzero pivots."""
    a0, a1, a2, a3, a4 = c.T
    with np.errstate(divide="ignore", invalid="ignore"):
        b1 = (a1 * a2 - a0 * a3) / a1
        c1 = (b1 * a3 - a1 * a4) / b1
    return np.vstack([a0, a1, b1, c1, a4]).T


def stability_columns(x, u, p, lam, n_nodes) -> dict:
    """Eigenvalues and criterion margins of equilibria given as columns (all trimmed).

    Parameters
    ----------
    x, u, p : ndarray, shapes (4, n), (3, n), (len(PARAM_NAMES), n)
        Equilibria, inputs and parameters.
    lam : ndarray, shape (n,)
        Tip-speed ratios.
    n_nodes : int
        Quadrature node count.

    Returns
    -------
    dict
        The columns of :class:`StabilityStudy`, each shape (n,).
    """
    from samara_ctrl.plant.linearization import linearize_batch
    from samara_ctrl.plant.model import PARAM_NAMES
    n = x.shape[1]
    A, _ = linearize_batch(BatchTrim(x=x, u=u, p=p, lam=lam, residual=np.zeros(n)),
                           n_nodes=n_nodes)
    eig = np.linalg.eigvals(A)
    dom = eig[np.arange(n), np.argmax(eig.real, axis=1)]
    mag = np.abs(dom)
    cp = _charpoly(eig)
    r0, rf = p[PARAM_NAMES.index("r0")], p[PARAM_NAMES.index("rf")]
    cd0 = u[1]
    chi = stations(r0, rf, n_nodes)
    margins = {
        "eq33_A21": -A[:, 1, 0], "eq33_A22": -A[:, 1, 1],
        "eq36_trace": -(A[:, 2, 2] + A[:, 3, 3]),
        "eq36_det": A[:, 2, 2] * A[:, 3, 3] - A[:, 2, 3] * A[:, 3, 2],
        "a34_negative": -A[:, 2, 3],
        "eq26_necessary": cd0_bound_eq26(lam, r0) - cd0,
        "eq42_cd0": np.min(_eq42(lam[None, :] / chi), axis=0) - cd0,
        "eq44_cd0": _eq42(lam / rf) - cd0,
        "eig_A": -eig.real.max(axis=1),
        "routh": np.min(_routh_first_column(cp), axis=1),
        "eig_A_star_1": -np.linalg.eigvals(A[:, :2, :2]).real.max(axis=1),
        "eig_A_star_2": -np.linalg.eigvals(A[:, 2:, 2:]).real.max(axis=1),
    }
    out = {"stable": eig.real.max(axis=1) < 0, "dominant_re": dom.real,
           "dominant_im": np.abs(dom.imag),
           "dominant_damping": np.where(mag > 0, -dom.real / np.where(mag > 0, mag, 1), 1.0),
           "time_constant": np.where(dom.real < 0, -1.0 / np.where(dom.real < 0, dom.real, -1),
                                     np.inf)}
    out.update({f"margin_{k}": v for k, v in margins.items()})
    return out


class StabilityStudy(Study):
    """Stability of every member's equilibrium: dominant eigenvalue, damping, criterion margins."""

    name = "stability"
    columns = (
        Column("stable", "bool", "every eigenvalue of A_e in the open left half plane"),
        Column("dominant_re", "1/s", "real part of the eigenvalue of A_e nearest instability"),
        Column("dominant_im", "rad/s", "|imaginary part| of that eigenvalue"),
        Column("dominant_damping", "", "its damping ratio -Re/|lambda| (1 if real)"),
        Column("time_constant", "s", "-1/Re of that eigenvalue (inf if not decaying)"),
    ) + tuple(Column(f"margin_{k}", unit, desc) for k, unit, desc in CRITERIA)

    def run(self, chunk, trim):
        """The stability columns (NaN, and ``stable`` False, where the member has no equilibrium).

        Parameters
        ----------
        chunk : Chunk
        trim : ChunkTrim

        Returns
        -------
        StudyOutput
        """
        m, ok = len(chunk), trim.ok
        out = {c.name: np.full(m, np.nan) for c in self.columns}
        out["stable"] = np.zeros(m, dtype=bool)
        if ok.any():
            cols = stability_columns(trim.x[:, ok], chunk.u[:, ok], chunk.p[:, ok], trim.lam[ok],
                                     chunk.n_nodes)
            for k, v in cols.items():
                out[k][ok] = v
        return StudyOutput(out, [""] * m)


register(TrimStudy())
register(StabilityStudy())


# ----------------------------------------------------------------------
# the task
# ----------------------------------------------------------------------
def study_columns(names, options=None) -> list:
    """The :class:`~.registry.Column` s a run of studies ``names`` writes, in table order.

    Parameters
    ----------
    names : sequence of str
        Study names.
    options : dict, optional
        Study options (a study's columns may depend on them, e.g. the
        closed-loop study's controllers and scenarios).

    Returns
    -------
    list of Column
    """
    cols = []
    for name in names:
        st = get_study(name)
        cols += list(st.columns_for(options or {}) if hasattr(st, "columns_for") else st.columns)
    return cols


def run_chunk(chunk) -> dict:
    """Every study of ``chunk.options["studies"]`` on one chunk: the records, as columns.

    The one function the engines run (module level, so it pickles by name).

    Parameters
    ----------
    chunk : Chunk
        Members and options; ``options["studies"]`` lists the study names
        (default ``("trim", "stability")``).

    Returns
    -------
    dict
        ``member`` (population index), every study's columns (each shape
        (m,)) and ``error`` (``""`` or why the member lacks values; studies
        joined by ``"; "``).
    """
    names = tuple(chunk.options.get("studies", ("trim", "stability")))
    trim = trim_chunk(chunk)
    out = {"member": chunk.ids}
    parts = [[e] if e else [] for e in trim.error]
    for name in names:
        res = get_study(name).run(chunk, trim)
        out.update(res.columns)
        for j, e in enumerate(res.errors):
            if e and e not in parts[j]:
                parts[j].append(e)
    out["error"] = np.array(["; ".join(e) for e in parts], dtype=object)
    return out
