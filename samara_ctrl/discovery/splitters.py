"""Splitters: how data are held out to score a candidate on data it was not fitted to.

=========================  ============================  ======================================
splitter                   data                          folds
=========================  ============================  ======================================
:class:`LeaveOneFlightOut` two or more flights           each flight in turn
:class:`TimeSplit`         one flight                    the last 40 % of its samples
:class:`LeaveOneRowOut`    steady rows of one specimen   each row, or interleaved folds
:class:`LeaveOneSpecimenOut` steady rows of several      each specimen's rows in turn
=========================  ============================  ======================================

Each splitter has ``split()`` (the folds) and ``description`` (the words the
report gives as ``holdout``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LeaveOneFlightOut", "TimeSplit", "LeaveOneRowOut", "LeaveOneSpecimenOut",
           "MAX_STEADY_FOLDS"]

#: Steady rows: leave one row out up to this many rows; more rows are split
#: into this many interleaved folds (the cost grows as folds x rows).
MAX_STEADY_FOLDS = 20


class LeaveOneFlightOut:
    """Each flight held out in turn, the others fitted.

    Parameters
    ----------
    n_flights : int
        Number of flights (at least 2).
    """

    def __init__(self, n_flights: int):
        self.n_flights = int(n_flights)
        self.description = f"leave one flight out ({self.n_flights} folds)"

    def split(self) -> list:
        """Folds ``(training flight indices, held-out flight index)``.

        Returns
        -------
        list of (list of int, int)
        """
        n = self.n_flights
        return [([j for j in range(n) if j != k], k) for k in range(n)]


class TimeSplit:
    """One flight: fit its first part, predict the rest.

    Parameters
    ----------
    t : array_like
        The flight's sample times (s).
    train_fraction : float, optional
        Fraction of the time span that is fitted (default 0.6: the last
        40 % is held out).
    """

    def __init__(self, t, train_fraction: float = 0.6):
        t = np.asarray(t, dtype=float)
        self.t = t
        self.cut = t[0] + train_fraction * (t[-1] - t[0])
        self.description = (f"time split: last {100 * (1 - train_fraction):.0f} % "
                            f"(t > {self.cut:.3g} s) held out")

    def split(self) -> list:
        """One fold ``(training sample mask, held-out sample mask)``.

        Returns
        -------
        list of (ndarray of bool, ndarray of bool)
        """
        return [(self.t <= self.cut, self.t > self.cut)]


class LeaveOneRowOut:
    """Steady rows of one specimen: each row held out, or interleaved folds of many rows.

    Parameters
    ----------
    n_rows : int
        Number of rows.
    max_folds : int, optional
        Most folds (default :data:`MAX_STEADY_FOLDS`); more rows are dealt
        into this many interleaved folds (rows ``k, k + max_folds, ...``).
    """

    def __init__(self, n_rows: int, max_folds: int = MAX_STEADY_FOLDS):
        self.n_rows, self.max_folds = int(n_rows), int(max_folds)
        if self.n_rows <= self.max_folds:
            self.description = f"leave one row out ({self.n_rows} rows)"
        else:
            self.description = (f"{self.max_folds} interleaved folds of {self.n_rows} rows "
                                f"(leave one fold out)")

    def split(self) -> list:
        """Folds ``(training rows, held-out rows)`` as index arrays.

        Returns
        -------
        list of (ndarray, ndarray)
        """
        every = np.arange(self.n_rows)
        if self.n_rows <= self.max_folds:
            tests = [np.array([i]) for i in range(self.n_rows)]
        else:
            tests = [every[k::self.max_folds] for k in range(self.max_folds)]
        return [(np.setdiff1d(every, t), t) for t in tests]


class LeaveOneSpecimenOut:
    """Steady rows of several specimens: each specimen's rows held out in turn.

    Parameters
    ----------
    groups : array_like of int
        Specimen index of each row.
    """

    def __init__(self, groups):
        self.groups = np.asarray(groups)
        self.n_groups = int(self.groups.max()) + 1
        self.description = f"leave one specimen out ({self.n_groups} specimens)"

    def split(self) -> list:
        """Folds ``(training rows, held-out rows)`` as index arrays, one per specimen.

        Returns
        -------
        list of (ndarray, ndarray)
        """
        every = np.arange(self.groups.size)
        tests = [np.flatnonzero(self.groups == g) for g in range(self.n_groups)]
        return [(np.setdiff1d(every, t), t) for t in tests]
