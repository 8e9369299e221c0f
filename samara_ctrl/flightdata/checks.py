"""Checks of a set of flights before a fit: frozen sensors, duplicates, units against the trim.

The readers (:mod:`~samara_ctrl.flightdata.readers`) check each file on its
own and do not know the specimen.  :func:`check_flights`, run by
:meth:`samara_ctrl.discovery.Discovery.fit` before any fit, adds what needs
the whole set or the specimen:

* :func:`check_frozen`: a transient channel constant on every sample, or
  stuck at one value for at least :data:`MIN_SAMPLES` and half of the
  samples (the readers use the same test); steady rows of one file with one
  value in all of at least 3 rows;
* :func:`check_duplicates` refuses a flight or row given twice, naming both
  sources;
* :func:`check_against_trim` compares each channel's robust magnitude
  (median of the second half of a flight, median over a file's steady rows)
  with the specimen's trim and refuses one nearer a unit factor of
  :data:`UNIT_FACTORS` (rev/s, rpm, deg/s, degrees, cm/s, mm/s, cm, mm) than
  1, naming the unit and the conversion; steady rows far from any
  equilibrium of the specimen (:data:`STEADY_ROW_BAND`) are refused.
"""

from __future__ import annotations

import math
import re

import numpy as np

from samara_ctrl.plant import trim

from .record import MIN_SAMPLES, SCALE_FLOOR, STEADY_CHANNELS, UNITS, FlightDataError

__all__ = ["UNIT_FACTORS", "STEADY_ROW_BAND", "check_frozen", "check_duplicates",
           "check_against_trim", "check_flights"]

#: Unit mix-ups recognised by :func:`check_against_trim`: per channel,
#: ``(factor, unit, conversion)`` with ``factor`` = value in that unit / value
#: in SI.  ``phi`` and ``z`` are compared through their late slope (a rate).
UNIT_FACTORS = {
    "theta": ((180 / math.pi, "degrees", "x pi/180"),),
    "phi_dot": ((1 / (2 * math.pi), "rev/s (or Hz)", "x 2 pi"),
                (60 / (2 * math.pi), "rpm", "x 2 pi/60"),
                (180 / math.pi, "deg/s", "x pi/180")),
    "v0": ((100.0, "cm/s", "/ 100"), (1000.0, "mm/s", "/ 1000")),
    "phi": ((1 / (2 * math.pi), "revolutions", "x 2 pi"), (180 / math.pi, "degrees", "x pi/180")),
    "z": ((100.0, "cm", "/ 100"), (1000.0, "mm", "/ 1000")),
}
#: A steady row is an equilibrium of the specimen when its ``phi_dot`` is within
#: this factor of the trim at its ``psi`` and ``|v0|`` below this factor times the
#: trim's (an updraft may slow the descent to nothing; ``theta`` is not compared
#: row by row: it nears 0 at large negative psi).
STEADY_ROW_BAND = 3.0


def _longest_run(y):
    """(first index, length) of the longest run of identical consecutive values of ``y``."""
    y = np.asarray(y)
    if y.size == 0:
        return 0, 0
    change = np.flatnonzero(np.diff(y) != 0) + 1          # first index of each run
    starts = np.concatenate([[0], change])
    lengths = np.diff(np.concatenate([starts, [y.size]]))
    k = int(np.argmax(lengths))
    return int(starts[k]), int(lengths[k])


def _file_of(source):
    """The file of a steady row's source ``path:line`` (or ``label:rowK``)."""
    head, _, tail = str(source).rpartition(":")
    if head and (tail.isdigit() or re.fullmatch(r"row\d+", tail)):
        return head
    return str(source)


