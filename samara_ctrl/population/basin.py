"""The release-basin map: from which release states does a samara reach autorotation?

:func:`basin` integrates the model (with the yaw angle and the altitude as
states) from a grid of release states -- two of ``theta0_deg``,
``theta_dot0``, ``phi_dot0`` and ``v0`` gridded, the other two fixed -- with
constant inputs, in chunks of one CasADi ``map`` over CVODES each
(:func:`samara_ctrl.plant.simulation.integrator_map`, no Python loop over
states), and classifies every release state:

*autorotates*
    from some output time ``t_a`` on, up to ``t_end``, the state stays in
    the trim's neighbourhood, the one definition of the transient study
    (:data:`samara_ctrl.population.transient.NEIGHBOURHOOD`,
    :func:`~samara_ctrl.population.transient.trim_distance`: theta within
    1 deg, theta_dot within 10 deg/s, phi_dot and v0 within 2 % of the
    trim's; ``tolerance=`` overrides its half-widths);
    ``t_a`` is the *time to autorotation*;
*tumbles*
    ``|theta|`` exceeds ``theta_limit_deg`` (default 80 deg) at an output
    time (whatever happens afterwards);
*doesn't settle*
    neither, within ``t_end``; also a state whose integration failed
    before it passed the tumble limit (flagged in ``failed``, counted in
    the notes).

The output times are spaced ``dt`` (default 1 ms), so an excursion beyond
the tumble limit shorter than ``dt`` is not seen.  Height lost is ``-z``
at ``t_a`` (autorotates) or at the last computed time; the peak descent
speed is the largest ``-v0`` over the computed times.  Memory is O(chunk):
one chunk's trajectories at a time.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError
from samara_ctrl.plant.model import DEFAULT_NODES
from samara_ctrl.results import JSONResult

from .transient import NEIGHBOURHOOD, settle_index, trim_distance

__all__ = ["basin", "BasinMap", "AXES", "CLASS_NAMES", "DEFAULT_TOLERANCE",
           "DEFAULT_THETA_LIMIT_DEG", "DEFAULT_CHUNK", "CHUNK_BYTES"]

#: Release-state axes: name -> (state index, unit, axis label).
AXES = {
    "theta0_deg": (0, "deg", "release pitch $\\theta_0$ (deg)"),
    "theta_dot0": (1, "rad/s", "release pitch rate $\\dot\\theta_0$ (rad/s)"),
    "phi_dot0": (2, "rad/s", "release spin $\\dot\\phi_0$ (rad/s)"),
    "v0": (3, "m/s", "release vertical speed $v_0$ (m/s, up +)"),
}
#: Class names by code (``BasinMap.code``).
CLASS_NAMES = ("autorotates", "tumbles", "doesn't settle")
AUTOROTATES, TUMBLES, NO_SETTLE = 0, 1, 2
#: Neighbourhood of the trim (half-widths; SI, phi_dot and v0 relative to the trim's):
#: the transient study's, so "autorotates" means one thing in the toolbox.
DEFAULT_TOLERANCE = dict(NEIGHBOURHOOD)
DEFAULT_THETA_LIMIT_DEG = 80.0
#: Release states per CasADi call: one chunk's trajectories are in memory (37 MB for 3,001
#: output times), and building a map costs about 1.3 ms per state (more for larger maps).
DEFAULT_CHUNK = 256
#: Longer runs get fewer states per chunk, to keep one chunk's trajectories below this.
CHUNK_BYTES = 64 * 2**20
#: Unfinished states re-run per call, each in its own thread (a failure stays alone).
_RETRY = 16


def _default_ranges(xs):
    """Axis ranges when not given, scaled by the trim ``xs`` (SI)."""
    return {"theta0_deg": (-80.0, 80.0), "theta_dot0": (-abs(xs[2]), abs(xs[2])),
            "phi_dot0": (-abs(xs[2]), 2.0 * abs(xs[2])),
            "v0": (4.0 * min(xs[3], -1e-3), 2.0 * abs(xs[3]))}


@dataclass
class BasinMap(JSONResult):
    """A release-basin map (:func:`basin`); arrays are ``(len(y), len(x))``.

    Attributes
    ----------
    specimen : str
        The specimen's name.
    axes : tuple of str
        The gridded release variables (x, y), keys of :data:`AXES`.
    x, y : ndarray
        Their values (in the units of :data:`AXES`).
    fixed : dict
        The other two release variables (same units).
    code : ndarray of int
        Class per release state (index into :attr:`class_names`).
    time_to_autorotation : ndarray
        ``t_a`` (s); NaN unless the state autorotates.
    height_lost : ndarray
        ``-z`` (m) at ``t_a``, or at the last computed time.
    peak_descent_speed : ndarray
        Largest ``-v0`` (m/s) over the computed times.
    tumble_time : ndarray
        First output time (s) with ``|theta|`` beyond the limit; NaN if none.
    failed : ndarray of bool
        CVODES failed before ``t_end`` (the values are of the part computed).
    trim : dict
        The equilibrium ``theta, theta_dot, phi_dot, v0`` (SI).
    settings : dict
        ``t_end``, ``dt``, inputs, ``theta_limit_deg``, ``tolerance``, tolerances.
    notes : list of str
        What a reader of the map should know (failures, sampling).
    class_names : tuple of str
        :data:`CLASS_NAMES`.
    params : SamaraParams
        The specimen's parameters (not in the JSON).
    """

    specimen: str
    axes: tuple
    x: np.ndarray
    y: np.ndarray
    fixed: dict
    code: np.ndarray
    time_to_autorotation: np.ndarray
    height_lost: np.ndarray
    peak_descent_speed: np.ndarray
    tumble_time: np.ndarray
    failed: np.ndarray
    trim: dict
    settings: dict
    notes: list = field(default_factory=list)
    class_names: tuple = CLASS_NAMES
    params: object = field(default=None, repr=False, metadata={"json": False})

    @property
    def counts(self) -> dict:
        """Release states per class, ``{name: count}``."""
        return {name: int(np.count_nonzero(self.code == k))
                for k, name in enumerate(self.class_names)}

    def _extra_dict(self) -> dict:
        return {"counts": self.counts, "units": {a: AXES[a][1] for a in AXES}}

    def release_state(self, i: int, j: int) -> np.ndarray:
        """The release state of cell ``(i, j)`` (row of ``y``, column of ``x``), SI.

        Parameters
        ----------
        i, j : int
            Indices into :attr:`y` and :attr:`x`.

        Returns
        -------
        ndarray, shape (4,)
            ``theta (rad), theta_dot, phi_dot (rad/s), v0 (m/s)``.
        """
        vals = {**self.fixed, self.axes[0]: self.x[j], self.axes[1]: self.y[i]}
        return _si(vals)

    def trajectory(self, i: int, j: int):
        """Integrate cell ``(i, j)`` again, as the map did, and return its transient.

        Parameters
        ----------
        i, j : int
            Indices into :attr:`y` and :attr:`x`.

        Returns
        -------
        tuple
            ``(t, X)``: the output times (s), shape (N,), and the states
            ``theta, theta_dot, phi_dot, v0, phi, z`` (SI), shape (6, N);
            NaN from a failure on.
        """
        s = self.settings
        t = np.linspace(0.0, s["t_end"], int(round(s["t_end"] / s["dt"])) + 1)
        x0 = np.concatenate([self.release_state(i, j), [0.0, 0.0]])[None, :]
        up = np.concatenate([[s["psi"], s["cd0"], s["w"]], self.params.vector()])
        opts = {k: s[k] for k in ("n_nodes", "rtol", "atol", "max_num_steps")}
        return t, _integrate(x0, up, t, 1, opts)[0].T

    def to_csv(self, path):
        """Write one row per release state (the four release values, class and results).

        Parameters
        ----------
        path : path-like
            The CSV file (written atomically).

        Returns
        -------
        Path
        """
        from .basin_output import write_basin_csv
        return write_basin_csv(self, path)

    def plot(self, ax=None):
        """Draw the map: classes in colour, contours of the time to autorotation, the trim.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw the class map there; default: a new figure with a second
            panel, the time to autorotation in colour with contours of the
            height lost.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from .basin_output import plot_basin
        return plot_basin(self, ax)


