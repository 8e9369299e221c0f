"""An INDEPENDENT flight generator for the discovery benchmark (issue #10, item 7).

This is a test oracle: a second, separately written blade-element model of
McConnell & Das (2023), in plain numpy, integrated by
:func:`scipy.integrate.solve_ivp`.  It does NOT use
:mod:`samara_ctrl.plant.model` or the toolbox's simulator (only the
specimen *parameter values* come from the catalogue), so an error or a
convenient assumption of the toolbox's model is not silently shared.

Model (the paper's Eqs. 1-12 and 19)
------------------------------------
States ``x = (theta, theta_dot, phi_dot, v0)``; inputs ``psi`` (roll /
feathering, rad) and ``C_D0``.  Blade element at radius ``r`` in
``[r0 R, rf R]``::

    p = r phi_dot cos(theta)                  (in-plane speed)
    q = v cos(theta) + r theta_dot            (out-of-plane speed), v = v0 - w
    |U|^2 = p^2 + q^2                          (Eq. 12)
    alpha = atan2(-q, p) + psi                 (Eq. 7 / 12)
    C_L = 2 pi sin(alpha),  C_D = C_L sin(alpha) + C_D0          (Eq. 19)
    dF_y = 1/2 rho c |U|^2 (sin(alpha) C_L - cos(alpha) C_D) dr   (Eq. 8)
    dF_z = 1/2 rho c |U|^2 (cos(alpha) C_L + sin(alpha) C_D) dr
    F_y = int dF_y, F_z = int dF_z, M_z = int r dF_y, M_y = -int r dF_z   (Eq. 9)

The loads are integrated by the composite MIDPOINT rule on
:data:`N_NODES` equal cells (the toolbox uses 12-node Gauss-Legendre).
Without an effect, and with its copies of the toolbox's own forms (updraft,
roll offset, added mass, ``k_lev``, quadratic seed drag), the trajectories
from the paper's case-2 start agree with :func:`samara_ctrl.plant.simulate`
to about 7e-6 of each channel's peak over 1.5 s (tested to 1e-4 in
``tests/discovery/test_independent_generator.py``).  The
rotational equations are the paper's Eq. 11 (with the yaw *acceleration*
``phi_ddot`` where the transcription prints ``phi_dot``), kept as the 2x2
linear system in ``(theta_ddot, phi_ddot)`` and solved by Cramer's rule at
every evaluation, with ``I = f m R^2 / 3`` (Eq. 10); heave is Eq. 2 with
``F_x = 0``::

    m_eff v0_dot = -m g + cos(theta) (F_y sin(psi) + F_z cos(psi)) + F_seed

Effect forms (keys of :data:`FORMS`)
------------------------------------
Forms chosen to DIFFER from the toolbox's candidates, plus the toolbox's
own forms for the "listed effect" rows:

================  ===================  =========================================
form              family               what it changes
================  ===================  =========================================
lev_lift_only     lev_lift             ``k C_L`` in the lift terms of Eq. 8 only;
                                       the induced drag keeps ``C_L sin(alpha)``
                                       (the toolbox's ``k_lev`` scales both)
lev_span          lev_lift             ``C_L`` times ``k(r) = 1 + (k-1)(rf R - r)
                                       / ((rf - r0) R)``: full gain at the root,
                                       none at the tip
lev_toolbox       lev_lift             ``k`` on ``C_L`` in lift AND induced drag
                                       (the toolbox's form)
updraft           updraft              ``v = v0 - w`` (the toolbox's form)
roll_offset       roll_offset          ``psi + psi0`` (the toolbox's form)
added_mass        added_mass           ``m_eff = m + m_a`` (the toolbox's form)
seed_drag_linquad seed_drag            ``F_seed = -(b1 v + b2 v |v|)``, half of the
                                       drag linear in v at the trim sink speed
                                       (the toolbox's is quadratic only)
tip_loss          out_of_library       ``C_L`` times a Prandtl-like factor
                                       ``F = 2/pi acos(exp(-(R - r)/(delta R)))``
stall_cap         out_of_library       ``C_L`` smoothly capped at ``C_L,max``
                                       (``C_L / (1 + (|C_L|/C_L,max)^8)^(1/8)``)
pitch_damping     out_of_library       pitch torque ``-c theta_dot``
                                       (``theta_ddot -= d theta_dot``, d = c/I)
theta_bias        theta_bias           measured theta = theta + b (the toolbox's
                                       sensor bias ``theta_bias``, family
                                       sensor_bias)
v0_bias           equivalent:updraft   measured v0 = v0 + b (identical outputs to
                                       an updraft w = b: the states other than v0
                                       see only v0 - w)
lev_updraft       two_effects:...      lev_lift_only and updraft together
massroll          two_effects:...      added_mass and roll_offset together
none              none                 nothing
================  ===================  =========================================

Measurement noise is white or AR(1) (``e_k = rho e_{k-1} + sqrt(1 - rho^2)
sigma eps_k``, stationary standard deviation ``sigma``) per channel, with
``sigma = noise * RMS(clean channel)``.

Datasets and labels
-------------------
:func:`benchmark_cases` lists >= 150 seeded cases; :func:`make_dataset`
turns one into 3 flights of 1.5 s at 100 Hz from different release states;
:func:`write_dataset` writes ``flight{j}.csv`` (columns
``t,theta,theta_dot,phi_dot,v0``, read by
:func:`samara_ctrl.flightdata.read_data_csv`) and ``truth.json``.  Every
dataset carries its ground truth: ``family``, ``form``, ``size``, the
``expected_verdicts`` an adequate method may give (``explained``,
``partially explained``, ``unexplained``), the signal-to-noise figures
below and ``detectable`` (below the limit ``none`` is also an acceptable
answer; ``None`` for the ``none`` form).

Signal to noise: ``snr`` and ``snr_recal``
------------------------------------------
``snr`` (raw) is the largest channel's ``RMS(y_effect - y_none) / sigma``
(clean outputs).  It overstates what a discovery can see: before it calls
anything a missing effect, the workflow recalibrates ``f`` and ``C_D0``
(shared by the flights) and refits each flight's 4 initial states, and that
absorbs most of some signatures (a 0.3-1.5 deg roll offset with ``snr``
0.5-11.5 keeps ``snr_recal`` 0.05-1.1).

``snr_recal`` is what is left: the RMS per sample (over all samples of all
channels of all flights, each divided by its ``sigma``) of the part of the
clean ``d = y_effect - y_none`` that the NO-EFFECT model of this module
cannot absorb by refitting ``theta = (f, C_D0, x0_1, ..., x0_F)`` (2 + 4 F
= 14 values) by weighted least squares.  No toolbox code is used:

1. the Jacobian ``dy/dtheta`` of the no-effect model at the true values, by
   forward differences (relative step 1e-4) in ONE batched integration
   (:func:`simulate_batch`, DOP853, rtol 1e-8: the members share the steps,
   so the differences carry no integration noise), on a 32-cell copy of the
   model (only DIFFERENCES of it are used, whose quadrature error is ~1e-4
   of the difference; ``d`` itself is from the full 160-cell integrations
   that make the data);
2. ``snr_recal_linear``: the whitened ``d`` projected onto the orthogonal
   complement of the whitened Jacobian (the linearised refit);
3. ``snr_recal``: the nonlinear refit, frozen-Jacobian Gauss-Newton steps
   from the true values (at most 3, step halving, ``f`` and ``C_D0`` kept
   >= 0.1 x nominal, iterates at rtol 1e-7); where it stays > 1.1 x the
   linearised value (strongly nonlinear: only signals far above the limit)
   up to 4 re-linearised Gauss-Newton steps.  It is the residual of a fit
   actually reached, so an upper bound of the least-squares minimum.
   Checked against :func:`scipy.optimize.least_squares` (TRF, full model,
   rtol 1e-9) on 6 datasets: 0.196 / 0.196, 0.754 / 0.754, 0.934 / 0.934,
   1.836 / 1.820, 7.838 / 7.829, 12.026 / 12.009 (this / least_squares);
   the linearised value alone is within ~10 % up to ``snr_recal`` ~ 5.

``snr_recal_channels`` is the same residual's RMS per channel.

"Divided by its sigma" is the noise model's metric: for white noise the
residual over ``sigma``; for AR(1) noise the PREWHITENED residual, ``u_0 =
e_0 / sigma``, ``u_t = (e_t - rho e_{t-1}) / (sigma sqrt(1 - rho^2))``
(independent N(0, 1) under the noise model), in which the refit is also
weighted: the toolbox's chi2, BIC and held-out scores use that (its
``discovery.noise.whiten``), and only there does ``chi2/N = 1 + s^2`` hold.
A smooth signature loses much of its weight under prewhitening (a constant
keeps ``sqrt((1 - rho) / (1 + rho))``, 0.16-0.33 for rho 0.95-0.8; the
benchmark's AR(1) datasets keep 0.3-1.1).  ``snr_recal_iid`` (AR(1)
datasets only) is the value in the white-noise metric, for reference.

Detection rule (from the toolbox's ``SELECTION_RULE``)
-------------------------------------------------------
A candidate must reduce the held-out chi2 by > 25 % AND the BIC by > 10.
With the noise level known, a recalibrated signal of RMS ``s`` per sample
(noise units) gives ``chi2/N = 1 + s^2`` without the effect and ``1`` with
it, a relative reduction ``s^2 / (1 + s^2) > 0.25`` iff ``s > 1/sqrt(3) =
0.577``.  The BIC condition (``-N s^2 + k ln N < -10``, N = 3 x 4 x 151 =
1812 samples, k = 1) needs only ``s > 0.1``: the held-out test binds.  The
benchmark takes a margin for the held-out folds (a fraction of the samples,
over which the signature is not spread evenly) and for the noise level
being estimated, not known::

    detectable = snr_recal >= DETECTION_LIMIT = 0.75   (reduction 0.36)

Two-effect forms: ``snr_recal`` and ``detectable`` are the PAIR's.
``snr_recal_each[family]`` is one effect ON TOP OF the other: the pair's
signal less the other effect's own, after refitting f, C_D0, the initial
states AND the other effect's size (one secant column ``(y_other - y_none)
/ size``); ``detectable_each[family] = snr_recal_each >= 0.75`` (the second
effect is detectable only if it is detectable on top of the first).  The
toolbox's own test of an ADDED effect (``added_excess_min``: remove > 25 %
of the parent's held-out excess over the noise and > 10 of chi2) is looser
(``N s^2 > 10``, ``s > 0.07`` with the noise known, but an error ``eps`` in
the estimated chi2/N adds ``eps N`` to the excess); the benchmark keeps
0.75, the conservative side: a second effect below it is not counted as a
miss.
``snr_recal_each_linear`` is its linearised value and ``snr_recal_alone``
each effect by itself after the no-effect refit.  The measurement biases
(``v0_bias``, ``theta_bias``) use the same definition (``d`` = the bias,
constant in one channel).  :func:`snr_table` / :func:`format_snr_table`
give the distribution by form and size (``python
benchmarks/independent_flights.py`` prints it for the 151 cases).

Cost (measured, one core, BLAS 1 thread, the 151 cases): the refit takes
0.45 s per dataset on average (0.3 s for the data themselves, so 0.74 s in
all; 112 s for the 151), at most ~2 s (two-effect and AR(1) datasets;
``none`` costs nothing).  One batched integration for the Jacobian, one per
Gauss-Newton step for all refits of a dataset together; cached by case
within a run.

The same seed gives the same datasets (``numpy.random.default_rng``).
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["N_NODES", "CHANNELS", "FORMS", "FAMILY", "rhs", "simulate_states", "simulate_batch",
           "make_dataset", "benchmark_cases", "write_dataset", "ar1_noise", "trim_sink_speed",
           "CASE2_X0", "SPECIMENS", "DETECTION_LIMIT", "snr_table", "format_snr_table"]

#: Midpoint-rule cells along the span (the toolbox: 12-node Gauss-Legendre).
N_NODES = 160
#: Measured channels, in the CSV column order after ``t``.
CHANNELS = ("theta", "theta_dot", "phi_dot", "v0")
#: The paper's case 2 release state (theta 45 deg, 0.175 rad/s, 4 rev/s, -0.4 m/s).
CASE2_X0 = (math.radians(45.0), 0.175, 4.0 * 2.0 * math.pi, -0.4)
#: Specimens used (parameter values from the catalogue only).
SPECIMENS = ("norberg", "holden-1", "holden-2", "samara-1", "samara-2", "samara-3",
             "samara-4", "samara-5")

#: Ground-truth family of each form.
FAMILY = {
    "none": "none",
    "lev_lift_only": "lev_lift", "lev_span": "lev_lift", "lev_toolbox": "lev_lift",
    "updraft": "updraft", "roll_offset": "roll_offset", "added_mass": "added_mass",
    "seed_drag_linquad": "seed_drag",
    "tip_loss": "out_of_library", "stall_cap": "out_of_library",
    "pitch_damping": "out_of_library", "theta_bias": "theta_bias",
    "v0_bias": "equivalent:updraft",
    "lev_updraft": "two_effects:lev_lift+updraft",
    "massroll": "two_effects:added_mass+roll_offset",
}
FORMS = tuple(FAMILY)
#: Verdicts an adequate discovery may give, by family kind.
_EXPECTED = {
    "none": ["explained"],
    "listed": ["explained"],
    "out_of_library": ["unexplained", "partially explained"],
    "equivalent:updraft": ["explained"],
    "two_effects": ["explained"],
}
#: Forms whose form differs from the toolbox's candidate of their family: an
#: adequate method may also say "partially explained" (form mismatch).
_MISMATCHED = ("lev_lift_only", "lev_span", "seed_drag_linquad")


def _specimen(name):
    from samara_ctrl.plant import specimen            # parameter VALUES only
    p = specimen(name)
    return {k: float(getattr(p, k)) for k in ("mass", "radius", "chord", "f", "cd0", "r0", "rf",
                                               "rho", "g")}


@functools.lru_cache(maxsize=None)
def specimen_values(name: str) -> tuple:
    """The catalogue specimen's parameter values as a sorted tuple of items (cached)."""
    return tuple(sorted(_specimen(name).items()))