def _frozen_problem(name, y):
    """Why a transient channel looks frozen, or None."""
    y = np.asarray(y, dtype=float)
    n = y.size
    if n < 2:
        return None
    if np.ptp(y) == 0:
        return (f"channel {name!r} is constant ({float(y[0]):g} {UNITS[name]}) on all {n} "
                f"samples: a frozen or disconnected sensor (a real measurement always "
                f"carries noise); drop the column")
    start, length = _longest_run(y)
    if length >= max(MIN_SAMPLES, n // 2):
        return (f"channel {name!r} is stuck at {float(y[start]):g} {UNITS[name]} for {length} "
                f"of {n} consecutive samples (samples {start + 1}-{start + length}): a frozen "
                f"sensor; drop the column or cut the flight before it froze")
    return None


def check_frozen(flight, *, where=None):
    """Refuse a frozen (constant, zero-noise) channel of a transient flight.

    A channel that is constant over the flight, or stuck at one value for at
    least :data:`MIN_SAMPLES` and half of the samples, cannot come from a
    working sensor; fitted, its zero noise gives it all the weight.

    Parameters
    ----------
    flight : Flight
        A transient (steady rows are checked by :func:`check_flights`).
    where : optional
        Line span for the message (the reader's).

    Raises
    ------
    FlightDataError
        Naming the flight's source and the channel.
    """
    if flight.t is None:
        return
    for name, y in flight.channels.items():
        why = _frozen_problem(name, y)
        if why:
            raise FlightDataError(flight.source, why, where)


def _same(a, b, rel=1e-9):
    """Whether two channel dicts hold the same data (to ``rel`` of each channel's scale)."""
    if set(a) != set(b):
        return False
    for k in a:
        x, y = np.atleast_1d(np.asarray(a[k], float)), np.atleast_1d(np.asarray(b[k], float))
        if x.shape != y.shape:
            return False
        sc = max(float(np.max(np.abs(x))), SCALE_FLOOR.get(k, 1e-12))
        if np.max(np.abs(x - y)) > rel * sc:
            return False
    return True


def check_duplicates(flights, specimens=None):
    """Refuse a flight (or steady row) given twice.

    Two transient flights are duplicates when every channel holds the same
    samples (to 1e-9 of its scale, whatever their times or sources): the same
    file given twice, or one copied into another.  Two steady rows are
    duplicates when they are of the same specimen, at the same inputs, with
    the same values.  A copy adds no information but counts twice in the fit,
    and sits in a training fold while its twin is held out.

    Parameters
    ----------
    flights : list of Flight
    specimens : list, optional
        Specimen of each steady row (rows of different specimens are never
        duplicates); default: all the same.

    Raises
    ------
    FlightDataError
        Naming both sources.
    """
    flights = list(flights)
    keys = [None] * len(flights) if specimens is None else [
        getattr(s, "name", str(s)) for s in specimens]
    seen = []
    for i, fl in enumerate(flights):
        for j in seen:
            other = flights[j]
            if fl.is_steady != other.is_steady or keys[i] != keys[j]:
                continue
            if fl.is_steady and not _same(fl.inputs, other.inputs, 0.0):
                continue
            if _same(fl.channels, other.channels):
                what = ("the same equilibrium values and inputs" if fl.is_steady else
                        f"the same {fl.n_samples} samples of {list(fl.channels)}")
                raise FlightDataError(
                    fl.source, f"holds {what} as {other.source}: the same data given twice "
                               f"(a copy counts twice in the fit and is predicted from its own "
                               f"twin when held out); give each measurement once")
        seen.append(i)


def _trim_of(p, psi, cache):
    key = (p.name, tuple(p.vector()), round(float(psi), 12))
    if key not in cache:
        try:
            tr = trim(p, float(psi))
            cache[key] = {"theta": float(tr.x[0]), "phi_dot": float(tr.x[2]),
                          "v0": float(tr.x[3])}
        except Exception:                       # noqa: BLE001  no trim: nothing to compare
            cache[key] = None
    return cache[key]


#: Expected magnitudes below these (SI) are too small to compare a ratio with.
_MIN_EXPECTED = {"theta": math.radians(0.5), "phi_dot": 1.0, "v0": 0.01}
#: Floor of the expected |theta| in a ratio: the trim's coning angle nears 0 at large
#: negative psi, where a ratio to it means nothing (degrees are still 57x 0.1 rad).
_THETA_FLOOR = 0.1
_RATE_OF = {"phi": "phi_dot", "z": "v0"}


def _unit_verdict(ratio, name):
    """The recognised unit whose factor is nearer (log scale) to ``ratio`` than 1 is."""
    best, d1 = None, abs(math.log(ratio))
    for factor, unit, conv in UNIT_FACTORS[name]:
        d = abs(math.log(ratio / factor))
        if d < d1:
            best, d1 = (factor, unit, conv), d
    return best


def _late_statistic(fl, name):
    """Robust late value of a transient channel: the median over the second half of the
    time span (a rate, from a straight-line fit there, for ``phi`` and ``z``)."""
    t = fl.t
    late = t >= t[0] + 0.5 * (t[-1] - t[0])
    if late.sum() < 3:
        late = np.ones(t.size, bool)
    y = np.asarray(fl.channels[name], dtype=float)[late]
    if name in _RATE_OF:
        return float(np.polyfit(t[late] - t[late][0], y, 1)[0])
    return float(np.median(y))


def _psi_of(fl):
    ps = fl.inputs.get("psi", 0.0)
    return float(np.median(ps)) if np.ndim(ps) else float(ps)


def check_against_trim(flights, spec, specimens=None):
    """Refuse channels whose magnitude is off the specimen's trim by a unit factor.

    The specimen's steady autorotation (:func:`samara_ctrl.plant.trim` at
    the flight's ``psi``) gives the magnitudes of ``theta``, ``phi_dot`` and
    ``v0`` that its flights settle to.  The measured magnitude is a robust
    statistic: for a transient the median over the second half of the time
    span (a flight from rest has not spun up at its start; ``phi`` and ``z``:
    their slope there, against ``phi_dot`` and ``v0``); for steady rows the
    median over the rows of one file.  The ratio measured / trim is compared,
    on a log scale, with 1 and with the unit factors of
    :data:`UNIT_FACTORS` (2 pi, 60/2 pi, 180/pi, 100, 1000): nearer a unit
    factor than 1 is refused, naming the unit and the conversion.  The band is
    therefore a factor sqrt(2 pi) = 2.5 below and sqrt(60/2 pi) = 3.1 above
    for ``phi_dot``, 7.6 above for ``theta`` and 10 above for ``v0``; on
    legitimate synthetic flights (catalogue specimens, from rest and the
    paper's starts, LEV gain +-30 %, updrafts +-0.3 m/s, psi +-15 deg, 5 %
    noise, tunables f +-30 % and C_D0 x0.5-2 off the nominal) the ratios stay
    within 0.58-1.96 (phi_dot), 0.67-4.1 (theta) and below 2.2 (v0).

    The expected ``|theta|`` is floored at 0.1 rad (the trim's coning angle
    nears 0 at large negative psi).  Steady rows must moreover each be an
    equilibrium: ``phi_dot`` within a factor :data:`STEADY_ROW_BAND` of the
    trim at the row's ``psi``, ``|v0|`` below that factor times the trim's (a
    row off by more is a transient sample, e.g. of a flight without its ``t``
    column).

    Parameters
    ----------
    flights : list of Flight
    spec : SamaraParams
        The specimen of the flights.
    specimens : list of SamaraParams, optional
        Steady rows: the specimen of each row (default all ``spec``).

    Raises
    ------
    FlightDataError
        Naming the source, the channel, the likely unit and the conversion.
    """
    flights = list(flights)
    specs = [spec] * len(flights) if specimens is None else list(specimens)
    cache = {}
    groups = {}                                # steady rows by (file, specimen)
    for fl, p in zip(flights, specs):
        if fl.is_steady:
            groups.setdefault((_file_of(fl.source), p.name), []).append(fl)
            continue
        psi = _psi_of(fl)
        ref = _trim_of(p, psi, cache)
        if ref is None:
            continue
        for name in fl.channels:
            if name not in UNIT_FACTORS:
                continue
            expected = ref[_RATE_OF.get(name, name)]
            if abs(expected) < _MIN_EXPECTED[_RATE_OF.get(name, name)]:
                continue
            stat = _late_statistic(fl, name)
            _refuse_unit(fl.source, name, stat, expected, p, psi,
                         "its slope over the second half of the flight" if name in _RATE_OF
                         else "its median over the second half of the flight", None)
    for (file, _), rows in groups.items():
        p = specs[flights.index(rows[0])]
        refs = [_trim_of(p, _psi_of(r), cache) for r in rows]
        for name in STEADY_CHANNELS:
            pairs = [(r.channels[name], ref[name]) for r, ref in zip(rows, refs)
                     if name in r.channels and ref is not None
                     and abs(ref[name]) >= _MIN_EXPECTED[name]]
            if not pairs:
                continue
            ratios = np.array([abs(m) / abs(e) for m, e in pairs])
            k = int(np.argsort(ratios)[len(ratios) // 2])
            what = ("its value" if len(pairs) == 1 else
                    f"its median over the file's {len(pairs)} rows")
            row = [r for r, ref in zip(rows, refs) if name in r.channels and ref is not None
                   and abs(ref[name]) >= _MIN_EXPECTED[name]][k]
            if len(pairs) > 1:
                what += f" (the row {row.source})"
            _refuse_unit(file, name, pairs[k][0], pairs[k][1], p, _psi_of(row), what, None)
        for r, ref in zip(rows, refs):
            if ref is None:
                continue
            for name, v in r.channels.items():
                if name == "theta" or abs(ref[name]) < _MIN_EXPECTED[name]:
                    continue                    # theta: nears 0 at large negative psi
                ratio = abs(v) / abs(ref[name])
                low = name == "phi_dot" and ratio < 1 / STEADY_ROW_BAND
                if low or ratio > STEADY_ROW_BAND:
                    raise FlightDataError(
                        r.source, f"{name} = {v:.4g} {UNITS[name]} is {ratio:.3g} x the "
                                  f"{ref[name]:.4g} {UNITS[name]} of specimen {p.name!r}'s "
                                  f"steady autorotation at psi = "
                                  f"{math.degrees(_psi_of(r)):.3g} deg (more than a factor "
                                  f"{STEADY_ROW_BAND:g} off): not an equilibrium; if the rows "
                                  f"are samples of a flight, add its time column 't' (s)")


def _refuse_unit(source, name, stat, expected, p, psi, what, where):
    ratio = abs(stat) / (max(abs(expected), _THETA_FLOOR) if name == "theta" else abs(expected))
    if ratio == 0 or not math.isfinite(ratio):
        return
    hit = _unit_verdict(ratio, name)
    if hit is None:
        return
    factor, unit, conv = hit
    rate = _RATE_OF.get(name)
    si = UNITS[rate or name]
    at = "" if psi is None else f" at psi = {math.degrees(psi):.3g} deg"
    against = (f"the trim's {rate} {abs(expected):.4g} {si}" if rate else
               f"the trim's {abs(expected):.4g} {si}")
    raise FlightDataError(
        source, f"{name} looks like {unit}: {what} is {abs(stat):.4g} against {against} "
                f"(specimen {p.name!r}{at}), a factor {ratio:.3g} (nearer the {unit} factor "
                f"{factor:.4g} than 1); convert to {UNITS[name]} with {conv}", where)


def check_flights(flights, spec=None, specimens=None):
    """All the checks of a set of flights (or steady rows) before a fit.

    Frozen channels (:func:`check_frozen`; for steady rows: a channel with one
    value in all of at least 3 rows of a file), duplicates
    (:func:`check_duplicates`), and, when the specimen is known, unit
    mix-ups and non-equilibrium rows (:func:`check_against_trim`).

    Parameters
    ----------
    flights : list of Flight
    spec : SamaraParams, optional
    specimens : list of SamaraParams, optional
        Steady rows: one per row.

    Raises
    ------
    FlightDataError
    """
    flights = list(flights)
    for fl in flights:
        check_frozen(fl)
    by_file = {}
    keys = [None] * len(flights) if specimens is None else [
        getattr(s, "name", str(s)) for s in specimens]
    for fl, key in zip(flights, keys):
        if fl.is_steady:
            by_file.setdefault((_file_of(fl.source), key), []).append(fl)
    for (file, _), rows in by_file.items():
        _check_steady_frozen(file, {c: np.array([r.channels[c] for r in rows])
                                    for c in STEADY_CHANNELS
                                    if all(c in r.channels for r in rows)}, None)
    check_duplicates(flights, specimens)
    if spec is not None:
        check_against_trim(flights, spec, specimens)


def _check_steady_frozen(path, cols, span):
    for name, y in cols.items():
        if name in STEADY_CHANNELS and y.size >= 3 and np.ptp(y) == 0:
            raise FlightDataError(
                path, f"column {name!r} has the same value {float(y[0]):g} {UNITS[name]} in all "
                      f"{y.size} rows: a frozen sensor (measured equilibria scatter); drop the "
                      f"column", span)


