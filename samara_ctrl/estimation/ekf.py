"""A discrete extended Kalman filter built from the one model (AD Jacobians).

The filter's state is the controlled plant's 6-state, the altitude ``z``
(``z_dot = v0``; the 6-state has none, the altimeter needs it), and
optionally the vertical wind ``w`` (a random walk entering ``cplant.f``
through its wind input) and the biases of the sensors that ask for it
(``Sensor.estimate_bias``, random walks added to their channels).

* **prediction** - one ZOH sample of ``cplant.f`` (the model itself, called
  on CasADi symbols, not a copy) by a fixed-step RK4 with ``substeps``
  steps; its Jacobian ``Phi`` by ``ca.jacobian`` (of each step, chained);
  process noise of continuous intensities ``q`` (unit^2/s per state)
  discretised over each RK4 step ``h`` as ``(F_h Q F_h^T + Q) h / 2`` and
  propagated to the end of the sample (``Q_d = sum``), which follows the
  stiff pitch dynamics where one trapezoid over the whole sample would not;
* **update** - the sensors' measurement map
  (:func:`~samara_ctrl.estimation.sensors.measurement_function`) plus the
  bias states; a channel with latency ``L`` is predicted to first order,
  ``h(x) - L dh/dt``; a channel with ``r_i <= 0`` (no new sample) is
  skipped; the update is iterated (``iterations``, relinearised at the
  updated estimate) and the covariance update is the Joseph form.

The whole step is ONE CasADi SX function (no callbacks, exportable as C)::

    ekf_step(xhat[n], P[n x n], u[2], y[m], q[n], r[m])
        -> (xhat_next[n], P_next[n x n], innovation[m], S[m x m])

``xhat, P`` are the estimate at the previous sample, ``u`` the commands
``(psi_cmd, cd0_cmd)`` held since then, ``y`` the new measurement; the
outputs are the estimate at this sample, the innovation (0 for a skipped
channel) and its covariance.  The specimen's parameters are constants of
the function.  The actuator states ``psi, cd0`` are predicted from the
commands by the actuator models (the flight computer knows what it
commanded) with a small process noise.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError

from .sensors import TRUTH, sensor_set, measurement_function

__all__ = ["EKF", "DEFAULT_Q", "DEFAULT_P0"]

_DEG = math.pi / 180.0
#: Default continuous process-noise intensities (unit^2/s) by state (bias states by kind).
DEFAULT_Q = {"theta": 1e-8, "theta_dot": 1e-2, "phi_dot": 1e-1, "v0": 1e-6, "psi": 1e-8,
             "cd0": 1e-8, "z": 1e-8, "w": 0.01, "bias:body_rates": (0.002 * _DEG) ** 2,
             "bias:specific_force": 1e-6, "bias": 1e-8}
#: Default initial standard deviations by state.
DEFAULT_P0 = {"theta": 0.2 * _DEG, "theta_dot": 0.05, "phi_dot": 0.2, "v0": 0.02, "psi": 1e-3,
              "cd0": 1e-3, "z": 0.1, "w": 0.05, "bias:body_rates": 0.5 * _DEG,
              "bias:specific_force": 0.5, "bias": 0.1}


def _by_name(table, names, kinds, given, what):
    out = np.array([table[n] if n in table else table.get(f"bias:{k}", table["bias"])
                    for n, k in zip(names, kinds)], dtype=float)
    if given is None:
        return out
    if isinstance(given, dict):
        unknown = set(given) - set(names)
        if unknown:
            raise InputError(f"{what}: unknown state(s) {sorted(unknown)}; the filter's states "
                             f"are {list(names)}")
        for k, v in given.items():
            out[names.index(k)] = real(f"{what}[{k!r}]", v, ge=0)
        return out
    arr = np.asarray(given, dtype=float).ravel()
    if arr.shape != out.shape or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"{what} must be {out.size} finite numbers >= 0 (one per state "
                         f"{list(names)}), got {given!r}")
    return arr


class EKF:
    """Discrete EKF of the controlled plant with a sensor set (module docstring).

    Parameters
    ----------
    cplant : ControlledPlant
        From :func:`samara_ctrl.controllers.controlled_plant`.
    sensors : str or SensorSet, optional
        Default :data:`~samara_ctrl.estimation.sensors.DEFAULT_SENSORS`.
    dt : float
        Sample time (s).
    wind : bool, optional
        Augment the vertical wind ``w`` (default True).
    biases : bool, optional
        Augment the biases of the sensors with ``estimate_bias`` (default True).
    substeps : int, optional
        RK4 steps per sample (default 4).
    q : dict or array_like, optional
        Continuous process-noise intensities (unit^2/s); a dict by state
        name overrides :data:`DEFAULT_Q`.
    r : array_like, optional
        Measurement variances per channel (default from the sensors).
    x0 : array_like, optional
        Initial estimate (default the trim, ``z = 0``, no wind or bias).
    p0 : dict, array_like or "steady", optional
        Initial standard deviations (default :data:`DEFAULT_P0`), or
        ``"steady"``: the covariance the filter settles to after 20 s of
        trimmed flight from :data:`DEFAULT_P0` (a filter that has flown the
        steady descent before ``t = 0``), the bias states kept at their
        prior (the estimate starts at zero bias).
    trim : TrimResult, optional
        For the default ``x0``.
    iterations : int, optional
        Linearisations of the update (default 2: the iterated EKF, one
        relinearisation at the updated estimate; 1 is the plain EKF).  The
        gyros see ``theta`` through ``phi_dot sin(theta)``, bilinear enough
        that a single linearisation of a wide prior is overconfident.
    compiled : bool, optional
        Compile the step to C through the verified cache
        (:func:`samara_ctrl.controllers.codegen.compile_functions`); the SX
        function otherwise (and when no compiler is there).

    Attributes
    ----------
    function : casadi.Function
        ``ekf_step(xhat, P, u, y, q, r) -> (xhat_next, P_next, innovation, S)``.
    transition : casadi.Function
        ``F(x, u) -> x_next``, the RK4 sample.
    transition_jacobian : casadi.Function
        ``Phi(x, u) -> dF/dx``.
    process_noise : casadi.Function
        ``Q_d(x, u, q)``, the discrete process noise of one sample.
    output : casadi.Function
        ``h(x, u) -> y_hat`` (with the biases and latency compensation).
    state_names, channels : list of str
        Filter states and measurement channels.

    Raises
    ------
    InputError
        Bad ``dt``, ``substeps``, ``q``, ``r``, ``x0`` or ``p0``, or a
        sensor rate or latency that does not fit ``dt``.
    """

    def __init__(self, cplant, sensors=None, dt: float = 0.02, *, wind: bool = True,
                 biases: bool = True, substeps: int = 4, q=None, r=None, x0=None, p0=None,
                 trim=None, compiled: bool = False, iterations: int = 2):
        self.cplant = cplant
        self.sensors = sensor_set(sensors)
        self.dt = real("dt", dt, gt=0, unit="s", what="EKF")
        self.substeps = int(real("substeps", substeps, ge=1, integer=True, what="EKF"))
        self.iterations = int(real("iterations", iterations, ge=1, le=10, integer=True,
                                   what="EKF"))
        self.wind = bool(wind)
        names = list(cplant.states) + ["z"] + (["w"] if wind else [])
        kinds = list(names)
        self._bias_rows = []                       # (state index, channel index)
        ch = 0
        for s in self.sensors:
            if biases and s.estimate_bias:
                for j, c in enumerate(s.channels()):
                    self._bias_rows.append((len(names), ch + j))
                    names.append(f"{c}_bias")
                    kinds.append(s.measures)
            ch += s.dim
        self.state_names, self.channels = names, self.sensors.channels
        self.n, self.m = len(names), len(self.channels)
        self.q = _by_name(DEFAULT_Q, names, kinds, q, "EKF q")
        steady = isinstance(p0, str) and p0 == "steady"
        if isinstance(p0, str) and not steady:
            raise InputError(f"EKF p0 must be standard deviations or 'steady', got {p0!r}")
        self.sd0 = sd0 = _by_name(DEFAULT_P0, names, kinds, None if steady else p0, "EKF p0")
        self.r = self.sensors.variance(self.dt) if r is None else np.asarray(r, dtype=float)
        if self.r.shape != (self.m,) or not np.all(np.isfinite(self.r)) or np.any(self.r <= 0):
            raise InputError(f"EKF r must be {self.m} finite variances > 0 (channels "
                             f"{self.channels}), got {r!r}")
        self.lags = np.concatenate([np.full(s.dim, s.timing(self.dt)[2] * self.dt)
                                    for s in self.sensors])
        self._build()
        if compiled:
            self._compile()
        from samara_ctrl.plant import trim as do_trim
        xe, ue = cplant.equilibrium(trim if trim is not None else do_trim(cplant.params))
        self.u_trim = ue[:2].copy()
        if x0 is None:
            x0 = np.concatenate([xe, np.zeros(self.n - 6)])
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape == (6,):
            x0 = np.concatenate([x0, np.zeros(self.n - 6)])
        if x0.shape != (self.n,) or not np.all(np.isfinite(x0)):
            raise InputError(f"EKF x0 must have 6 or {self.n} finite entries {names}, "
                             f"got {x0.size}")
        self._x0, self._P0 = x0, np.diag(sd0 ** 2)
        if steady:
            P = self.settled_covariance()
            for i, _ in self._bias_rows:           # the biases stay at their prior: the
                P[i, :] = P[:, i] = 0.0            # estimate starts at zero bias
                P[i, i] = sd0[i] ** 2
            self._P0 = P
        self.reset()

    def settled_covariance(self, seconds: float = 20.0) -> np.ndarray:
        """The covariance after ``seconds`` of trimmed flight from the initial one.

        The filter's step is iterated at the initial estimate with the trim
        commands and every channel at its own rate (innovations discarded).

        Parameters
        ----------
        seconds : float, optional
            Flight time (s).

        Returns
        -------
        ndarray, shape (n, n)
        """
        every = np.concatenate([np.full(s.dim, s.timing(self.dt)[1]) for s in self.sensors])
        P = np.diag(self.sd0 ** 2)
        y = np.asarray(self.output(self._x0, self.u_trim)).ravel()
        for k in range(int(round(seconds / self.dt))):
            r = np.where(k % every == 0, self.r, -1.0)
            P = np.asarray(self.function(self._x0, P, self.u_trim, y, self.q, r)[1])
        return P

    # -- the CasADi functions ---------------------------------------------
    def _cont(self, xa, u, p):
        w = xa[7] if self.wind else 0.0
        x6dot = self.cplant.f(xa[:6], ca.vertcat(u[0], u[1], w), p)
        return ca.vertcat(x6dot, xa[3], ca.DM.zeros(self.n - 7))

    def _build(self):
        n, m = self.n, self.m
        p = ca.DM(np.asarray(self.cplant.p, dtype=float))
        xa, u, qs = ca.SX.sym("xhat", n), ca.SX.sym("u", 2), ca.SX.sym("q", n)
        h = self.dt / self.substeps
        k1 = self._cont(xa, u, p)                      # one RK4 step on the model's own f
        k2 = self._cont(xa + h / 2 * k1, u, p)
        k3 = self._cont(xa + h / 2 * k2, u, p)
        k4 = self._cont(xa + h * k3, u, p)
        x1 = xa + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        rk4 = ca.Function("ekf_rk4", [xa, u], [x1, ca.jacobian(x1, xa)])
        # compose the substeps: x, Phi = F_k ... F_1, and Q_d = sum of the substeps'
        # trapezoidal noise propagated to the end of the sample
        xk, phi, Qd, Qc = xa, ca.SX.eye(n), ca.SX.zeros(n, n), ca.diag(qs)
        for _ in range(self.substeps):
            xk, Fh = rk4(xk, u)
            phi = Fh @ phi
            Qd = Fh @ Qd @ Fh.T + 0.5 * h * (Fh @ Qc @ Fh.T + Qc)
        self.transition = ca.Function("ekf_transition", [xa, u], [xk], ["x", "u"], ["x_next"])
        self.transition_jacobian = ca.Function("ekf_transition_jac", [xa, u], [phi],
                                               ["x", "u"], ["Phi"])
        self.process_noise = ca.Function("ekf_process_noise", [xa, u, qs], [Qd],
                                         ["x", "u", "q"], ["Q_d"])
        predict = ca.Function("ekf_predict", [xa, u, qs], [xk, phi, Qd])
        # measurement: the sensors' map on the truth vector built from the estimate
        hs = measurement_function(self.sensors, self.cplant)
        xt = ca.vertcat(xa[:7], xa[7] if self.wind else 0.0)
        assert xt.numel() == len(TRUTH)
        yh = hs(xt, p)
        for i, c in self._bias_rows:
            yh[c] = yh[c] + xa[i]
        if np.any(self.lags > 0):                      # first-order latency compensation
            yh = yh - ca.DM(self.lags) * ca.jtimes(yh, xa, self._cont(xa, u, p))
        self.output = ca.Function("ekf_output", [xa, u], [yh], ["x", "u"], ["y_hat"])
        # the step: predict over the last interval, update with the new sample
        x, P = ca.SX.sym("xhat", n), ca.SX.sym("P", n, n)
        y, q, r = ca.SX.sym("y", m), ca.SX.sym("q", n), ca.SX.sym("r", m)
        xp, F, Qd = predict(x, u, q)                   # one call: shared subexpressions
        Pp = F @ P @ F.T + Qd
        H = ca.jacobian(self.output(xa, u), xa)
        Hf = ca.Function("ekf_H", [xa, u], [H])
        mask = r > 0
        R = ca.diag(ca.if_else(mask, r, 1.0))
        innov = mask * (y - self.output(xp, u))        # the a-priori innovation
        xi, S = xp, None
        for _ in range(self.iterations):               # iterated update (Gauss-Newton)
            Hm = ca.diag(mask) @ Hf(xi, u)
            Si = Hm @ Pp @ Hm.T + R
            Si = 0.5 * (Si + Si.T)
            S = Si if S is None else S                 # S of the a-priori innovation
            K = ca.solve(Si, Hm @ Pp).T
            xi = xp + K @ (mask * (y - self.output(xi, u)) - Hm @ (xp - xi))
        xn = xi
        IKH = ca.DM.eye(n) - K @ Hm
        Pn = IKH @ Pp @ IKH.T + K @ R @ K.T          # Joseph form
        Pn = 0.5 * (Pn + Pn.T)
        outs = ca.cse([xn, Pn, innov, S])              # merge repeated subexpressions
        self.function = ca.Function("ekf_step", [x, P, u, y, q, r], outs,
                                    ["xhat", "P", "u", "y", "q", "r"],
                                    ["xhat_next", "P_next", "innovation", "S"])

    def _compile(self):
        from samara_ctrl.controllers.codegen import compile_functions, generate_source
        src = generate_source([self.function], "samara_ekf")
        self.function = compile_functions("samara_ekf", src, {"ekf_step": self.function},
                                          what="EKF step")["ekf_step"]

    # -- running -------------------------------------------------------------
    def reset(self, x0=None, P0=None):
        """Restart from the initial estimate (or ``x0``, ``P0``).

        Parameters
        ----------
        x0 : array_like, optional
            Initial estimate (``n`` entries).
        P0 : array_like, optional
            Initial covariance (``n x n``).
        """
        self.x = (self._x0 if x0 is None else np.asarray(x0, dtype=float)).copy()
        self.P = (self._P0 if P0 is None else np.asarray(P0, dtype=float)).copy()
        self.innovation = np.zeros(self.m)
        self.S = np.eye(self.m)

    def step(self, u, y) -> np.ndarray:
        """One sample: predict over the last interval with ``u``, update with ``y``.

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
            A measurement vector of the wrong size.
        """
        y = np.asarray(y, dtype=float)
        if y.shape != (self.m,):
            raise InputError(f"EKF measurement must have {self.m} entries {self.channels}, "
                             f"got {y.shape}")
        miss = np.isnan(y)
        r = np.where(miss, -1.0, self.r)
        out = self.function(self.x, self.P, np.asarray(u, dtype=float), np.where(miss, 0.0, y),
                            self.q, r)
        self.x = np.asarray(out[0]).ravel()
        self.P = np.asarray(out[1])
        self.innovation = np.asarray(out[2]).ravel()
        self.S = np.asarray(out[3])
        return self.x.copy()

    @property
    def bias_rows(self) -> list:
        """``(state index, channel index)`` of each augmented sensor-bias state."""
        return list(self._bias_rows)

    @property
    def x6(self) -> np.ndarray:
        """The estimate of the controlled plant's 6-state."""
        return self.x[:6].copy()