def _nodes(p, n=N_NODES):
    a, b = p["r0"] * p["radius"], p["rf"] * p["radius"]
    h = (b - a) / n
    return a + h * (np.arange(n) + 0.5), h


def rhs(t, x, p, psi=0.0, cd0=None, eff=None, r=None, h=None):
    """Right-hand side ``dx/dt`` of the independent model (numpy).

    Parameters
    ----------
    t : float
        Time (unused: constant inputs).
    x : array_like
        ``(theta, theta_dot, phi_dot, v0)``, shape ``(4,)``, or a batch of
        ``K`` states, shape ``(4, K)`` or flattened (then ``p["f"]``,
        ``psi``, ``cd0`` and the values of ``eff`` may be arrays of shape
        ``(K,)``: one value per batch member).
    p : dict
        Specimen values (mass, radius, chord, f, cd0, r0, rf, rho, g).
    psi, cd0 : float
        Inputs (``cd0`` default the specimen's).
    eff : dict, optional
        Dynamic effect parameters: ``w``, ``psi0``, ``m_a``, ``k_lift``
        (lift-only LEV), ``k_span`` (spanwise LEV), ``k_both`` (toolbox LEV),
        ``tip_delta``, ``cl_max``, ``pitch_d`` (1/s), ``b1``, ``b2`` (seed
        drag, N s/m and N s^2/m^2).
    r, h : array, float, optional
        Quadrature nodes and cell width (default from ``p``).

    Returns
    -------
    numpy.ndarray
        ``dx/dt``, the shape of ``x``.
    """
    eff = eff or {}
    if r is None:
        r, h = _nodes(p)
    batch = np.ndim(x) == 2 or np.size(x) != 4
    if batch:
        # the same equations on columns: every state is (K, 1), r is (n,), loads (K, n)
        xb = np.asarray(x, dtype=float).reshape(4, -1)
        theta, theta_dot, phi_dot, v0 = (xb[i][:, None] for i in range(4))
        cos, sin, fabs = np.cos, np.sin, np.abs
        eff = {k: np.asarray(v, dtype=float).reshape(-1, 1) if np.ndim(v) else v
               for k, v in eff.items()}
        if np.ndim(psi):
            psi = np.asarray(psi, dtype=float).reshape(-1, 1)
    else:
        theta, theta_dot, phi_dot, v0 = (float(v) for v in x)
        cos, sin, fabs = math.cos, math.sin, abs
    psi = psi + eff.get("psi0", 0.0)
    cd0 = p["cd0"] if cd0 is None else cd0
    if batch and np.ndim(cd0):
        cd0 = np.asarray(cd0, dtype=float).reshape(-1, 1)
    v = v0 - eff.get("w", 0.0)
    R = p["radius"]
    cth, sth = cos(theta), sin(theta)
    pp = r * phi_dot * cth
    qq = v * cth + r * theta_dot
    u2 = pp * pp + qq * qq
    alpha = np.arctan2(-qq, pp) + psi
    sa, ca = np.sin(alpha), np.cos(alpha)
    cl0 = 2.0 * math.pi * sa
    gain = np.ones_like(r)
    if "k_span" in eff:
        a, b = p["r0"] * R, p["rf"] * R
        gain = gain * (1.0 + (eff["k_span"] - 1.0) * (b - r) / (b - a))
    if "k_both" in eff:
        gain = gain * eff["k_both"]
    if "tip_delta" in eff:
        gain = gain * (2.0 / math.pi) * np.arccos(np.exp(-(R - r) / (eff["tip_delta"] * R)))
    cl = gain * cl0
    if "cl_max" in eff:
        cm = eff["cl_max"]
        cl = cl / (1.0 + (np.abs(cl) / cm) ** 8) ** 0.125
    cd = cl * sa + cd0                       # induced drag from the (modified) C_L
    cl_lift = cl * eff.get("k_lift", 1.0)    # lift-only LEV: lift terms only
    qd = 0.5 * p["rho"] * p["chord"] * u2
    dfy = qd * (sa * cl_lift - ca * cd)
    dfz = qd * (ca * cl_lift + sa * cd)
    fy = h * dfy.sum(axis=-1, keepdims=batch)
    fz = h * dfz.sum(axis=-1, keepdims=batch)
    mz = h * (r * dfy).sum(axis=-1, keepdims=batch)
    my = -h * (r * dfz).sum(axis=-1, keepdims=batch)
    m = p["mass"]
    f = p["f"]
    if batch and np.ndim(f):
        f = np.asarray(f, dtype=float).reshape(-1, 1)
    inertia = f * m * R * R / 3.0
    cps, sps = cos(psi), sin(psi)
    # Eq. 11 as a 2x2 linear system A [theta_ddot, phi_ddot] = c, Cramer's rule
    a11, a12 = cps, -cth * sps
    a21, a22 = sps, cth * cps
    c1 = -my / inertia - phi_dot**2 * sth * cth * cps - 2.0 * phi_dot * theta_dot * sth * sps
    c2 = mz / inertia - phi_dot**2 * sth * cth * sps + 2.0 * phi_dot * theta_dot * sth * cps
    det = a11 * a22 - a12 * a21
    theta_ddot = (c1 * a22 - a12 * c2) / det
    phi_ddot = (a11 * c2 - a21 * c1) / det
    theta_ddot = theta_ddot - eff.get("pitch_d", 0.0) * theta_dot
    seed = -(eff.get("b1", 0.0) * v + eff.get("b2", 0.0) * v * fabs(v))
    v0_dot = (-m * p["g"] + cth * (fy * sps + fz * cps) + seed) / (m + eff.get("m_a", 0.0))
    if batch:
        return np.concatenate([theta_dot, theta_ddot, phi_ddot, v0_dot], axis=1).T.reshape(
            np.shape(x))
    return np.array([theta_dot, theta_ddot, phi_ddot, v0_dot])


