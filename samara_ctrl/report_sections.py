"""The report's body: its sections as (title, kind, payload) items, every quantity
with its unit.

Part of :mod:`samara_ctrl.report`, which renders the same items as HTML and
Markdown.  SI units and radians inside; degrees, rev/s and Hz appear here, at
the edge, beside the SI value.  A dimensionless quantity says so with ``–``.
"""

from __future__ import annotations

import math
import re

__all__ = ["sections", "parameter_rows", "criteria_rows", "CRITERION_UNITS",
           "RELATIVE_MARGIN_TEXT", "NA_HOLDS", "entry_unit"]

#: What the "holds" cell of a psi = 0 argument says at psi != 0.
NA_HOLDS = "n/a: derived for ψ = 0; not a stability test at this ψ"

#: The definition of the relative margin column, as printed in the report.
RELATIVE_MARGIN_TEXT = (
    "Each criterion is a signed margin: > 0 where it holds, < 0 where it fails, in the unit of "
    "the quantities it compares (column 'unit'). The relative margin (dimensionless) is the "
    "margin divided by the size of the terms it compares, so that criteria can be compared: "
    "±1 when one sign decides (A21 < 0, A22 < 0, A34 < 0); −(A33 + A44)/(|A33| + |A44|) and "
    "(A33 A44 − A34 A43)/(|A33 A44| + |A34 A43|) for Eq. 36; (bound − C_D0)/bound for the C_D0 "
    "bounds; −max Re λ / max |λ| for the eigenvalue tests; for Routh, the smallest first-column "
    "entry divided by the largest |entry| of its own row. Role: 'stability test' decides "
    "stability at any ψ (the eigenvalues of A_e, the Routh array); 'ψ = 0 argument' is the "
    "paper's Sec. 5 argument on the decoupled A_e* (Eqs. 32–36, 41–44), derived for ψ = 0; "
    "'existence condition' (Eq. 26) is necessary for an equilibrium to exist and says nothing "
    "about its stability.")

# units of the states and their derivatives (theta, theta_dot, phi_dot, v0)
_X = ("rad", "rad/s", "rad/s", "m/s")
_UNITS_A = (("1/s", "–", "–", "rad/m"),
            ("1/s²", "1/s", "1/s", "rad/(m·s)"),
            ("1/s²", "1/s", "1/s", "rad/(m·s)"),
            ("m/(rad·s²)", "m/(rad·s)", "m/(rad·s)", "1/s"))

#: The unit of each criterion's margin.
CRITERION_UNITS = {"eq33_A21": "1/s²", "eq33_A22": "1/s", "eq36_trace": "1/s",
                   "eq36_det": "1/s²", "a34_negative": "rad/(m·s)", "eq26_necessary": "–",
                   "eq44_cd0": "–", "eig_A": "1/s", "eig_A_star_1": "1/s", "eig_A_star_2": "1/s"}

_ROLE_LABEL = {"stability test": "stability test", "psi = 0 argument": "ψ = 0 argument",
               "existence condition": "existence condition"}

#: base parameters: (description, SI unit); the effect parameters come from the registry
_PARAMS = {"mass": ("mass m", "kg"), "radius": ("blade radius R", "m"),
           "chord": ("blade chord w", "m"),
           "f": ("inertia factor f (Eq. 10: I = f m R²/3)", "–"),
           "cd0": ("drag coefficient C_D0 (Eq. 19), nominal", "–"),
           "r0": ("aerodynamic root station r0/R", "– (fraction of R)"),
           "rf": ("aerodynamic tip station rf/R", "– (fraction of R)"),
           "rho": ("air density ρ", "kg/m³"), "g": ("gravity g", "m/s²")}


def _unit_text(u: str) -> str:
    return {"-": "–", "": "–", "m^2": "m²", "kg/m^3": "kg/m³", "m/s^2": "m/s²"}.get(u, u)