def _si(vals: dict) -> np.ndarray:
    return np.array([math.radians(vals["theta0_deg"]), vals["theta_dot0"], vals["phi_dot0"],
                     vals["v0"]])


def _check_axes(axes):
    if isinstance(axes, str) or len(axes) != 2:
        raise InputError(f"basin 'axes' must be two of {', '.join(AXES)}, got {axes!r}")
    for a in axes:
        if a not in AXES:
            raise InputError(f"basin 'axes': unknown axis {a!r}; use two of {', '.join(AXES)}")
    if axes[0] == axes[1]:
        raise InputError(f"basin 'axes' must be two different axes, got {axes!r}")
    return tuple(axes)


def _check_n(n):
    pair = (n, n) if isinstance(n, (int, np.integer)) and not isinstance(n, bool) else n
    try:
        nx, ny = pair
    except (TypeError, ValueError):
        raise InputError(f"basin 'n' must be an integer or a pair (nx, ny), got {n!r}") from None
    return tuple(int(real(f"n[{k}]", v, ge=2, integer=True, what="basin"))
                 for k, v in enumerate((nx, ny)))


def _check_range(axis, r):
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError):
        raise InputError(f"basin range of {axis!r} must be (low, high), got {r!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InputError(f"basin range of {axis!r} must be finite with low < high, got "
                         f"({lo:g}, {hi:g})")
    if axis == "theta0_deg" and not (-90.0 < lo and hi < 90.0):
        raise InputError(f"basin range of 'theta0_deg' must lie inside (-90, 90) deg (the "
                         f"model's Euler-angle singularity), got ({lo:g}, {hi:g})")
    return lo, hi