def simulate_states(p, t, x0, *, psi=0.0, cd0=None, eff=None, n_nodes=N_NODES,
                    rtol=1e-10, atol=1e-11):
    """States (4 x len(t)) of the independent model, by ``solve_ivp`` (LSODA).

    ``p`` is a specimen name or a dict of values; ``t`` the output times
    (starting at the release).
    """
    if isinstance(p, str):
        p = dict(specimen_values(p))
    r, h = _nodes(p, n_nodes)
    t = np.asarray(t, dtype=float)
    sol = solve_ivp(rhs, (t[0], t[-1]), np.asarray(x0, dtype=float), method="LSODA",
                    t_eval=t, rtol=rtol, atol=atol, args=(p, psi, cd0, eff, r, h))
    if not sol.success or sol.y.shape[1] != t.size or not np.all(np.isfinite(sol.y)):
        raise RuntimeError(f"independent model failed from x0={list(x0)}: {sol.message}")
    if np.any(np.abs(sol.y[0]) >= math.pi / 2):
        raise RuntimeError(f"independent model: |theta| reached 90 deg from x0={list(x0)}")
    return sol.y


#: |theta| at which a batched integration stops (and fails): 85 deg.
_THETA_STOP = math.radians(85.0)


def simulate_batch(p, t, x0s, *, f=None, cd0=None, psi=0.0, eff=None, n_nodes=N_NODES,
                   rtol=1e-8, atol=1e-9):
    """States (K x 4 x len(t)) of ``K`` flights integrated as ONE system.

    The members share the integrator's steps (DOP853), so the differences
    between members (finite differences, refits) carry almost no integration
    noise; one call costs about as much as 3-5 single flights.

    Parameters
    ----------
    p : str or dict
        Specimen name or values.
    t : array_like
        Output times (from the release).
    x0s : array_like
        ``(K, 4)`` release states.
    f, cd0 : float or array_like, optional
        Inertia factor and profile drag, one value or one per member
        (default the specimen's).
    psi : float
        Roll input.
    eff : dict, optional
        Dynamic effect (as :func:`rhs`), the same for every member.
    rtol, atol : float
        Tolerances of the (shared) error control.

    Raises
    ------
    RuntimeError
        If the integration fails or a member's |theta| reaches 85 deg.
    """
    if isinstance(p, str):
        p = dict(specimen_values(p))
    else:
        p = dict(p)
    if f is not None:
        p["f"] = f
    r, h = _nodes(p, n_nodes)
    t = np.asarray(t, dtype=float)
    x0s = np.asarray(x0s, dtype=float).reshape(-1, 4)
    k = x0s.shape[0]
    def steep(_t, y, *_args):                 # stop at once when a member pitches past 85 deg
        return _THETA_STOP - np.max(np.abs(y[:k]))
    steep.terminal = True
    sol = solve_ivp(rhs, (t[0], t[-1]), x0s.T.ravel(), method="DOP853", t_eval=t,
                    rtol=rtol, atol=atol, args=(p, psi, cd0, eff, r, h), events=steep)
    if sol.status == 1:
        raise RuntimeError(f"independent model (batch of {k}): |theta| reached 85 deg")
    if not sol.success or sol.y.shape[1] != t.size or not np.all(np.isfinite(sol.y)):
        raise RuntimeError(f"independent model (batch of {k}) failed: {sol.message}")
    y = sol.y.reshape(4, k, t.size).transpose(1, 0, 2)
    return y


