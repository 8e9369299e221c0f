"""Reading flight and steady-data CSV files, with the checks of each file.

:func:`read_flight_csv` reads a transient (a ``t`` column),
:func:`read_steady_csv` measured equilibria (one row each, no ``t``), and
:func:`read_data_csv` either, told apart by the ``t`` column.  Columns and
units are those of :mod:`~samara_ctrl.flightdata.record`.

CSV format and checks
---------------------
A header line names the columns (any order; names as in
:data:`~samara_ctrl.flightdata.UNITS`); then one line per sample.  Full-line
comments starting with ``#`` and blank lines are skipped (line numbers in
messages are the file's physical lines).  Files are opened read-only and
never modified.  Every problem raises :class:`FlightDataError` (a
``SamaraError`` and a ``ValueError``) whose message names the file, the line
(or lines) and the problem:

* missing file / not a file / not UTF-8 text; empty file; no data rows;
* a missing column (``t`` in a transient file, or no measured channel), an
  unknown or duplicated column, with the closest known name suggested;
* a row with the wrong number of cells; a non-numeric cell; an empty, NaN
  or infinite cell;
* times that repeat or go backwards;
* fewer than :data:`MIN_SAMPLES` (20) samples, or a span shorter than
  :data:`MIN_SPAN_S` (0.5 s, the initial transient of the paper's cases
  settles in about that time) for a transient;
* times that look like milliseconds (span > :data:`MAX_SPAN_S` with a
  median step >= 1);
* angles that look like degrees: ``|theta|`` or ``|psi| >= pi/2``;
* a steady file whose ``phi_dot`` never reaches :data:`MIN_STEADY_PHI_DOT`
  (20 rad/s = 3.2 rev/s; the catalogue's steady spins are 6-17 rev/s):
  looks like rev/s;
* a derivative channel inconsistent with its integral by a recognisable
  factor -- ``theta``/``theta_dot``, ``phi``/``phi_dot``, ``z``/``v0`` are
  compared through ``x(t) - x(t0) = int d dt`` (least-squares factor, only
  when the fit is conclusive); factors near 2 pi, 180/pi, 100, 1000, -1 ...
  are named (rev/s, degrees, cm, mm, sign convention);
* ``v0 > 0`` on every sample (or on a steady row), or ``z`` rising while
  ``v0`` is absent: the model's convention is ``v0 < 0`` descending;
* a frozen sensor: a transient channel constant on every sample, or stuck at
  one value for at least :data:`MIN_SAMPLES` and half of the samples; a
  steady column with one value in all of at least 3 rows;
* a steady file (no ``t``) whose rows at one input setting drift smoothly
  (at least :data:`STEADY_DRIFT_MIN_ROWS` rows, block means more than
  :data:`STEADY_DRIFT_Z` standard errors of the row-to-row noise apart): the
  samples of a flight that lost its ``t`` column, not repeated equilibria.

Checks against the specimen

The checks that need the specimen or the whole set of flights are in
:mod:`~samara_ctrl.flightdata.checks`.
"""

from __future__ import annotations

import csv
import difflib
import math
import re
from pathlib import Path

import numpy as np

from .checks import _check_steady_frozen, _frozen_problem
from .record import (CHANNELS, INPUT_COLUMNS, MAX_SPAN_S, MIN_SAMPLES, MIN_SPAN_S,
                     MIN_STEADY_PHI_DOT, STEADY_CHANNELS, UNITS, Flight, FlightDataError)

__all__ = ["STEADY_DRIFT_MIN_ROWS", "STEADY_DRIFT_Z", "read_flight_csv", "read_steady_csv",
           "read_data_csv"]

#: A steady table with at least this many rows at one input setting is tested
#: for a smooth drift (rows of a flight that lost its ``t`` column; a flight of
#: the shortest span, 0.5 s, at 100 Hz has 51).
STEADY_DRIFT_MIN_ROWS = 40
#: Drift statistic above which such rows are refused: the largest deviation of
#: the mean of a quarter of the rows from the mean of all, in standard errors
#: of the row-to-row noise (from second differences).  Repeated equilibria
#: (white scatter, 40-151 rows): at most 5.8 in 10^5 draws per channel; the
#: rows of a 0.5-1.5 s transient at 1-5 % noise: 10.5 and more (411 for the
#: paper's case 2 at 1 %); a flight that starts at trim is rows of one
#: equilibrium, and is read as such.
STEADY_DRIFT_Z = 8.0