def _check_tolerance(tolerance):
    tol = dict(DEFAULT_TOLERANCE)
    for k, v in (tolerance or {}).items():
        if k not in tol:
            raise InputError(f"basin 'tolerance': unknown key {k!r}; use "
                             f"{', '.join(DEFAULT_TOLERANCE)}")
        tol[k] = real(f"tolerance[{k!r}]", v, gt=0, what="basin")
    return tol


def _release_grid(axes, ranges, n, fixed, xs):
    """The gridded axes' values, the fixed values and the release states (SI), row-major."""
    ranges = dict(ranges or {})
    for a in ranges:
        if a not in axes:
            raise InputError(f"basin 'ranges': {a!r} is not one of the gridded axes {axes}")
    default = _default_ranges(xs)
    (lo0, hi0), (lo1, hi1) = (_check_range(a, ranges.get(a, default[a])) for a in axes)
    vals = {"theta0_deg": 0.0, "theta_dot0": 0.0, "phi_dot0": 0.0, "v0": 0.0}
    for k, v in (fixed or {}).items():
        if k not in AXES:
            raise InputError(f"basin 'fixed': unknown release variable {k!r}; use "
                             f"{', '.join(AXES)}")
        if k in axes:
            raise InputError(f"basin 'fixed': {k!r} is a gridded axis; fix only the others")
        vals[k] = real(f"fixed[{k!r}]", v, what="basin", unit=AXES[k][1])
    if abs(vals["theta0_deg"]) >= 90.0:
        raise InputError(f"basin 'fixed' theta0_deg must be in (-90, 90) deg, got "
                         f"{vals['theta0_deg']:g}")
    x, y = np.linspace(lo0, hi0, n[0]), np.linspace(lo1, hi1, n[1])
    fixed_out = {k: v for k, v in vals.items() if k not in axes}
    X0 = np.repeat(_si(vals)[None, :], n[0] * n[1], axis=0)
    X0[:, AXES[axes[0]][0]] = np.tile(x, n[1])
    X0[:, AXES[axes[1]][0]] = np.repeat(y, n[0])
    for a in axes:
        if a == "theta0_deg":
            X0[:, 0] = np.radians(X0[:, 0])
    return x, y, fixed_out, X0