@functools.lru_cache(maxsize=None)
def trim_sink_speed(name: str) -> float:
    """|v0| of the independent model's steady autorotation (4 s from case 2, then settled)."""
    y = simulate_states(name, np.linspace(0.0, 6.0, 61), CASE2_X0, rtol=1e-8, atol=1e-10)
    return float(abs(y[3, -1]))


def ar1_noise(rng, n, sigma, rho):
    """Stationary AR(1) noise: ``e_k = rho e_{k-1} + sqrt(1 - rho^2) sigma eps_k``."""
    e = np.empty(n)
    e[0] = sigma * rng.standard_normal()
    s = sigma * math.sqrt(1.0 - rho * rho)
    eps = rng.standard_normal(n)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + s * eps[k]
    return e


def _effect_params(form, size, name):
    """(dynamic effect dict, measurement biases dict) of a form at ``size``."""
    p = dict(specimen_values(name))
    if form == "none":
        return {}, {}
    if form == "lev_lift_only":
        return {"k_lift": size}, {}
    if form == "lev_span":
        return {"k_span": size}, {}
    if form == "lev_toolbox":
        return {"k_both": size}, {}
    if form == "updraft":
        return {"w": size}, {}
    if form == "roll_offset":
        return {"psi0": size}, {}
    if form == "added_mass":
        return {"m_a": size * p["mass"]}, {}
    if form == "seed_drag_linquad":
        # size = seed drag / weight at the trim sink speed, half linear, half quadratic
        v = trim_sink_speed(name)
        wgt = p["mass"] * p["g"]
        return {"b1": 0.5 * size * wgt / v, "b2": 0.5 * size * wgt / (v * v)}, {}
    if form == "tip_loss":
        return {"tip_delta": size}, {}
    if form == "stall_cap":
        return {"cl_max": size}, {}
    if form == "pitch_damping":
        return {"pitch_d": size}, {}
    if form == "theta_bias":
        return {}, {"theta": size}
    if form == "v0_bias":
        return {}, {"v0": size}
    if form == "lev_updraft":
        return {"k_lift": size[0], "w": size[1]}, {}
    if form == "massroll":
        return {"m_a": size[0] * p["mass"], "psi0": size[1]}, {}
    raise ValueError(f"unknown form {form!r}; forms: {', '.join(FORMS)}")


def _release_states(rng):
    """Three release states: case 2 and two others, each perturbed by the rng."""
    base = [CASE2_X0,
            (math.radians(30.0), 0.0, 2.0 * 2.0 * math.pi, -0.2),
            (math.radians(10.0), 0.5, 8.0 * 2.0 * math.pi, -1.0)]
    out = []
    for j, x in enumerate(base):
        if j == 0:
            out.append(tuple(x))
            continue
        f = 1.0 + 0.15 * rng.uniform(-1.0, 1.0, 4)
        out.append((x[0] * f[0], x[1] * f[1] if x[1] else 0.1 * rng.uniform(-1, 1),
                    x[2] * f[2], x[3] * f[3]))
    return out


