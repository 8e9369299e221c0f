"""The result of a population study: a columnar table with units, and what it says.

:class:`PopulationResult` holds one numpy array per column (one value per
member), the columns' units and descriptions, the population it came from and
how the study ran.  It writes CSV always, Parquet when pyarrow is installed,
and becomes a pandas DataFrame when pandas is; :meth:`~PopulationResult.fraction`
gives the share of members meeting a criterion with its exact binomial
(Clopper-Pearson) confidence interval.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field

import numpy as np

from samara_ctrl.errors import InputError

from .registry import Column

__all__ = ["PopulationResult", "Fraction", "PARAM_UNITS"]

#: Units of the parameters and inputs that can appear as columns.
PARAM_UNITS = {"mass": "kg", "radius": "m", "chord": "m", "f": "", "r0": "", "rf": "",
               "rho": "kg/m^3", "g": "m/s^2", "psi": "rad", "cd0": "", "w": "m/s"}


@dataclass(frozen=True)
class Fraction:
    """The share of members meeting a criterion, with a binomial confidence interval.

    Attributes
    ----------
    name : str
        What was counted.
    k, n : int
        Members meeting it, members counted (those with a value).
    value : float
        ``k / n`` (NaN when ``n == 0``).
    low, high : float
        Clopper-Pearson interval at ``confidence``.
    confidence : float
    """

    name: str
    k: int
    n: int
    value: float
    low: float
    high: float
    confidence: float = 0.95

    def __str__(self) -> str:
        d = 1 if self.n < 1000 else (2 if self.n < 10_000 else 3)   # the interval's resolution
        return (f"{self.name}: {self.k}/{self.n} = {self.value:.{d}%} "
                f"({self.confidence:.0%} CI {self.low:.{d}%} to {self.high:.{d}%})")

    def to_dict(self) -> dict:
        """The fraction as JSON-ready numbers."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in self.__dict__.items()}


