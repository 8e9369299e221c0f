"""Flight data: reading measured samara flights and generating synthetic ones.

This is the data layer of the model-discrepancy workflow.  A :class:`Flight`
holds measured channels of one drop (or one measured equilibrium); CSV files
are read with :func:`read_flight_csv` (transients) and
:func:`read_steady_csv` (steady states), and checked on the way in; and
:func:`generate_flight` makes synthetic flights from the one plant model
(:mod:`samara_ctrl.plant.model`) with exactly ONE hidden effect switched on,
so that a discrepancy method can be tested against a known answer.

Channels and units (SI, the model's sign conventions)
-----------------------------------------------------
=============  ======  ===================================================
column         unit    meaning
=============  ======  ===================================================
``t``          s       time (transient files only), strictly increasing
``theta``      rad     pitch / coning angle, ``|theta| < pi/2``
``theta_dot``  rad/s   pitch rate
``phi_dot``    rad/s   yaw (spin) rate (NOT rev/s)
``v0``         m/s     vertical velocity, *negative while descending*
``phi``        rad     yaw angle
``z``          m       altitude, positive up (decreases while descending)
``psi``        rad     input: feathering / roll angle
``cd0``        -       input: drag coefficient C_D0
=============  ======  ===================================================

Initial state ``Flight.x0``
---------------------------
The 4-state ``(theta, theta_dot, phi_dot, v0)`` at the first sample: the
measured value where the channel is present, else the default of
:data:`X0_DEFAULTS`, which is rest (every state 0, the simulator's own
default initial state): ``theta = 0`` rad, ``theta_dot = 0`` rad/s,
``phi_dot = 0`` rad/s, ``v0 = 0`` m/s.  :attr:`Flight.x0_measured` says which
entries were measured; a discrepancy fit should estimate the others.  For a
steady row ``theta_dot = 0`` is exact (it is an equilibrium).

CSV format and checks
---------------------
A header line names the columns (any order; names as in the table above);
then one line per sample.  Full-line comments starting with ``#`` and blank
lines are skipped (line numbers in messages are the file's physical lines).
Files are opened read-only and never modified.  Every problem raises
:class:`FlightDataError` (a ``ValueError``) whose message names the file, the
line (or lines) and the problem:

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
---------------------------
The readers do not know the specimen; :func:`check_flights`, run by
:meth:`samara_ctrl.discovery.Discovery.fit` before any fit, adds what needs
it: :func:`check_against_trim` compares each channel's robust magnitude
(median of the second half of a flight, median over a file's steady rows)
with the specimen's trim and refuses one nearer a unit factor of
:data:`UNIT_FACTORS` (rev/s, rpm, deg/s, degrees, cm/s, mm/s, cm, mm) than
1, naming the unit and the conversion; steady rows far from any equilibrium
of the specimen (:data:`STEADY_ROW_BAND`) are refused; and
:func:`check_duplicates` refuses a flight or row given twice, naming both
sources.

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
holden-2 (5.2x).  Halving any size keeps the best channel >= 5x with ``theta_dot`` sampled
(lev_lift 10.6, roll_offset 6.4, seed_drag 6.2, added_mass 15.6, updraft
21.7) but not all without it.
"""

from __future__ import annotations

import csv
import difflib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .plant import SamaraParams, specimen, simulate, trim
from .plant.model import PARAM_DEFAULTS, STATES, STATES_WITH_POSITION

__all__ = [
    "CHANNELS", "INPUT_COLUMNS", "STEADY_CHANNELS", "UNITS", "X0_DEFAULTS",
    "MIN_SAMPLES", "MIN_SPAN_S", "MAX_SPAN_S", "MIN_STEADY_PHI_DOT", "SCALE_FLOOR",
    "EFFECTS", "EFFECT_PARAMETER", "EFFECT_SIZE_UNIT", "DEFAULT_EFFECT_SIZE", "DEFAULT_X0",
    "FlightDataError", "Flight", "read_flight_csv", "read_steady_csv", "read_data_csv",
    "write_steady_csv", "UNIT_FACTORS", "STEADY_DRIFT_MIN_ROWS", "STEADY_DRIFT_Z",
    "STEADY_ROW_BAND", "check_frozen", "check_duplicates", "check_against_trim", "check_flights",
    "effect_parameters", "generate_flight", "generate_steady", "effect_signature",
]