def _read_table(path, kind):
    """Parse a CSV into (header, header line, rows [(line, cells)]), all checks of form."""
    path = Path(path)
    if not path.exists():
        raise FlightDataError(path, f"{kind} file not found")
    if not path.is_file():
        raise FlightDataError(path, f"not a file (a {kind} CSV file is expected)")
    try:
        with open(path, "r", encoding="utf-8-sig", newline="") as fh:   # read-only
            reader = csv.reader(fh)
            lines = []
            for cells in reader:
                lines.append((reader.line_num, cells))
    except UnicodeDecodeError as exc:
        raise FlightDataError(path, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise FlightDataError(path, f"not valid CSV ({exc})") from None
    except OSError as exc:
        raise FlightDataError(path, f"cannot read file ({exc.strerror})") from None
    rows = [(n, [c.strip() for c in cells]) for n, cells in lines
            if cells and any(c.strip() for c in cells) and not cells[0].lstrip().startswith("#")]
    if not rows:
        raise FlightDataError(path, "empty file: no header line naming the columns "
                                    f"(expected e.g. {'t,' if kind == 'flight' else ''}"
                                    "theta,phi_dot,v0)")
    (hline, header), data = rows[0], rows[1:]
    return path, header, hline, data


_UNIT_SUFFIX = re.compile(
    r"^(?P<base>.+?)[\s_]*[\[(]?\s*(?P<unit>deg/s|deg_s|degs|deg|degrees|rad/s|rad_s|rad|"
    r"rev/s|rev_s|revs|rev|rps|rpm|hz|mm/s|mm_s|mm|cm/s|cm_s|cm|m/s|m_s|ms|m|s)\s*[\])]?$",
    re.IGNORECASE)


def _unit_suffix(name, known):
    """``('theta', 'deg')`` for a header like ``theta_deg`` or ``theta [rad]``, else None."""
    m = _UNIT_SUFFIX.match(name)
    if m and m.group("base") in known:
        return m.group("base"), m.group("unit")
    return None


def _suggest(name, known):
    unit = _unit_suffix(name, known)
    if unit:
        return unit[0]
    lower = {k.lower(): k for k in known}
    if name.lower() in lower:
        return lower[name.lower()]
    m = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.5)
    if m:
        return lower[m[0]]
    for k in sorted(known, key=len, reverse=True):      # 'theta_deg' -> 'theta'
        if name.lower().startswith(k.lower()):
            return k
    return None


def _check_header(path, header, hline, allowed, kind):
    seen = {}
    for i, name in enumerate(header):
        col = i + 1
        if not name:
            raise FlightDataError(path, f"column {col} of the header has no name", hline)
        if name in seen:
            raise FlightDataError(path, f"column {name!r} appears twice (columns {seen[name]} "
                                        f"and {col})", hline)
        seen[name] = col
        if name not in allowed:
            hint = _suggest(name, allowed)
            why = ""
            if kind == "steady" and name == "t":
                why = (" (a steady file has no time column; for a transient flight use "
                       "read_flight_csv)")
            elif kind == "steady" and name in CHANNELS:
                why = (f" (steady rows carry only {list(STEADY_CHANNELS)}"
                       + ("; theta_dot is 0 at an equilibrium)" if name == "theta_dot" else ")"))
            unit = _unit_suffix(name, allowed)
            if unit:
                why = (f" (column names carry no unit suffix: name it {unit[0]!r}, "
                       f"with values in {UNITS[unit[0]]})")
            raise FlightDataError(
                path, f"unknown column {name!r}{why}"
                + (f"; did you mean {hint!r}?" if hint else "")
                + "; known columns (SI units): "
                + ", ".join(f"{k} ({UNITS[k]})" for k in allowed), hline)


def _parse_cells(path, header, data):
    values = np.empty((len(data), len(header)))
    for r, (line, cells) in enumerate(data):
        if len(cells) != len(header):
            raise FlightDataError(path, f"{len(cells)} cells, but the header names "
                                        f"{len(header)} columns", line)
        for c, (name, cell) in enumerate(zip(header, cells)):
            if cell == "":
                raise FlightDataError(path, f"column {name!r}: empty cell (missing value)", line)
            try:
                v = float(cell)
            except ValueError:
                raise FlightDataError(path, f"column {name!r}: {cell!r} is not a number",
                                      line) from None
            if math.isnan(v):
                raise FlightDataError(path, f"column {name!r}: NaN (missing value)", line)
            if not math.isfinite(v):
                raise FlightDataError(path, f"column {name!r}: {cell!r} is not finite", line)
            values[r, c] = v
    return values