@dataclass
class PopulationResult:
    """Records of every member of a population study, as columns.

    Attributes
    ----------
    columns : dict of str to ndarray
        ``member``, the varied parameters, every study's columns and
        ``error``; each shape (N,).
    meta : dict of str to Column
        Unit and description of each column.
    population : Population
        The members.
    studies : tuple of str
    options : dict
        The study options.
    info : dict
        How it ran: engine, workers, chunks, chunk size, wall time (s).
    """

    columns: dict
    meta: dict
    population: object
    studies: tuple
    options: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["member"])

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise InputError(f"no column {name!r} in this study; columns: "
                             f"{', '.join(self.columns)}")
        return self.columns[name]

    def __repr__(self) -> str:
        return (f"PopulationResult({len(self)} members, studies {', '.join(self.studies)}; "
                f"{self.n_failed} with errors)")

    @property
    def failed(self) -> np.ndarray:
        """Members whose record carries an error (bool, shape (N,))."""
        return np.array([bool(e) for e in self.columns["error"]])

    @property
    def n_failed(self) -> int:
        """How many members carry an error."""
        return int(self.failed.sum())

    def errors(self, limit: int = 5) -> dict:
        """Distinct error kinds (text up to the first ``:`` after the study) and their counts.

        Parameters
        ----------
        limit : int, optional
            Kinds to return (the most frequent).

        Returns
        -------
        dict
            ``{kind: count}``.
        """
        kinds = {}
        for e in self.columns["error"]:
            if e:
                key = re.sub(r" (for|of) specimen '[^']*'", "", e)
                key = re.sub(r"(?<![\w.])[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", key)
                key = re.sub(r" at psi=[^:]*", "", key)[:160]
                kinds[key] = kinds.get(key, 0) + 1
        return dict(sorted(kinds.items(), key=lambda kv: -kv[1])[:limit])

    def fraction(self, criterion, *, name: str | None = None,
                 confidence: float = 0.95) -> Fraction:
        """The share of members meeting ``criterion``, with a Clopper-Pearson interval.

        Parameters
        ----------
        criterion : str or array_like of bool
            A bool column (``"stable"``), a margin column (``"margin_eq44_cd0"``:
            counts ``> 0``) or a mask over the members.
        name : str, optional
            Label (default the column name).
        confidence : float, optional
            Confidence level of the interval.

        Returns
        -------
        Fraction
            Members with an error (no value) are left out of ``n``.
        """
        from scipy.stats import binomtest
        if isinstance(criterion, str):
            col = self[criterion]
            name = name or criterion
            valid = ~self.failed
            hit = col > 0 if col.dtype != bool else col
        else:
            hit = np.asarray(criterion, dtype=bool)
            valid = ~self.failed
            name = name or "criterion"
        k, n = int(np.sum(hit & valid)), int(np.sum(valid))
        if n == 0:
            return Fraction(name, 0, 0, math.nan, math.nan, math.nan, confidence)
        ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="exact")
        return Fraction(name, k, n, k / n, float(ci.low), float(ci.high), confidence)

    # ------------------------------------------------------------------
    def describe(self, name: str) -> dict:
        """Summary statistics of a numeric column over the members with a value.

        Parameters
        ----------
        name : str

        Returns
        -------
        dict
            ``n``, ``mean``, ``std``, ``min``, ``p5``, ``median``, ``p95``, ``max``, ``unit``.
        """
        v = np.asarray(self[name], dtype=float)
        v = v[np.isfinite(v)]
        unit = self.meta[name].unit if name in self.meta else ""
        if v.size == 0:
            return {"n": 0, "unit": unit}
        q = np.percentile(v, [5, 50, 95])
        return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if
                v.size > 1 else 0.0, "min": float(v.min()), "p5": float(q[0]),
                "median": float(q[1]), "p95": float(q[2]), "max": float(v.max()), "unit": unit}

    def summary(self) -> dict:
        """What the study found, JSON-ready: counts, errors, fractions, statistics, how it ran."""
        out = {"population": self.population.source, "members": len(self),
               "seed": self.population.seed, "studies": list(self.studies),
               "varied": list(self.population.varied),
               "resampled": dict(self.population.resampled),
               "members_with_errors": self.n_failed, "error_kinds": self.errors(),
               "info": dict(self.info), "fractions": {}, "statistics": {},
               "columns": {k: {"unit": c.unit, "description": c.description}
                           for k, c in self.meta.items()}}
        for name in self.columns:
            if name.startswith("margin_") or self.meta.get(name, Column("", "", "")).unit == "bool":
                out["fractions"][name] = self.fraction(name).to_dict()
            elif name not in ("member", "error") and np.issubdtype(
                    np.asarray(self.columns[name]).dtype, np.number):
                out["statistics"][name] = self.describe(name)
        return out

    # ------------------------------------------------------------------
    def _rows(self):
        names = list(self.columns)
        cols = []
        for k in names:
            c = self.columns[k]
            if c.dtype == bool:
                cols.append(["true" if v else "false" for v in c.tolist()])
            elif np.issubdtype(c.dtype, np.floating):
                txt = [repr(v) for v in c.tolist()]
                bad = np.flatnonzero(~np.isfinite(c))
                for i in bad:
                    txt[i] = "" if math.isnan(c[i]) else ("inf" if c[i] > 0 else "-inf")
                cols.append(txt)
            else:
                cols.append([str(v) for v in c.tolist()])
        yield names
        yield from zip(*cols)

    def to_csv(self, path=None) -> str | None:
        """The table as CSV (one header row; SI units as in :attr:`meta`; missing values empty).

        Parameters
        ----------
        path : path-like, optional
            File to write atomically (it must not exist unless you mean to
            replace it: callers check with :mod:`samara_ctrl.output_files`).
            None returns the text.

        Returns
        -------
        str or None
        """
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(self._rows())
        if path is None:
            return buf.getvalue()
        from samara_ctrl.output_files import atomic_write_text
        atomic_write_text(path, buf.getvalue())
        return None

    def to_pandas(self):
        """The table as a pandas DataFrame (units in ``df.attrs["units"]``).

        Raises
        ------
        InputError
            If pandas is not installed (install the ``population`` extra).
        """
        try:
            import pandas as pd
        except ImportError:
            raise InputError("to_pandas needs pandas: pip install 'samara-ctrl[population]'") \
                from None
        df = pd.DataFrame({k: v for k, v in self.columns.items()})
        df.attrs["units"] = {k: c.unit for k, c in self.meta.items()}
        return df

    def to_arrow(self):
        """The table as a pyarrow Table, with each column's unit in its field metadata.

        Raises
        ------
        InputError
            If pyarrow is not installed (install the ``population`` extra).
        """
        try:
            import pyarrow as pa
        except ImportError:
            raise InputError("Parquet output needs pyarrow: pip install "
                             "'samara-ctrl[population]'") from None
        fields, arrays = [], []
        for k, v in self.columns.items():
            arr = pa.array(list(v) if v.dtype == object else v)
            c = self.meta.get(k)
            meta = {"unit": c.unit, "description": c.description} if c else {}
            fields.append(pa.field(k, arr.type, metadata=meta))
            arrays.append(arr)
        return pa.Table.from_arrays(arrays, schema=pa.schema(fields))

    def to_parquet(self, path) -> None:
        """Write the table as Parquet (needs pyarrow), atomically.

        Parameters
        ----------
        path : path-like
        """
        import pyarrow.parquet as pq
        from samara_ctrl.output_files import atomic_write
        table = self.to_arrow()
        with atomic_write(path, "wb") as fh:
            pq.write_table(table, fh)
