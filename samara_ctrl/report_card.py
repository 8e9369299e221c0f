"""The report's summary card: the answer on the first screen.

Part of :mod:`samara_ctrl.report`.  :func:`summary_card` reads the report
JSON and returns the verdict and the few lines that decide it: the
specimen and operating point, the dominant eigenvalue (damping, time
constant), the margins that decide the verdict with their units, the C_D0
bound that binds, and the status of the paper's psi = 0 argument.  The
verdict is always the eigenvalues of ``A_e``; at psi != 0 the paper's
psi = 0 criteria (Eqs. 32-36, 41-44) are named as not being a stability test
there.  :func:`card_html` and :func:`card_markdown` render it.
"""

from __future__ import annotations

import html
import math

__all__ = ["summary_card", "card_html", "card_markdown", "CARD_CSS"]

#: Styles of the card (the border colour is what the screenshot test looks for).
CARD_CSS = """.card{border:3px solid #1f4e79;border-radius:8px;padding:.6em 1.1em;margin:.6em 0 1.4em;
background:#f5f9fd}.card .verdict{font-size:1.5em;font-weight:bold;margin:.2em 0 .4em}
.card .verdict .ok,.card .verdict .bad{padding:0 .35em;border-radius:4px;color:#fff}
.card .verdict .ok{background:#2e7d32}.card .verdict .bad{background:#b00020}
.card table{margin:.2em 0 .4em;border:none}.card td,.card th{border:none;border-bottom:1px solid #dde;
text-align:left;font-size:14px;padding:3px 10px 3px 0;vertical-align:top}
.card th{background:none;white-space:nowrap;width:13em}.card .warn{color:#8a4b00;font-weight:bold}
.card .basis{margin:.2em 0}.na{color:#666;font-style:italic}"""


def _c(re, im):
    return f"{re:.4g} {'+' if im >= 0 else '−'} {abs(im):.4g}j"


def _binding_bound(d: dict, psi0_applies: bool) -> str:
    """The tightest C_D0 bound that applies, and the paper's tighter ones that do not."""
    b = d["cd0_bounds"]
    cd0 = b["cd0"]
    e26 = (f"Eq. 26 (necessary for an equilibrium; existence condition): C_D0 = {cd0:.4g} < "
           f"{b['eq26']['bound']:.4g} (–), margin {b['eq26']['margin']:+.4g} (–), "
           f"{'holds' if b['eq26']['holds'] else 'FAILS'}")
    tight = min((b["eq44"]["bound"], "Eq. 44 (A34 < 0 at every station; ψ = 0 argument)"),
                (b["eq42"]["min_bound"], "Eq. 42 (smallest station bound; ψ = 0 argument)"))
    if not psi0_applies:
        return (f"{e26}; the paper's {tight[1].split(' (')[0]} bound C_D0 ≤ {tight[0]:.4g} is "
                f"derived for ψ = 0; not a stability test at this ψ")
    if b["eq26"]["bound"] <= tight[0]:
        return e26
    ok = cd0 <= tight[0]
    return (f"{tight[1]}: C_D0 = {cd0:.4g} ≤ {tight[0]:.4g} (–), margin {tight[0] - cd0:+.4g} "
            f"(–), {'holds' if ok else 'FAILS'}; existence bound Eq. 26: C_D0 < "
            f"{b['eq26']['bound']:.4g}, margin {b['eq26']['margin']:+.4g}")


