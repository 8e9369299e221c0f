"""Which steady references the actuators can reach, and the trims that hold them.

A reference ``(theta_ref, v0_ref)`` is reachable in steady state when some
input inside the actuator box gives an equilibrium with those values.  The
maps come from batched trims of the one model over the input box.  Which
inputs a loop may move:

``"pitch"``  theta through psi (cd0 held at its trim value);
``"heave"``  v0 through cd0 (psi held);
``"heave-psi"`` v0 through psi (cd0 held) - often NOT reachable: the
             psi -> v0 map is not monotonic (Fig. 6(a));
``"mimo"``   theta and v0 through psi and cd0.

The loop tables live in :mod:`samara_ctrl.controllers.loops`.
:class:`ReachableTable` interpolates batched trims over the box, so that a
controller finds the target of a new reference in the loop without a trim
solve (the MPC's online references).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, least_squares

from samara_ctrl.errors import InputError, SamaraError
from samara_ctrl.plant import TrimError, trim, trim_batch

from .loops import LOOPS, box_limits, channels, check_loop

__all__ = ["UnreachableReference", "SteadyMap", "steady_map", "reference_trim", "target_trim",
           "ReachableTable", "ReferenceTargets", "LOOPS"]


class UnreachableReference(SamaraError, ValueError):
    """A reference the actuator limits cannot hold in steady state."""


@dataclass(frozen=True)
class SteadyMap:
    """Steady theta and v0 over one input's range (the other input held).

    Attributes
    ----------
    input : str  ("psi" or "cd0")
    values : ndarray   input values
    theta, v0 : ndarray  steady states (rad, m/s)
    """

    input: str
    values: np.ndarray
    theta: np.ndarray
    v0: np.ndarray

    def range(self, output: str) -> tuple:
        y = self.theta if output == "theta" else self.v0
        return float(np.min(y)), float(np.max(y))

    def gain(self, output: str, at: float) -> float:
        """Local steady-state gain d(output)/d(input) at input value ``at``."""
        y = self.theta if output == "theta" else self.v0
        return float(np.interp(at, self.values, np.gradient(y, self.values)))


def steady_map(cplant, input: str, n: int = 121, held=None) -> SteadyMap:
    """Steady theta and v0 as one input sweeps its actuator range (batched trims).

    Parameters
    ----------
    cplant : ControlledPlant
        Its actuators give the range.
    input : {"psi", "cd0"}
        The swept input.
    n : int, optional
        Number of trims (default 121).
    held : float, optional
        Value of the other input (default: its trim value).

    Returns
    -------
    SteadyMap

    Raises
    ------
    InputError
        For an unknown input.
    """
    p = cplant.params
    tr0 = trim(p)
    if input == "psi":
        vals = np.linspace(cplant.servo.lower, cplant.servo.upper, n)
        psi, cd0 = vals, np.full(n, tr0.cd0 if held is None else held)
    elif input == "cd0":
        vals = np.linspace(cplant.drag.lower, cplant.drag.upper, n)
        psi, cd0 = np.full(n, tr0.psi if held is None else held), vals
    else:
        raise InputError(f"input must be 'psi' or 'cd0', got {input!r}")
    bt = trim_batch(np.repeat(p.vector()[:, None], n, axis=1), psi, cd0)
    return SteadyMap(input, vals, bt.x[0], bt.x[3])


def _fmt_range(lo, hi, output):
    if output == "theta":
        return f"[{math.degrees(lo):.2f}, {math.degrees(hi):.2f}] deg"
    return f"[{lo:.4f}, {hi:.4f}] m/s"


def reference_trim(cplant, loop: str, theta_ref: float | None = None,
                   v0_ref: float | None = None):
    """The trim that holds a reference, or :class:`UnreachableReference`.

    Parameters
    ----------
    cplant : ControlledPlant
        The plant (its actuators give the input box).
    loop : {"pitch", "heave", "heave-psi", "mimo"}
        Which inputs may move.
    theta_ref : float, optional
        Pitch reference (rad) for ``pitch`` and ``mimo``.
    v0_ref : float, optional
        Vertical-velocity reference (m/s, < 0 descending) for the heave
        loops and ``mimo``.

    Returns
    -------
    TrimResult
        Verified equilibrium whose inputs lie in the actuator box.

    Raises
    ------
    UnreachableReference
        With the reachable range found from trims over the input box.
    """
    check_loop(loop)
    p = cplant.params
    tr0 = trim(p)
    if loop == "pitch":
        return _solve_1d(cplant, "psi", "theta", theta_ref, tr0)
    if loop == "heave":
        return _solve_1d(cplant, "cd0", "v0", v0_ref, tr0)
    if loop == "heave-psi":
        return _solve_1d(cplant, "psi", "v0", v0_ref, tr0)
    return _solve_2d(cplant, theta_ref, v0_ref, tr0)


def _solve_1d(cplant, input, output, ref, tr0):
    if ref is None or not math.isfinite(ref):
        raise InputError(f"a finite {output}_ref is needed for this loop, got {ref!r}")
    m = steady_map(cplant, input)
    y = m.theta if output == "theta" else m.v0
    lo, hi = m.range(output)
    d = y - ref
    cross = np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) <= 0)
    if cross.size == 0:
        box = ((cplant.servo.lower, cplant.servo.upper) if input == "psi"
               else (cplant.drag.lower, cplant.drag.upper))
        shown = (f"[{math.degrees(box[0]):.1f}, {math.degrees(box[1]):.1f}] deg" if input == "psi"
                 else f"[{box[0]:.3g}, {box[1]:.3g}]")
        ref_s = f"{math.degrees(ref):.3f} deg" if output == "theta" else f"{ref:.4f} m/s"
        raise UnreachableReference(
            f"{output} reference {ref_s} is not reachable in steady state through {input} "
            f"within its limits {shown} for {cplant.params.name!r}: the reachable {output} range "
            f"is {_fmt_range(lo, hi, output)} (from {m.values.size} trims over the input box)")
    # the crossing nearest the nominal input
    nominal = tr0.psi if input == "psi" else tr0.cd0
    k = cross[np.argmin(np.abs(m.values[cross] - nominal))]
    held = {"psi": tr0.psi, "cd0": tr0.cd0}

    def resid(v):
        kw = dict(held)
        kw[input] = v
        t = trim(p_, kw["psi"], kw["cd0"])
        return (t.theta if output == "theta" else t.v0) - ref

    p_ = cplant.params
    v = brentq(resid, m.values[k], m.values[k + 1], xtol=1e-14, rtol=1e-13)
    kw = dict(held)
    kw[input] = v
    return trim(p_, kw["psi"], kw["cd0"])


def _solve_2d(cplant, theta_ref, v0_ref, tr0):
    for name, v in (("theta_ref", theta_ref), ("v0_ref", v0_ref)):
        if v is None or not math.isfinite(v):
            raise InputError(f"a finite {name} is needed for the mimo loop, got {v!r}")
    p = cplant.params
    lb = np.array([cplant.servo.lower, cplant.drag.lower])
    ub = np.array([cplant.servo.upper, cplant.drag.upper])
    scale = np.array([abs(theta_ref) + 0.1, abs(v0_ref) + 0.1])

    def resid(z):
        try:
            t = trim(p, z[0], z[1])
        except TrimError:
            return np.array([10.0, 10.0])
        return (np.array([t.theta, t.v0]) - [theta_ref, v0_ref]) / scale

    best = None
    for start in ([tr0.psi, tr0.cd0], [0.5 * lb[0], tr0.cd0], [0.5 * ub[0], tr0.cd0],
                  [tr0.psi, 0.5 * (lb[1] + ub[1])]):
        sol = least_squares(resid, np.clip(start, lb, ub), bounds=(lb, ub), xtol=1e-14,
                            ftol=1e-14, gtol=1e-14)
        if best is None or sol.cost < best.cost:
            best = sol
        if best.cost < 1e-20:
            break
    if best.cost > 1e-16:
        # describe the reachable set from a grid of trims over the input box
        n = 25
        P, C = np.meshgrid(np.linspace(lb[0], ub[0], n), np.linspace(lb[1], ub[1], n))
        bt = trim_batch(np.repeat(p.vector()[:, None], n * n, axis=1), P.ravel(), C.ravel())
        raise UnreachableReference(
            f"reference theta={math.degrees(theta_ref):.3f} deg, v0={v0_ref:.4f} m/s is not "
            f"reachable in steady state for {p.name!r} with psi in "
            f"[{math.degrees(lb[0]):.1f}, {math.degrees(ub[0]):.1f}] deg and cd0 in "
            f"[{lb[1]:.3g}, {ub[1]:.3g}]: over that box theta spans "
            f"{_fmt_range(bt.x[0].min(), bt.x[0].max(), 'theta')} and v0 spans "
            f"{_fmt_range(bt.x[3].min(), bt.x[3].max(), 'v0')}, but not this combination "
            f"(closest: theta={math.degrees(trim(p, *best.x).theta):.3f} deg, "
            f"v0={trim(p, *best.x).v0:.4f} m/s)")
    return trim(p, best.x[0], best.x[1])


def target_trim(cplant, loop: str, trim, ref):
    """The trim holding ``ref = (theta_ref, v0_ref)``: ``trim`` itself when ``ref``
    is its own steady state, else :func:`reference_trim` (which may raise
    :class:`UnreachableReference`).  Shared by the LQR and MPC controllers."""
    th, v0 = (float(v) for v in ref)
    if abs(th - trim.theta) < 1e-12 and abs(v0 - trim.v0) < 1e-12:
        return trim
    return reference_trim(cplant, loop, theta_ref=th, v0_ref=v0)


class ReachableTable:
    """Steady states over the actuator box, interpolated: references -> targets.

    Built once from batched trims (:func:`samara_ctrl.plant.trim_batch`):
    for the single-input loops over the moving input's range (the other
    input held at the trim), for ``"mimo"`` over a grid of both inputs.
    Cubic splines of the equilibrium states in the inputs give the target of
    any reference without a trim solve; outside the reachable set the
    reference saturates to the nearest reachable one.

    For a single-input loop the reachable range is that of the monotonic
    branch of the steady map through the trim input (the branch the exact
    :func:`~samara_ctrl.controllers.reachability.reference_trim` picks: the
    crossing nearest the nominal input).  For ``"mimo"`` "nearest" is in the
    Bryson-scaled distance ``((theta - theta_ref)/s_theta)^2 + ((v0 -
    v0_ref)/s_v0)^2``.

    Parameters
    ----------
    cplant : ControlledPlant
        The plant whose actuator box is swept.
    loop : str
        One of :data:`LOOPS`.
    trim : TrimResult
        Gives the held input and the nominal branch.
    n : int
        Grid points per input (default 161 for one input, 41 per input for
        ``"mimo"``).
    scales : (float, float)
        ``(s_theta, s_v0)`` for the mimo distance.
    """

    def __init__(self, cplant, loop, trim, n=None, scales=(math.radians(0.5), 0.005)):
        from scipy.interpolate import CubicSpline, RectBivariateSpline

        self.loop = loop
        self.scales = np.asarray(scales, dtype=float)
        pv = np.asarray(cplant.p, dtype=float)
        lo, hi = box_limits(cplant)
        self.lo, self.hi = lo, hi
        outs, ins = channels(loop)
        self.outputs, self.inputs = outs, ins
        held = np.array([trim.psi, trim.cd0])
        if len(ins) == 1:
            j, i = ins[0], outs[0]
            n = n or 161
            grid = np.linspace(lo[j], hi[j], n)
            u = np.repeat(held[:, None], n, axis=1)
            u[j] = grid
            X = trim_batch(np.repeat(pv[:, None], n, axis=1), u[0], u[1]).x
            y = X[i]
            dy = np.diff(y)
            k0 = int(np.clip(np.searchsorted(grid, held[j]) - 1, 0, n - 2))
            sgn = np.sign(dy[k0])
            a = k0
            while a > 0 and np.sign(dy[a - 1]) == sgn:
                a -= 1
            b = k0
            while b < n - 2 and np.sign(dy[b + 1]) == sgn:
                b += 1
            sl = slice(a, b + 2)
            ub, yb = grid[sl], y[sl]
            order = np.argsort(yb)
            self._u_of_y = CubicSpline(yb[order], ub[order])
            self._x_of_u = CubicSpline(grid, X, axis=1)
            self.range = (float(yb.min()), float(yb.max()))
            self._held = held
        else:
            n = n or 41
            gp, gc = np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n)
            P, C = np.meshgrid(gp, gc, indexing="ij")
            X = trim_batch(np.repeat(pv[:, None], n * n, axis=1), P.ravel(), C.ravel()).x
            self._grid = (P.ravel(), C.ravel(), X)
            self._spl = [RectBivariateSpline(gp, gc, X[r].reshape(n, n), kx=3, ky=3)
                         for r in range(4)]

    def _state_2d(self, z, dx=0, dy=0):
        return np.array([float(s.ev(z[0], z[1], dx=dx, dy=dy)) for s in self._spl])

    def lookup(self, ref):
        """``(x_ref, u_ref, reached, saturated)`` for ``ref = (theta_ref, v0_ref)``.

        Parameters
        ----------
        ref : (float, float)
            ``(theta_ref (rad), v0_ref (m/s))``.

        Returns
        -------
        tuple
            ``x_ref`` (6), ``u_ref`` (3, the wind 0), ``reached`` (the
            reference actually targeted: ``ref`` itself unless ``saturated``)
            and ``saturated`` (bool).
        """
        ref = np.asarray(ref, dtype=float)
        if len(self.inputs) == 1:
            j, i = self.inputs[0], self.outputs[0]
            r = float(ref[0 if i == 0 else 1])
            rc = float(np.clip(r, *self.range))
            uj = float(np.clip(self._u_of_y(rc), self.lo[j], self.hi[j]))
            u = self._held.copy()
            u[j] = uj
            xs = np.asarray(self._x_of_u(uj), dtype=float)
            reached = ref.copy()
            reached[0 if i == 0 else 1] = rc
            sat = abs(rc - r) > 1e-12 * (1.0 + abs(r))
        else:
            from scipy.optimize import least_squares

            sc = self.scales

            def res(z):
                s = self._state_2d(z)
                return np.array([s[0] - ref[0], s[3] - ref[1]]) / sc

            def jac(z):
                gx, gy = self._state_2d(z, dx=1), self._state_2d(z, dy=1)
                return np.array([[gx[0], gy[0]], [gx[3], gy[3]]]) / sc[:, None]

            P, C, X = self._grid
            d = ((X[0] - ref[0]) / sc[0]) ** 2 + ((X[3] - ref[1]) / sc[1]) ** 2
            z0 = np.array([P[np.argmin(d)], C[np.argmin(d)]])
            sol = least_squares(res, z0, jac=jac, bounds=(self.lo, self.hi), xtol=1e-15,
                                ftol=1e-15, gtol=1e-15, method="trf")
            u = np.clip(sol.x, self.lo, self.hi)
            xs = self._state_2d(u)
            sat = bool(np.max(np.abs(res(u))) > 1e-3)     # 1e-3 Bryson scales
            reached = np.array([xs[0], xs[3]]) if sat else ref.copy()
        x_ref = np.concatenate([xs, u])
        x_ref[1] = 0.0                                   # steady: no pitch rate
        return x_ref, np.array([u[0], u[1], 0.0]), reached, bool(sat)


class ReferenceTargets:
    """The targets ``(x_ref, u_ref, P)`` of references for one loop, cached.

    Two ways to a target: :meth:`exact` solves the trim that holds the
    reference (:func:`target_trim`; raises :class:`UnreachableReference`),
    :meth:`online` - for a reference met in the loop - takes a prepared
    exact target if there is one, else the design point, else the
    :class:`ReachableTable` lookup (no trim solve; an unreachable reference
    saturates to the nearest reachable one), else (no table) the exact solve,
    holding the last target when that is unreachable.

    Parameters
    ----------
    cplant : ControlledPlant
        The plant.
    loop : str
        One of :data:`LOOPS`.
    trim : TrimResult
        The design point.
    table : ReachableTable or None
        The interpolated reachable set.
    weight : callable
        ``weight(x_ref, u_ref) -> P``, the terminal weight stored with each
        target.
    """

    def __init__(self, cplant, loop, trim, table, weight):
        self.cplant, self.loop, self.trim, self.table = cplant, loop, trim, table
        self.weight = weight
        self.exact_cache, self.online_cache = {}, {}
        self.last = None

    @staticmethod
    def key(ref) -> tuple:
        """The cache key of a reference (rounded to 1e-12).

        Parameters
        ----------
        ref : (float, float)
            ``(theta_ref, v0_ref)``.

        Returns
        -------
        tuple
        """
        return tuple(np.round(np.asarray(ref, dtype=float), 12))

    def exact(self, ref) -> tuple:
        """``(x_ref, u_ref, P)`` from the trim that holds ``ref`` (solved once).

        Parameters
        ----------
        ref : (float, float)
            ``(theta_ref, v0_ref)``.

        Returns
        -------
        tuple

        Raises
        ------
        UnreachableReference
            If the actuator limits cannot hold the reference in steady state.
        """
        key = self.key(ref)
        if key not in self.exact_cache:
            tr = target_trim(self.cplant, self.loop, self.trim, key)
            x_ref, u_ref = self.cplant.equilibrium(tr)
            self.exact_cache[key] = (x_ref, u_ref, self.weight(x_ref, u_ref))
        return self.exact_cache[key]

    def online(self, ref) -> tuple:
        """``(x_ref, u_ref, P, saturated, reached)`` for a reference met in the loop.

        Parameters
        ----------
        ref : (float, float)
            ``(theta_ref, v0_ref)``.

        Returns
        -------
        tuple
            ``reached`` is the reference targeted (``ref`` unless ``saturated``).
        """
        key = self.key(ref)
        if key in self.exact_cache:
            return (*self.exact_cache[key], False, key)
        if key not in self.online_cache:
            th, v0 = key
            if abs(th - self.trim.theta) < 1e-12 and abs(v0 - self.trim.v0) < 1e-12:
                x_ref, u_ref = self.cplant.equilibrium(self.trim)      # the design point
                entry = (x_ref, u_ref, self.weight(x_ref, u_ref), False, key)
            elif self.table is not None:
                x_ref, u_ref, reached, sat = self.table.lookup(key)
                entry = (x_ref, u_ref, self.weight(x_ref, u_ref), sat, tuple(reached))
            else:
                try:
                    entry = (*self.exact(key), False, key)
                except UnreachableReference:
                    if self.last is None:
                        raise
                    entry = (*self.last[:3], True, self.last[4])
            self.online_cache[key] = entry
        self.last = self.online_cache[key]
        return self.last


class _Targeting:
    """Mixin of a controller: :meth:`target` from its :class:`ReferenceTargets` (``targets``)."""

    def target(self, ref) -> tuple:
        """``(x_ref, u_ref)`` of the controlled plant for ``ref = (theta_ref, v0_ref)``.

        Parameters
        ----------
        ref : (float, float)
            ``(theta_ref (rad), v0_ref (m/s))``.

        Returns
        -------
        (ndarray, ndarray)

        Raises
        ------
        UnreachableReference
            If the actuator limits cannot hold the reference in steady state.
        """
        return self.targets.exact(ref)[:2]
