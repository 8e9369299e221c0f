"""Synthetic flights: the one model with exactly ONE hidden effect, and its signature.

:func:`generate_flight` (transients) and :func:`generate_steady` (measured
equilibria) make data from the one plant model
(:mod:`samara_ctrl.plant.model`) with one effect of the registry
(:mod:`samara_ctrl.plant.effects`) switched on, so that a discrepancy
method can be tested against a known answer.


Synthetic flights and the default effect sizes
----------------------------------------------
:func:`generate_flight` simulates the one model with one effect at a given
size; the size is in the effect's natural unit (:data:`EFFECT_SIZE_UNIT`)
and is turned into a model parameter by :func:`effect_parameters`:

``lev_lift``     ``k_lev = size`` (LEV lift gain, -)
``roll_offset``  ``psi0 = size`` (rad)
``seed_drag``    ``cds = size * 2 m g / (rho v_trim^2)``: ``size`` is the seed
                 drag as a fraction of the weight at the effect-free trim sink
                 speed (so the same size means the same physics for a 30 mg
                 and a 240 mg seed)
``added_mass``   ``m_a = size * m``
``updraft``      constant input ``w = size`` (m/s, positive up)

The samples are the clean states at ``rate_hz`` plus white Gaussian noise of
standard deviation ``noise * scale_k``, where ``scale_k`` is the RMS value
``sqrt(mean(y_k^2))`` of the clean channel ``k`` over the record (floored at
:data:`SCALE_FLOOR`).  The noise of every channel is drawn, in the fixed
order of :data:`CHANNELS`, before any channel is dropped, so the noise of a
kept channel does not depend on ``drop``.

:func:`effect_signature` measures an effect's per-sample visibility:
``sig_k = RMS_t(y_k,effect - y_k,none) / scale_k``, so ``sig_k / noise`` is
the signature-to-noise ratio of channel ``k``.  :data:`DEFAULT_EFFECT_SIZE`
is chosen so that on the ``norberg`` specimen, over the default record
(case 2 start, 1.5 s at 100 Hz), the best channel beats 5x the noise RMS at
1 % noise even with ``theta_dot`` dropped.  Measured ``sig_k / 0.01``
(theta, theta_dot, phi_dot, v0; phi, z with position):

==============  =====  =====  =========  =======  ===  ===  ==========
effect          size   theta  theta_dot  phi_dot  v0   phi  z
==============  =====  =====  =========  =======  ===  ===  ==========
lev_lift        1.25   8.8    19.8       4.0      9.2  2.1  8.3
roll_offset     1.5deg 12.1   10.2       5.4      4.1  4.3  3.5
seed_drag       0.10   2.9    12.2       7.2      7.1  7.4  6.0
added_mass      0.30   4.3    29.9       3.4      6.3  1.7  1.4
updraft         0.15   3.4    40.8       2.3      19.0 1.4  17.5
==============  =====  =====  =========  =======  ===  ===  ==========

Why these sizes.  The requirement is detectability: the best sampled
channel must show the effect at >= 5x the per-sample noise RMS at 1 %
noise, with every channel and also with ``theta_dot`` dropped (the rate a
camera track measures worst); the sizes are otherwise kept modest.

* ``k_lev = 1.25``: a 25 % lift gain from a leading-edge vortex; 1.1 shows
  only on ``theta_dot`` (8.6x) and barely on ``v0`` (3.9x).
* ``psi0 = 1.5 deg``: a plausible bias of a measured feathering angle (the
  paper's own variable-psi fit moves psi by 0.17 deg for Norberg,
  Table 4); 1 deg already gives 8.3x on ``theta``.
* ``seed_drag = 0.10`` (Norberg: ``cds = 3.0e-4 m^2``): larger than a bare
  ~1 cm^2 nut with C_d ~ 1 (about 3 % of the weight, which gives only 4.2x
  on ``theta_dot``, 2.5x on ``v0``); read it as "seed body plus any other
  parasitic heave drag".
* ``added_mass = 0.30`` (Norberg: ``m_a = 3.9e-5 kg``): a flat-plate apparent
  mass ``rho pi (c/2)^2 R`` is only ~2.4 % of Norberg's mass (2.6x on
  ``theta_dot``, below detection); 30 % stands for slower heave dynamics in
  general (apparent mass plus inflow lag) at a detectable size.
* ``updraft = 0.15 m/s``: a gentle room draft, ~18 % of the sink speed.

Over the whole catalogue (all channels sampled) the best channel is >= 5.1x
for every effect; the tightest are roll_offset on samara-5 (5.1x) and
"""