def entry_unit(name: str) -> str:
    """The unit of the entry ``A_ij`` of Eq. 29 named ``"A21"`` (``""`` if not such a name).

    Parameters
    ----------
    name : str
        ``"A<i><j>"`` with ``i, j`` in 1..4.

    Returns
    -------
    str
    """
    m = re.fullmatch(r"A([1-4])([1-4])", name)
    return _UNITS_A[int(m[1]) - 1][int(m[2]) - 1] if m else ""


def _criterion_unit(key: str, d: dict) -> str:
    if key != "routh":
        return CRITERION_UNITS.get(key, "?")
    r = d["routh"]
    n = len(r["table"]) - 1
    k = min(range(len(r["first_column"])), key=lambda i: r["first_column"][i])
    return "–" if k == 0 else f"1/s^{k} (row s^{n - k})"


def parameter_rows(prm: dict) -> list:
    """Rows ``[parameter, description, value, unit, at the edge]`` of the parameter table.

    Parameters
    ----------
    prm : dict
        :meth:`SamaraParams.to_dict` (``name`` is left out: it titles the table).

    Returns
    -------
    list of list of str
        One row per parameter; the unit is ``?`` only for a parameter
        neither this module nor the effect registry knows.
    """
    from samara_ctrl.plant.effects import EFFECTS
    known = dict(_PARAMS)
    for e in EFFECTS.values():
        if e.kind == "parameter":
            known.setdefault(e.symbol, (e.description, _unit_text(e.unit)))
    rows = []
    for key, v in prm.items():
        if key == "name":
            continue
        desc, unit = known.get(key, ("", "?"))
        edge = ""
        if unit == "rad":
            edge = f"{math.degrees(v):.4g} deg"
        elif key in ("r0", "rf") and "radius" in prm:
            edge = f"{v * prm['radius']:.4g} m"
        rows.append([key, desc, f"{v:.6g}" if isinstance(v, float) else str(v), unit, edge])
    return rows


def _relative(v: float) -> str:
    """``+0.894``; a small non-zero value in exponent form (``+1.5e-06``), never ``+0.000``."""
    return f"{v:+.2e}" if v != 0 and abs(v) < 5e-4 else f"{v:+.3f}"


def criteria_rows(d: dict) -> list:
    """Rows of the criteria table, a psi = 0 argument at psi != 0 marked :data:`NA_HOLDS`.

    Parameters
    ----------
    d : dict
        The report JSON.

    Returns
    -------
    list of list of str
        ``[criterion, where, statement, role, holds, margin, unit, relative margin]``.
    """
    rows = []
    for k, c in d["criteria"].items():
        holds = ("yes" if c["holds"] else "NO") if c.get("applies", True) else NA_HOLDS
        rows.append([k, c["equation"], c["statement"],
                     _ROLE_LABEL.get(c.get("role", ""), c.get("role", "")), holds,
                     f"{c['margin']:.4g}", _criterion_unit(k, d), _relative(c["relative"])])
    return rows


def _eig_rows(eigs):
    rows = []
    for e in eigs:
        tau = e["time_constant"]
        rows.append([f"{e['real']:.4g} {e['imag']:+.4g}j", f"{e['damping']:.3f}",
                     f"{e['omega_n']:.4g}", f"{e['omega_n'] / (2 * math.pi):.4g}",
                     "∞" if tau is None else f"{tau * 1e3:.1f}"])
    return rows


def _at(psi: float, cd0: float) -> str:
    """The inputs a section was computed at, for its title: ``ψ = 0°, C_D0 = 1.1``."""
    return f"ψ = {math.degrees(psi):.4g}°, C_D0 = {cd0:.4g}"


def _holds(flag, applies=True):
    if not applies:
        return NA_HOLDS
    return "yes" if flag else "NO"