#: Measured channels, in the canonical column order (the model's states).
CHANNELS = STATES_WITH_POSITION
#: Input columns (commanded; constant or per-sample).
INPUT_COLUMNS = ("psi", "cd0")
#: Channels a steady (equilibrium) row may carry.
STEADY_CHANNELS = ("theta", "phi_dot", "v0")
#: SI unit of every column.
UNITS = {"t": "s", "theta": "rad", "theta_dot": "rad/s", "phi_dot": "rad/s", "v0": "m/s",
         "phi": "rad", "z": "m", "psi": "rad", "cd0": "-"}
#: Initial-state defaults for channels that are not measured (rest).
X0_DEFAULTS = {"theta": 0.0, "theta_dot": 0.0, "phi_dot": 0.0, "v0": 0.0}
#: Fewest samples of a transient flight.
MIN_SAMPLES = 20
#: Shortest time span (s) of a transient flight: the initial transient of the
#: paper's cases (pitch overshoot, spin-up, heave overshoot) settles in ~0.5 s.
MIN_SPAN_S = 0.5
#: Longest plausible span (s) of a drop; longer with steps >= 1 looks like ms.
MAX_SPAN_S = 120.0
#: A steady file whose largest |phi_dot| is below this (rad/s) looks like rev/s.
MIN_STEADY_PHI_DOT = 20.0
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
#: A steady row is an equilibrium of the specimen when its ``phi_dot`` is within
#: this factor of the trim at its ``psi`` and ``|v0|`` below this factor times the
#: trim's (an updraft may slow the descent to nothing; ``theta`` is not compared
#: row by row: it nears 0 at large negative psi).
STEADY_ROW_BAND = 3.0
#: Floor of the noise / normalisation scale of each channel (SI units).
SCALE_FLOOR = {"theta": 1e-6, "theta_dot": 1e-6, "phi_dot": 1e-6, "v0": 1e-6,
               "phi": 1e-6, "z": 1e-6}

#: Hidden effects of :func:`generate_flight`.
EFFECTS = ("none", "lev_lift", "roll_offset", "seed_drag", "added_mass", "updraft")
#: Model parameter (or input, ``w``) that each effect sets.
EFFECT_PARAMETER = {"lev_lift": "k_lev", "roll_offset": "psi0", "seed_drag": "cds",
                    "added_mass": "m_a", "updraft": "w"}
#: Meaning and unit of an effect's ``size``.
EFFECT_SIZE_UNIT = {
    "lev_lift": "k_lev, LEV lift gain (-)",
    "roll_offset": "psi0, roll offset (rad)",
    "seed_drag": "seed drag / weight at the effect-free trim sink speed (-)",
    "added_mass": "m_a / m (-)",
    "updraft": "w, constant updraft (m/s, positive up)",
}
#: Default sizes (units of :data:`EFFECT_SIZE_UNIT`; justified in the module doc).
DEFAULT_EFFECT_SIZE = {
    "lev_lift": 1.25,
    "roll_offset": math.radians(1.5),
    "seed_drag": 0.10,
    "added_mass": 0.30,
    "updraft": 0.15,
}
#: Default initial state of a synthetic flight: the paper's case 2
#: (theta 45 deg, theta_dot 0.175 rad/s, phi_dot 4 rev/s, v0 -0.4 m/s).
DEFAULT_X0 = (math.radians(45.0), 0.175, 4.0 * 2.0 * math.pi, -0.4)


class FlightDataError(ValueError):
    """Bad flight data; the message names the file, the line(s) and the problem.

    Attributes
    ----------
    path : str
    line : int or tuple of int or None
        Physical line (1-based), a ``(first, last)`` range, or None for the
        whole file.
    problem : str
    """

    def __init__(self, path, problem, line=None):
        self.path, self.line, self.problem = str(path), line, problem
        if line is None:
            loc = ""
        elif isinstance(line, tuple) and line[0] != line[1]:
            loc = f", lines {line[0]}-{line[1]}"
        elif isinstance(line, tuple):
            loc = f", line {line[0]}"
        else:
            loc = f", line {line}"
        super().__init__(f"{path}{loc}: {problem}")