def summary_card(d: dict) -> dict:
    """The summary card of a report: verdict, basis and the lines that decide it.

    Parameters
    ----------
    d : dict
        The report JSON (:func:`samara_ctrl.report.build_report`'s ``json``).

    Returns
    -------
    dict
        ``verdict`` (``"STABLE"``, ``"UNSTABLE"`` or ``"NO EQUILIBRIUM"``),
        ``ok`` (bool), ``basis`` (the sentence saying what decides it),
        ``rows`` (list of ``(label, text)``, every quantity with its unit) and
        ``warnings`` (list of str: criteria that must not be read as
        stability evidence here, or that disagree with the eigenvalues).
    """
    inp = d["inputs"]
    psi_deg = inp.get("psi_deg", math.degrees(inp["psi"]))
    point = f"ψ = {psi_deg:.4g}° ({inp['psi']:.4g} rad), C_D0 = {inp['cd0']:.4g} (–)"
    prm = d["parameters"]
    spec = (f"{d['specimen']}: m = {prm['mass']:.4g} kg, R = {prm['radius']:.4g} m, "
            f"chord = {prm['chord']:.4g} m, f = {prm['f']:.4g} (–)")
    if d["status"] != "ok":
        return {"verdict": "NO EQUILIBRIUM", "ok": False, "basis": d["error"],
                "rows": [("Specimen", spec), ("Inputs", point)], "warnings": []}
    t, dom, crit = d["trim"], d["dominant_eigenvalue"], d["criteria"]
    stable = bool(d["stable"])
    tau = dom["time_constant"]
    psi0 = [c for c in crit.values() if c.get("role") == "psi = 0 argument"]
    psi0_applies = all(c.get("applies", True) for c in psi0)
    r = d["routh"]
    rows = [
        ("Specimen", spec),
        ("Operating point", f"{point}, w = {t.get('w', 0.0):.4g} m/s → trim θ = "
                            f"{t['theta_deg']:.4g}° ({t['theta']:.4g} rad), φ̇ = "
                            f"{t['phi_dot_rev_s']:.4g} rev/s ({t['phi_dot']:.4g} rad/s), v0 = "
                            f"{t['v0']:.4g} m/s, λ = {t['lambda']:.4g} (–)"),
        ("Dominant eigenvalue", f"{_c(dom['real'], dom['imag'])} 1/s: damping ratio ζ = "
                                f"{dom['damping']:.3f} (–), ω_n = {dom['omega_n']:.4g} rad/s "
                                f"({dom['omega_n'] / (2 * math.pi):.4g} Hz), time constant "
                                f"τ = 1/|Re λ| = "
                                + ("∞" if tau is None else f"{tau * 1e3:.4g} ms")
                                + f", rise time 1.8/ω_n = {d['rise_time']:.3g} s"),
        ("Deciding margins", f"stability margin −max Re λ(A_e) = {crit['eig_A']['margin']:+.4g} "
                             f"1/s (> 0: stable; relative {crit['eig_A']['relative']:+.3f}); "
                             f"Routh array of Eq. 30: {r['sign_changes']} sign change(s) in the "
                             f"first column, {r['n_rhp']} root(s) in the right half plane"),
        ("Binding C_D0 bound", _binding_bound(d, psi0_applies)),
    ]
    held = sum(1 for c in psi0 if c["holds"])
    eqs = "Eqs. 32–36, 41–44 on the decoupled A_e*"
    warnings = []
    if psi0_applies:
        rows.append(("ψ = 0 argument", f"{held} of {len(psi0)} criteria hold ({eqs}; the paper's "
                                       f"sufficient conditions, evaluated at ψ = 0)"))
        if held == len(psi0) and not stable:
            warnings.append("All of the paper's ψ = 0 criteria hold, yet A_e is unstable: the "
                            "coupling A_e* drops matters here. The eigenvalues decide.")
        elif held < len(psi0) and stable:
            warnings.append(f"{len(psi0) - held} of the paper's ψ = 0 criteria fail, yet A_e is "
                            f"stable: they are sufficient conditions only. The eigenvalues "
                            f"decide.")
    else:
        rows.append(("ψ = 0 argument", f"not a stability test at ψ = {psi_deg:.4g}°: the "
                                       f"{len(psi0)} criteria of {eqs} are derived for ψ = 0 "
                                       f"and are marked n/a below"))
        warnings.append(f"At ψ = {psi_deg:.4g}° the paper's ψ = 0 criteria (Eqs. 33, 36, 41–44) "
                        f"are not a stability test, whatever their margins; only the "
                        f"eigenvalues of A_e (and the Routh array) are.")
    basis = ("all have negative real parts" if stable
             else "at least one has a non-negative real part")
    return {"verdict": "STABLE" if stable else "UNSTABLE", "ok": stable,
            "basis": f"Decided by the eigenvalues of A_e (Eq. 29, exact AD Jacobian) at this "
                     f"operating point: {basis}.", "rows": rows, "warnings": warnings}


def card_html(card: dict) -> str:
    """The card as an HTML ``<section id='summary-card'>``.

    Parameters
    ----------
    card : dict
        From :func:`summary_card`.

    Returns
    -------
    str
    """
    cls = "ok" if card["ok"] else "bad"
    parts = ["<section id='summary-card' class='card' aria-label='summary'>",
             f"<div class='verdict'>Verdict: <span class='{cls}'>{card['verdict']}</span>"
             f"</div>", f"<p class='basis'>{html.escape(card['basis'])}</p>"]
    parts += [f"<p class='warn'>⚠ {html.escape(w)}</p>" for w in card["warnings"]]
    parts.append("<table>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>"
                                     for k, v in card["rows"]) + "</table></section>")
    return "\n".join(parts)


def card_markdown(card: dict) -> list:
    """The card as Markdown lines (a two-column table under the verdict).

    Parameters
    ----------
    card : dict
        From :func:`summary_card`.

    Returns
    -------
    list of str
    """
    lines = [f"**Verdict: {card['verdict']}** — {card['basis']}", ""]
    lines += [f"> ⚠ {w}" for w in card["warnings"]]
    if card["warnings"]:
        lines.append("")
    lines += ["| summary | |", "|---|---|"]
    lines += [f"| {k} | {v.replace('|', chr(92) + '|')} |" for k, v in card["rows"]]
    return lines + [""]
