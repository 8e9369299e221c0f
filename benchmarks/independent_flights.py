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
theta_bias        out_of_library       measured theta = theta + b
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
``partially explained``, ``unexplained``), and ``snr`` (the effect's
per-sample signature over the noise, the largest channel's
``RMS(y_effect - y_none) / sigma``) with ``detectable`` (``snr >= 1``;
below it ``none`` is also an acceptable answer).

The same seed gives the same datasets (``numpy.random.default_rng``).
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["N_NODES", "CHANNELS", "FORMS", "FAMILY", "rhs", "simulate_states", "make_dataset",
           "benchmark_cases", "write_dataset", "ar1_noise", "trim_sink_speed",
           "CASE2_X0", "SPECIMENS"]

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
    "pitch_damping": "out_of_library", "theta_bias": "out_of_library",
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
        ``(theta, theta_dot, phi_dot, v0)``.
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
    """
    eff = eff or {}
    if r is None:
        r, h = _nodes(p)
    theta, theta_dot, phi_dot, v0 = x
    psi = psi + eff.get("psi0", 0.0)
    cd0 = p["cd0"] if cd0 is None else cd0
    v = v0 - eff.get("w", 0.0)
    R = p["radius"]
    cth, sth = math.cos(theta), math.sin(theta)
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
    fy = h * dfy.sum()
    fz = h * dfz.sum()
    mz = h * (r * dfy).sum()
    my = -h * (r * dfz).sum()
    m = p["mass"]
    inertia = p["f"] * m * R * R / 3.0
    cps, sps = math.cos(psi), math.sin(psi)
    # Eq. 11 as a 2x2 linear system A [theta_ddot, phi_ddot] = c, Cramer's rule
    a11, a12 = cps, -cth * sps
    a21, a22 = sps, cth * cps
    c1 = -my / inertia - phi_dot**2 * sth * cth * cps - 2.0 * phi_dot * theta_dot * sth * sps
    c2 = mz / inertia - phi_dot**2 * sth * cth * sps + 2.0 * phi_dot * theta_dot * sth * cps
    det = a11 * a22 - a12 * a21
    theta_ddot = (c1 * a22 - a12 * c2) / det
    phi_ddot = (a11 * c2 - a21 * c1) / det
    theta_ddot -= eff.get("pitch_d", 0.0) * theta_dot
    seed = -(eff.get("b1", 0.0) * v + eff.get("b2", 0.0) * v * abs(v))
    v0_dot = (-m * p["g"] + cth * (fy * sps + fz * cps) + seed) / (m + eff.get("m_a", 0.0))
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
    for x0 in _release_states(rng):
        clean = simulate_states(name, t, x0, eff=eff)
        base = simulate_states(name, t, x0) if (eff or bias) else clean
        chans, clean_meas = {}, {}
        for i, c in enumerate(CHANNELS):
            y = clean[i] + bias.get(c, 0.0)
            sigma = noise * max(float(np.sqrt(np.mean(y * y))), 1e-9)
            e = (ar1_noise(rng, t.size, sigma, rho) if rho > 0
                 else sigma * rng.standard_normal(t.size))
            chans[c] = y + e
            clean_meas[c] = y
            d = y - base[i]
            snr = max(snr, float(np.sqrt(np.mean(d * d))) / sigma)
        flights.append({"t": t, "channels": chans, "clean": clean_meas,
                        "x0": [float(v) for v in x0]})
    fam = FAMILY[form]
    truth = {
        "id": case["id"], "specimen": name, "form": form, "family": fam,
        "size": list(size) if isinstance(size, tuple) else size,
        "noise": noise, "noise_kind": f"AR(1) rho={rho:g}" if rho > 0 else "white",
        "rho": rho, "seed": case["seed"],
        "expected_verdicts": _expected(form),
        "snr": snr, "detectable": bool(snr >= 1.0) if form != "none" else None,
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
_NOISES = (0.01, 0.02, 0.03)
_RHOS = (0.8, 0.9, 0.95)


def benchmark_cases(seed: int = 0) -> list:
    """The benchmark's case list (>= 150 cases; deterministic in ``seed``).

    Each case: ``id``, ``specimen``, ``form``, ``size``, ``noise``, ``rho``
    (0 for white noise), ``seed``.  White-noise ``none`` cases and AR(1)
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
    return cases
