"""The next experiment: the flight that best tells the top hypotheses apart (issue #10, item 6).

When discovery cannot name an effect, :func:`suggest_experiment` proposes the
flight (release state, ``psi``, C_D0 setting, duration, channels) that
maximises the predicted separation of the hypotheses relative to the noise.
Each hypothesis refits a new flight (its ``f``, ``C_D0``, effect symbols and
six initial states): with ``d = (y_A - y_B) / sigma`` per channel and sample
and ``J_B`` the weighted sensitivity columns of ``B``
(:func:`~samara_ctrl.plant.simulation.sensitivity_integrator`; a sensor bias
or an initial ``phi`` or ``z`` is a constant column on its channel), the chi2
separation is ``|(I - P_B) d|^2``, the smaller of that and its mirror image,
and the smallest over the pairs.  Every candidate is screened so; the best
:data:`REFINE_TOP` per channel set and the reference flight (first release, psi
and factor nearest 0 and 1) get Gauss-Newton refits, as the projection leaves a
second-order residual (an updraft and a ``v0`` bias, equivalent on theta,
theta_dot, phi_dot and v0, screen at chi2 ~ 10-100 and refine to < 1e-6).

Candidates: :data:`RELEASE_STATES` x ``psi`` at the ends and middle of
``psi_range`` x C_D0 factors (on each hypothesis's fitted C_D0), on the
current channels or those plus one.  chi2 never drops when samples or
channels are added: the longest duration wins, and an extra channel must
multiply the best chi2 by :data:`EXTRA_CHANNEL_GAIN`.  A channel without a
``noise`` entry (``z``, say) gets :data:`DEFAULT_RELATIVE_NOISE` of its RMS over
:data:`REFERENCE_DURATION_S` from case 2 (mean over the hypotheses).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from samara_ctrl.errors import SamaraError
from samara_ctrl.plant import DEFAULT_NODES, INPUTS, PARAM_NAMES, STATES_WITH_POSITION
from samara_ctrl.plant.effects import EFFECTS
from samara_ctrl.plant.sensitivity import sensitivity_integrator
from samara_ctrl.plant.simulation import UP_NAMES, integrator
from samara_ctrl.results import JSONResult, jsonable

from .problem import DiscoveryError
from .threads import single_blas_thread

__all__ = ["ExperimentSuggestion", "suggest_experiment", "RELEASE_STATES", "DEFAULT_MEASURED",
           "DEFAULT_RATE_HZ", "DEFAULT_RELATIVE_NOISE", "REFERENCE_DURATION_S",
           "EXTRA_CHANNEL_GAIN", "GN_STEPS", "REFINE_TOP"]

_REV = 2.0 * math.pi
#: Release states ``(theta, theta_dot, phi_dot, v0)`` (rad, rad/s, rad/s, m/s) of the
#: candidate flights: the paper's case 2 (the reference) and slow/fast spin and sink.
RELEASE_STATES = {
    "case 2": (math.radians(45.0), 0.175, 4.0 * _REV, -0.4),
    "slow spin, no sink": (math.radians(10.0), 0.0, 2.0 * _REV, 0.0),
    "fast spin, fast sink": (math.radians(10.0), 0.0, 20.0 * _REV, -1.5),
    "flat, fast sink": (0.0, 0.0, 6.0 * _REV, -1.2),
}
#: Channels measured by default, and the sample rate (Hz, the synthetic flights').
DEFAULT_MEASURED, DEFAULT_RATE_HZ = ("theta", "phi_dot", "v0"), 100.0
#: Sigma of a channel without a ``noise`` entry, relative to its RMS over a reference
#: flight of ``REFERENCE_DURATION_S`` (s).
DEFAULT_RELATIVE_NOISE, REFERENCE_DURATION_S = 0.01, 3.0
#: An extra channel must multiply the best chi2 by EXTRA_CHANNEL_GAIN; the REFINE_TOP best
#: screened flights per channel set (1 per extra channel for 3+ hypotheses) are refined.
EXTRA_CHANNEL_GAIN, REFINE_TOP = 2.0, 2
#: Most Gauss-Newton steps of a refit; it stops earlier when a step keeps more than
#: ``GN_STALL`` of the chi2 or the chi2 is below ``CHI2_FLOOR`` (equivalent hypotheses).
GN_STEPS, GN_STALL, CHI2_FLOOR = 6, 0.5, 1e-6
_RANK_TOL = 1e-9
_X0_SENS = (0, 1, 2, 3)       # the dynamics do not depend on phi, z: constant columns
_IDX = {c: i for i, c in enumerate(STATES_WITH_POSITION)}
_SYMBOLS = ("f", "cd0") + tuple(e.symbol for e in EFFECTS.values())


#: A parsed hypothesis: its fitted entries of ``[u; p]``, that vector, its sensor biases.
_Hyp = namedtuple("_Hyp", "name fit up biases")


def _up(h, psi, factor):
    """``[u; p]`` of hypothesis ``h`` on a flight at ``psi`` with C_D0 x ``factor``."""
    return np.concatenate([[psi, factor * h.up[1]], h.up[2:]])


def _number(what, value, positive=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DiscoveryError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (positive and v <= 0):
        raise DiscoveryError(f"{what} must be {'> 0' if positive else 'finite'}, got {value!r}")
    return v


def _numbers(what, values, positive=False):
    try:
        return tuple(_number(what, v, positive) for v in values)
    except TypeError:
        raise DiscoveryError(f"{what} must be a sequence of numbers, got {values!r}") from None


def _hypotheses(base, hypotheses):
    seq = isinstance(hypotheses, (list, tuple))
    if not seq or len(hypotheses) < 2:
        raise DiscoveryError(f"hypotheses: need at least 2 to tell apart, got "
                             f"{len(hypotheses) if seq else repr(hypotheses)}")
    out = []
    for k, h in enumerate(hypotheses):
        if not (isinstance(h, dict) and isinstance(h.get("name"), str) and h["name"]
                and isinstance(h.get("values"), dict)):
            raise DiscoveryError(f"hypothesis {k} must be a dict with a non-empty 'name' and a "
                                 f"'values' dict {{symbol: value}}, got {h!r}")
        name, bad = h["name"], [s for s in h["values"] if s not in _SYMBOLS]
        if bad:
            raise DiscoveryError(f"hypothesis {name!r}: unknown symbol(s) {bad}; the fitted "
                                 f"symbols are {', '.join(_SYMBOLS)}")
        vals = {s: _number(f"hypothesis {name!r}: {s!r}", v) for s, v in h["values"].items()}
        cd0 = _number(f"hypothesis {name!r}: 'cd0'", vals.get("cd0", base.cd0), positive=True)
        try:
            p = base.replace(**{s: v for s, v in vals.items() if s in PARAM_NAMES})
        except SamaraError as exc:
            raise DiscoveryError(f"hypothesis {name!r}: {exc}") from None
        u = {"psi": 0.0, **{e.symbol: e.neutral for e in EFFECTS.values() if e.kind == "input"},
             **{s: v for s, v in vals.items() if s in INPUTS}, "cd0": cd0}
        fit = ("f", "cd0") + tuple(e.symbol for e in EFFECTS.values()
                                   if e.symbol in vals and e.symbol in UP_NAMES)
        biases = {e.channel: vals[e.symbol] for e in EFFECTS.values()
                  if e.kind == "sensor" and e.symbol in vals}
        out.append(_Hyp(name, fit, np.concatenate([[u[n] for n in INPUTS], p.vector()]), biases))
    dup = sorted({h.name for h in out if [g.name for g in out].count(h.name) > 1})
    if dup:
        raise DiscoveryError(f"hypotheses: names must differ, {dup} appear more than once")
    return sorted(out, key=lambda h: h.name)      # the order given does not matter


def _channels(what, chans, default):
    chans = default if chans is None else ((chans,) if isinstance(chans, str) else tuple(chans))
    bad = [c for c in chans if c not in STATES_WITH_POSITION]
    if bad or not chans:
        raise DiscoveryError(f"{what}: {'unknown channel(s) ' + str(bad) if bad else 'empty'}; "
                             f"channels are {', '.join(STATES_WITH_POSITION)}")
    return tuple(c for c in STATES_WITH_POSITION if c in chans)


def _grid(duration, rate_hz):
    return tuple(k / rate_hz for k in range(int(math.floor(duration * rate_hz + 1e-9)) + 1))


def _simulate(h, up, x0, grid, n_nodes):
    """``(X, S)`` of hypothesis ``h`` (``S`` as ``(6, ncol, N)``), or None if it fails."""
    F = sensitivity_integrator(grid, h.fit, _X0_SENS, n_nodes=n_nodes, with_position=True)
    try:
        X, S = F(np.asarray(x0, float), up)
    except RuntimeError:
        return None
    X = np.asarray(X)
    if not np.all(np.isfinite(X)) or np.any(np.abs(X[0]) >= math.pi / 2):
        return None
    return X, np.asarray(S).reshape(len(h.fit) + len(_X0_SENS), X.shape[0], -1).transpose(1, 0, 2)


def _stack(h, sim, biases, chans, sigma):
    """Noise-weighted predicted samples and sensitivity columns (fit, x0, biases)."""
    X, S = sim
    y = np.concatenate([(X[_IDX[c]] + biases.get(c, 0.0)) / sigma[c] for c in chans])
    J = [np.concatenate([S[_IDX[c]].T / sigma[c] for c in chans])]
    for b in STATES_WITH_POSITION[len(_X0_SENS):] + tuple(h.biases):
        J.append(np.concatenate([np.full((X.shape[1], 1), 1.0 / sigma[c] if c == b else 0.0)
                                 for c in chans]))
    return y, np.hstack(J)


def _normed(J):
    norms = np.linalg.norm(J, axis=0)
    norms[norms <= 1e-300] = 1.0
    return J / norms, norms


class _Flights:
    """Simulations of the candidate flights ``(release, psi, factor)`` and their separations."""

    def __init__(self, hyps, sigma, grid, n_nodes):
        self.hyps, self.sigma, self.grid, self.n_nodes, self.sims = hyps, sigma, grid, n_nodes, {}

    def sim(self, flight):
        if flight not in self.sims:
            x0 = np.array(RELEASE_STATES[flight[0]] + (0.0, 0.0))
            self.sims[flight] = [_simulate(h, _up(h, *flight[1:]), x0, self.grid,
                                           self.n_nodes) for h in self.hyps]
        return None if any(s is None for s in self.sims[flight]) else self.sims[flight]

    def screen(self, flight, chans):
        """Smallest pairwise separation by the linear projection (None if a run fails)."""
        sims = self.sim(flight)
        if sims is None:
            return None
        st = [_stack(h, s, h.biases, chans, self.sigma) for h, s in zip(self.hyps, sims)]
        Q = [(U[:, s > _RANK_TOL * max(s[0], 1e-300)]) for _, J in st
             for U, s, _ in [np.linalg.svd(_normed(J)[0], full_matrices=False)]]
        m = len(self.hyps)
        res = [d - q @ (q.T @ d) for i in range(m) for j in range(i + 1, m)
               for d in [st[i][0] - st[j][0]] for q in (Q[i], Q[j])]
        return min(float(r @ r) for r in res)

    def mimic(self, target, h, flight, chans, sim):
        """chi2 left when ``h`` refits its values and initial states to ``target`` (G-N)."""
        up0, idx = _up(h, *flight[1:]), [UP_NAMES.index(s) for s in h.fit]
        k, bch, nx = len(idx), list(h.biases), len(STATES_WITH_POSITION)
        th = np.concatenate([up0[idx], RELEASE_STATES[flight[0]], (0.0, 0.0),
                             [h.biases[c] for c in bch]])
        y, J = _stack(h, sim, h.biases, chans, self.sigma)
        r = target - y
        cost = float(r @ r)
        for _ in range(GN_STEPS):
            if cost < CHI2_FLOOR:
                break
            Jn, norms = _normed(J)
            delta = np.linalg.lstsq(Jn, r, rcond=_RANK_TOL)[0] / norms
            step, before = 1.0, cost
            for _ in range(4):                    # step halving
                trial, up = th + step * delta, up0.copy()
                up[idx] = trial[:k]
                sim = _simulate(h, up, trial[k:k + nx], self.grid, self.n_nodes)
                if sim is not None:
                    y, Jt = _stack(h, sim, dict(zip(bch, trial[k + nx:])), chans, self.sigma)
                    if float((target - y) @ (target - y)) < cost:
                        th, J, r = trial, Jt, target - y
                        cost = float(r @ r)
                        break
                step *= 0.5
            if cost > GN_STALL * before:          # converged to a non-zero residual, or stuck
                break
        return cost

    def refine(self, flight, chans):
        """``(smallest chi2, pairwise list of dicts)`` after the nonlinear refits, or None."""
        sims = self.sim(flight)
        if sims is None:
            return None
        ys = [_stack(h, s, h.biases, chans, self.sigma)[0] for h, s in zip(self.hyps, sims)]
        out, m, n = [], len(self.hyps), len(self.grid) * len(chans)
        for i, j in ((i, j) for i in range(m) for j in range(i + 1, m)):
            ba = self.mimic(ys[i], self.hyps[j], flight, chans, sims[j])
            ab = self.mimic(ys[j], self.hyps[i], flight, chans, sims[i])
            out.append({"a": self.hyps[i].name, "b": self.hyps[j].name,
                        "separation_chi2": min(ab, ba),
                        "separation_rms": math.sqrt(min(ab, ba) / n),
                        "chi2_b_refitted_to_a": ba, "chi2_a_refitted_to_b": ab})
        return min(p["separation_chi2"] for p in out), out


def _sigma(hyps, noise, measured, n_nodes, rate_hz):
    """Per-channel sigma: ``noise``, else 1 % of the RMS over the reference flight."""
    if not isinstance(noise, dict):
        raise DiscoveryError(f"noise must be a dict {{channel: sigma}}, got {noise!r}")
    _channels("noise", tuple(noise) or measured, ())
    missing = [c for c in measured if c not in noise]
    if missing:
        raise DiscoveryError(f"noise: no sigma for the measured channel(s) {missing}")
    sigma = {c: _number(f"noise (sigma) of channel {c!r}", s, True) for c, s in noise.items()}
    rest = [c for c in STATES_WITH_POSITION if c not in sigma]
    if rest:
        F = integrator(_grid(REFERENCE_DURATION_S, rate_hz), n_nodes=n_nodes, with_position=True)
        x0 = RELEASE_STATES["case 2"] + (0.0, 0.0)
        rms = np.mean([np.sqrt(np.mean(np.asarray(F(x0, _up(h, 0.0, 1.0))[0]) ** 2, axis=1))
                       for h in hyps], axis=0)
        sigma.update({c: max(DEFAULT_RELATIVE_NOISE * float(rms[_IDX[c]]), 1e-9) for c in rest})
    return sigma


@dataclass
class ExperimentSuggestion(JSONResult):
    """The proposed next flight (see :func:`suggest_experiment`).

    Attributes
    ----------
    release_state : dict
        ``name``, ``theta``, ``theta_dot``, ``phi_dot``, ``v0`` (SI),
        ``theta_deg``, ``theta_dot_deg_s``, ``phi_dot_rev_s``.
    psi : float
        Feathering angle (rad); ``psi_deg`` is in the JSON.
    cd0, cd0_factor : float
        C_D0 setting: ``cd0_factor`` (on each hypothesis's fitted C_D0) x the
        specimen's nominal C_D0, and the factor.
    duration_s, rate_hz : float
        Length of the flight (s) and the sample rate assumed (Hz).
    channels, extra_channel : list of str, str or None
        Channels to measure, and the one added to the current ones (or None).
    separation_chi2, separation_rms : float
        Smallest pairwise chi2 after the refits, and ``sqrt(chi2 / samples)``.
    pairwise : list of dict
        Per pair ``a``, ``b``: ``separation_chi2``, ``separation_rms`` and the
        chi2 of each refitted to the other.
    baseline_separation : float
        chi2 of the same flight on the current channels only.
    ranking : list of dict
        Up to 5 alternatives (``release``, ``psi_deg``, ``cd0_factor``,
        ``duration_s``, ``channels``, ``separation_chi2``), best first.
    noise : dict
        The sigma used per channel (SI; defaults filled in).
    text : str
        The suggestion in one sentence.
    """

    release_state: dict
    psi: float
    cd0: float
    cd0_factor: float
    duration_s: float
    rate_hz: float
    channels: list
    extra_channel: str | None
    separation_chi2: float
    separation_rms: float
    pairwise: list
    baseline_separation: float
    ranking: list
    noise: dict
    text: str

    def _extra_dict(self) -> dict:
        return {"psi_deg": math.degrees(self.psi)}

    def __str__(self) -> str:
        lines = ["Next experiment: " + self.text]
        lines += [f"  {p['a']} vs {p['b']}: chi2 {p['separation_chi2']:.4g} "
                  f"({p['separation_rms']:.3g} x the noise per sample)" for p in self.pairwise]
        if self.extra_channel:
            lines.append(f"  on the current channels only: chi2 {self.baseline_separation:.4g}")
        lines += [f"  alternative: {r['release']}, psi {r['psi_deg']:.3g} deg, C_D0 x"
                  f"{r['cd0_factor']:g}, {r['duration_s']:g} s, {', '.join(r['channels'])}: "
                  f"chi2 {r['separation_chi2']:.4g}" for r in self.ranking]
        return "\n".join(lines)


def suggest_experiment(base, hypotheses, noise, *, channels=None,
                       psi_range=(-math.radians(10.0), math.radians(10.0)),
                       cd0_factors=(0.5, 1.0, 2.0), durations=(2.0, 3.0, 4.0),
                       n_nodes=DEFAULT_NODES, measured=None, rate_hz=DEFAULT_RATE_HZ,
                       releases=None) -> ExperimentSuggestion:
    """The flight that best tells the hypotheses apart (see the module docstring).

    Parameters
    ----------
    base : SamaraParams
        The specimen.
    hypotheses : list of dict
        At least two ``{"name": str, "values": {symbol: value}}``: each one's
        fitted ``f``, ``cd0`` (default the specimen's) and effect symbols
        (model parameters, the input ``w``, sensor biases ``b_v0``...), SI.
    noise : dict
        ``{channel: sigma}``, absolute per-sample noise; every measured
        channel needs one, others default to 1 % of their RMS.
    channels : sequence of str, optional
        Channels a new flight could measure (default all six states); each
        one not in ``measured`` is tried as the one extra channel.
    psi_range : (float, float), optional
        Feathering angles to try (rad): the ends and the middle.
    cd0_factors, durations : sequence of float, optional
        C_D0 settings (factors on the fitted C_D0); flight lengths allowed (s).
    n_nodes : int, optional
        Quadrature nodes of the model.
    measured : sequence of str, optional
        Channels measured now (default :data:`DEFAULT_MEASURED`).
    rate_hz : float, optional
        Sample rate of the new flight (Hz).
    releases : sequence of str, optional
        Keys of :data:`RELEASE_STATES` to try (default all).  One release,
        ``psi_range=(psi, psi)``, one factor, one duration and ``channels=
        measured`` evaluate that one flight.

    Returns
    -------
    ExperimentSuggestion

    Raises
    ------
    DiscoveryError
        Fewer than two hypotheses, an unknown symbol, channel or release, a
        non-positive noise, a bad grid, or no flight every hypothesis can fly.
    """
    hyps, rate_hz = _hypotheses(base, hypotheses), _number("rate_hz", rate_hz, positive=True)
    measured = _channels("measured", measured, DEFAULT_MEASURED)
    allowed = _channels("channels", channels, STATES_WITH_POSITION)
    sigma = _sigma(hyps, noise, measured, n_nodes, rate_hz)
    psis = _numbers("psi_range", psi_range)
    factors = _numbers("cd0_factors", cd0_factors, positive=True)
    durs = _numbers("durations", durations, positive=True)
    releases = tuple(RELEASE_STATES) if releases is None else tuple(releases)
    if len(psis) != 2 or not -math.pi / 2 < psis[0] <= psis[1] < math.pi / 2:
        raise DiscoveryError(f"psi_range must be (low, high) in rad, low <= high within +-90 "
                             f"deg, got {psi_range!r}")
    if not factors or not durs or max(durs) * rate_hz < 1:
        raise DiscoveryError(f"need a C_D0 factor and a duration of >= 2 samples at "
                             f"{rate_hz:g} Hz, got {cd0_factors!r}, {durations!r}")
    if not releases or any(r not in RELEASE_STATES for r in releases):
        raise DiscoveryError(f"releases must be among {list(RELEASE_STATES)}, got {releases}")
    psis, d = sorted({psis[0], 0.5 * (psis[0] + psis[1]), psis[1]}), max(durs)
    grid = _grid(d, rate_hz)
    sets = {None: measured, **{c: tuple(x for x in STATES_WITH_POSITION if x in measured + (c,))
                               for c in allowed if c not in measured}}
    fl, refined = _Flights(hyps, sigma, grid, n_nodes), {}

    def refine(key):
        if key not in refined:
            refined[key] = fl.refine(key[0], sets[key[1]])
        return refined[key]

    with single_blas_thread():
        screened = {(fli, e): s for fli in [(r, p, f) for r in releases for p in psis
                                            for f in factors]
                    for e, chans in sets.items() for s in [fl.screen(fli, chans)] if s is not None}
        if not screened:
            raise DiscoveryError("no candidate flight could be simulated for every hypothesis")
        refine(((releases[0], min(psis, key=abs), min(factors, key=lambda f: abs(f - 1.0))),
                None))
        for extra in sets:                # 3+ hypotheses: the top one of an extra set
            for key in sorted((k for k in screened if k[1] == extra), key=lambda k: -screened[k])[
                    :REFINE_TOP if extra is None or len(hyps) < 3 else 1]:
                refine(key)
        ok = {k: v for k, v in refined.items() if v is not None}
        best = {e: max((k for k in ok if k[1] == e), key=lambda k: ok[k][0], default=None)
                for e in sets}
        choice = best[None] or max(ok, key=lambda k: ok[k][0])
        s0 = ok[choice][0] if best[None] else 0.0
        for key in (k for k in best.values() if k is not None and k[1] is not None):
            if ok[key][0] >= max(EXTRA_CHANNEL_GAIN * s0, s0 + 1.0) and (
                    choice[1] is None or ok[key][0] > ok[choice][0]):
                choice = key
        (rname, psi, factor), extra = choice
        sep, pairwise = ok[choice]
        base_sep = sep if extra is None else (refine((choice[0], None)) or (float("nan"),))[0]
    chans, rms = list(sets[extra]), math.sqrt(sep / (len(grid) * len(sets[extra])))
    what = f"{extra} in addition to {', '.join(measured)}" if extra else ", ".join(chans)
    ranking = [{"release": k[0][0], "psi_deg": math.degrees(k[0][1]), "cd0_factor": k[0][2],
                "duration_s": d, "channels": list(sets[k[1]]), "separation_chi2": v[0]}
               for k, v in sorted(ok.items(), key=lambda kv: -kv[1][0]) if k != choice][:5]
    rel = {"name": rname, **dict(zip(STATES_WITH_POSITION, RELEASE_STATES[rname]))}
    rel.update(theta_deg=math.degrees(rel["theta"]), phi_dot_rev_s=rel["phi_dot"] / _REV,
               theta_dot_deg_s=math.degrees(rel["theta_dot"]))
    text = (f"fly the {rname} release (theta {rel['theta_deg']:.0f} deg, theta_dot "
            f"{rel['theta_dot']:.3g} rad/s, phi_dot {rel['phi_dot_rev_s']:.3g} rev/s, v0 "
            f"{rel['v0']:.3g} m/s) at psi {math.degrees(psi):.3g} deg with C_D0 x{factor:g} "
            f"({factor * base.cd0:.3g}) for {d:g} s and measure {what}: predicted "
            f"separation chi2 {sep:.3g} "
            f"({rms:.2g} x the noise){f'; without {extra}: chi2 {base_sep:.3g}' * bool(extra)}"
            + "; no candidate flight separates the hypotheses (chi2 < 1)" * (sep < 1))
    return ExperimentSuggestion(**jsonable(dict(
        release_state=rel, psi=psi, cd0=factor * base.cd0, cd0_factor=factor, duration_s=d,
        rate_hz=rate_hz, channels=chans, extra_channel=extra, separation_chi2=sep,
        separation_rms=rms, pairwise=pairwise, baseline_separation=base_sep, ranking=ranking,
        noise={c: sigma[c] for c in STATES_WITH_POSITION}, text=text)))
