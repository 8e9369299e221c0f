"""What the model's sensitivities say before and after a fit (issue #10, items 2 and 3).

Three uses of the exact Jacobian of the normalised residual (the forward
sensitivities of :func:`samara_ctrl.plant.simulation.sensitivity_integrator`,
a sensor bias being a constant column on its channel):

* **Screening** (:func:`screen`): the score (Lagrange-multiplier) test of
  every candidate at a fitted model: with ``J0`` the columns the model
  already fits (calibration, its effects, every initial state) and ``j`` a
  candidate's column, the one-step Gauss-Newton chi2 drop of adding it is
  ``(c . r)^2 / (c . c)`` with ``c = (I - P0) j`` (``P0`` the projector on
  ``J0``).  Only the most promising candidates are then fitted in full.
* **Equivalence** (:func:`equivalences`): two effects whose projected columns
  are parallel predict the same outputs once the calibration and initial
  states are refitted (``1 - |cos| <= EQUIVALENCE_TOL``): a v0 sensor bias
  and an updraft, for instance.  Each pair is re-tested with every
  unmeasured channel added (``theta_dot``, ``phi``, ``z``) to say which
  measurement would separate them.
* **Robust standard errors** (:func:`robust_covariance`): the sandwich
  ``B M B`` with ``B = (J^T J)^+`` and ``M`` the Bartlett (Newey-West) sum of
  the per-sample scores ``J_t r_t`` within each flight and channel.  It does
  not assume the fitted model is right or the noise white: a residual that
  keeps structure widens it.
"""

from __future__ import annotations

import math

import numpy as np

from samara_ctrl.plant import STATES_WITH_POSITION


def _tunable(symbol):
    from .candidates import tunable
    return tunable(symbol)

__all__ = ["EQUIVALENCE_TOL", "SEPARATION_TOL", "screen", "equivalences",
           "robust_covariance", "projected", "design", "screen_problem",
           "equivalences_problem", "equivalence_words", "loo_values"]

#: ``1 - |cos|`` of two projected sensitivity columns at or below which the effects
#: predict the same outputs (CVODES sensitivities are accurate to ~1e-8 relative).
EQUIVALENCE_TOL = 1e-5
#: ``1 - |cos|`` above which an added channel separates two equivalent effects.
SEPARATION_TOL = 1e-3
#: One-step held-out folds: singular values below this (relative) are dropped, and a
#: step larger than this many optimiser scales is not taken (the fold is refitted).
LOO_RCOND, LOO_MAX_STEP = 1e-8, 1.0