def _fmt(v, digits=4):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _trim_rows(t):
    return [["θ (pitch)", f"{t['theta']:.6g}", "rad", f"{t['theta_deg']:.4f} deg"],
            ["φ̇ (yaw rate)", f"{t['phi_dot']:.6g}", "rad/s", f"{t['phi_dot_rev_s']:.4f} rev/s"],
            ["v0 (vertical velocity)", f"{t['v0']:.5f}", "m/s", ""],
            ["λ = −v0/(φ̇ R) (tip-speed ratio)", f"{t['lambda']:.5f}", "–", ""],
            ["ψ (feathering, input)", f"{t['psi']:.6g}", "rad", f"{t['psi_deg']:.4g} deg"],
            ["C_D0 (input)", f"{t['cd0']:.4g}", "–", ""],
            ["w (updraft, input)", f"{t.get('w', 0.0):.4g}", "m/s", ""],
            ["scaled residual", f"{t['residual']:.1e}", "–", ""]]


def _bounds_section(d, at, psi0_applies):
    b = d["cd0_bounds"]
    hdr = ["bound", "role", "bound value (–)", "C_D0 used (–)", "margin (–)", "holds"]
    arg = "ψ = 0 argument"
    return (f"C_D0 bounds at the equilibrium's own λ = {b['lambda']:.4g} ({at})", "table", (
        hdr,
        [["Eq. 26 (necessary for autorotation)", "existence condition",
          f"{b['eq26']['bound']:.4g}", f"{b['cd0']:.4g}", f"{b['eq26']['margin']:.4g}",
          _holds(b["eq26"]["holds"])],
         ["Eq. 44 (A34 < 0, conservative)", arg, f"{b['eq44']['bound']:.4g}", f"{b['cd0']:.4g}",
          f"{b['eq44']['margin']:.4g}", _holds(b["eq44"]["holds"], psi0_applies)],
         ["Eq. 42 (per station, smallest)", arg, f"{b['eq42']['min_bound']:.4g}",
          f"{b['cd0']:.4g}", f"{b['eq42']['margin']:.4g}",
          f"{b['eq42']['stations_holding']}/{b['eq42']['stations']} stations"
          if psi0_applies else NA_HOLDS]]))


def _controller_sections(d, at):
    S, rows = [], []
    for c in d["controller"].values():
        for ch, m in c["margins"].items():
            if ch == "mimo_disk_margin":
                rows.append([c["name"], "MIMO (both inputs)", "–", "–", "–", "–", "–",
                             f"{m['disk_margin']:.3f}", _fmt(m["disk_gain_margin_db"]),
                             _fmt(m["disk_phase_margin_deg"])])
                continue
            up, down, pm = m["gain_margin_up_db"], m["gain_margin_down_db"], m["phase_margin_deg"]
            rows.append([c["name"], ch, "∞" if up is None else f"{up:.3g}",
                         "∞" if down is None else f"{-down:.3g}",
                         _fmt(m.get("phase_crossover_up_rad_s")),
                         "∞" if pm is None else f"{pm:.3g}", _fmt(m["crossover_rad_s"]),
                         f"{m['disk_margin']:.3f}", _fmt(m["disk_gain_margin_db"]),
                         _fmt(m["disk_phase_margin_deg"])])
    S.append((f"Controllers: LQR loop margins at {at} (broken at the plant input, 50 Hz)",
              "table", (["design", "loop", "GM up (dB)", "GM down (dB below nominal)",
                         "GM-up phase crossover (rad/s)",
                         "PM (deg)", "gain crossover (rad/s)", "disk margin α (–)",
                         "disk GM (dB)", "disk PM (deg)"], rows)))
    S.append(("", "text",
              "Classical margins in python-control's sense (control.stability_margins) on each "
              "channel's loop with the other loops closed: GM up is the gain increase and GM down "
              "the gain reduction (in dB below the nominal gain; report.json's "
              "gain_margin_down_db is the same number negated) the loop tolerates before a "
              "closed-loop pole reaches the unit circle; ∞ (JSON null, with a note starting "
              "'inf') means there is no such crossing: any increase, or any reduction down to "
              "zero, keeps the loop stable. PM is the phase margin at the gain crossover. Two crossings python-control "
              "0.10 gets wrong on a sampled loop are corrected (see each margin's 'corrections' "
              "in report.json): the integrator's pole at z = 1 is not a crossing (python-control "
              "evaluates L at that pole and reports a round-off value as a gain margin), and the "
              "Nyquist frequency π/dt is one when L(−1) < 0. The disk margins are the "
              "balanced (skew 0) ones of control.disk_margins."))
    S.append((f"Controllers: closed-loop poles at {at} (equivalent continuous, 1/s)", "table", (
        ["design", "poles (1/s)"],
        [[c["name"], ", ".join(f"{q['real']:.1f}{q['imag']:+.1f}j"
                               for q in c["closed_loop_poles"])]
         for c in d["controller"].values()])))
    return S