# --------------------------------------------------------------------------
# the Flight record
# --------------------------------------------------------------------------

def _frozen(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Flight:
    """One measured (or synthetic) samara flight, or one measured equilibrium.

    Parameters
    ----------
    t : ndarray or None
        Sample times (s), strictly increasing; None for a steady row.
    channels : dict
        Measured channels by name (a subset of :data:`CHANNELS`, SI units):
        arrays like ``t`` for a transient, floats for a steady row.
    inputs : dict, optional
        Commanded inputs ``psi`` (rad) and/or ``cd0``, same shapes.
    source : str, optional
        File path (``path:line`` for a steady row) or a label.
    x0 : ndarray, shape (4,), optional
        Initial ``(theta, theta_dot, phi_dot, v0)``; by default the first
        sample of each measured channel, else :data:`X0_DEFAULTS`.
    truth : dict, optional
        Clean (noise-free) states of a synthetic flight, by name.
    metadata : dict, optional
        Generator settings of a synthetic flight (effect, size, ...).

    Raises
    ------
    ValueError
        Unknown channel or input name, mismatched lengths, no channel.
    """

    t: np.ndarray | None
    channels: dict
    inputs: dict = field(default_factory=dict)
    source: str = ""
    x0: np.ndarray | None = None
    truth: dict | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        unknown = sorted(set(self.channels) - set(CHANNELS))
        if unknown:
            raise ValueError(f"unknown channel(s) {unknown}; channels are {list(CHANNELS)}")
        unknown = sorted(set(self.inputs) - set(INPUT_COLUMNS))
        if unknown:
            raise ValueError(f"unknown input(s) {unknown}; inputs are {list(INPUT_COLUMNS)}")
        if not self.channels:
            raise ValueError("a Flight needs at least one measured channel")
        order = lambda d, names: {k: d[k] for k in names if k in d}  # noqa: E731
        if self.t is None:
            chans = {k: float(v) for k, v in order(self.channels, CHANNELS).items()}
            inputs = {k: float(v) for k, v in order(self.inputs, INPUT_COLUMNS).items()}
        else:
            t = _frozen(self.t).ravel()
            object.__setattr__(self, "t", t)
            chans = {k: _frozen(v).ravel() for k, v in order(self.channels, CHANNELS).items()}
            inputs = {k: _frozen(np.broadcast_to(np.asarray(v, dtype=float), t.shape))
                      for k, v in order(self.inputs, INPUT_COLUMNS).items()}
            for k, v in {**chans, **inputs}.items():
                if v.shape != t.shape:
                    raise ValueError(f"channel {k!r} has {v.size} samples, t has {t.size}")
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "inputs", inputs)
        if self.x0 is None:
            x0 = [self._first(name) for name in STATES]
        else:
            x0 = np.asarray(self.x0, dtype=float).ravel()
            if x0.shape != (4,):
                raise ValueError(f"x0 must have 4 entries {STATES}, got {x0.size}")
        object.__setattr__(self, "x0", _frozen(x0))
        if self.truth is not None:
            object.__setattr__(self, "truth", {k: _frozen(v) for k, v in self.truth.items()})

    def _first(self, name):
        if name not in self.channels:
            return X0_DEFAULTS[name]
        v = self.channels[name]
        return float(v) if self.t is None else float(v[0])

    # ------------------------------------------------------------------
    @property
    def is_steady(self) -> bool:
        """True for a measured equilibrium (no time axis)."""
        return self.t is None

    @property
    def n_samples(self) -> int:
        """Number of samples (1 for a steady row)."""
        return 1 if self.t is None else int(self.t.size)

    @property
    def duration(self) -> float:
        """Time span ``t[-1] - t[0]`` (s); 0 for a steady row."""
        return 0.0 if self.t is None else float(self.t[-1] - self.t[0])

    @property
    def x0_measured(self) -> dict:
        """For each of the 4 states, whether :attr:`x0` holds a measured value."""
        return {name: name in self.channels for name in STATES}

    @property
    def columns(self) -> tuple:
        """CSV columns of this flight, in canonical order."""
        head = () if self.t is None else ("t",)
        return head + tuple(self.channels) + tuple(self.inputs)

    def _rows(self):
        cols = [self.channels.get(k, self.inputs.get(k)) for k in self.columns if k != "t"]
        if self.t is None:
            return [[float(c) for c in cols]]
        return np.column_stack([self.t] + cols).tolist()

    def to_csv(self, path, *, overwrite: bool = False) -> Path:
        """Write the flight as CSV (header, then one line per sample, ``repr`` precision).

        A steady row is written as a one-row steady file.  The clean
        ``truth`` and the ``metadata`` are not written (they stay hidden).

        Parameters
        ----------
        path : str or Path
        overwrite : bool, optional
            Replace an existing file (default False: data files are not
            clobbered by accident).

        Returns
        -------
        Path

        Raises
        ------
        FileExistsError
            If ``path`` exists and ``overwrite`` is False.
        """
        return _write_csv(path, self.columns, self._rows(), overwrite)

    def __repr__(self):
        kind = "steady" if self.t is None else f"{self.n_samples} samples, {self.duration:.3g} s"
        return (f"Flight({kind}, channels={list(self.channels)}, inputs={list(self.inputs)}, "
                f"source={self.source!r})")