from __future__ import annotations

import difflib
import math

import numpy as np

from samara_ctrl._checks import real
from samara_ctrl.errors import InputError, InputTypeError
from samara_ctrl.plant import as_params, simulate, trim
from samara_ctrl.plant.effects import EFFECT_NAMES, effect as _effect
from samara_ctrl.plant.effects import EFFECTS as _REGISTRY
from samara_ctrl.plant.model import STATES, STATES_WITH_POSITION

from .readers import _suggest
from .record import SCALE_FLOOR, STEADY_CHANNELS, Flight

__all__ = ["EFFECTS", "EFFECT_PARAMETER", "EFFECT_SIZE_UNIT", "DEFAULT_EFFECT_SIZE",
           "DEFAULT_X0", "effect_parameters", "generate_flight", "generate_steady",
           "effect_signature"]

#: Hidden effects of :func:`generate_flight`: ``"none"`` and the registry's effects.
EFFECTS = ("none",) + EFFECT_NAMES
#: Model parameter (or input, ``w``) that each effect sets.
EFFECT_PARAMETER = {n: e.symbol for n, e in _REGISTRY.items()}
#: Meaning and unit of an effect's ``size``.
EFFECT_SIZE_UNIT = {n: e.size_unit for n, e in _REGISTRY.items()}
#: Default sizes (units of :data:`EFFECT_SIZE_UNIT`; justified in the module doc).
DEFAULT_EFFECT_SIZE = {n: e.default_size for n, e in _REGISTRY.items()}
#: Default initial state of a synthetic flight: the paper's case 2
#: (theta 45 deg, theta_dot 0.175 rad/s, phi_dot 4 rev/s, v0 -0.4 m/s).
DEFAULT_X0 = (math.radians(45.0), 0.175, 4.0 * 2.0 * math.pi, -0.4)

#: Model inputs that input-kind effects set, at their neutral values (``{"w": 0.0}``).
_NEUTRAL_INPUTS = {e.symbol: e.neutral for e in _REGISTRY.values() if e.kind == "input"}
#: Range of a valid size, by the symbol the effect sets (bounds for :func:`real`), from
#: the registry's physical ranges (every size is a positive multiple of its value).
_SIZE_RANGE = {e.symbol: {e.valid[0]: e.valid[1]} for e in _REGISTRY.values() if e.valid}


def effect_parameters(spec, effect: str, size=None, *, psi: float = 0.0, cd0=None) -> dict:
    """Model parameter (or ``w`` input) value that realises ``effect`` at ``size``.

    The conversion is the registry's :meth:`Effect.value
    <samara_ctrl.plant.effects.Effect.value>`.

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Specimen name, TOML path or parameters.
    effect : str
        One of :data:`EFFECTS`.
    size : float, optional
        In the unit of :data:`EFFECT_SIZE_UNIT`; default
        :data:`DEFAULT_EFFECT_SIZE`.  Must be None for ``"none"``.
    psi, cd0 : float, optional
        Inputs of the flight (the ``seed_drag`` conversion uses the trim sink
        speed at these).

    Returns
    -------
    dict
        E.g. ``{"cds": 3.0e-4}``; empty for ``"none"``.

    Raises
    ------
    InputError
        An unknown effect (the closest name suggested), a size given to
        ``"none"``, a size out of the effect's range.
    InputTypeError
        A size or ``psi`` that is not a number.
    """
    p = as_params(spec)
    if effect not in EFFECTS:
        hint = difflib.get_close_matches(str(effect), EFFECTS, n=1)
        raise InputError(f"unknown effect {effect!r}"
                         + (f"; did you mean {hint[0]!r}?" if hint else "")
                         + f" Effects are {list(EFFECTS)}")
    if effect == "none":
        if size not in (None, 0, 0.0):
            raise InputError(f"effect 'none' takes no size, got {size!r}")
        return {}
    e = _effect(effect)
    size = real("size", e.default_size if size is None else size, what=f"effect {effect!r}",
                **_SIZE_RANGE.get(e.symbol, {}))
    psi = real("psi", psi, unit="rad")
    if e.symbol == "psi0" and abs(psi + size) >= math.pi / 2:
        raise InputError(f"{effect} {size!r} rad puts psi + psi0 beyond +-pi/2 "
                         f"(radians, not degrees)")
    return {e.symbol: e.value(size, p, psi=psi, cd0=cd0)}


