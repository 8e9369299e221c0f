"""The multiple-shooting transcription of the MPC problem: layout and symbolic NLP.

:class:`ShootingLayout` places the decision variables ``w = [a_0 u_0 a_1 u_1
... a_{N-1} u_{N-1} a_N]`` (``a_k = [x_k, v_k, z_k]`` the lifted stage state:
the state, the previous move ``v_k = u_{k-1}`` and the integrated tracking
error) and the parameters ``p = (a_0, x_ref, u_ref, P, w)``, writes the
symbolic NLP (:meth:`ShootingLayout.transcribe`) and packs / unpacks
numerical vectors: the parameter vector, a cold guess, the shifted warm
start, the plan.  :class:`~samara_ctrl.controllers.mpc_solver.MPCSolver`
builds the CasADi solver on it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["ShootingLayout"]


class ShootingLayout:
    """Where each stage's variables sit in ``w``, and the symbolic NLP over them.

    Parameters
    ----------
    N : int
        Shooting intervals.
    nx : int
        States.
    inputs : list of int
        Moving command indices.
    outputs : list of int
        Tracked state indices.
    integral : bool
        Integral action (one integrator per tracked output).
    dt : float
        Sample time (s).
    """

    def __init__(self, N, nx, inputs, outputs, integral, dt):
        self.N, self.nx, self.dt = int(N), int(nx), float(dt)
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.nu = len(self.inputs)
        self.nz = len(self.outputs) if integral else 0
        self.na = na = self.nx + self.nu + self.nz
        stride = na + self.nu
        self._ia = [np.arange(k * stride, k * stride + na) for k in range(self.N + 1)]
        self._iu = [np.arange(k * stride + na, k * stride + na + self.nu) for k in range(self.N)]
        self.nw = self.N * stride + na
        self.np_ = na + self.nx + 2 + na * na + 1    # a_0, x_ref, u_ref, P, wind
        self.ig_gap, self.ig_rate = [], []           # constraint rows, set by the solver

    def transcribe(self, sym, Fmap, gap_sign, weights) -> tuple:
        """The symbolic NLP: decision variables, parameters, gaps, moves, cost, initial gap.

        Parameters
        ----------
        sym : {casadi.MX, casadi.SX}
            Symbol type.
        Fmap : casadi.Function
            The stage map mapped over the N intervals, ``(X, U, w) -> X+``.
        gap_sign : float
            +1 for ``F(x, u) - x+`` (HPIPM), -1 for ``x+ - F(x, u)`` (FATROP).
        weights : (ndarray, ndarray, ndarray, ndarray)
            ``(Q, R, S, Qz)``.

        Returns
        -------
        tuple
            ``(w, p, G, dV, J, init)``: variables, parameters, the ``na x N``
            dynamics gaps, the ``nu x N`` moves, the cost, ``a_0 - p_a0``.
        """
        N, dt, nx, nu, na = self.N, self.dt, self.nx, self.nu, self.na
        nz, npar, stride = self.nz, self.np_, na + nu
        Q, R, S, Qz = weights
        w = sym.sym("w", self.nw)
        p = sym.sym("p", npar)
        p_a0, p_xr, p_ur = p[:na], p[na:na + nx], p[na + nx:na + nx + 2]
        p_P = ca.reshape(p[na + nx + 2:na + nx + 2 + na * na], na, na)
        p_w = p[npar - 1]
        Wm = ca.reshape(w[:N * stride], stride, N)           # one column per stage
        Xk, Vk, Zk, Uk = Wm[:nx, :], Wm[nx:nx + nu, :], Wm[nx + nu:na, :], Wm[na:, :]
        aN = w[N * stride:]
        nxt = ca.horzcat(Wm[:na, 1:], aN) if N > 1 else aN
        Xn, Vn, Zn = nxt[:nx, :], nxt[nx:nx + nu, :], nxt[nx + nu:, :]
        rows = [Uk[self.inputs.index(i), :] if i in self.inputs else ca.repmat(p_ur[i], 1, N)
                for i in (0, 1)]
        gaps = [Fmap(Xk, ca.vertcat(*rows), ca.repmat(p_w, 1, N)) - Xn, Uk - Vn]
        if nz:
            err = Xk[self.outputs, :] - ca.repmat(p_xr[self.outputs], 1, N)
            gaps.append(Zk + dt * err - Zn)
        G = gap_sign * ca.vertcat(*gaps)                       # na x N
        dV = Uk - Vk                                           # nu x N: the moves
        ur_m = p_ur[self.inputs]
        dX = Xk - ca.repmat(p_xr, 1, N)
        dU = Uk - ca.repmat(ur_m, 1, N)

        def quad(W, E):
            return ca.sum2(ca.sum1(E * ca.mtimes(ca.DM(W), E)))

        J = quad(Q, dX) + quad(R, dU) + quad(S, dV)
        if nz:
            J += quad(Qz, Zk)
        eN = ca.vertcat(aN[:nx] - p_xr, aN[nx:nx + nu] - ur_m, aN[nx + nu:])
        J += ca.bilin(p_P, eN, eN)
        return w, p, G, dV, J, w[:na] - p_a0

    # ------------------------------------------------------------------
    # numerical vectors
    # ------------------------------------------------------------------
    def parameters(self, x, v0, z, x_ref, u_ref, P, w=0.0) -> tuple:
        """``(a_0, p)``: the lifted initial state and the solver's parameter vector.

        Parameters
        ----------
        x : ndarray
            Measured state (6).
        v0 : ndarray
            Last applied command of the moving inputs.
        z : ndarray
            Integrator states.
        x_ref, u_ref : ndarray
            Target.
        P : ndarray
            Terminal weight (:meth:`terminal_weight`).
        w : float, optional
            Vertical wind of the prediction (m/s).

        Returns
        -------
        (ndarray, ndarray)
        """
        a0 = np.concatenate([x, v0, z])
        return a0, np.concatenate([a0, x_ref, u_ref[:2], P.ravel(order="F"), [float(w)]])

    def cold_guess(self, a0) -> np.ndarray:
        """A cold start: the lifted initial state held along the horizon.

        Parameters
        ----------
        a0 : ndarray
            Lifted initial state (:meth:`parameters`).

        Returns
        -------
        ndarray
        """
        a0 = np.asarray(a0, dtype=float)
        stage = np.concatenate([a0, a0[self.nx:self.nx + self.nu]])
        return np.concatenate([np.tile(stage, self.N), a0])

    def shift_index(self) -> np.ndarray:
        """Gather index of :meth:`shift`: ``shift(w) == w[shift_index()]``.

        Returns
        -------
        ndarray
            ``nw`` integers.
        """
        idx = np.arange(self.nw)
        out = idx.copy()
        for k in range(self.N):
            out[self._ia[k]] = idx[self._ia[k + 1]]
        for k in range(self.N - 1):
            out[self._iu[k]] = idx[self._iu[k + 1]]
        return out

    def shift_multipliers_index(self) -> np.ndarray:
        """Gather index of :meth:`shift_multipliers` (after the solver set the rows).

        Returns
        -------
        ndarray
        """
        ng = sum(len(b) for b in self.ig_gap) + sum(len(b) for b in self.ig_rate) + self.na
        out = np.arange(ng)
        for blocks in (self.ig_gap, self.ig_rate):
            for k in range(len(blocks) - 1):
                out[blocks[k]] = blocks[k + 1]
        return out

    def shift(self, w) -> np.ndarray:
        """Shift a solution (or bound multipliers) one stage forward, the last repeated.

        Parameters
        ----------
        w : ndarray
            Decision variables (``nw``).

        Returns
        -------
        ndarray
        """
        if getattr(self, "_perm_w", None) is None:
            self._perm_w = self.shift_index()
        return np.asarray(w)[self._perm_w]

    def shift_multipliers(self, lam) -> np.ndarray:
        """Shift the constraint multipliers like the primal solution.

        Parameters
        ----------
        lam : ndarray
            Constraint multipliers (``ng``).

        Returns
        -------
        ndarray
        """
        lam = np.asarray(lam)
        if getattr(self, "_perm_g", None) is None or self._perm_g.size != lam.size:
            if not self.ig_gap:
                return lam.copy()
            self._perm_g = self.shift_multipliers_index()
            if self._perm_g.size != lam.size:
                raise ValueError(f"shift_multipliers: {lam.size} multipliers, the layout "
                                 f"has {self._perm_g.size} constraint rows")
        return lam[self._perm_g]

    def first_move(self, w) -> np.ndarray:
        """The first move of the moving inputs in a solution.

        Parameters
        ----------
        w : ndarray
            Decision variables.

        Returns
        -------
        ndarray
        """
        return w[self._iu[0]]

    def unpack(self, w, u_ref) -> tuple:
        """``(X (6, N+1), U (2, N))`` of a solution, the held input at ``u_ref``.

        Parameters
        ----------
        w : ndarray
            Decision variables.
        u_ref : array_like
            Target input (gives the held input).

        Returns
        -------
        (ndarray, ndarray)
        """
        X = np.column_stack([w[self._ia[k][:self.nx]] for k in range(self.N + 1)])
        U = np.repeat(np.asarray(u_ref, dtype=float)[:2, None], self.N, axis=1)
        U[self.inputs] = np.column_stack([w[self._iu[k]] for k in range(self.N)])
        return X, U