def _expected(form):
    fam = FAMILY[form]
    kind = ("none" if fam == "none" else "out_of_library" if fam == "out_of_library"
            else "equivalent:updraft" if fam.startswith("equivalent") else
            "two_effects" if fam.startswith("two_effects") else "listed")
    exp = list(_EXPECTED[kind])
    if form in _MISMATCHED or form == "lev_updraft":
        exp.append("partially explained")
    return exp


# --------------------------------------------------------------------------
# what the no-effect model cannot absorb (snr_recal)
# --------------------------------------------------------------------------
#: ``detectable = snr_recal >= DETECTION_LIMIT`` (derivation: module docstring).
DETECTION_LIMIT = 0.75
#: Spanwise cells of the refit's model.  The refit only ever uses
#: DIFFERENCES of this model (sensitivities, and the change of the outputs
#: along the refit), whose quadrature error is ~1e-4 of the difference; the
#: signal itself (``y_effect - y_none``) comes from the full model.
_RECAL_NODES = 32
#: Relative finite-difference step of the refit Jacobian, and the floors of
#: the initial-state steps (rad, rad/s, rad/s, m/s).
_FD_REL = 1e-4
_X0_FLOOR = (0.1, 0.1, 1.0, 0.1)
#: Tolerances of the refit's batched integrations (shared steps, DOP853): the
#: Jacobian's, and the Gauss-Newton iterates' (their error, < 1e-2 sigma, is
#: far below the detection limit).
_RECAL_RTOL, _RECAL_ATOL = 1e-8, 1e-9
_ITER_RTOL, _ITER_ATOL = 1e-7, 1e-8
#: Frozen-Jacobian Gauss-Newton (chord) iterations of the nonlinear refit,
#: then at most this many re-linearised steps when the refit stays > 1.1 x the
#: linearised residual (strongly nonlinear: only large signals).
_RECAL_ITERS = 3
_RELIN_ITERS = 4
#: The two single-effect forms of each two-effect form: (family, form, size index).
_PAIRS = {"lev_updraft": (("lev_lift", "lev_lift_only", 0), ("updraft", "updraft", 1)),
          "massroll": (("added_mass", "added_mass", 0), ("roll_offset", "roll_offset", 1))}
#: The size at which a single-effect form is no effect.
_NULL_SIZE = {"lev_lift_only": 1.0}
#: Effect parameter values that are no effect (to batch members with and
#: without an effect).
_NEUTRAL = {"w": 0.0, "psi0": 0.0, "m_a": 0.0, "k_lift": 1.0, "k_span": 1.0, "k_both": 1.0,
            "pitch_d": 0.0, "b1": 0.0, "b2": 0.0}


def _batch_effects(effs, reps):
    """One ``eff`` dict of per-member arrays for members ``reps`` times each of ``effs``."""
    keys = sorted(set().union(*[e or {} for e in effs]))
    missing = [k for k in keys if k not in _NEUTRAL]
    if missing:
        raise ValueError(f"cannot batch effects without a neutral value: {missing}")
    return {k: np.repeat([(e or {}).get(k, _NEUTRAL[k]) for e in effs], reps) for k in keys}


def _recal_jacobian(name, t, x0s, effs, f=None, cd0=None):
    """Coarse-model outputs at the true values and the no-effect Jacobian.

    ONE batched integration: each flight's no-effect base and its 6
    forward-difference copies (f, cd0, the 4 initial states), plus the
    flights under each single effect of ``effs`` (for two-effect forms).
    Returns ``(y0, jac, theta0, ys)``: ``y0`` (F, 4, T); ``jac`` (F, 4, T,
    2 + 4 F) w.r.t. ``theta0 = (f, cd0, x0_1, ..., x0_F)``; ``ys`` a list of
    (F, 4, T) arrays, one per ``effs``.  ``f``, ``cd0``: another
    linearisation point (default the specimen's).
    """
    p = dict(specimen_values(name))
    p["f"] = p["f"] if f is None else float(f)
    p["cd0"] = p["cd0"] if cd0 is None else float(cd0)
    nf, nt = len(x0s), t.size
    hf, hc = _FD_REL * p["f"], _FD_REL * max(p["cd0"], 0.01)
    members, fs, cds, steps = [], [], [], []
    for x0 in x0s:
        members += [x0, x0, x0]
        fs += [p["f"], p["f"] + hf, p["f"]]
        cds += [p["cd0"], p["cd0"], p["cd0"] + hc]
        for i in range(4):
            hi = _FD_REL * max(abs(x0[i]), _X0_FLOOR[i])
            xi = list(x0)
            xi[i] += hi
            members.append(tuple(xi))
            fs.append(p["f"])
            cds.append(p["cd0"])
            steps.append(hi)
    n_fd = len(members)
    for _ in effs:
        members += list(x0s)
        fs += [p["f"]] * nf
        cds += [p["cd0"]] * nf
    eff = _batch_effects([None] + list(effs), [n_fd] + [nf] * len(effs)) if effs else None
    y = simulate_batch(p, t, members, f=np.array(fs), cd0=np.array(cds), eff=eff,
                       n_nodes=_RECAL_NODES, rtol=_RECAL_RTOL, atol=_RECAL_ATOL)
    yfd = y[:n_fd].reshape(nf, 7, 4, nt)
    y0 = yfd[:, 0]
    jac = np.zeros((nf, 4, nt, 2 + 4 * nf))
    jac[..., 0] = (yfd[:, 1] - y0) / hf
    jac[..., 1] = (yfd[:, 2] - y0) / hc
    for j in range(nf):
        for i in range(4):
            jac[j, ..., 2 + 4 * j + i] = (yfd[j, 3 + i] - y0[j]) / steps[4 * j + i]
    theta0 = np.concatenate([[p["f"], p["cd0"]], np.ravel(x0s)])
    ys = [y[n_fd + k * nf:n_fd + (k + 1) * nf] for k in range(len(effs))]
    return y0, jac, theta0, ys


