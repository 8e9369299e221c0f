"""The flight record: :class:`Flight`, the column names and units, writing CSV.

A :class:`Flight` holds the measured channels of one drop (or of one
measured equilibrium, a *steady row*), its commanded inputs and its initial
state.  It is what the readers (:mod:`~samara_ctrl.flightdata.readers`)
return, what the generator (:mod:`~samara_ctrl.flightdata.synthetic`) makes
and what the discrepancy workflow fits.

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
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from samara_ctrl.errors import InputError, SamaraError
from samara_ctrl.plant.model import STATES, STATES_WITH_POSITION

__all__ = ["CHANNELS", "INPUT_COLUMNS", "STEADY_CHANNELS", "UNITS", "X0_DEFAULTS",
           "MIN_SAMPLES", "MIN_SPAN_S", "MAX_SPAN_S", "MIN_STEADY_PHI_DOT", "SCALE_FLOOR",
           "FlightDataError", "Flight", "write_steady_csv"]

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
#: Floor of the noise / normalisation scale of each channel (SI units).
SCALE_FLOOR = {"theta": 1e-6, "theta_dot": 1e-6, "phi_dot": 1e-6, "v0": 1e-6,
               "phi": 1e-6, "z": 1e-6}


class FlightDataError(SamaraError, ValueError):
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
    InputError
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
            raise InputError(f"unknown channel(s) {unknown}; channels are {list(CHANNELS)}")
        unknown = sorted(set(self.inputs) - set(INPUT_COLUMNS))
        if unknown:
            raise InputError(f"unknown input(s) {unknown}; inputs are {list(INPUT_COLUMNS)}")
        if not self.channels:
            raise InputError("a Flight needs at least one measured channel")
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
                    raise InputError(f"channel {k!r} has {v.size} samples, t has {t.size}")
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "inputs", inputs)
        if self.x0 is None:
            x0 = [self._first(name) for name in STATES]
        else:
            x0 = np.asarray(self.x0, dtype=float).ravel()
            if x0.shape != (4,):
                raise InputError(f"x0 must have 4 entries {STATES}, got {x0.size}")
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

    Raises
    ------
    InputError
        No rows, a transient among them, or rows with different columns.
    FileExistsError
        If ``path`` exists and ``overwrite`` is False.
    """
    rows = list(rows)
    if not rows:
        raise InputError("write_steady_csv needs at least one row")
    cols = rows[0].columns
    for r in rows:
        if not r.is_steady:
            raise InputError(f"{r!r} is a transient flight; use Flight.to_csv")
        if r.columns != cols:
            raise InputError(f"rows have different columns: {list(cols)} and {list(r.columns)}")
    return _write_csv(path, cols, [r._rows()[0] for r in rows], overwrite)