def _write_csv(path, columns, rows, overwrite):
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: exists; pass overwrite=True to replace it")
    with path.open("w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(columns)
        for row in rows:
            w.writerow([repr(float(v)) for v in row])
    return path


def write_steady_csv(rows, path, *, overwrite: bool = False) -> Path:
    """Write steady rows (``Flight`` with ``t=None``, all with the same columns).

    Parameters
    ----------
    rows : iterable of Flight
        Steady rows, all with the same columns.
    path : str or Path
    overwrite : bool, optional
        Replace an existing file (default False).

    Returns
    -------
    Path
    """
    rows = list(rows)
    if not rows:
        raise ValueError("write_steady_csv needs at least one row")
    cols = rows[0].columns
    for r in rows:
        if not r.is_steady:
            raise ValueError(f"{r!r} is a transient flight; use Flight.to_csv")
        if r.columns != cols:
            raise ValueError(f"rows have different columns: {list(cols)} and {list(r.columns)}")
    return _write_csv(path, cols, [r._rows()[0] for r in rows], overwrite)


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------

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
    if not any(h in CHANNELS for h in header):
        raise FlightDataError(path, f"no measured channel: the header names only {header}; "
                                    f"add at least one of {list(CHANNELS)}", hline)
    if not data:
        raise FlightDataError(path, "no data rows after the header", hline)
    values = _parse_cells(path, header, data)
    lines = [n for n, _ in data]
    cols = {name: values[:, i] for i, name in enumerate(header)}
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
    if not any(h in STEADY_CHANNELS for h in header):
        raise FlightDataError(path, f"no measured channel: the header names only {header}; "
                                    f"add at least one of {list(STEADY_CHANNELS)}", hline)
    if not data:
        raise FlightDataError(path, "no data rows after the header", hline)
    values = _parse_cells(path, header, data)
    lines = [n for n, _ in data]
    cols = {name: values[:, i] for i, name in enumerate(header)}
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


# --------------------------------------------------------------------------
# synthetic flights
# --------------------------------------------------------------------------

def _params(spec) -> SamaraParams:
    if isinstance(spec, SamaraParams):
        return spec
    return specimen(spec)


def effect_parameters(spec, effect: str, size=None, *, psi: float = 0.0, cd0=None) -> dict:
    """Model parameter (or ``w`` input) value that realises ``effect`` at ``size``.

    Parameters
    ----------
    spec : str or SamaraParams
        Specimen name or parameters.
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
    """
    p = _params(spec)
    if effect not in EFFECTS:
        hint = difflib.get_close_matches(str(effect), EFFECTS, n=1)
        raise ValueError(f"unknown effect {effect!r}"
                         + (f"; did you mean {hint[0]!r}?" if hint else "")
                         + f" Effects are {list(EFFECTS)}")
    if effect == "none":
        if size not in (None, 0, 0.0):
            raise ValueError(f"effect 'none' takes no size, got {size!r}")
        return {}
    size = DEFAULT_EFFECT_SIZE[effect] if size is None else size
    if isinstance(size, bool) or not isinstance(size, (int, float, np.integer, np.floating)) \
            or not math.isfinite(size):
        raise ValueError(f"effect size must be a finite number, got {size!r}")
    size = float(size)
    if effect == "lev_lift":
        if size <= 0:
            raise ValueError(f"lev_lift size is the gain k_lev and must be > 0, got {size!r}")
        return {"k_lev": size}
    if effect == "roll_offset":
        if abs(psi + size) >= math.pi / 2:
            raise ValueError(f"roll_offset {size!r} rad puts psi + psi0 beyond +-pi/2 "
                             f"(radians, not degrees)")
        return {"psi0": size}
    if effect == "seed_drag":
        if size < 0:
            raise ValueError(f"seed_drag size (drag/weight) must be >= 0, got {size!r}")
        v = trim(p, psi, p.cd0 if cd0 is None else cd0).v0
        return {"cds": size * 2.0 * p.mass * p.g / (p.rho * v * v)}
    if effect == "added_mass":
        if size < 0:
            raise ValueError(f"added_mass size (m_a/m) must be >= 0, got {size!r}")
        return {"m_a": size * p.mass}
    return {"w": size}


def _clean(p, effect, size, t, x0, psi, cd0, with_position):
    extra = effect_parameters(p, effect, size, psi=psi, cd0=cd0)
    w = extra.get("w", 0.0)
    model_params = {k: v for k, v in extra.items() if k != "w"}
    pe = p.replace(**model_params) if model_params else p
    resp = simulate(pe, t_eval=t, x0=x0, psi=psi, cd0=cd0, w=w, with_position=with_position)
    names = STATES_WITH_POSITION if with_position else STATES
    states = np.asarray(resp.states)
    return {k: states[i] for i, k in enumerate(names)}, extra


def _setup(spec, t_end, rate_hz, x0, with_position):
    p = _params(spec)
    nonneutral = {k: getattr(p, k) for k in ("k_lev", "psi0", "cds", "m_a")
                  if getattr(p, k) != PARAM_DEFAULTS[k]}
    if nonneutral:
        raise ValueError(f"specimen {p.name!r} already carries effect parameter(s) {nonneutral}; "
                         f"generate_flight adds ONE hidden effect to a neutral specimen")
    for name, val in (("t_end", t_end), ("rate_hz", rate_hz)):
        if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)) \
                or not math.isfinite(val) or val <= 0:
            raise ValueError(f"{name} must be a positive number, got {val!r}")
    n = int(math.floor(t_end * rate_hz + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"t_end={t_end!r} s at rate_hz={rate_hz!r} gives fewer than 2 samples")
    t = np.arange(n) / float(rate_hz)
    x0 = np.array(DEFAULT_X0 if x0 is None else x0, dtype=float).ravel()
    if x0.shape != (4,) and not (with_position and x0.shape == (6,)):
        raise ValueError(f"x0 must have 4 entries {STATES}"
                         + (" (or 6 with phi, z)" if with_position else "") + f", got {x0.size}")
    if with_position and x0.size == 4:
        x0 = np.concatenate([x0, [0.0, 0.0]])
    return p, t, x0


def _scale(name, y):
    return max(float(np.sqrt(np.mean(y**2))), SCALE_FLOOR[name])


def generate_flight(spec, effect: str = "none", size=None, *, t_end: float = 1.5,
                    rate_hz: float = 100, x0=None, noise: float = 0.01, drop=(), seed=0,
                    with_position: bool = False, psi: float = 0.0, cd0=None) -> Flight:
    """A synthetic flight of the one model with ONE hidden effect.

    Parameters
    ----------
    spec : str or SamaraParams
        Specimen (name or parameters, with neutral effect parameters).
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
        Noisy ``channels``; ``truth`` holds every clean state; ``metadata``
        the specimen, effect, size, its unit, the model parameter it set,
        noise, noise std per channel, rate, seed, true x0 and dropped
        channels.  ``source`` does not name the effect.

    Examples
    --------
    >>> from samara_ctrl.flightdata import generate_flight
    >>> f = generate_flight("norberg", "lev_lift", seed=1)
    >>> f.n_samples, f.metadata["parameters"]
    (151, {'k_lev': 1.25})
    """
    p, t, x0 = _setup(spec, t_end, rate_hz, x0, with_position)
    if isinstance(noise, bool) or not isinstance(noise, (int, float, np.integer, np.floating)) \
            or not math.isfinite(noise) or noise < 0:
        raise ValueError(f"noise must be a finite number >= 0 (relative to each channel's RMS), "
                         f"got {noise!r}")
    cd0 = p.cd0 if cd0 is None else float(cd0)
    truth, extra = _clean(p, effect, size, t, x0, psi, cd0, with_position)
    drop = (drop,) if isinstance(drop, str) else tuple(drop)
    for d in drop:
        if d not in truth:
            hint = _suggest(d, tuple(truth))
            raise ValueError(f"cannot drop {d!r}: the sampled channels are {list(truth)}"
                             + (f"; did you mean {hint!r}?" if hint else ""))
    if len(set(drop)) >= len(truth):
        raise ValueError("drop leaves no measured channel")
    rng = np.random.default_rng(seed)
    std = {k: noise * _scale(k, y) for k, y in truth.items()}
    noisy = {k: y + std[k] * rng.standard_normal(y.size) for k, y in truth.items()}
    channels = {k: v for k, v in noisy.items() if k not in drop}
    eff_size = None if effect == "none" else float(
        DEFAULT_EFFECT_SIZE[effect] if size is None else size)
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

    Examples
    --------
    >>> from samara_ctrl.flightdata import effect_signature
    >>> sig = effect_signature("norberg", "updraft")
    >>> max(sig.values()) / 0.01 > 5
    True
    """
    p, t, x0 = _setup(spec, t_end, rate_hz, x0, with_position)
    cd0 = p.cd0 if cd0 is None else float(cd0)
    if effect == "none":
        raise ValueError("effect_signature needs an effect other than 'none'")
    eff, _ = _clean(p, effect, size, t, x0, psi, cd0, with_position)
    ref, _ = _clean(p, "none", None, t, x0, psi, cd0, with_position)
    names = tuple(eff) if channels is None else tuple(channels)
    unknown = [c for c in names if c not in eff]
    if unknown:
        raise ValueError(f"unknown channel(s) {unknown}; sampled channels are {list(eff)}")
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
    spec : str or SamaraParams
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
    """
    p = _params(spec)
    _setup(p, 1.0, 1.0, None, False)                 # neutral-specimen check
    if isinstance(noise, bool) or not isinstance(noise, (int, float, np.integer, np.floating)) \
            or not math.isfinite(noise) or noise < 0:
        raise ValueError(f"noise must be a finite number >= 0 (relative), got {noise!r}")
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    if psi.ndim != 1 or psi.size == 0 or not np.all(np.isfinite(psi)):
        raise ValueError(f"psi must be a non-empty sequence of finite angles (rad), got {psi!r}")
    if np.any(np.abs(psi) >= math.pi / 2):
        raise ValueError(f"psi {psi.tolist()} must be radians with |psi| < pi/2")
    drop = (drop,) if isinstance(drop, str) else tuple(drop)
    for d in drop:
        if d not in STEADY_CHANNELS:
            raise ValueError(f"cannot drop {d!r}: the steady channels are {list(STEADY_CHANNELS)}")
    if len(set(drop)) >= len(STEADY_CHANNELS):
        raise ValueError("drop leaves no measured channel")
    cd0 = p.cd0 if cd0 is None else float(cd0)
    rng = np.random.default_rng(seed)
    rows = []
    # one physical effect for every row: a seed_drag size is converted to C_d S at the
    # psi = 0 trim sink speed, not row by row
    extra = effect_parameters(p, effect, size, psi=0.0, cd0=cd0)
    for k, ps in enumerate(psi):
        w = extra.get("w", 0.0)
        pe = p.replace(**{a: b for a, b in extra.items() if a != "w"})
        tr = trim(pe, float(ps), cd0, w)
        clean = {"theta": float(tr.x[0]), "phi_dot": float(tr.x[2]), "v0": float(tr.x[3])}
        noisy = {c: v * (1.0 + noise * rng.standard_normal()) for c, v in clean.items()}
        rows.append(Flight(t=None, channels={c: v for c, v in noisy.items() if c not in drop},
                           inputs={"psi": float(ps)}, source=f"generated:{p.name}:row{k}",
                           truth=clean,
                           metadata={"specimen": p.name, "effect": effect, "parameters": extra,
                                     "noise": float(noise), "seed": seed, "cd0": cd0}))
    return rows