def _columns(path, header, hline, data, channels):
    """``(cols, lines)``: the parsed columns by name and the line numbers of the rows.

    Refuses a header without any of the measured ``channels`` and a table
    without data rows.
    """
    if not any(h in channels for h in header):
        raise FlightDataError(path, f"no measured channel: the header names only {header}; "
                                    f"add at least one of {list(channels)}", hline)
    if not data:
        raise FlightDataError(path, "no data rows after the header", hline)
    values = _parse_cells(path, header, data)
    return {name: values[:, i] for i, name in enumerate(header)}, [n for n, _ in data]


def _check_angles(path, cols, lines):
    for name in ("theta", "psi"):
        if name in cols:
            bad = np.flatnonzero(np.abs(cols[name]) >= math.pi / 2)
            if bad.size:
                v = cols[name][bad[0]]
                raise FlightDataError(
                    path, f"column {name!r}: {v:g} is beyond +-pi/2 rad (+-90 deg), outside the "
                          f"model's range; the column looks like degrees ({v:g} deg = "
                          f"{math.radians(v):.4g} rad): write angles in radians", lines[bad[0]])


def _noise_rms(y):
    """White-noise RMS from second differences, ``std(y[k+1] - 2 y[k] + y[k-1]) / sqrt(6)``
    (smooth content cancels; the plain std is a tighter estimate than a MAD for the
    few rows of a steady table)."""
    d2 = np.diff(np.asarray(y, dtype=float), 2)
    return float(np.std(d2) / math.sqrt(6.0)) if d2.size else 0.0


def _check_steady_drift(path, cols, lines):
    """Rows at one input setting that drift smoothly are a flight without its ``t``."""
    keys = [k for k in INPUT_COLUMNS if k in cols]
    setting = (np.column_stack([cols[k] for k in keys]) if keys
               else np.zeros((len(lines), 1)))
    _, inv = np.unique(setting, axis=0, return_inverse=True)
    for g in np.unique(inv):
        idx = np.flatnonzero(inv.ravel() == g)
        n = idx.size
        if n < STEADY_DRIFT_MIN_ROWS:
            continue
        m = n // 4
        for name in STEADY_CHANNELS:
            if name not in cols:
                continue
            y = cols[name][idx]
            sigma = _noise_rms(y)
            blocks = np.array([y[b * m:(b + 1) * m].mean() for b in range(4)])
            dev = float(np.max(np.abs(blocks - y.mean())))
            z = math.inf if sigma == 0 and dev > 0 else dev * math.sqrt(m) / max(sigma, 1e-300)
            if z > STEADY_DRIFT_Z:
                at = ", ".join(f"{k} = {cols[k][idx[0]]:g}" for k in keys) or "the same inputs"
                raise FlightDataError(
                    path, f"no 't' column, but its {n} rows at {at} drift smoothly ({name} "
                          f"goes from {blocks[0]:.4g} to {blocks[-1]:.4g} {UNITS[name]} over "
                          f"the rows, {z:.3g} x the row-to-row noise): these are not repeated "
                          f"equilibria but the samples of a flight; add its time column 't' "
                          f"(s), or give one row per measured equilibrium",
                    (lines[idx[0]], lines[idx[-1]]))


#: (integral, derivative) pairs and the recognisable factors k = d(integral)/dt / derivative.
_PAIRS = {
    ("theta", "theta_dot"): [
        (180 / math.pi, "'theta' looks like degrees"),
        (math.pi / 180, "'theta_dot' looks like deg/s"),
        (-1.0, "the two columns have opposite sign conventions")],
    ("phi", "phi_dot"): [
        (2 * math.pi, "'phi_dot' looks like rev/s (x 2 pi = rad/s)"),
        (1 / (2 * math.pi), "'phi' looks like revolutions"),
        (180 / math.pi, "'phi' looks like degrees"),
        (math.pi / 180, "'phi_dot' looks like deg/s"),
        (360.0, "'phi' looks like degrees and 'phi_dot' like rev/s"),
        (-1.0, "the two columns have opposite sign conventions")],
    ("z", "v0"): [
        (-1.0, "one of them has the opposite sign: z is altitude (positive up) and v0 < 0 "
               "while descending"),
        (100.0, "'z' looks like cm"), (0.01, "'v0' looks like cm/s"),
        (1000.0, "'z' looks like mm"), (0.001, "'v0' looks like mm/s")],
}


