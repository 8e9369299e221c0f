"""Classical loop margins in python-control's sense, with ∞ where no crossing exists.

:func:`classical_margins` takes the crossings of :func:`control.stability_margins`
(``returnall=True``) and corrects the two points where python-control 0.10's
polynomial root filter goes wrong on a sampled loop:

* ``omega = 0`` when the loop has a pole at ``z = 1`` (an integrator, as every
  LQR with integral action has).  ``z = 1`` is always a root of the
  real-axis-crossing polynomial; python-control then evaluates ``L`` *at its
  pole* and gets a round-off value of about 1e9-1e11, hence the meaningless
  "gain margin" of -179 dB / -213 dB.  ``|L|`` is infinite there, so it is
  not a crossing and is dropped (the same for a continuous pole on the
  imaginary axis).
* ``omega = pi / dt`` (``z = -1``) is never kept (its filter keeps
  ``0 <= arg z < pi``), so a sampled loop whose Nyquist curve ends on the
  negative real axis loses its real upper gain margin.  It is added when
  ``L(-1) < 0``.

The gain margins are then split into the increase the loop tolerates
(``gain_margin_up_db`` > 0 dB, the smallest) and the reduction
(``gain_margin_down_db`` < 0 dB, the closest to 0 dB).  Where there is no
crossing the margin is unbounded: the JSON value is ``null`` and
``notes[key]`` says ``"inf: ..."``; the report prints ``∞``.  The values
are checked against the closed-loop eigenvalues of ``1 + k L`` in
``tests/report/test_margins.py``.
"""

from __future__ import annotations

import math
import warnings

import control as ct
import numpy as np

__all__ = ["classical_margins", "channel_loop", "INF_NOTES"]

#: The note written beside a ``null`` (unbounded) margin in the JSON.
INF_NOTES = {
    "gain_margin_up_db": "inf: no phase crossover with |L| < 1; any gain increase keeps "
                         "the loop stable",
    "gain_margin_down_db": "inf: no phase crossover with |L| > 1; any gain reduction (to zero) "
                           "keeps the loop stable",
    "phase_margin_deg": "inf: |L| never crosses 1",
}


def _at_pole(L, s_or_z, tol: float = 1e-6) -> bool:
    poles = np.asarray(L.poles(), dtype=complex)
    return bool(poles.size and np.min(np.abs(poles - s_or_z)) <= tol * max(1.0, abs(s_or_z)))


def classical_margins(L) -> dict:
    """Gain and phase margins of a SISO loop, with ∞ (``None``) where there is no crossing.

    Parameters
    ----------
    L : control.LTI
        The loop transfer function (continuous or discrete), negative
        feedback ``u = -L y`` assumed, as in :func:`control.stability_margins`.

    Returns
    -------
    dict
        ``gain_margin_up_db`` (> 0) and ``gain_margin_down_db`` (< 0) with
        their phase crossover frequencies ``phase_crossover_up_rad_s`` and
        ``phase_crossover_down_rad_s``; ``phase_margin_deg`` (the smallest
        ``|PM|``) at ``crossover_rad_s``; ``stability_margin`` (the least
        distance of the Nyquist curve from -1) at ``stability_margin_rad_s``;
        the crossings python-control reported that were dropped or added
        (``corrections``) and ``notes`` for every ``None`` (unbounded) value.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                # its singular-matrix warning at a pole
        gms, pms, sms, wpcs, wgcs, wss = (np.atleast_1d(v) for v in
                                          ct.stability_margins(L, returnall=True))
    dt = L.dt if L.isdtime() else None
    crossings, corrections = [], []
    for g, w in zip(gms, wpcs):
        point = np.exp(1j * w * dt) if dt else 1j * w
        if _at_pole(L, point):
            corrections.append(f"dropped the phase crossover at {w:.6g} rad/s: a pole of L "
                               f"lies there (|L| infinite), python-control's GM {g:.3g} is "
                               f"round-off")
            continue
        crossings.append((float(g), float(w)))
    if dt and not _at_pole(L, -1.0):
        nyq = complex(np.asarray(L(-1.0)).ravel()[0])
        if nyq.real < 0 and not any(abs(w - math.pi / dt) < 1e-9 * math.pi / dt
                                    for _, w in crossings):
            crossings.append((1.0 / abs(nyq.real), math.pi / dt))
            corrections.append(f"added the phase crossover at the Nyquist frequency "
                               f"{math.pi / dt:.6g} rad/s (L(-1) = {nyq.real:.4g}), which "
                               f"python-control's root filter excludes")
    up = [(g, w) for g, w in crossings if g > 1]
    down = [(g, w) for g, w in crossings if 0 < g < 1]
    gu = min(up) if up else None
    gd = max(down) if down else None
    k = int(np.argmin(np.abs(pms))) if pms.size else None
    s = int(np.argmin(sms)) if sms.size else None
    out = {
        "gain_margin_up_db": 20 * math.log10(gu[0]) if gu else None,
        "phase_crossover_up_rad_s": gu[1] if gu else None,
        "gain_margin_down_db": 20 * math.log10(gd[0]) if gd else None,
        "phase_crossover_down_rad_s": gd[1] if gd else None,
        "phase_margin_deg": float(pms[k]) if k is not None else None,
        "crossover_rad_s": float(wgcs[k]) if k is not None else None,
        "stability_margin": float(sms[s]) if s is not None else None,
        "stability_margin_rad_s": float(wss[s]) if s is not None else None,
        "corrections": corrections,
    }
    out["notes"] = {key: note for key, note in INF_NOTES.items() if out[key] is None}
    return out


def channel_loop(ctrl, j: int):
    """The loop of input channel ``j`` of an LQR design, broken at the plant input.

    The other channels' loops stay closed (the loop
    :func:`samara_ctrl.controllers.loop_margins` analyses).

    Parameters
    ----------
    ctrl : LQRController
        The design (``A_aug``, ``B_aug``, ``K``, ``dt``).
    j : int
        Position of the channel in ``ctrl.inputs``.

    Returns
    -------
    control.StateSpace
        ``L_j(z) = K_j (zI - A_cl)^-1 B_j``, discrete with the design's ``dt``.
    """
    A, B, K = ctrl.A_aug, ctrl.B_aug, ctrl.K
    others = [k for k in range(len(ctrl.inputs)) if k != j]
    Acl = A - B[:, others] @ K[others, :] if others else A
    return ct.ss(Acl, B[:, [j]], K[[j], :], [[0.0]], ctrl.dt)