@contextlib.contextmanager
def _quiet_stderr():
    """Drop CasADi's per-failure dumps (written to Python's stderr and to C's) for a while."""
    import io
    saved_py, sys.stderr = sys.stderr, io.StringIO()
    try:
        saved = os.dup(2)
    except OSError:
        saved = None
    try:
        if saved is not None:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 2)
        yield
    finally:
        if saved is not None:
            os.dup2(saved, 2)
            os.close(saved)
        sys.stderr = saved_py


def _run(M, X0, UP, res):
    """One call of the mapped integrator ``M`` into ``res`` (NaN-filled; left NaN on failure)."""
    fb, run = M.buffer()
    fb.set_arg(0, memoryview(X0))
    fb.set_arg(M.index_in("p"), memoryview(UP))
    fb.set_res(0, memoryview(res))
    try:
        with _quiet_stderr():
            run()
    except RuntimeError:            # a serial map stops at the failure: the rest stays NaN
        pass


def _integrate(X0, up, grid, n_threads, opts, buf=None):
    """Trajectories ``(m, len(grid), 6)`` from the release states ``X0`` (m, 6), NaN from a
    failure on; a view of ``buf`` (rows reused from chunk to chunk) when it is big enough."""
    from samara_ctrl.plant.simulation import integrator_map
    m, N = X0.shape[0], grid.size
    g = tuple(float(t) for t in grid)
    mp = -(-m // n_threads) * n_threads                # whole threads: one ThreadMap
    Xp = np.concatenate([X0, np.repeat(X0[-1:], mp - m, axis=0)]) if mp > m else X0
    res = buf[:mp * N] if buf is not None and buf.shape[0] >= mp * N else np.empty((mp * N, 6))
    res[N - 1::N] = np.nan         # a state whose last time stays NaN did not finish
    _run(integrator_map(g, mp, n_threads=n_threads, **opts), Xp, np.repeat(up[None], mp, 0), res)
    traj = res.reshape(mp, N, 6)[:m]
    todo = np.flatnonzero(~np.isfinite(traj[:, -1]).all(axis=1))
    for s in range(0, todo.size, _RETRY):              # each unfinished state in its own thread
        idx = todo[s:s + _RETRY]
        r = np.full((idx.size * N, 6), np.nan)
        _run(integrator_map(g, idx.size, n_threads=idx.size, **opts), X0[idx],
             np.repeat(up[None], idx.size, 0), r)
        traj[idx] = r.reshape(idx.size, N, 6)
    return traj


def _classify(traj, t, xs, tol, limit):
    """Per state: code, t_a, height lost, peak descent, tumble time, failed."""
    m, N, _ = traj.shape
    last = np.full(m, N - 1)
    bad = np.flatnonzero(~np.isfinite(traj[:, -1]).all(axis=1))    # failed: NaN from there on
    if bad.size:
        last[bad] = np.argmin(np.isfinite(traj[bad]).all(axis=2), axis=1) - 1
    th, v = traj[:, :, 0], traj[:, :, 3]
    with np.errstate(invalid="ignore"):           # NaN compares False: never beyond or inside
        beyond = np.abs(th) > limit
        dist = trim_distance(np.moveaxis(traj, 2, 0), np.asarray(xs[:4]), tol)
    failed = last < N - 1
    tumbled = beyond.any(axis=1)
    k_in = settle_index(dist)              # the transient study's rule: -1 = not settled
    settled = ~failed & ~tumbled & (k_in >= 0)
    code = np.where(tumbled, TUMBLES, np.where(settled, AUTOROTATES, NO_SETTLE))
    k_a = np.where(k_in >= 0, k_in, N - 1)
    t_a = np.where(settled, t[k_a], np.nan)
    height = -traj[np.arange(m), np.where(settled, k_a, last), 5]
    peak = -v.min(axis=1)
    if bad.size:
        peak[bad] = np.nanmax(-v[bad], axis=1)
    t_tumble = np.where(tumbled, t[np.argmax(beyond, axis=1)], np.nan)
    return code, t_a, height, peak, t_tumble, failed


def _progress(total, show):
    if not show:
        return contextlib.nullcontext(None)
    try:
        from tqdm import tqdm
        return tqdm(total=total, unit="state", file=sys.stderr, desc="basin")
    except ImportError:
        return contextlib.nullcontext("plain")


def basin(spec, *, axes=("theta0_deg", "phi_dot0"), ranges=None, n=(100, 100), fixed=None,
          t_end: float = 3.0, psi: float = 0.0, cd0: float | None = None, w: float = 0.0,
          theta_limit_deg: float = DEFAULT_THETA_LIMIT_DEG, tolerance=None, dt: float = 1e-3,
          chunk: int | None = None, n_jobs: int | None = None, progress: bool = False,
          rtol: float = 1e-6, atol: float = 1e-8, max_num_steps: int = 20000,
          n_nodes: int = DEFAULT_NODES) -> BasinMap:
    """Classify a grid of release states: autorotates, tumbles or doesn't settle.

    Parameters
    ----------
    spec : str, Path or SamaraParams
        The specimen (catalogue name, TOML path or parameters).
    axes : pair of str, optional
        The two gridded release variables (x, y), from :data:`AXES`:
        ``theta0_deg`` (deg), ``theta_dot0`` (rad/s), ``phi_dot0`` (rad/s),
        ``v0`` (m/s, positive up).  Default ``("theta0_deg", "phi_dot0")``.
    ranges : dict, optional
        ``{axis: (low, high)}`` of a gridded axis.  Defaults, from the trim
        ``(theta*, phi_dot*, v0*)``: ``theta0_deg`` (-80, 80);
        ``theta_dot0`` (-|phi_dot*|, |phi_dot*|); ``phi_dot0``
        (-|phi_dot*|, 2 |phi_dot*|); ``v0`` (4 v0*, 2 |v0*|).
    n : int or pair of int, optional
        Grid points along x and y, each >= 2 (default 100 x 100).
    fixed : dict, optional
        Release values of the two variables not gridded; default released
        at rest: ``theta0_deg = 0``, ``theta_dot0 = 0``, ``phi_dot0 = 0``,
        ``v0 = 0``.  Yaw and altitude start at 0.
    t_end : float, optional
        Duration of every run (s), > 0 (default 3).
    psi, cd0, w : float, optional
        Constant inputs: feathering angle (rad), drag coefficient (default
        the specimen's), vertical wind (m/s).
    theta_limit_deg : float, optional
        Tumble limit on ``|theta|`` (deg), in (0, 90) (default 80).
    tolerance : dict, optional
        The trim's neighbourhood: ``theta_deg`` (deg), ``phi_dot`` and
        ``v0`` (fractions of the trim's values); missing keys take
        :data:`DEFAULT_TOLERANCE` (2 deg, 5 %, 5 %).
    dt : float, optional
        Output spacing (s) at which the classification is made (default
        1 ms).
    chunk : int, optional
        Release states per CasADi call (memory O(chunk)); default
        :data:`DEFAULT_CHUNK`, fewer when their trajectories would exceed
        :data:`CHUNK_BYTES`.  The results do not depend on it.
    n_jobs : int, optional
        Threads of the CasADi map (default: the CPUs available).
    progress : bool, optional
        Show progress on stderr (tqdm when installed).
    rtol, atol : float, optional
        CVODES tolerances (default 1e-6, 1e-8: on a 16 x 16 map of Norberg's
        samara within 2e-3 deg, 0.23 rad/s and 3e-5 m/s of the 1e-8, 1e-10
        of ``simulate``, far inside the neighbourhood, at 0.7x the cost).
    max_num_steps : int, optional
        CVODES step limit per output interval (a run that needs more fails).
    n_nodes : int, optional
        Quadrature node count.

    Returns
    -------
    BasinMap

    Raises
    ------
    InputError
        If an axis, range, grid size, fixed value, time, limit or tolerance
        is bad (the message names it).
    TrimError
        If the specimen has no equilibrium at these inputs (there is then
        nothing to autorotate to).
    """
    from samara_ctrl.plant import as_params, trim
    axes = _check_axes(axes)
    n = _check_n(n)
    t_end = real("t_end", t_end, gt=0, unit="s", what="basin")
    dt = real("dt", dt, gt=0, le=t_end, unit="s", what="basin")
    limit = real("theta_limit_deg", theta_limit_deg, gt=0, lt=90, unit="deg", what="basin")
    tol = _check_tolerance(tolerance)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    jobs = (cpus or 1) if n_jobs is None else int(
        real("n_jobs", n_jobs, ge=1, integer=True, what="basin"))
    p = as_params(spec)
    tr = trim(p, psi=psi, cd0=cd0, w=w)
    xs = np.asarray(tr.x, dtype=float)
    x, y, fixed_out, X0 = _release_grid(axes, ranges, n, fixed, xs)
    X0 = np.ascontiguousarray(np.concatenate([X0, np.zeros((X0.shape[0], 2))], axis=1))
    cd0_in = p.cd0_input(cd0)
    up = np.concatenate([[float(psi), cd0_in, float(w)], p.vector()])
    N = max(int(round(t_end / dt)) + 1, 2)
    chunk = max(1, min(DEFAULT_CHUNK, CHUNK_BYTES // (48 * N))) if chunk is None else int(
        real("chunk", chunk, ge=1, integer=True, what="basin"))
    t = np.linspace(0.0, t_end, N)
    opts = dict(n_nodes=int(n_nodes), rtol=real("rtol", rtol, gt=0, what="basin"),
                atol=real("atol", atol, gt=0, what="basin"),
                max_num_steps=int(real("max_num_steps", max_num_steps, ge=1, integer=True,
                                       what="basin")))
    total = X0.shape[0]
    out = [np.empty(total) for _ in range(5)] + [np.empty(total, dtype=bool)]
    buf = np.empty((-(-min(chunk, total) // jobs) * jobs * N, 6))    # one chunk's trajectories
    with _progress(total, progress) as bar:
        for s in range(0, total, chunk):
            traj = _integrate(X0[s:s + chunk], up, t, jobs, opts, buf)
            for arr, val in zip(out, _classify(traj, t, xs, tol, math.radians(limit))):
                arr[s:s + traj.shape[0]] = val
            if isinstance(bar, str):
                print(f"basin: {min(s + chunk, total)}/{total} states", file=sys.stderr)
            elif bar is not None:
                bar.update(traj.shape[0])
    code, t_a, height, peak, t_tumble, failed = (a.reshape(n[1], n[0]) for a in out)
    code = code.astype(int)
    notes = [f"classified at output times every {t[1]:.3g} s: an excursion beyond "
             f"|theta| = {limit:g} deg shorter than that is not seen"]
    n_fail = int(np.count_nonzero(failed & (code == NO_SETTLE)))
    if n_fail:
        notes.append(f"{n_fail} release state(s): CVODES failed before t_end without passing "
                     f"the tumble limit; classified doesn't settle (see 'failed')")
    if np.count_nonzero(failed & (code == TUMBLES)):
        notes.append(f"{int(np.count_nonzero(failed & (code == TUMBLES)))} tumbling release "
                     f"state(s): CVODES failed after passing the tumble limit")
    trim_d = dict(zip(("theta", "theta_dot", "phi_dot", "v0"), map(float, xs)))
    settings = {"t_end": t_end, "dt": float(t[1]), "psi": float(psi), "cd0": cd0_in,
                "w": float(w), "theta_limit_deg": limit, "tolerance": tol, **opts}
    return BasinMap(p.name, axes, x, y, fixed_out, code, t_a, height, peak, t_tumble, failed,
                    trim_d, settings, notes, params=p)
