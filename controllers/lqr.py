"""Discrete LQR with integral action, designed on the exact linearisation.

Three designs share one code path (:func:`design_lqr`):

``"pitch"``   theta through the flap (psi_cmd); cd0 held.
``"heave"``   v0 through the drag input (cd0_cmd); psi held.  This is the
              heave loop that works: the cd0 -> v0 steady map is monotonic
              over [0.02, 1.0] and reaches a 10 % slower descent.  Through
              psi (``"heave-psi"``) the steady v0 is non-monotonic with a
              smallest descent speed a few percent below the trim (Fig. 6a),
              so a 10 % slower descent is unreachable; see
              :mod:`samara_ctrl.controllers.reachability`.
``"mimo"``    theta and v0 through psi_cmd and cd0_cmd.

The plant is the controlled plant (samara + actuator states), linearised by
AD about the trim and discretised exactly (ZOH) at the sample time; the
tracked outputs get discrete integrators.  The law is two-degree-of-freedom:
``u = u_ref - K_x (x - x_ref) - K_z z`` with ``(x_ref, u_ref)`` the trim
that holds the reference (feedforward) and ``z`` the integrated tracking
error (with conditional anti-windup).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from .actuators import CL_STATES
from .loops import _CHANNELS, _IN_NAMES, _OUT_NAMES, DEFAULT_SCALES, box_limits, channels  # noqa: F401
from .reachability import ReferenceTargets, _Targeting
from samara_ctrl.errors import SolverError

__all__ = ["LQRController", "LQRDesignError", "design_lqr", "loop_margins", "DEFAULT_SCALES"]


class LQRDesignError(SolverError):
    """No stabilising LQR exists for the loop at this operating point (the message says why)."""


def _no_weight(x_ref, u_ref):
    """The LQR has no terminal weight: the ``P`` of its targets is None."""
    return None


@dataclass
class LQRController(_Targeting):
    """A discrete LQR (state feedback + integral action) for one loop.

    Call it as ``u = ctrl(t, x, ref)`` (the sampled-data simulator's
    protocol).  ``ctrl.ss`` is the same law as a python-control discrete
    system in deviation variables.

    Attributes
    ----------
    loop : str
        The loop (:data:`~samara_ctrl.controllers.loops.LOOPS`).
    cplant : ControlledPlant
        The plant it was designed for.
    trim : TrimResult
        Design operating point.
    dt : float
        Sample time (s).
    K : ndarray
        Gain on ``[x - x_ref; z]`` (rows: the loop's inputs).
    A_aug, B_aug : ndarray
        Discrete augmented plant used for the design.
    outputs, inputs : list of int
        Tracked state indices and moved command indices.
    Q, R : ndarray
        The design weights.
    name : str
        Label (default ``"lqr-<loop>"``).
    z : ndarray
        Integrator states.
    fallbacks : int
        Always 0 (the protocol of the MPC).
    targets : ReferenceTargets
        The steady-state target of each reference, solved once (built on
        construction; no terminal weight).
    """

    loop: str
    cplant: object
    trim: object
    dt: float
    K: np.ndarray
    A_aug: np.ndarray
    B_aug: np.ndarray
    outputs: list
    inputs: list
    Q: np.ndarray
    R: np.ndarray
    name: str = ""
    z: np.ndarray = field(default=None, repr=False)
    fallbacks: int = 0
    targets: object = field(default=None, repr=False)

    def __post_init__(self):
        self.name = self.name or f"lqr-{self.loop}"
        if self.targets is None:
            self.targets = ReferenceTargets(self.cplant, self.loop, self.trim, None, _no_weight)
        self.reset()

    def reset(self):
        """Zero the integrators."""
        self.z = np.zeros(len(self.outputs))

    # -- reference handling ------------------------------------------------
    def __call__(self, t, x, ref):
        x_ref, u_ref = self.target(ref)
        full = np.concatenate([np.asarray(x, dtype=float) - x_ref, self.z])
        du = -self.K @ full
        u = u_ref[:2].copy()
        u[self.inputs] += du
        lo, hi = box_limits(self.cplant)
        sat = (u < lo) | (u > hi)
        u = np.clip(u, lo, hi)
        if not np.any(sat[self.inputs]):          # conditional integration (anti-windup)
            err = np.asarray(x, dtype=float)[self.outputs] - x_ref[self.outputs]
            self.z = self.z + self.dt * err
        return u

    # -- analysis ------------------------------------------------------------
    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        """Discrete closed-loop eigenvalues ``z`` of the design model."""
        return np.linalg.eigvals(self.A_aug - self.B_aug @ self.K)

    @property
    def closed_loop_poles_s(self) -> np.ndarray:
        """The same as equivalent continuous poles ``log(z)/dt`` (1/s)."""
        return np.log(self.closed_loop_eigenvalues.astype(complex)) / self.dt

    @property
    def ss(self) -> ct.StateSpace:
        """The control law as a discrete python-control system (deviation variables).

        Inputs ``<output>_err`` (y - r, per tracked output) and the six
        state deviations ``d<state>``; states the integrators; outputs the
        command deviations.
        """
        ny, nx = len(self.outputs), 6
        A = np.eye(ny)
        B = np.hstack([self.dt * np.eye(ny), np.zeros((ny, nx))])
        C = -self.K[:, nx:]
        D = np.hstack([np.zeros((len(self.inputs), ny)), -self.K[:, :nx]])
        return ct.ss(A, B, C, D, self.dt,
                     inputs=[f"{_OUT_NAMES[i]}_err" for i in self.outputs]
                     + [f"d{s}" for s in CL_STATES],
                     outputs=[f"d{_IN_NAMES[i]}" for i in self.inputs],
                     states=[f"int_{_OUT_NAMES[i]}_err" for i in self.outputs],
                     name=self.name)

    def iosystem(self, *, clip: bool = True, name: str | None = None) -> ct.NonlinearIOSystem:
        """This law as a discrete python-control system for ``ct.interconnect``.

        See :func:`samara_ctrl.controllers.iosys.lqr_iosystem` (inputs the
        six states and ``theta_ref, v0_ref``; outputs ``psi_cmd, cd0_cmd``;
        the integrators as states; limits and anti-windup as
        :meth:`__call__`), to be connected with
        :func:`~samara_ctrl.controllers.iosys.discrete_plant`.

        Parameters
        ----------
        clip : bool, optional
            Apply the command box and the conditional anti-windup (default).
        name : str, optional
            System name (default :attr:`name`).

        Returns
        -------
        control.NonlinearIOSystem
        """
        from .iosys import lqr_iosystem
        return lqr_iosystem(self, clip=clip, name=name)

    def loop_transfer(self) -> ct.StateSpace:
        """Loop transfer at the plant input, ``L(z) = K (zI - A_aug)^-1 B_aug``."""
        return ct.ss(self.A_aug, self.B_aug, self.K, np.zeros((len(self.inputs),) * 2), self.dt,
                     inputs=[_IN_NAMES[i] for i in self.inputs],
                     outputs=[_IN_NAMES[i] for i in self.inputs])

    def margins(self) -> dict:
        """Gain, phase and disk margins of each loop, broken at the plant input."""
        return loop_margins(self)

    def summary(self) -> dict:
        """Name, loop, closed-loop poles and margins, as a JSON-ready dict.

        Returns
        -------
        dict
        """
        poles = self.closed_loop_poles_s
        return {"name": self.name, "loop": self.loop, "dt": self.dt,
                "inputs": [_IN_NAMES[i] for i in self.inputs],
                "outputs": [_OUT_NAMES[i] for i in self.outputs],
                "closed_loop_poles": [{"real": float(p.real), "imag": float(p.imag)}
                                      for p in poles[np.argsort(-poles.real)]],
                "margins": self.margins()}


def _disk_from_alpha(alpha):
    if alpha >= 2:
        return math.inf, 90.0
    gmin = (1 - alpha / 2) / (1 + alpha / 2)
    gmax = 1 / gmin
    c = (1 + gmin * gmax) / (gmin + gmax)
    return 20 * math.log10(gmax), math.degrees(math.acos(min(1.0, c)))


def _mimo_disk_margin(L: ct.StateSpace, omega) -> dict:
    """Balanced (skew 0) MIMO disk margin with an unstructured bound.

    ``alpha = 1 / max_w sigma_max(S - I/2)`` with ``S = (I + L)^-1``: a
    conservative (smaller) value than python-control's structured-mu bound,
    which needs slycot.
    """
    n = L.ninputs
    resp = L.frequency_response(omega)
    G = resp.complex                                     # (n, n, len(omega))
    worst = 0.0
    for k in range(len(omega)):
        S = np.linalg.inv(np.eye(n) + G[:, :, k])
        worst = max(worst, np.linalg.norm(S - 0.5 * np.eye(n), 2))
    alpha = 1.0 / worst
    dgm, dpm = _disk_from_alpha(alpha)
    return {"disk_margin": float(alpha), "disk_gain_margin_db": float(dgm),
            "disk_phase_margin_deg": float(dpm),
            "method": "unstructured sigma_max bound of S - I/2 (conservative)"}


def loop_margins(ctrl: LQRController) -> dict:
    """Per-channel classical margins (other loops closed) and disk margins.

    Each channel is broken at the plant input with the other loops closed
    (:func:`~samara_ctrl.controllers.margins.channel_loop`).  The classical
    margins are :func:`~samara_ctrl.controllers.margins.classical_margins`:
    ``gain_margin_up_db`` is the gain increase the loop tolerates,
    ``gain_margin_down_db`` the gain *reduction* (negative dB); None (with a
    ``notes`` entry starting ``"inf"``) when unbounded -- never the round-off
    value python-control reports at the integrator's pole ``z = 1``.

    Parameters
    ----------
    ctrl : LQRController
        The design.

    Returns
    -------
    dict
        For each input channel the keys of ``classical_margins`` and
        ``disk_margin``, ``disk_gain_margin_db``, ``disk_phase_margin_deg``;
        and ``mimo_disk_margin`` for 2x2 loops.
    """
    from .margins import channel_loop, classical_margins
    nyq = math.pi / ctrl.dt
    omega = np.logspace(-2, math.log10(nyq * 0.999), 600)
    out = {}
    for j, idx in enumerate(ctrl.inputs):
        Lj = channel_loop(ctrl, j)
        dm, dgm, dpm = ct.disk_margins(Lj, omega)
        out[_IN_NAMES[idx]] = {
            **classical_margins(Lj),
            "disk_margin": float(dm),
            "disk_gain_margin_db": float(dgm) if np.isfinite(dgm) else None,
            "disk_phase_margin_deg": float(dpm) if np.isfinite(dpm) else None,
        }
    if len(ctrl.inputs) > 1:
        out["mimo_disk_margin"] = _mimo_disk_margin(ctrl.loop_transfer(), omega)
    return out


def design_lqr(cplant, loop: str = "pitch", *, dt: float = 0.02, trim=None,
               scales: dict | None = None) -> LQRController:
    """Design a discrete LQR with integral action for one loop.

    Parameters
    ----------
    cplant : ControlledPlant
        The plant to design for.
    loop : {"pitch", "heave", "heave-psi", "mimo"}
        Which inputs move and which outputs are tracked.
    dt : float
        Sample time (s), default 0.02 (50 Hz).
    trim : TrimResult, optional
        Design point (default: the specimen's trim).
    scales : dict, optional
        Override :data:`DEFAULT_SCALES` (Bryson's rule: Q = diag(1/scale^2)).

    Returns
    -------
    LQRController
    """
    from samara_ctrl.plant import trim as do_trim

    outs, ins = channels(loop)
    sc = dict(DEFAULT_SCALES, **(scales or {}))
    tr = trim if trim is not None else do_trim(cplant.params)
    lin = cplant.linearize(tr)
    A, B = np.asarray(lin.A), np.asarray(lin.B)[:, ins]
    sysd = ct.c2d(ct.ss(A, B, np.eye(A.shape[0]), 0), dt, method="zoh")   # exact ZOH
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    ny = len(outs)
    C = np.zeros((ny, 6))
    for r, i in enumerate(outs):
        C[r, i] = 1.0
    A_aug = np.block([[Ad, np.zeros((6, ny))], [dt * C, np.eye(ny)]])
    B_aug = np.vstack([Bd, np.zeros((ny, len(ins)))])
    q = [sc[s] for s in CL_STATES] + [sc[f"int_{_OUT_NAMES[i]}"] for i in outs]
    # states a loop does not track get a light weight so the loop does not fight them
    for i in range(4):
        if i not in outs and i in (0, 3):
            q[i] *= 10.0
    Q = np.diag(1.0 / np.asarray(q) ** 2)
    R = np.diag([1.0 / sc[_IN_NAMES[i]] ** 2 for i in ins])
    try:
        K, _, _ = ct.dlqr(A_aug, B_aug, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        eig = np.linalg.eigvals(np.asarray(lin.A)[:4, :4])
        raise LQRDesignError(
            f"no {loop} LQR for {cplant.params.name!r} at psi = {math.degrees(tr.psi):.4g} deg, "
            f"C_D0 = {tr.cd0:.4g}: the discrete Riccati equation has no finite solution "
            f"({exc}); the trim's fastest mode is {max(abs(eig)):.3g} rad/s against the "
            f"{1 / dt:.3g} Hz sampling, so design at another operating point, a shorter dt or "
            f"another loop") from None
    return LQRController(loop, cplant, tr, float(dt), np.asarray(K), A_aug, B_aug, list(outs),
                         list(ins), Q, R)