class _Refit:
    """One weighted least-squares refit of f, cd0, the initial states (and a size).

    ``d0`` is the signal to absorb (F, 4, T), ``y_ref`` the coarse model at
    ``theta0`` and ``effect(theta)`` the effect of the refitted model at
    ``theta`` (None: the no-effect model).  The refit model at ``theta``
    then predicts the signal ``y(theta) - y_ref``; the residual is ``d0``
    minus that, whitened.
    """

    def __init__(self, d0, w, cols, theta0, y_ref, effect=None):
        # w: the whitening of (F, 4, T, ...) arrays (:func:`_whitener`)
        self.d0, self.w, self.theta0, self.y_ref, self.effect = d0, w, theta0, y_ref, effect
        a = w(cols).reshape(-1, theta0.size)
        self.scale = np.linalg.norm(a, axis=0)
        self.scale[self.scale == 0.0] = 1.0
        self.a = a / self.scale
        self.r = w(d0).ravel()
        self.step = np.linalg.lstsq(self.a, self.r, rcond=1e-12)[0]
        self.r_lin = self.r - self.a @ self.step                      # linearised
        self.best, self.best_n = self.r, float(self.r @ self.r)
        self.best_delta = np.zeros(theta0.size)
        self.halvings = 0
        self.active = True

    def relinearise(self, cols):
        """A Gauss-Newton step from the best iterate with the Jacobian ``cols`` there."""
        a = self.w(cols).reshape(-1, self.theta0.size)
        self.scale = np.linalg.norm(a, axis=0)
        self.scale[self.scale == 0.0] = 1.0
        self.a = a / self.scale
        self.step = np.linalg.lstsq(self.a, self.best, rcond=1e-12)[0]
        self.halvings = 0
        self.active = True

    def trial(self):
        """The next Gauss-Newton iterate ``theta`` (f and cd0 kept >= 0.1 x nominal)."""
        base = self.theta0 + self.best_delta
        dth = self.step / self.scale
        for i in (0, 1):
            lo = 0.1 * self.theta0[i]
            if base[i] + dth[i] < lo:                    # shorten the step, keep its direction
                frac = max((base[i] - lo) / (base[i] - (base[i] + dth[i])), 0.0)
                self.step, dth = self.step * frac, dth * frac
        return base + dth

    def update(self, y):
        """Take the trial's outputs (None: it failed).

        A failed or worse trial halves the step (at most 3 times); a better
        one is kept and gives the next step; the refit stops when a step
        gains < 0.5 % of the RMS.
        """
        n = math.inf
        if y is not None:
            r = self.w(self.d0 - (y - self.y_ref)).ravel()
            n = float(r @ r)
        if not n < self.best_n:
            self.halvings += 1
            self.step = 0.5 * self.step
            self.active = self.halvings <= 3
            return
        gain, self.best, self.best_n = self.best_n - n, r, n
        self.best_delta = self.best_delta + self.step / self.scale
        self.halvings = 0
        if gain < 1e-2 * n:
            self.active = False
            return
        self.step = np.linalg.lstsq(self.a, r, rcond=1e-12)[0]


def _iterate(name, t, refits, iters=_RECAL_ITERS):
    """Frozen-Jacobian Gauss-Newton steps of all ``refits`` together (one batch per step)."""
    for _ in range(iters):
        act = [rf for rf in refits if rf.active]
        if not act:
            return
        ths = [rf.trial() for rf in act]
        nf = (ths[0].size - 2) // 4
        x0s = np.concatenate([th[2:2 + 4 * nf].reshape(nf, 4) for th in ths])
        f = np.repeat([th[0] for th in ths], nf)
        cd0 = np.repeat([th[1] for th in ths], nf)
        effs = [rf.effect(th) if rf.effect else None for rf, th in zip(act, ths)]
        eff = _batch_effects(effs, nf) if any(effs) else None
        try:
            y = simulate_batch(name, t, x0s, f=f, cd0=cd0, eff=eff, n_nodes=_RECAL_NODES,
                               rtol=_ITER_RTOL, atol=_ITER_ATOL)
            ys = [y[k * nf:(k + 1) * nf] for k in range(len(act))]
        except RuntimeError:                       # a wild step: find it, one by one
            ys = []
            for k, th in enumerate(ths):
                sub = {kk: v[k * nf:(k + 1) * nf] for kk, v in (eff or {}).items()}
                try:
                    ys.append(simulate_batch(name, t, x0s[k * nf:(k + 1) * nf], f=th[0],
                                             cd0=th[1], eff=sub or None, n_nodes=_RECAL_NODES,
                                             rtol=_ITER_RTOL, atol=_ITER_ATOL))
                except RuntimeError:
                    ys.append(None)
        for rf, yk in zip(act, ys):
            rf.update(yk)


def _whitener(sigma, rho):
    """The noise model's whitening of (F, 4, T, ...) arrays (along T).

    White noise: divide by ``sigma``.  AR(1): the prewhitening under which
    the noise is independent N(0, 1), ``u_0 = e_0 / sigma`` and ``u_t =
    (e_t - rho e_{t-1}) / (sigma sqrt(1 - rho^2))`` (what the toolbox's chi2
    uses, :func:`samara_ctrl.discovery.noise.whiten`).
    """
    sigma = np.asarray(sigma, dtype=float)

    def white(x):
        s = sigma.reshape(sigma.shape + (1,) * (x.ndim - 2))
        if rho == 0.0:
            return x / s
        u = np.empty_like(x)
        u[:, :, 0] = x[:, :, 0] / s[:, :, 0]
        u[:, :, 1:] = (x[:, :, 1:] - rho * x[:, :, :-1]) / (s * math.sqrt(1.0 - rho * rho))
        return u
    return white


def _rms(r):
    return float(np.sqrt(np.mean(np.square(r))))


def _recal(name, form, size, t, x0s, d, sigma, rho=0.0):
    """The snr_recal fields of a dataset (see the module docstring).

    ``d`` is the clean signal ``y_effect - y_none`` (F, 4, T) of the full
    model, ``sigma`` (F, 4) the noise levels, ``rho`` the AR(1) coefficient.
    """
    w = _whitener(sigma, rho)
    pair = _PAIRS.get(form, ())
    singles = [_effect_params(single, size[idx], name)[0] for _, single, idx in pair]
    y0, jac, theta0, ys = _recal_jacobian(name, t, x0s, singles)
    refits = {"pair": _Refit(d, w, jac, theta0, y0)}
    for k, (fam, single, idx) in enumerate(pair):
        _, other, oidx = pair[1 - k]
        yo = ys[1 - k]
        # alone: this effect's own signal, after the no-effect refit
        refits["alone", fam] = _Refit(ys[k] - y0, w, jac, theta0, y0)
        # on top of the other: the pair's signal, less the other effect's
        # (the other effect's model, with its size refitted too: one secant column)
        null = _NULL_SIZE.get(other, 0.0)
        cols = np.concatenate([jac, ((yo - y0) / (size[oidx] - null))[..., None]], axis=-1)
        refits["each", fam] = _Refit(
            d - (yo - y0), w, cols, np.append(theta0, size[oidx]), yo,
            effect=lambda th, other=other: _effect_params(other, th[-1], name)[0])
    _iterate(name, t, list(refits.values()))
    main = refits["pair"]
    # strongly nonlinear (large signals only): re-linearise the main refit (Gauss-Newton)
    nf = len(x0s)
    for _ in range(_RELIN_ITERS):
        if main.best_n <= (1.1 * np.linalg.norm(main.r_lin)) ** 2:
            break
        before = main.best_n
        th = main.theta0 + main.best_delta
        jac_b = _recal_jacobian(name, t, [tuple(x) for x in th[2:].reshape(nf, 4)], [],
                                f=th[0], cd0=th[1])[1]
        main.relinearise(jac_b)
        _iterate(name, t, [main], iters=3)          # 1 step, or up to 2 halvings of it
        if main.best_n > 0.98 * before:
            break
    r_nl = main.best.reshape(d.shape)
    out = {"snr_recal": _rms(r_nl), "snr_recal_linear": _rms(main.r_lin),
           "snr_recal_channels": {c: _rms(r_nl[:, i]) for i, c in enumerate(CHANNELS)}}
    if pair:
        each = {fam: _rms(refits["each", fam].best) for fam, _, _ in pair}
        out["snr_recal_each"] = each
        out["snr_recal_each_linear"] = {fam: _rms(refits["each", fam].r_lin)
                                        for fam, _, _ in pair}
        out["snr_recal_alone"] = {fam: _rms(refits["alone", fam].best) for fam, _, _ in pair}
        out["detectable_each"] = {k: bool(v >= DETECTION_LIMIT) for k, v in each.items()}
    return out