def _check_pairs(path, t, cols, span):
    for (xi, di), factors in _PAIRS.items():
        if xi not in cols or di not in cols:
            continue
        x, d = cols[xi], cols[di]
        integ = np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t))])
        a = np.column_stack([np.ones_like(t), integ])
        if np.ptp(integ) <= 0 or np.ptp(x) <= 0:
            continue
        coef, *_ = np.linalg.lstsq(a, x, rcond=None)
        k = float(coef[1])
        resid = np.linalg.norm(x - a @ coef) / np.linalg.norm(x - x.mean())
        if resid > 0.3 or abs(k - 1.0) < 0.15:      # inconclusive, or consistent
            continue
        for f, hint in factors:
            if abs(k / f - 1.0) < 0.15:
                raise FlightDataError(
                    path, f"d({xi})/dt is {k:.4g} x the {di!r} column (expected 1 in SI units, "
                          f"{UNITS[xi]} and {UNITS[di]}): {hint}", span)


def read_flight_csv(path) -> Flight:
    """Read a transient flight from a CSV file (opened read-only, never modified).

    Parameters
    ----------
    path : str or Path
        CSV with a header naming ``t`` and at least one of :data:`CHANNELS`,
        optionally the inputs ``psi``, ``cd0`` (SI units, see module doc).

    Returns
    -------
    Flight
        ``source`` is the path; ``x0`` from the first sample (defaults
        :data:`X0_DEFAULTS` for unmeasured states).

    Raises
    ------
    FlightDataError
        With the file, the line and the problem (see the module doc's list).

    Examples
    --------
    >>> import tempfile, os
    >>> from samara_ctrl.flightdata import generate_flight, read_flight_csv
    >>> d = tempfile.mkdtemp(); p = os.path.join(d, "f.csv")
    >>> _ = generate_flight("norberg", "updraft").to_csv(p)
    >>> read_flight_csv(p).channels.keys()
    dict_keys(['theta', 'theta_dot', 'phi_dot', 'v0'])
    """
    path, header, hline, data = _read_table(path, "flight")
    allowed = ("t",) + CHANNELS + INPUT_COLUMNS
    _check_header(path, header, hline, allowed, "flight")
    if "t" not in header:
        raise FlightDataError(path, "missing column 't' (time, s); a transient flight needs it "
                                    "(for steady data without time use read_steady_csv)", hline)
    cols, lines = _columns(path, header, hline, data, CHANNELS)
    t = cols["t"]
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "repeats" if dt[i - 1] == 0 else "goes backwards from"
        raise FlightDataError(path, f"time t={float(t[i])!r} s {what} t={float(t[i - 1])!r} s "
                                    f"on line {lines[i - 1]}; times must be strictly increasing",
                              lines[i])
    span = (lines[0], lines[-1])
    n = t.size
    if n < MIN_SAMPLES:
        raise FlightDataError(path, f"only {n} samples; a transient flight needs at least "
                                    f"{MIN_SAMPLES}", span)
    dur = float(t[-1] - t[0])
    if dur > MAX_SPAN_S and np.median(dt) >= 1.0:
        raise FlightDataError(path, f"t spans {dur:g} 's' with a median step of "
                                    f"{np.median(dt):g}: the times look like milliseconds "
                                    f"(write t in seconds)", span)
    if dur < MIN_SPAN_S:
        raise FlightDataError(path, f"the flight spans only {dur:.4g} s (t = {t[0]:g} to "
                                    f"{t[-1]:g} s); at least {MIN_SPAN_S:g} s is needed to "
                                    f"hold the initial transient", span)
    _check_angles(path, cols, lines)
    for name in CHANNELS:
        if name in cols:
            why = _frozen_problem(name, cols[name])
            if why:
                raise FlightDataError(path, why, span)
    _check_pairs(path, t, cols, span)
    if "v0" in cols and np.all(cols["v0"] > 0):
        raise FlightDataError(path, f"v0 > 0 on every sample (min {cols['v0'].min():.4g} m/s): "
                                    f"sign-convention problem? samara_ctrl uses v0 < 0 while "
                                    f"descending (z up); negate the column", span)
    if "z" in cols and "v0" not in cols:
        slope, icpt = np.polyfit(t - t[0], cols["z"], 1)
        fit = np.polyval([slope, icpt], t - t[0])
        r2 = 1 - np.sum((cols["z"] - fit) ** 2) / max(np.sum((cols["z"] - cols["z"].mean()) ** 2),
                                                       1e-300)
        if slope > 0 and r2 > 0.5:
            raise FlightDataError(path, f"z rises at {slope:.3g} m/s: sign-convention problem? "
                                        f"z is altitude (positive up) and falls while "
                                        f"descending; negate the column", span)
    return Flight(t=t, channels={k: cols[k] for k in CHANNELS if k in cols},
                  inputs={k: cols[k] for k in INPUT_COLUMNS if k in cols}, source=str(path))