def sections(d: dict) -> list:
    """Report content after the summary card, as (title, kind, payload) items.

    Every section is computed at the report's inputs ``d["inputs"]`` (psi,
    cd0), and the titles of those that depend on them say so.

    Parameters
    ----------
    d : dict
        The report JSON.

    Returns
    -------
    list of tuple
        ``(title, kind, payload)`` with kind ``"text"`` (payload a string),
        ``"table"`` (``(header, rows)``) or ``"figure"`` (a figure name).
    """
    S = []
    if d["status"] != "ok":
        S.append(("No equilibrium", "text", d["error"]))
        S.append((f"Specimen parameters: {d['specimen']}", "table", (
            ["parameter", "description", "value (SI)", "unit", "at the edge"],
            parameter_rows(d["parameters"]))))
        return S
    at = _at(d["inputs"]["psi"], d["inputs"]["cd0"])
    psi0_applies = all(c.get("applies", True) for c in d["criteria"].values())
    S.append(("Stability criteria (signed margins: > 0 holds)", "table", (
        ["criterion", "where", "statement", "role", "holds", "margin", "unit",
         "relative margin (–)"], criteria_rows(d))))
    S.append(("", "text", RELATIVE_MARGIN_TEXT))
    S.append(_bounds_section(d, at, psi0_applies))
    S.append(("Inputs", "text", f"Every section below is computed at {at} "
                                "(the report's psi and cd0 inputs)."))
    S.append((f"Specimen parameters: {d['specimen']}", "table", (
        ["parameter", "description", "value (SI)", "unit", "at the edge"],
        parameter_rows(d["parameters"]))))
    S.append(("Trim (steady autorotation)", "table", (
        ["quantity", "value (SI)", "unit", "at the edge"], _trim_rows(d["trim"]))))
    states = ["theta", "theta_dot", "phi_dot", "v0"]
    S.append(("Units of the entries A_ij of A_e, A_e* and Ā_e (row: d/dt of the state; column: "
              "the state)", "table", ([""] + [f"{s} ({u})" for s, u in zip(states, _X)],
                                      [[states[i]] + list(row) for i, row in enumerate(_UNITS_A)])))
    for key, title in (("A", "A_e (Eq. 29, exact AD Jacobian)"), ("A_star", "A_e* (Eq. 31)"),
                       ("A_bar", "Ā_e (Eq. 31)")):
        S.append((title + " (SI; units in the table above)", "table", (
            [""] + states, [[states[i]] + [f"{v:.5g}" for v in row]
                            for i, row in enumerate(d[key])])))
    for key, title in (("eig_A", "Eigenvalues of A_e"), ("eig_A_star", "Eigenvalues of A_e*"),
                       ("eig_A_bar", "Eigenvalues of Ā_e"),
                       ("eig_A_star_1", "Eigenvalues of A*_e,1 (pitch block, Eq. 32)"),
                       ("eig_A_star_2", "Eigenvalues of A*_e,2 (yaw-heave block, Eq. 35)")):
        S.append((title, "table", (["eigenvalue (1/s)", "damping ratio ζ (–)", "ω_n (rad/s)",
                                    "ω_n/2π (Hz)", "time constant (ms)"], _eig_rows(d[key]))))
    dom = d["dominant_eigenvalue"]
    S.append(("Rise time (Sec. 5)", "text",
              f"Dominant eigenvalue {dom['real']:.4g} {dom['imag']:+.4g}j 1/s; rise time ≈ "
              f"1.8/ω_n = 1.8/({dom['omega_n']:.4g} rad/s) = {d['rise_time']:.3f} s "
              f"(the paper: about −9 1/s and 0.2 s for Norberg)."))
    cp = d["charpoly"]
    S.append(("Characteristic polynomial (Eq. 30)", "table", (
        ["coefficient", "s⁴ (–)", "s³ (1/s)", "s² (1/s²)", "s¹ (1/s³)", "s⁰ (1/s⁴)"],
        [["from the matrix"] + [f"{v:.6g}" for v in cp["matrix"]],
         ["Eq. 30 closed form"] + [f"{v:.6g}" for v in cp["eq30"]]])))
    r = d["routh"]
    n = len(r["table"]) - 1
    width = max(len(row) for row in r["table"])
    S.append(("Routh–Hurwitz array", "table", (
        ["row"] + [f"col {j + 1}" for j in range(width)] + ["sign", "units (col 1, col 2, …)"],
        [[f"s^{n - i}"] + [f"{v:.5g}" for v in row] + [""] * (width - len(row))
         + ["+" if r["signs"][i] > 0 else ("−" if r["signs"][i] < 0 else "0"),
            ", ".join("–" if i + 2 * j == 0 else f"1/s^{i + 2 * j}" for j in range(len(row)))]
         for i, row in enumerate(r["table"])])))
    S.append(("Routh verdict", "text", r["verdict"] + (
        " Special cases: " + "; ".join(r["special_cases"]) if r.get("special_cases") else "")))
    b = d["cd0_bounds"]
    S.append(("Eq. 42 per blade station" + ("" if psi0_applies else " (derived for ψ = 0)"),
              "table", (["χ = r/R (–)"] + [f"{c:.3f}" for c in b["eq42"]["chi"]],
                        [["bound (–)"] + [f"{v:.3f}" for v in b["eq42"]["bound"]]])))
    ap = d["appendix_check"]
    if ap.get("entries"):
        S.append(("Appendix A1–A12 against the exact Jacobian", "table", (
            ["entry", "unit", "printed", "exact (AD)", "rel. error printed (–)", "corrected",
             "erratum"],
            [[e["name"], entry_unit(e["name"]), f"{e['printed']:.6g}", f"{e['ad']:.6g}",
              f"{e['rel_error_printed']:.1e}", f"{e['corrected']:.6g}",
              "ERRATUM" if e["is_erratum"] else ""] for e in ap["entries"]])))
    else:
        S.append(("Appendix A1–A12", "text", ap.get("reason", "not available")))
    sw = d["fig10_sweep"]["summary"]
    S.append((f"Fig. 10 sweep at {at}: which substitute approximates A_e better?", "table", (
        ["matrix", "largest eigenvalue distance (1/s)", "largest relative (–)",
         "median relative (–)"],
        [["A_e*", f"{sw['A_star']['max_distance']:.3g}", f"{sw['A_star']['max_relative']:.3f}",
          f"{sw['A_star']['median_relative']:.3f}"],
         ["Ā_e", f"{sw['A_bar']['max_distance']:.3g}", f"{sw['A_bar']['max_relative']:.3f}",
          f"{sw['A_bar']['median_relative']:.3f}"]])))
    S.append(("", "text", f"A_e* is closer than Ā_e at {100 * sw['fraction_A_star_better']:.0f}% of the "
                          f"{4 * d['fig10_sweep']['points']} sweep points (±30% in m, R, f, C_D0, "
                          f"about {at})."))
    if d.get("controller"):
        S.extend(_controller_sections(d, at))
    S.append((f"Fig. 10: eigenvalues under ±30% perturbations about {at}", "figure", "fig10"))
    S.append((f"Figs. 5–6: steady state over the feathering angle ψ at C_D0 = "
              f"{d['inputs']['cd0']:.4g}", "figure", "psi"))
    S.append((f"Transient from rest (Figs. 7–8) at {at}", "figure", "transient"))
    return S