_RECAL_CACHE: dict = {}


def make_dataset(case: dict) -> dict:
    """Make one dataset (3 flights) from a case of :func:`benchmark_cases`.

    Returns
    -------
    dict
        ``flights``: list of ``{"t", "channels", "clean", "x0"}``; ``truth``:
        the labels (JSON-ready).
    """
    name, form, size = case["specimen"], case["form"], case["size"]
    noise, rho = case["noise"], case.get("rho", 0.0)
    rng = np.random.default_rng(case["seed"])
    eff, bias = _effect_params(form, size, name)
    t = np.arange(int(round(case.get("t_end", 1.5) * 100)) + 1) / 100.0
    flights, snr = [], 0.0
    x0s = _release_states(rng)
    target, base_all, sig = [], [], []
    for x0 in x0s:
        clean = simulate_states(name, t, x0, eff=eff)
        base = simulate_states(name, t, x0) if (eff or bias) else clean
        chans, clean_meas, sg = {}, {}, []
        for i, c in enumerate(CHANNELS):
            y = clean[i] + bias.get(c, 0.0)
            sigma = noise * max(float(np.sqrt(np.mean(y * y))), 1e-9)
            e = (ar1_noise(rng, t.size, sigma, rho) if rho > 0
                 else sigma * rng.standard_normal(t.size))
            chans[c] = y + e
            clean_meas[c] = y
            d = y - base[i]
            snr = max(snr, float(np.sqrt(np.mean(d * d))) / sigma)
            sg.append(sigma)
        flights.append({"t": t, "channels": chans, "clean": clean_meas,
                        "x0": [float(v) for v in x0]})
        target.append([clean_meas[c] for c in CHANNELS])
        base_all.append(base)
        sig.append(sg)
    if form == "none":
        recal = {"snr_recal": 0.0, "snr_recal_linear": 0.0,
                 "snr_recal_channels": {c: 0.0 for c in CHANNELS}}
    else:
        key = (name, form, json.dumps(size), float(noise), float(rho), int(case["seed"]), t.size)
        if key not in _RECAL_CACHE:
            d = np.array(target) - np.array(base_all)
            _RECAL_CACHE[key] = _recal(name, form, size, t, x0s, d, np.array(sig), rho)
            if rho > 0:                  # for reference: the same, white-noise metric
                _RECAL_CACHE[key]["snr_recal_iid"] = _recal(name, "", None, t, x0s, d,
                                                            np.array(sig))["snr_recal"]
        recal = json.loads(json.dumps(_RECAL_CACHE[key]))             # a private copy
    fam = FAMILY[form]
    truth = {
        "id": case["id"], "specimen": name, "form": form, "family": fam,
        "size": list(size) if isinstance(size, tuple) else size,
        "noise": noise, "noise_kind": f"AR(1) rho={rho:g}" if rho > 0 else "white",
        "rho": rho, "seed": case["seed"],
        "expected_verdicts": _expected(form),
        "snr": snr, **recal,
        "detectable": bool(recal["snr_recal"] >= DETECTION_LIMIT) if form != "none" else None,
        "detection_rule": f"snr_recal >= {DETECTION_LIMIT:g}",
        "x0": [f["x0"] for f in flights], "generator": "benchmarks/independent_flights.py",
    }
    return {"flights": flights, "truth": truth}


