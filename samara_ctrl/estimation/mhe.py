"""A moving-horizon estimator (MHE) on the EKF's own model functions.

The window holds the last ``N = horizon`` samples: the states ``x_0 .. x_N``
at the samples ``k-N .. k`` (multiple shooting), the commands ``u_j`` held
over ``(j-1, j)`` and the measurements ``y_j``.  The estimate minimises::

    |x_0 - xbar|^2_{Pbar^-1}                       arrival cost
    + sum_j |x_j - F(x_{j-1}, u_j)|^2_{Q_j^-1}     process noise
    + sum_j |y_j - h(x_j, u_j)|^2_{R^-1}           measurements (channels with a sample)

with ``F``, ``h`` and ``Q_j`` the :class:`~samara_ctrl.estimation.EKF`'s
own CasADi functions (``transition``, ``transition_jacobian``, ``output``,
``process_noise``: the model ``cplant.f`` called once, in the EKF; no second
copy of the equations).  ``Q_j`` is the EKF's discrete process noise,
evaluated once, when the sample enters the window, at the predicted state.

* **solver** - ``iterations`` Gauss-Newton iterations per sample, each one
  solved exactly as the linear-Gaussian smoothing problem it is: a Kalman
  filter forward over the window and a Rauch-Tung-Striebel pass back (the
  iterated Kalman smoother is Gauss-Newton on this cost, Bell 1994).
  ``Q`` is never inverted, so a state with no process noise is fine.  The
  sample is ONE CasADi function (no callbacks): an MX graph of
  ``horizon x iterations`` calls of one SX node function of each pass
  (built once: a few seconds, whatever the horizon), ::

      mhe_step(X[n x N], xbar[n], Pbar[n x n], U[2 x N], Y[m x N], R[m x N],
               active[N], Qs[n x nN]) -> (X_next[n x (N+1)], P[n x n],
                                          innovation[m], S[m x m], Q_new[n x n])

  ``X`` is the warm start of the nodes ``0 .. N-1`` (the last solution
  shifted by one sample; the new node ``N`` is predicted by ``F`` inside,
  and its ``Q_new`` returned for the later samples), ``R`` the variances (``<= 0``: channel skipped,
  as in the EKF), ``P`` the covariance of the estimate ``x_N`` (the forward
  pass's, at the last linearisation);
* **arrival cost** - ``(xbar, Pbar)`` is the EKF's step over the sample
  that leaves the window (``EKF.function`` from the previous arrival): the
  prior summarises exactly the samples before the window, once;
* **start** - before the window has filled the leading transitions are
  inactive (identity, no noise, no measurement), so the estimator runs on
  the samples it has; the first prior is :attr:`x`, :attr:`P` as they
  stand before the first :meth:`step` (the output-feedback loop sets the
  altitude there, as for the EKF).

On a linear-Gaussian model the window problem is the Kalman filter's (the
arrival summarises the earlier samples exactly), for any horizon.  With
``horizon = 1`` and ``iterations = 1`` the window problem linearised at
``(xbar, F(xbar))`` is the EKF's update and the arrival is the EKF: the MHE
is then the EKF with ``iterations = 1``, sample for sample (to round-off).
With more iterations the two differ at second order: the MHE relinearises
``F`` at the smoothed start, the iterated EKF only ``h``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError

from .ekf import EKF

__all__ = ["MHE", "MAX_HORIZON"]

#: Longest window accepted (the step is one SX function; its size grows with the window).
MAX_HORIZON = 50


class MHE:
    """Moving-horizon estimator with the EKF's model and arrival cost (module docstring).

    A drop-in estimator for the output-feedback loop
    (``simulate_closed_loop(..., estimator=MHE(...))``): it has the EKF's
    attributes the loop and the observability check use (``dt``,
    ``sensors``, ``state_names``, ``x``, ``P``, ``x6``, ``r``, ``lags``,
    ``reset``, ``step``, ...) with the same meanings.

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    sensors : str or SensorSet, optional
        Default :data:`~samara_ctrl.estimation.sensors.DEFAULT_SENSORS`.
    dt : float
        Sample time (s).
    horizon : int, optional
        Samples in the window, ``1 .. MAX_HORIZON`` (default 10).
    iterations : int, optional
        Gauss-Newton iterations per sample, ``1 .. 10``; also the arrival
        EKF's update iterations.  Default 2, as the EKF: the older nodes are
        relinearised at every sample they stay in the window, but the
        newest one (the estimate) has only these, and with one the gust
        scenario's ``theta`` error is ~1.2 x the iterated EKF's.
    wind, biases : bool, optional
        Augmented states, as :class:`~samara_ctrl.estimation.EKF`.
    substeps : int, optional
        RK4 steps per sample, as the EKF.
    q, r, x0, p0, trim : optional
        As :class:`~samara_ctrl.estimation.EKF` (``p0="steady"`` for a
        prior that has flown the trimmed descent).
    compiled : bool, optional
        Compile the node functions (and the arrival EKF's step) to C through
        the verified cache (:func:`samara_ctrl.controllers.codegen.compile_functions`);
        CasADi's virtual machine otherwise (and when no compiler is there).

    Attributes
    ----------
    ekf : EKF
        The filter whose functions the MHE uses, and that updates the arrival cost.
    function : casadi.Function
        ``mhe_step`` (module docstring).
    horizon, iterations : int
        Window length and Gauss-Newton iterations.
    x, P : ndarray
        The estimate at the last sample and its covariance.
    innovation, S : ndarray
        The newest sample's innovation (at the first linearisation; 0 for a
        skipped channel) and its covariance.
    trajectory : ndarray, shape (n, horizon + 1)
        The window's estimates (the leading columns repeat the prior until
        the window has filled).
    state_names, channels : list of str
        Filter states and measurement channels.

    Raises
    ------
    InputError
        Bad ``horizon`` or ``iterations``, or any EKF argument the EKF
        refuses.
    """

    def __init__(self, cplant, sensors=None, dt: float = 0.02, *, horizon: int = 10,
                 iterations: int = 2, wind: bool = True, biases: bool = True,
                 substeps: int = 4, q=None, r=None, x0=None, p0=None, trim=None,
                 compiled: bool = False):
        self.horizon = int(real("horizon", horizon, ge=1, le=MAX_HORIZON, integer=True,
                                what="MHE"))
        self.iterations = int(real("iterations", iterations, ge=1, le=10, integer=True,
                                   what="MHE"))
        self.ekf = ekf = EKF(cplant, sensors, dt, wind=wind, biases=biases, substeps=substeps,
                             q=q, r=r, x0=x0, p0=p0, trim=trim, iterations=self.iterations,
                             compiled=compiled)
        self.cplant, self.sensors, self.dt = ekf.cplant, ekf.sensors, ekf.dt
        self.state_names, self.channels, self.n, self.m = (ekf.state_names, ekf.channels,
                                                           ekf.n, ekf.m)
        self.q, self.r, self.lags, self.sd0 = ekf.q, ekf.r, ekf.lags, ekf.sd0
        self.wind, self.u_trim = ekf.wind, ekf.u_trim
        self.transition, self.transition_jacobian = ekf.transition, ekf.transition_jacobian
        self.process_noise, self.output = ekf.process_noise, ekf.output
        self.bias_rows = ekf.bias_rows              # (state, channel) of each bias state
        self._build(bool(compiled))
        self.reset()

    # -- the CasADi function --------------------------------------------------
    def _build(self, compiled):
        ekf, n, m, N = self.ekf, self.n, self.m, self.horizon
        eye = ca.DM.eye(n)
        # one node of the forward pass (SX): predict the deviation d_j = x_j - traj_j
        # through the linearised transition, update it with the node's measurement
        x0, x1, u, a = ca.SX.sym("x_prev", n), ca.SX.sym("x", n), ca.SX.sym("u", 2), ca.SX.sym("a")
        md, C, Q = ca.SX.sym("m", n), ca.SX.sym("C", n, n), ca.SX.sym("Q", n, n)
        y, r = ca.SX.sym("y", m), ca.SX.sym("r", m)
        Phi = a * ekf.transition_jacobian(x0, u) + (1 - a) * eye   # inactive: identity
        Fx = a * ekf.transition(x0, u) + (1 - a) * x0
        mp = Phi @ md + (Fx - x1)
        Cp = Phi @ C @ Phi.T + a * Q
        Cp = 0.5 * (Cp + Cp.T)
        mask = a * (r > 0)
        Hm = ca.diag(mask) @ ca.jacobian(ekf.output(x1, u), x1)
        Rd = ca.diag(ca.if_else(mask, r, 1.0))
        res = mask * (y - ekf.output(x1, u)) - Hm @ mp          # the linearised innovation
        S = Hm @ Cp @ Hm.T + Rd
        S = 0.5 * (S + S.T)
        K = ca.solve(S, Hm @ Cp).T
        IKH = eye - K @ Hm
        Cf = IKH @ Cp @ IKH.T + K @ Rd @ K.T                   # Joseph form
        fwd = ca.Function("mhe_forward", [x0, x1, md, C, u, y, r, a, Q],
                          ca.cse([mp, Cp, mp + K @ res, 0.5 * (Cf + Cf.T), Phi, res, S]))
        # one node of the backward (Rauch-Tung-Striebel) pass (SX)
        mf, Cf_, Cp1, Phi1 = ca.SX.sym("mf", n), ca.SX.sym("Cf", n, n), ca.SX.sym("Cp1", n, n), \
            ca.SX.sym("Phi1", n, n)
        ms1, mp1 = ca.SX.sym("ms1", n), ca.SX.sym("mp1", n)
        G = ca.solve(Cp1, Phi1 @ Cf_).T
        bwd = ca.Function("mhe_backward", [mf, Cf_, Cp1, Phi1, ms1, mp1],
                          [mf + G @ (ms1 - mp1)])
        pred = ca.Function("mhe_predict", [x0, u], ca.cse(
            [ekf.transition(x0, u), ekf.process_noise(x0, u, ca.DM(self.q))]))
        if compiled:
            from samara_ctrl.controllers.codegen import compile_functions, generate_source
            parts = {f.name(): f for f in (fwd, bwd, pred)}
            parts = compile_functions("samara_mhe", generate_source(parts.values(), "samara_mhe"),
                                      parts, what="MHE node functions")
            fwd, bwd, pred = (parts[k] for k in ("mhe_forward", "mhe_backward", "mhe_predict"))
        # the sample (MX): `iterations` Gauss-Newton steps = iterated Kalman smoother
        X, xbar, Pbar = ca.MX.sym("X", n, N), ca.MX.sym("xbar", n), ca.MX.sym("Pbar", n, n)
        U, Y, R = ca.MX.sym("U", 2, N), ca.MX.sym("Y", m, N), ca.MX.sym("R", m, N)
        act, Qs = ca.MX.sym("active", N), ca.MX.sym("Qs", n, n * N)
        x_new, Q_new = pred(X[:, N - 1], U[:, N - 1])
        Qj = [Qs[:, j * n:(j + 1) * n] for j in range(N - 1)] + [Q_new]
        traj = [X[:, j] for j in range(N)] + [x_new]
        innov = S0 = P = None
        for it in range(self.iterations):
            mf, Cf, mp, Cp, Phis = [xbar - traj[0]], [Pbar], [None], [None], [None]
            for j in range(1, N + 1):
                o = fwd(traj[j - 1], traj[j], mf[-1], Cf[-1], U[:, j - 1], Y[:, j - 1],
                        R[:, j - 1], act[j - 1], Qj[j - 1])
                for lst, v in zip((mp, Cp, mf, Cf, Phis), o[:5]):
                    lst.append(v)
                if it == 0 and j == N:
                    innov, S0 = o[5], o[6]
            ms = [None] * N + [mf[N]]
            for j in range(N - 1, -1, -1):
                ms[j] = bwd(mf[j], Cf[j], Cp[j + 1], Phis[j + 1], ms[j + 1], mp[j + 1])
            traj = [traj[j] + ms[j] for j in range(N + 1)]
            P = Cf[N]
        self.function = ca.Function(
            "mhe_step", [X, xbar, Pbar, U, Y, R, act, Qs],
            [ca.horzcat(*traj), P, innov, S0, Q_new],
            ["X", "xbar", "Pbar", "U", "Y", "R", "active", "Qs"],
            ["X_next", "P", "innovation", "S", "Q_new"])

    # -- running ----------------------------------------------------------------
    def reset(self, x0=None, P0=None):
        """Empty the window and restart from the initial estimate (or ``x0``, ``P0``).

        Parameters
        ----------
        x0 : array_like, optional
            Initial estimate (``n`` entries).
        P0 : array_like, optional
            Initial covariance (``n x n``).
        """
        self.ekf.reset(x0, P0)
        self.x, self.P = self.ekf.x.copy(), self.ekf.P.copy()
        n, m, N = self.n, self.m, self.horizon
        self.innovation, self.S = np.zeros(m), np.eye(m)
        self.trajectory = np.tile(self.x[:, None], (1, N + 1))
        self._U, self._Y = np.zeros((2, N)), np.zeros((m, N))
        self._R, self._act = -np.ones((m, N)), np.zeros(N)
        self._Qs = np.zeros((n, n * N))
        self._k = 0

    @property
    def samples(self) -> int:
        """Samples in the window (``horizon`` once it has filled)."""
        return int(self._act.sum())

    def step(self, u, y) -> np.ndarray:
        """One sample: slide the window by ``(u, y)`` and re-estimate it.

        Parameters
        ----------
        u : array_like, shape (2,)
            Commands ``(psi_cmd, cd0_cmd)`` held since the previous sample.
        y : array_like, shape (m,)
            The new measurement (``NaN`` for a channel with no new sample).

        Returns
        -------
        ndarray
            The estimate (a copy of :attr:`x`).

        Raises
        ------
        InputError
            Commands or a measurement vector of the wrong size, or
            non-finite commands.
        """
        u = np.asarray(u, dtype=float).ravel()
        if u.shape != (2,) or not np.all(np.isfinite(u)):
            raise InputError(f"MHE u must be 2 finite commands (psi_cmd, cd0_cmd), got {u!r}")
        y = np.asarray(y, dtype=float)
        if y.shape != (self.m,):
            raise InputError(f"MHE measurement must have {self.m} entries {self.channels}, "
                             f"got {y.shape}")
        miss = np.isnan(y)
        n = self.n
        if self._k == 0:                 # the prior as it stands (the loop may have set z)
            self.ekf.reset(self.x, self.P)
            self.trajectory = np.tile(self.x[:, None], (1, self.horizon + 1))
        elif self._act[0]:               # the oldest sample leaves: the EKF carries it
            e = self.ekf
            out = e.function(e.x, e.P, self._U[:, 0], self._Y[:, 0], self.q, self._R[:, 0])
            e.x, e.P = np.asarray(out[0]).ravel(), np.asarray(out[1])
        for buf in (self._U, self._Y, self._R, self._act):
            buf[..., :-1] = buf[..., 1:]
        self._Qs[:, :-n] = self._Qs[:, n:]
        self._U[:, -1], self._act[-1] = u, 1.0
        self._Y[:, -1] = np.where(miss, 0.0, y)
        self._R[:, -1] = np.where(miss, -1.0, self.r)
        out = self.function(self.trajectory[:, 1:], self.ekf.x, self.ekf.P, self._U, self._Y,
                            self._R, self._act, self._Qs)
        self.trajectory = np.asarray(out[0])
        self.x = self.trajectory[:, -1].copy()
        self.P = np.asarray(out[1])
        self.innovation = np.asarray(out[2]).ravel()
        self.S = np.asarray(out[3])
        self._Qs[:, -n:] = np.asarray(out[4])
        self._k += 1
        return self.x.copy()

    def cost(self, trajectory=None) -> float:
        """The window's objective (module docstring) at a trajectory of its samples.

        Evaluated directly (arrival cost, process noise, measurements) with
        the EKF's functions, the current window's data and arrival, and the
        stored ``Q_j``; the nodes before the window has filled are left out.
        The estimate :attr:`trajectory` minimises it (Gauss-Newton's fixed
        point), which makes this a check of the solver.

        Parameters
        ----------
        trajectory : array_like, shape (n, horizon + 1), optional
            Default :attr:`trajectory`.

        Returns
        -------
        float

        Raises
        ------
        InputError
            A trajectory of the wrong shape.
        """
        N, n = self.horizon, self.n
        X = self.trajectory if trajectory is None else np.asarray(trajectory, dtype=float)
        if X.shape != (n, N + 1):
            raise InputError(f"MHE trajectory must be {n} x {N + 1}, got {X.shape}")
        s = N - self.samples
        e = X[:, s] - self.ekf.x
        J = float(e @ np.linalg.solve(self.ekf.P, e))
        for j in range(s, N):
            u = self._U[:, j]
            w = X[:, j + 1] - np.asarray(self.transition(X[:, j], u)).ravel()
            J += float(w @ np.linalg.solve(self._Qs[:, j * n:(j + 1) * n], w))
            ok = self._R[:, j] > 0
            v = (self._Y[:, j] - np.asarray(self.output(X[:, j + 1], u)).ravel())[ok]
            J += float(np.sum(v ** 2 / self._R[ok, j]))
        return J

    @property
    def x6(self) -> np.ndarray:
        """The estimate of the controlled plant's 6-state."""
        return self.x[:6].copy()