def _split(extra):
    """``effect_parameters``' dict as (model parameters, model inputs with neutral
    defaults, sensor biases by channel)."""
    kinds = {e.symbol: e for e in _REGISTRY.values()}
    params = {k: v for k, v in extra.items() if kinds[k].kind == "parameter"}
    inputs = {**_NEUTRAL_INPUTS, **{k: v for k, v in extra.items() if kinds[k].kind == "input"}}
    biases = {kinds[k].channel: v for k, v in extra.items() if kinds[k].kind == "sensor"}
    return params, inputs, biases


def _clean(p, effect, size, t, x0, psi, cd0, with_position):
    """The measured quantities without noise (a sensor bias is part of the measurement)."""
    extra = effect_parameters(p, effect, size, psi=psi, cd0=cd0)
    model_params, inputs, biases = _split(extra)
    pe = p.replace(**model_params) if model_params else p
    resp = simulate(pe, t_eval=t, x0=x0, psi=psi, cd0=cd0, with_position=with_position,
                    **inputs)
    names = STATES_WITH_POSITION if with_position else STATES
    states = np.asarray(resp.states)
    return {k: states[i] + biases.get(k, 0.0) for i, k in enumerate(names)}, extra


def _setup(spec, t_end, rate_hz, x0, with_position):
    p = as_params(spec)
    nonneutral = {e.symbol: getattr(p, e.symbol) for e in _REGISTRY.values()
                  if e.kind == "parameter" and getattr(p, e.symbol) != e.neutral}
    if nonneutral:
        raise InputError(f"specimen {p.name!r} already carries effect parameter(s) "
                         f"{nonneutral}; generate_flight adds ONE hidden effect to a neutral "
                         f"specimen")
    t_end = real("t_end", t_end, gt=0, unit="s")
    rate_hz = real("rate_hz", rate_hz, gt=0, unit="Hz")
    n = int(math.floor(t_end * rate_hz + 1e-9)) + 1
    if n < 2:
        raise InputError(f"t_end={t_end!r} s at rate_hz={rate_hz!r} gives fewer than 2 samples")
    t = np.arange(n) / rate_hz
    try:
        x0 = np.array(DEFAULT_X0 if x0 is None else x0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputTypeError(f"x0 must be numbers {STATES}, got {x0!r}") from None
    if x0.shape != (4,) and not (with_position and x0.shape == (6,)):
        raise InputError(f"x0 must have 4 entries {STATES}"
                         + (" (or 6 with phi, z)" if with_position else "") + f", got {x0.size}")
    if with_position and x0.size == 4:
        x0 = np.concatenate([x0, [0.0, 0.0]])
    return p, t, x0


def _scale(name, y):
    return max(float(np.sqrt(np.mean(y**2))), SCALE_FLOOR[name])


def _drops(drop, names, kind="sampled"):
    """``drop`` as a tuple of names among ``names``, leaving at least one."""
    drop = (drop,) if isinstance(drop, str) else tuple(drop)
    for d in drop:
        if d not in names:
            hint = _suggest(d, tuple(names)) if kind == "sampled" else None
            raise InputError(f"cannot drop {d!r}: the {kind} channels are {list(names)}"
                             + (f"; did you mean {hint!r}?" if hint else ""))
    if len(set(drop)) >= len(names):
        raise InputError("drop leaves no measured channel")
    return drop


def generate_flight(spec, effect: str = "none", size=None, *, t_end: float = 1.5,
                    rate_hz: float = 100, x0=None, noise: float = 0.01, drop=(), seed=0,
                    with_position: bool = False, psi: float = 0.0, cd0=None) -> Flight:
    """A synthetic flight of the one model with ONE hidden effect.

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Specimen (name, TOML path or parameters, with neutral effect parameters).
    effect : str, optional
        One of :data:`EFFECTS` (default ``"none"``).
    size : float, optional
        Effect size in the unit of :data:`EFFECT_SIZE_UNIT`; default
        :data:`DEFAULT_EFFECT_SIZE` (see the module doc).
    t_end : float, optional
        Record length (s), default 1.5.
    rate_hz : float, optional
        Sample rate (Hz), default 100: samples at ``t = k / rate_hz``.
    x0 : array_like, optional
        Initial ``(theta, theta_dot, phi_dot, v0)`` (and ``phi, z``, default
        0, with ``with_position``); default :data:`DEFAULT_X0` (case 2).
    noise : float, optional
        Relative noise: white Gaussian, std ``noise * RMS(clean channel)``.
    drop : iterable of str, optional
        Channels to leave out of the measurement (e.g. ``("theta_dot",)``).
    seed : int, optional
        Seed of the noise generator (``numpy.random.default_rng``).
    with_position : bool, optional
        Also sample ``phi`` (rad) and ``z`` (m).
    psi, cd0 : float, optional
        Constant commanded inputs (recorded in ``inputs``); ``cd0`` defaults
        to the specimen's.

    Returns
    -------
    Flight
        Noisy ``channels``; ``truth`` every clean measured quantity (a sensor
        bias included, no noise); ``metadata``
        the specimen, effect, size, its unit, the model parameter it set,
        noise, noise std per channel, rate, seed, true x0 and dropped
        channels.  ``source`` does not name the effect.

    Raises
    ------
    InputError
        A bad effect, size, record length, rate, ``x0``, noise level or
        dropped channel, or a specimen that already carries an effect.
    InputTypeError
        A scalar argument that is not a number.

    Examples
    --------
    >>> from samara_ctrl.flightdata import generate_flight
    >>> f = generate_flight("norberg", "lev_lift", seed=1)
    >>> f.n_samples, f.metadata["parameters"]
    (151, {'k_lev': 1.25})
    """
    p, t, x0 = _setup(spec, t_end, rate_hz, x0, with_position)
    noise = real("noise", noise, ge=0, unit="relative to each channel's RMS")
    cd0 = real("cd0", p.cd0_input(cd0))
    truth, extra = _clean(p, effect, size, t, x0, psi, cd0, with_position)
    drop = _drops(drop, tuple(truth))
    rng = np.random.default_rng(seed)
    std = {k: noise * _scale(k, y) for k, y in truth.items()}
    noisy = {k: y + std[k] * rng.standard_normal(y.size) for k, y in truth.items()}
    channels = {k: v for k, v in noisy.items() if k not in drop}
    eff_size = None if effect == "none" else float(
        _effect(effect).default_size if size is None else size)
    meta = {
        "specimen": p.name, "effect": effect, "size": eff_size,
        "size_unit": EFFECT_SIZE_UNIT.get(effect), "parameters": extra,
        "noise": float(noise), "noise_std": {k: std[k] for k in channels},
        "noise_scale": "RMS of the clean channel", "rate_hz": float(rate_hz),
        "t_end": float(t[-1]), "seed": seed, "x0_true": [float(v) for v in x0],
        "dropped": list(drop), "psi": float(psi), "cd0": cd0,
    }
    return Flight(t=t, channels=channels,
                  inputs={"psi": np.full(t.size, float(psi)), "cd0": np.full(t.size, cd0)},
                  source=f"generated:{p.name}(seed={seed})", truth=truth, metadata=meta)


def effect_signature(spec, effect: str, size=None, *, t_end: float = 1.5, rate_hz: float = 100,
                     x0=None, with_position: bool = False, psi: float = 0.0, cd0=None,
                     channels=None) -> dict:
    """Per-channel normalised RMS difference between a flight with and without ``effect``.

    ``sig_k = RMS_t(y_k,effect - y_k,none) / scale_k`` over the clean
    samples of :func:`generate_flight` (same arguments), with ``scale_k``
    the RMS of the clean channel with the effect -- the same scale the
    generator's noise uses.  So ``sig_k / noise`` is channel ``k``'s
    signature-to-noise ratio (per sample).

    Parameters
    ----------
    spec, effect, size, t_end, rate_hz, x0, with_position, psi, cd0
        As in :func:`generate_flight`.
    channels : iterable of str, optional
        Channels to report (default every sampled state).

    Returns
    -------
    dict
        Channel name -> ``sig_k``.

    Raises
    ------
    InputError
        As :func:`generate_flight`; also for ``effect="none"`` and an unknown
        channel.

    Examples
    --------
    >>> from samara_ctrl.flightdata import effect_signature
    >>> sig = effect_signature("norberg", "updraft")
    >>> max(sig.values()) / 0.01 > 5
    True
    """
    p, t, x0 = _setup(spec, t_end, rate_hz, x0, with_position)
    cd0 = real("cd0", p.cd0_input(cd0))
    if effect == "none":
        raise InputError("effect_signature needs an effect other than 'none'")
    eff, _ = _clean(p, effect, size, t, x0, psi, cd0, with_position)
    ref, _ = _clean(p, "none", None, t, x0, psi, cd0, with_position)
    names = tuple(eff) if channels is None else tuple(channels)
    unknown = [c for c in names if c not in eff]
    if unknown:
        raise InputError(f"unknown channel(s) {unknown}; sampled channels are {list(eff)}")
    return {k: float(np.sqrt(np.mean((eff[k] - ref[k]) ** 2)) / _scale(k, eff[k])) for k in names}


def generate_steady(spec, effect: str = "none", size=None, *, psi=(0.0,), noise: float = 0.01,
                    drop=(), seed=0, cd0=None) -> list:
    """Synthetic measured equilibria of the one model with ONE hidden effect.

    One steady row per commanded feathering angle in ``psi``: the model's
    trim (:func:`samara_ctrl.plant.trim`) with the effect switched on, plus
    white Gaussian noise of standard deviation ``noise * |value|`` on each of
    ``theta``, ``phi_dot`` and ``v0`` (relative, like a percent error).

    Parameters
    ----------
    spec : str, Path or SamaraParams
        Specimen with neutral effect parameters.
    effect, size
        As in :func:`generate_flight` (a ``seed_drag`` size is turned into
        ``cds`` once, at the ``psi = 0`` trim).  ``added_mass`` has no steady
        signature (an equilibrium does not accelerate); it is accepted, and
        the rows then equal the effect-free ones.
    psi : sequence of float, optional
        Commanded feathering angles (rad), one row each (default ``(0,)``).
    noise : float, optional
        Relative noise level (default 0.01).
    drop : iterable of str, optional
        Steady channels to leave out.
    seed : int, optional
        Seed of ``numpy.random.default_rng``.
    cd0 : float, optional
        The true C_D0 (default the specimen's).

    Returns
    -------
    list of Flight
        Steady rows (``t=None``) with ``inputs={"psi": ...}``, the clean
        values in ``truth`` and the settings in ``metadata``.

    Raises
    ------
    InputError
        A bad effect, size, noise level, ``psi`` (not radians, empty, not
        finite) or dropped channel, or a specimen that already carries an
        effect.
    """
    p = as_params(spec)
    _setup(p, 1.0, 1.0, None, False)                 # neutral-specimen check
    noise = real("noise", noise, ge=0, unit="relative")
    try:
        psi = np.atleast_1d(np.asarray(psi, dtype=float))
    except (TypeError, ValueError):
        raise InputTypeError(f"psi must be a sequence of angles (rad), got {psi!r}") from None
    if psi.ndim != 1 or psi.size == 0 or not np.all(np.isfinite(psi)):
        raise InputError(f"psi must be a non-empty sequence of finite angles (rad), got {psi!r}")
    if np.any(np.abs(psi) >= math.pi / 2):
        raise InputError(f"psi {psi.tolist()} must be radians with |psi| < pi/2")
    drop = _drops(drop, STEADY_CHANNELS, "steady")
    cd0 = real("cd0", p.cd0_input(cd0))
    rng = np.random.default_rng(seed)
    rows = []
    # one physical effect for every row: a seed_drag size is converted to C_d S at the
    # psi = 0 trim sink speed, not row by row
    extra = effect_parameters(p, effect, size, psi=0.0, cd0=cd0)
    model_params, inputs, biases = _split(extra)
    for k, ps in enumerate(psi):
        pe = p.replace(**model_params)
        tr = trim(pe, float(ps), cd0, **inputs)
        clean = {c: float(tr.x[i]) + biases.get(c, 0.0) for c, i in
                 (("theta", 0), ("phi_dot", 2), ("v0", 3))}
        noisy = {c: v * (1.0 + noise * rng.standard_normal()) for c, v in clean.items()}
        rows.append(Flight(t=None, channels={c: v for c, v in noisy.items() if c not in drop},
                           inputs={"psi": float(ps)}, source=f"generated:{p.name}:row{k}",
                           truth=clean,
                           metadata={"specimen": p.name, "effect": effect, "parameters": extra,
                                     "noise": float(noise), "seed": seed, "cd0": cd0}))
    return rows