def projected(J0: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Columns ``cols`` with their projection on the span of ``J0`` removed.

    Parameters
    ----------
    J0 : ndarray, shape (n, k)
        Columns already fitted.
    cols : ndarray, shape (n, m)
        Further columns.

    Returns
    -------
    ndarray, shape (n, m)
    """
    if J0.shape[1] == 0:
        return cols.copy()
    scale = np.linalg.norm(J0, axis=0)
    keep = scale > 0
    Q, R = np.linalg.qr(J0[:, keep] / scale[keep])
    rank = np.abs(np.diag(R)) > 1e-10 * max(np.abs(np.diag(R)).max(), 1e-300)
    Q = Q[:, rank]
    return cols - Q @ (Q.T @ cols)


def screen(r: np.ndarray, J0: np.ndarray, cols: dict, duplicates: dict | None = None) -> dict:
    """Predicted chi2 drop of adding each candidate column (the score test).

    Parameters
    ----------
    r : ndarray, shape (n,)
        Normalised residual of the fitted model.
    J0 : ndarray, shape (n, k)
        Its fitted columns.
    cols : dict
        ``{candidate: column (n,) or (n, m)}`` (several columns for a
        candidate with several parameters).
    duplicates : dict, optional
        Filled with ``{candidate: earlier candidate}`` for single columns
        whose projections are parallel (``1 - |cos| <= EQUIVALENCE_TOL``):
        added to this model they predict the same, so one fit serves both.

    Returns
    -------
    dict
        ``{candidate: predicted chi2 drop}`` (0 for a column in the span of ``J0``).
    """
    out, kept = {}, {}
    blocks = {name: np.atleast_2d(np.asarray(c, float).T).T for name, c in cols.items()}
    if not blocks:
        return out
    # one projection (one QR of J0) for every candidate column at once
    P = projected(J0, np.column_stack(list(blocks.values())))
    edges = np.cumsum([0] + [b.shape[1] for b in blocks.values()])
    for (name, c), a, b in zip(blocks.items(), edges[:-1], edges[1:]):
        C = P[:, a:b]
        norm = np.linalg.norm(C, axis=0)
        if not np.any(norm > 1e-12 * max(np.linalg.norm(c), 1e-300)):
            out[name] = 0.0
            continue
        coef, *_ = np.linalg.lstsq(C, r, rcond=None)
        out[name] = float(np.sum((C @ coef) ** 2))
        if duplicates is not None and C.shape[1] == 1:
            twin = next((k for k, v in kept.items()
                         if 1.0 - _cos(C[:, 0], v) <= EQUIVALENCE_TOL), None)
            if twin is not None:
                duplicates[name] = twin
            else:
                kept[name] = C[:, 0]
    return out


def _cos(a, b):
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 0.0
    return abs(float(a @ b)) / (na * nb)


def equivalences(J0: np.ndarray, cols: dict, selected: list, rows: dict) -> list:
    """Pairs (a selected effect, another candidate) that predict the same outputs.

    Parameters
    ----------
    J0 : ndarray, shape (n, k)
        Columns of the calibration and of every initial state (including
        those of unmeasured channels), over the rows of every channel.
    cols : dict
        ``{effect: column (n,)}`` of every single-parameter candidate,
        including the selected ones.
    selected : list of str
        The selected effects.
    rows : dict
        ``{"measured": mask, channel: mask, ...}``: the rows of the measured
        channels, and of each unmeasured channel.

    Returns
    -------
    list of dict
        ``{"effects": [a, b], "relation", "one_minus_cos", "separated_by":
        [unmeasured channels whose measurement would tell them apart]}``.
    """
    out = []
    meas = rows["measured"]
    names = list(cols)
    allc = np.column_stack([cols[n] for n in names])
    for a in selected:
        others = [cols[s] for s in selected if s != a]
        base = np.column_stack([J0] + others) if others else J0
        proj = projected(base[meas], allc[meas])          # every candidate, one QR
        pa = proj[:, names.index(a)]
        for j, (b, cb) in enumerate(cols.items()):
            if b in selected:
                continue
            pb = proj[:, j]
            gap = 1.0 - _cos(pa, pb)
            if gap > EQUIVALENCE_TOL:
                continue
            sep = []
            for ch, m in rows.items():
                if ch == "measured":
                    continue
                sel = meas | m
                qa, qb = projected(base[sel], np.column_stack([cols[a], cb])[sel]).T
                if 1.0 - _cos(qa, qb) > SEPARATION_TOL:
                    sep.append(ch)
            out.append({"effects": [a, b], "relation": "identical predictions of the measured "
                        "channels once f, C_D0 and the initial states are refitted",
                        "one_minus_cos": float(max(gap, 0.0)), "separated_by": sep})
    return out


def loo_values(design: dict, k: int) -> dict:
    """The global values refitted without flight ``k``: one Gauss-Newton step.

    At the all-data optimum the gradient vanishes, so removing flight ``k``'s
    rows leaves the gradient ``-J_k^T r_k``; one Gauss-Newton step on the
    other flights' rows (their Jacobian ``J_-k``, flight ``k``'s initial
    states dropped) is ``dz = -(J_-k)^+ r_-k``.  Exact for a model linear in
    its parameters; for the fits here it matches a converged refit's
    held-out chi2 to a fraction of a unit per thousand samples
    (``tests/discovery/test_discovery_forward.py``), at the cost of one
    least-squares solve instead of a refit of ``k - 1`` flights.

    Parameters
    ----------
    design : dict
        :attr:`FitResult.design` of an all-data fit.
    k : int
        The held-out flight.

    Returns
    -------
    dict or None
        ``{symbol: value}`` (SI), clipped to the search bounds; None when the
        step exceeds :data:`LOO_MAX_STEP` optimiser scales (then one linear
        step is not to be trusted and the fold is refitted).
    """
    J, r, ng, rows = design["J"], design["r"], design["ng"], design["rows"]
    start = int(sum(rows[:k]))
    keep = np.ones(J.shape[0], bool)
    keep[start:start + rows[k]] = False
    Jk = J[keep]
    cols = np.flatnonzero(np.any(Jk != 0.0, axis=0))
    step = np.zeros(J.shape[1])
    step[cols] = np.linalg.lstsq(Jk[:, cols], -r[keep], rcond=LOO_RCOND)[0]
    if np.max(np.abs(step[:ng])) > LOO_MAX_STEP:
        return None                 # too far for one linear step: the caller refits the fold
    zg = np.clip(design["z"][:ng] + step[:ng], design["lb"], design["ub"])
    return {n: float(v) for n, v in zip(design["names"], zg * design["g_scale"])}


def robust_covariance(J: np.ndarray, r: np.ndarray, segments: list) -> np.ndarray:
    """Sandwich covariance with Bartlett (Newey-West) weights within each segment.

    Parameters
    ----------
    J : ndarray, shape (n, k)
        Jacobian of the normalised residual.
    r : ndarray, shape (n,)
        The normalised residual.
    segments : list of int
        Lengths of the contiguous segments of ``r`` (one per flight and
        channel); lags never cross a segment.

    Returns
    -------
    ndarray, shape (k, k)
        The lag window of each segment is set from its lag-1 autocorrelation
        ``rho``: ``L = ceil(3 (1 + rho) / (1 - rho))``, at most a quarter of the
        segment.
    """
    B = np.linalg.pinv(J.T @ J)
    k = J.shape[1]
    M = np.zeros((k, k))
    off = 0
    for n in segments:
        Js, rs = J[off:off + n], r[off:off + n]
        off += n
        g = Js * rs[:, None]
        M += g.T @ g
        den = float(rs @ rs)
        rho = float(rs[1:] @ rs[:-1]) / den if den > 0 and n > 2 else 0.0
        rho = min(max(rho, 0.0), 0.98)
        L = min(int(math.ceil(3.0 * (1.0 + rho) / (1.0 - rho))), max(n // 4, 1))
        for lag in range(1, L + 1):
            w = 1.0 - lag / (L + 1.0)
            G = g[lag:].T @ g[:-lag]
            M += w * (G + G.T)
    return B @ M @ B


def design(prob, fit, symbols=(), position=False) -> dict:
    """Normalised residual and sensitivity columns at ``fit`` (see :mod:`~.structure`).

    Parameters
    ----------
    prob : TransientProblem
        The flights.
    fit : FitResult
        A fit on all flights (its values and initial states).
    symbols : sequence of str
        Further effect symbols, at their neutral values.
    position : bool, optional
        Add the rows of ``phi`` and ``z`` (with their initial states).

    Returns
    -------
    dict
        ``r`` (measured rows), ``G`` (one column per ``names`` entry, all
        rows), ``N`` (initial states, block by flight), ``names``,
        ``rows`` (``"measured"`` and each unmeasured channel: row masks).
        Unmeasured rows are scaled by 1 % of the channel's RMS.
    """
    names = list(fit.parameters) + [s for s in symbols if s not in fit.parameters]
    values = {**{s: _tunable(s).neutral for s in names if s not in fit.parameters},
              **fit.parameters}
    from samara_ctrl.errors import SolverError
    rs, G, N, chan, meas = [], [], [], [], []
    for fd, nv in zip(prob.data, fit.nuisance):
        X, S = prob._simulate(fd, names, values, nv, position=position)
        if X is None:
            raise SolverError(f"{fd.flight.source}: cannot simulate the {fit.name!r} fit")
        blocks = []
        for i in range(X.shape[0]):
            c = STATES_WITH_POSITION[i]
            sig = fd.sigma.get(c) or 0.01 * (float(np.sqrt(np.mean(X[i] ** 2))) + 1e-9)
            rs.append((X[i] - fd.channels[c]) / sig if c in fd.channels else
                      np.zeros(X.shape[1]))
            G.append(S[i, :len(names)].T / sig)
            blocks.append(S[i, len(names):].T / sig)
            chan += [c] * X.shape[1]
            meas.append(np.full(X.shape[1], c in fd.channels))
        N.append(np.vstack(blocks))
    n_all = sum(b.shape[0] for b in N)
    Nb, off, r0 = np.zeros((n_all, sum(b.shape[1] for b in N))), 0, 0
    for b in N:
        Nb[r0:r0 + b.shape[0], off:off + b.shape[1]] = b
        r0, off = r0 + b.shape[0], off + b.shape[1]
    chan, measured = np.array(chan), np.concatenate(meas)
    r = np.concatenate(rs)
    rows = {"measured": measured}
    for c in STATES_WITH_POSITION:
        m = (chan == c) & ~measured
        if m.any():
            rows[c] = m
    return {"r": r[measured], "G": np.vstack(G), "N": Nb, "names": names, "rows": rows}


def screen_problem(prob, fit, names) -> dict:
    """The score test of each candidate ``names`` added to ``fit`` on flights.

    Parameters
    ----------
    prob : TransientProblem
        The flights.
    fit : FitResult
        The fitted model the candidates would be added to.
    names : list of str
        Single effects.

    Returns
    -------
    dict
        ``drop``: ``{name: predicted chi2 drop}`` (:func:`screen`);
        ``duplicates``: ``{name: earlier name}`` of exactly equivalent additions.
    """
    from samara_ctrl.plant.effects import EFFECTS
    syms = [EFFECTS[n].symbol for n in names]
    d = design(prob, fit, syms)
    m = d["rows"]["measured"]
    have = list(fit.parameters)
    J0 = np.column_stack([d["G"][m][:, [d["names"].index(s) for s in have]], d["N"][m]])
    dup = {}
    drops = screen(d["r"], J0, {n: d["G"][m][:, d["names"].index(s)]
                                for n, s in zip(names, syms)}, dup)
    return {"drop": drops, "duplicates": dup}


def equivalences_problem(prob, fit, names) -> list:
    """Effects of ``fit`` that another candidate imitates exactly (:func:`equivalences`).

    Parameters
    ----------
    prob : TransientProblem
        The flights.
    fit : FitResult
        A fitted model with one or more effects.
    names : list of str
        Every single-effect candidate.

    Returns
    -------
    list of dict
    """
    from samara_ctrl.plant.effects import EFFECTS
    from .candidates import CALIBRATED, candidate_effects
    chosen = [e.name for e in candidate_effects(fit.name)]
    names = list(dict.fromkeys(chosen + list(names)))
    syms = [EFFECTS[n].symbol for n in names]
    d = design(prob, fit, syms, position=True)
    J0 = np.column_stack([d["G"][:, [d["names"].index(s) for s in CALIBRATED]], d["N"]])
    cols = {n: d["G"][:, d["names"].index(s)] for n, s in zip(names, syms)}
    return equivalences(J0, cols, chosen, d["rows"])


def equivalence_words(eqs: list) -> str:
    """Words appended to the verdict for each equivalence ("" if none).

    Parameters
    ----------
    eqs : list of dict
        :func:`equivalences`.

    Returns
    -------
    str
    """
    out = ""
    for q in eqs:
        a, b = q["effects"]
        sep = (f"measuring {' or '.join(q['separated_by'])} would separate them"
               if q["separated_by"] else "no further channel of this flight separates them")
        out += (f"; {a} and {b} are equivalent on this data (identical predictions of the "
                f"measured channels once f, C_D0 and the initial states are refitted): {sep}")
    return out