def read_steady_csv(path) -> list:
    """Read measured equilibria: one CSV row per steady autorotation.

    Parameters
    ----------
    path : str or Path
        CSV without a ``t`` column; the header names any of ``theta`` (rad),
        ``phi_dot`` (rad/s), ``v0`` (m/s), and optionally ``psi`` (rad),
        ``cd0``.  Opened read-only.

    Returns
    -------
    list of Flight
        One steady :class:`Flight` (``t=None``, float channels) per row, in
        file order; ``source`` is ``"path:line"`` and ``x0`` the equilibrium
        with ``theta_dot = 0`` (:data:`X0_DEFAULTS` for unmeasured states).

    Raises
    ------
    FlightDataError
        With the file, the line and the problem.
    """
    path, header, hline, data = _read_table(path, "steady-data")
    allowed = STEADY_CHANNELS + INPUT_COLUMNS
    _check_header(path, header, hline, allowed, "steady")
    cols, lines = _columns(path, header, hline, data, STEADY_CHANNELS)
    _check_angles(path, cols, lines)
    if "phi_dot" in cols:
        top = float(np.max(np.abs(cols["phi_dot"])))
        if top < MIN_STEADY_PHI_DOT:
            raise FlightDataError(
                path, f"column 'phi_dot': the fastest steady spin is {top:g}, below "
                      f"{MIN_STEADY_PHI_DOT:g} rad/s ({MIN_STEADY_PHI_DOT / (2 * math.pi):.2g} "
                      f"rev/s; steady samaras spin at 6-17 rev/s): the column looks like rev/s "
                      f"(x 2 pi = rad/s)", (lines[0], lines[-1]))
    _check_steady_frozen(path, cols, (lines[0], lines[-1]))
    _check_steady_drift(path, cols, lines)
    if "v0" in cols:
        bad = np.flatnonzero(cols["v0"] >= 0)
        if bad.size:
            raise FlightDataError(
                path, f"column 'v0': {cols['v0'][bad[0]]:g} m/s >= 0: sign-convention problem? "
                      f"a steady autorotation descends, and samara_ctrl uses v0 < 0 while "
                      f"descending", lines[bad[0]])
    out = []
    for r, line in enumerate(lines):
        out.append(Flight(t=None,
                          channels={k: cols[k][r] for k in STEADY_CHANNELS if k in cols},
                          inputs={k: cols[k][r] for k in INPUT_COLUMNS if k in cols},
                          source=f"{path}:{line}"))
    return out


def read_data_csv(path) -> list:
    """Read a flight or a steady-data file, told apart by the ``t`` column.

    A header with ``t`` is a transient flight (:func:`read_flight_csv`);
    without ``t`` it is steady data, one row per measured equilibrium
    (:func:`read_steady_csv`).  A file without ``t`` whose header names a
    transient-only channel (``theta_dot``, ``phi``, ``z``), or whose rows at one
    input setting drift smoothly like the samples of a flight, is an error: a
    flight that lost its time column, not steady data.

    Parameters
    ----------
    path : str or Path
        CSV file (opened read-only).

    Returns
    -------
    list of Flight
        ``[flight]`` for a transient file, the rows for a steady file.

    Raises
    ------
    FlightDataError
    """
    path, header, hline, _ = _read_table(path, "data")
    if "t" in header:
        return [read_flight_csv(path)]
    moving = [h for h in header if h in ("theta_dot", "phi", "z")]
    if moving:
        raise FlightDataError(
            path, f"no 't' column, but the header names {moving}, which only a transient has: "
                  f"add the time column 't' (s) for a flight; a steady file (one row per "
                  f"equilibrium) has only {list(STEADY_CHANNELS + INPUT_COLUMNS)}", hline)
    return read_steady_csv(path)


