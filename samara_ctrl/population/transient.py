"""The transient study: each member released from one state, until it autorotates.

Each member is simulated at its own inputs ``(psi, cd0, w)`` with
:func:`samara_ctrl.plant.simulate_arrays` (compiled CVODES, yaw angle and
altitude as states, output every 1 ms) from the release state of the
options, and the run is judged against the member's trim with
:func:`trim_distance` / :func:`settle_index` -- the one definition of
"reached autorotation" (the release-basin map can import it).

Options (keys of ``chunk.options``; the dict is shared with the other
studies, so every key this study reads is named for it and the others are
ignored):

``release``
    The release state: ``"trim"`` (every state at the member's trim), or a
    dict with any of ``theta`` (rad, ``|theta| < pi/2``), ``theta_dot``
    (rad/s), ``phi_dot`` (rad/s), ``v0`` (m/s, positive up), each a number
    or ``"trim"`` (that state at the member's trim value).  A state left out
    is ``0``: the default is released at rest with the wing level
    (``theta = 0``, the rest state of :func:`~samara_ctrl.plant.simulate`),
    the same for every member whatever its trim.  Yaw angle and altitude
    start at 0.
``t_end``
    Length of the transient (s), > 0; default 3.

Columns (prefix ``tr_``): see :func:`TransientStudy.columns_for`.  A member
whose trim failed, whose parameters are not physical or whose simulation
raises a :class:`~samara_ctrl.plant.SimulationError` (e.g. it pitches
through 90 deg, the model's Euler-angle singularity) has NaN values,
``tr_autorotates`` False and the error ``"transient: <message>"``.
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np

from samara_ctrl.errors import InputError, SamaraError
from samara_ctrl.plant.model import INPUTS, PARAM_NAMES, STATES, STATES_WITH_POSITION

from .chunk import StudyOutput
from .registry import Column, Study, register

__all__ = ["NEIGHBOURHOOD", "trim_distance", "settle_index", "member_params", "release_state",
           "transient_record", "TransientStudy", "DEFAULT_T_END"]

#: Half-widths of the trim's neighbourhood ("autorotating"): theta within
#: 1 deg and theta_dot within 10 deg/s (1 deg at the ~10 rad/s of the slow
#: modes) of the trim; phi_dot and v0 within 2 % of their trim values (the
#: heave scenario's tolerance).
NEIGHBOURHOOD = {"theta": math.radians(1.0), "theta_dot": math.radians(10.0),
                 "phi_dot_rel": 0.02, "v0_rel": 0.02}
#: Default transient length (s).
DEFAULT_T_END = 3.0
_ZERO = 1e-12           # floor of the relative half-widths (a trim value of 0)


def trim_distance(x, x_trim, neighbourhood: dict | None = None) -> np.ndarray:
    """Scaled distance of states to a trim: <= 1 inside the trim's neighbourhood.

    ``max(|dtheta| / tol_theta, |dtheta_dot| / tol_theta_dot,
    |dphi_dot| / (rel |phi_dot*|), |dv0| / (rel |v0*|))`` with the
    half-widths of :data:`NEIGHBOURHOOD`.  Vectorised: the release-basin
    map and the transient study share this one definition.

    Parameters
    ----------
    x : array_like, shape (4, ...)
        States ``theta, theta_dot, phi_dot, v0`` (SI); further rows (phi, z)
        are ignored.
    x_trim : array_like, shape (4,) or broadcastable to ``x[:4]``
        The trim (e.g. shape (4, 1) for one trim over a time series, or
        (4, m, 1) for m trims).
    neighbourhood : dict, optional
        Half-widths overriding :data:`NEIGHBOURHOOD` (same keys).

    Returns
    -------
    ndarray
        Shape ``x.shape[1:]``; NaN where a state or the trim is NaN.
    """
    nb = dict(NEIGHBOURHOOD, **(neighbourhood or {}))
    x = np.asarray(x, dtype=float)[:4]
    xt = np.asarray(x_trim, dtype=float)
    if xt.ndim == 1:
        xt = xt.reshape((4,) + (1,) * (x.ndim - 1))
    tol = [nb["theta"], nb["theta_dot"],
           np.maximum(nb["phi_dot_rel"] * np.abs(xt[2]), _ZERO),
           np.maximum(nb["v0_rel"] * np.abs(xt[3]), _ZERO)]
    d = [np.abs(x[i] - xt[i]) / tol[i] for i in range(4)]
    return functools.reduce(np.maximum, d)


def settle_index(distance) -> np.ndarray:
    """First sample after which a series stays inside the neighbourhood (``distance <= 1``).

    Parameters
    ----------
    distance : array_like, shape (..., n)
        :func:`trim_distance` along time (last axis).

    Returns
    -------
    ndarray of int
        Shape ``distance.shape[:-1]``: the index ``k`` with
        ``distance[..., k:] <= 1`` and ``distance[..., k - 1] > 1`` (0 when
        inside from the start), or -1 when the last sample is outside (it
        does not settle within the series).  NaN counts as outside.
    """
    d = np.asarray(distance, dtype=float)
    outside = ~(d <= 1.0)
    n = d.shape[-1]
    last_out = n - 1 - np.argmax(outside[..., ::-1], axis=-1)
    k = np.where(outside.any(axis=-1), last_out + 1, 0)
    return np.where(k >= n, -1, k).astype(np.int64)


def member_params(chunk, j: int):
    """The :class:`~samara_ctrl.plant.SamaraParams` of member ``j`` of a chunk.

    Parameters
    ----------
    chunk : Chunk
        The members.
    j : int
        Member within the chunk (0-based).

    Returns
    -------
    SamaraParams
        Named ``"member <population index>"``, with the member's ``cd0`` input
        as its nominal C_D0.

    Raises
    ------
    SpecimenError
        If a value is out of its range (e.g. a negative mass).
    """
    from samara_ctrl.plant import SamaraParams

    col = dict(zip(PARAM_NAMES, (float(v) for v in chunk.p[:, j])))
    return SamaraParams(name=f"member {int(chunk.start + j)}",
                        cd0=float(chunk.u[INPUTS.index("cd0"), j]), **col)


def _check_release(release) -> None:
    if release is None or (isinstance(release, str) and release == "trim"):
        return
    if not isinstance(release, dict):
        raise InputError(f"transient option 'release' must be 'trim' or a dict of "
                         f"{', '.join(STATES)} values (SI), got {release!r}")
    unknown = sorted(set(release) - set(STATES))
    if unknown:
        raise InputError(f"transient option 'release' has unknown state(s) {unknown}; "
                         f"use {', '.join(STATES)}")
    for name, val in release.items():
        if isinstance(val, str) and val == "trim":
            continue
        if isinstance(val, bool) or not isinstance(val, numbers.Real) or not math.isfinite(val):
            raise InputError(f"transient option 'release' {name!r} must be a finite number "
                             f"(SI) or 'trim', got {val!r}")
        if name == "theta" and abs(val) >= math.pi / 2:
            raise InputError(f"transient option 'release' 'theta' must be in (-pi/2, pi/2) rad "
                             f"(the model's Euler angles are singular at 90 deg), got {val!r}")


def release_state(release, x_trim) -> np.ndarray:
    """The 6-state ``(theta, theta_dot, phi_dot, v0, phi=0, z=0)`` a member is released from.

    Parameters
    ----------
    release : None, "trim" or dict
        The ``release`` option (see the module docstring); None is at rest
        with ``theta = 0``.
    x_trim : array_like, shape (4,)
        The member's trim (used by ``"trim"`` entries).

    Returns
    -------
    ndarray, shape (6,)
    """
    x_trim = np.asarray(x_trim, dtype=float)
    if isinstance(release, str):
        return np.concatenate([x_trim[:4], [0.0, 0.0]])
    rel = release or {}
    x0 = np.zeros(6)
    for i, name in enumerate(STATES):
        val = rel.get(name, 0.0)
        x0[i] = x_trim[i] if isinstance(val, str) else float(val)
    return x0


class TransientStudy(Study):
    """Release each member and measure how fast, and after how much height, it autorotates.

    See the module docstring for the options and the error records.

    Attributes
    ----------
    name : str
        ``"transient"``.
    columns : tuple of Column
        The columns for the default options (:meth:`columns_for` of ``{}``;
        they do not depend on the options).
    """

    name = "transient"
    needs_trim = True

    def __init__(self):
        self.columns = self.columns_for({})

    def columns_for(self, options: dict) -> tuple:
        """The columns :meth:`run` writes (the same whatever the options).

        Parameters
        ----------
        options : dict
            The study options.

        Returns
        -------
        tuple of Column
        """
        return (
            Column("tr_time_to_autorotation", "s",
                   "first time after which the state stays in the trim's neighbourhood "
                   "(transient.NEIGHBOURHOOD) until t_end; NaN if it does not settle"),
            Column("tr_height_lost", "m",
                   "altitude lost from release to the time to autorotation; NaN if it does "
                   "not settle"),
            Column("tr_peak_descent_speed", "m/s", "largest downward speed -v0 of the transient"),
            Column("tr_final_distance", "",
                   "scaled distance to the trim at t_end (<= 1 inside the neighbourhood)"),
            Column("tr_autorotates", "bool", "reached the trim's neighbourhood and stayed there"),
        )

    def check_options(self, options: dict) -> None:
        """Refuse a bad ``release`` or ``t_end`` before any work.

        Parameters
        ----------
        options : dict
            The study options (keys of other studies are ignored).

        Raises
        ------
        InputError
            Naming the option and what it must be.
        """
        _check_release(options.get("release"))
        t_end = options.get("t_end", DEFAULT_T_END)
        if isinstance(t_end, bool) or not isinstance(t_end, numbers.Real) \
                or not math.isfinite(t_end) or t_end <= 0:
            raise InputError(f"transient option 't_end' must be a number > 0 (s), got {t_end!r}")

    def run(self, chunk, trim) -> StudyOutput:
        """One transient per member of ``chunk``.

        Parameters
        ----------
        chunk : Chunk
            The members and the options.
        trim : ChunkTrim
            Their trims (the neighbourhood's centre and ``"trim"`` release
            values).

        Returns
        -------
        StudyOutput
            The columns of :meth:`columns_for` and an error string per member.
        """
        from samara_ctrl.plant import simulate_arrays

        self.check_options(chunk.options)
        release = chunk.options.get("release")
        t_end = float(chunk.options.get("t_end", DEFAULT_T_END))
        m = len(chunk)
        cols = {c.name: np.full(m, np.nan) for c in self.columns}
        cols["tr_autorotates"] = np.zeros(m, dtype=bool)
        errors = [""] * m
        psi, cd0, w = (chunk.u[INPUTS.index(k)] for k in ("psi", "cd0", "w"))
        for j in range(m):
            if not trim.ok[j]:
                errors[j] = f"transient: {trim.error[j] or 'the member has no trim'}"
                continue
            try:
                params = member_params(chunk, j)
                sim = simulate_arrays(params, t_end, release_state(release, trim.x[:, j]),
                                      psi=float(psi[j]), cd0=float(cd0[j]), w=float(w[j]),
                                      with_position=True, n_nodes=chunk.n_nodes)
            except SamaraError as exc:
                errors[j] = f"transient: {exc}"
                continue
            rec = transient_record(sim.time, sim.states, trim.x[:, j])
            for k, v in rec.items():
                cols[k][j] = v
        return StudyOutput(cols, errors)


def transient_record(t, states, x_trim) -> dict:
    """The ``tr_`` values of one transient.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times (s), from 0.
    states : ndarray, shape (6, n)
        ``theta, theta_dot, phi_dot, v0, phi, z`` (SI; z altitude, up).
    x_trim : array_like, shape (4,)
        The trim.

    Returns
    -------
    dict
        One value per column of :class:`TransientStudy`.
    """
    d = trim_distance(states, x_trim)
    k = int(settle_index(d))
    z = states[STATES_WITH_POSITION.index("z")]
    return {"tr_time_to_autorotation": float(t[k]) if k >= 0 else math.nan,
            "tr_height_lost": float(z[0] - z[k]) if k >= 0 else math.nan,
            "tr_peak_descent_speed": float(np.max(-states[3])),
            "tr_final_distance": float(d[-1]),
            "tr_autorotates": k >= 0}


register(TransientStudy())