def write_dataset(ds: dict, folder) -> list:
    """Write ``flight{j}.csv`` and ``truth.json`` into ``folder``; return the CSV paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for j, fl in enumerate(ds["flights"]):
        path = folder / f"flight{j}.csv"
        cols = [fl["t"]] + [fl["channels"][c] for c in CHANNELS]
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("t," + ",".join(CHANNELS) + "\n")
            for row in zip(*cols):
                fh.write(",".join(f"{v:.10g}" for v in row) + "\n")
        paths.append(path)
    (folder / "truth.json").write_text(json.dumps(ds["truth"], indent=1))
    return paths


# --------------------------------------------------------------------------
# the benchmark's cases
# --------------------------------------------------------------------------
#: (form, sizes, count per size) of the case list.  Sizes go from about the
#: detection limit (3 flights, 1-3 % noise) to clearly visible.
_PLAN = [
    ("none", [None], 12),
    ("lev_lift_only", [1.03, 1.08, 1.15, 1.25], 3),
    ("lev_span", [1.15, 1.3, 1.5, 2.0], 2),
    ("lev_toolbox", [1.05, 1.25], 3),
    ("updraft", [0.03, 0.08, 0.15], 3),
    ("roll_offset", [math.radians(0.3), math.radians(0.8), math.radians(1.5)], 3),
    ("added_mass", [0.05, 0.15, 0.30], 3),
    ("seed_drag_linquad", [0.03, 0.06, 0.10, 0.15], 2),
    ("tip_loss", [0.08, 0.12, 0.18, 0.25], 2),
    ("stall_cap", [5.0, 4.0, 3.0, 2.0], 2),
    ("pitch_damping", [2.0, 5.0, 10.0, 20.0], 2),
    ("theta_bias", [math.radians(0.5), math.radians(1.0), math.radians(2.0), math.radians(3.0)], 2),
    ("v0_bias", [0.02, 0.05, 0.1, 0.15], 2),
    ("lev_updraft", [(1.1, 0.08), (1.2, 0.15), (1.15, 0.05), (1.25, 0.1)], 2),
    ("massroll", [(0.15, math.radians(0.8)), (0.3, math.radians(1.5)),
                  (0.2, math.radians(0.5)), (0.3, math.radians(1.0))], 2),
]
#: Cases appended after the AR(1) ones (see :func:`benchmark_cases`).
_PLAN_LATER = [("roll_offset", math.radians(3.0)),
               ("massroll", (0.15, math.radians(3.0))), ("massroll", (0.3, math.radians(4.0)))]
_NOISES = (0.01, 0.02, 0.03)
_RHOS = (0.8, 0.9, 0.95)


def benchmark_cases(seed: int = 0) -> list:
    """The benchmark's case list (>= 150 cases; deterministic in ``seed``).

    Each case: ``id``, ``specimen``, ``form``, ``size``, ``noise``, ``rho``
    (0 for white noise), ``seed``.  :data:`_PLAN_LATER` adds 7 cases at the
    end (roll offsets of 3 deg, alone and under added mass, and 4 deg).  White-noise ``none`` cases and AR(1)
    ``none`` cases (rho 0.8, 0.9, 0.95) are 12 each; six listed-effect cases
    and four out-of-library cases get AR(1) noise as well.
    """
    rng = np.random.default_rng(seed)
    cases = []

    def add(form, size, noise, rho):
        k = len(cases)
        cases.append({"id": k, "specimen": SPECIMENS[(k * 3 + int(rng.integers(0, 8))) % 8],
                      "form": form, "size": size, "noise": noise, "rho": rho,
                      "seed": int(seed) * 100003 + 7919 * k + 1})

    for form, sizes, reps in _PLAN:
        for size in sizes:
            for j in range(reps):
                add(form, size, _NOISES[(len(cases) + j) % 3], 0.0)
    for j in range(12):
        add("none", None, _NOISES[j % 3], _RHOS[j % 3])
    for form, size in (("updraft", 0.15), ("roll_offset", math.radians(1.5)),
                       ("added_mass", 0.3), ("lev_toolbox", 1.25), ("updraft", 0.08),
                       ("roll_offset", math.radians(0.8)), ("tip_loss", 0.12),
                       ("stall_cap", 4.0), ("pitch_damping", 10.0),
                       ("theta_bias", math.radians(2.0))):
        add(form, size, 0.02, _RHOS[len(cases) % 3])
    # added in session 5, after the rest so the earlier cases keep their ids and seeds:
    # roll offsets large enough to see past f and C_D0 (alone and under added mass), so
    # the two-effect rate is measured on pairs whose second effect the data can show
    for form, size in _PLAN_LATER:
        for j in range(2 if form == "massroll" else 3):
            add(form, size, _NOISES[(len(cases) + j) % 3], 0.0)
    return cases


# --------------------------------------------------------------------------
# the distribution of the signal to noise by form and size
# --------------------------------------------------------------------------
def _size_label(form, size):
    """A readable size: angles in degrees, mass as a fraction of the seed's."""
    deg = {"roll_offset", "theta_bias"}
    if size is None:
        return "-"
    if form == "massroll":
        return f"m_a {size[0]:g} x, psi0 {math.degrees(size[1]):.2g} deg"
    if form == "lev_updraft":
        return f"k {size[0]:g}, w {size[1]:g} m/s"
    if form in deg:
        return f"{math.degrees(size):.2g} deg"
    label = {"updraft": "{} m/s", "v0_bias": "{} m/s", "added_mass": "{} x seed mass",
             "pitch_damping": "d {} 1/s", "seed_drag_linquad": "{} x weight at trim",
             "tip_loss": "delta {} R", "stall_cap": "C_L,max {}", "lev_lift_only": "k {}",
             "lev_span": "k(root) {}", "lev_toolbox": "k {}"}.get(form, "{}")
    return label.format(f"{size:g}")


def snr_table(truths) -> list:
    """Rows of the signal to noise by form and size.

    Parameters
    ----------
    truths : iterable of dict
        The ``truth`` of :func:`make_dataset` (or ``truth.json``) of each dataset.

    Returns
    -------
    list of dict
        One row per (form, size), in first-seen order: ``form``, ``size``
        (readable), ``n``, ``snr`` and ``snr_recal`` (lists, one per dataset),
        ``n_detectable`` and, for two-effect forms, ``snr_recal_each``
        (family -> list); ``ar1``: which datasets have AR(1) noise.
    """
    rows = {}
    for tr in truths:
        size = tuple(tr["size"]) if isinstance(tr["size"], list) else tr["size"]
        key = (tr["form"], json.dumps(size))
        row = rows.setdefault(key, {"form": tr["form"], "size": _size_label(tr["form"], size),
                                    "n": 0, "snr": [], "snr_recal": [], "n_detectable": 0,
                                    "ar1": []})
        row["n"] += 1
        row["ar1"].append(bool(tr.get("rho", 0.0) > 0))
        row["snr"].append(tr["snr"])
        row["snr_recal"].append(tr["snr_recal"])
        row["n_detectable"] += bool(tr["detectable"])
        for fam, v in (tr.get("snr_recal_each") or {}).items():
            row.setdefault("snr_recal_each", {}).setdefault(fam, []).append(v)
    return list(rows.values())


def format_snr_table(rows) -> str:
    """:func:`snr_table` rows as text: per form and size, snr and snr_recal of each dataset."""
    def vals(v, ar1):
        if not any(v):
            return f"0 (all {len(v)})"
        return " ".join(f"{x:.2f}" + ("*" if a else "") for x, a in zip(v, ar1))
    lines = [f"{'form':18s} {'size':26s} {'n':>2s} {'det':>3s}  snr | snr_recal "
             f"(detectable: snr_recal >= {DETECTION_LIMIT:g}; * AR(1) noise)"]
    for r in rows:
        ar1 = r.get("ar1") or [False] * r["n"]
        lines.append(f"{r['form']:18s} {r['size']:26s} {r['n']:2d} {r['n_detectable']:3d}  "
                     f"{vals(r['snr'], ar1)} | {vals(r['snr_recal'], ar1)}")
        for fam, v in (r.get("snr_recal_each") or {}).items():
            lines.append(f"{'':18s}   {fam + ' on top of the other':40s} | {vals(v, ar1)}")
    return "\n".join(lines)


if __name__ == "__main__":
    import argparse
    import time

    ap = argparse.ArgumentParser(description="snr and snr_recal of the benchmark's datasets")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    truths = [make_dataset(c)["truth"] for c in benchmark_cases(args.seed)]
    print(format_snr_table(snr_table(truths)))
    print(f"{len(truths)} datasets in {time.perf_counter() - t0:.0f} s")
