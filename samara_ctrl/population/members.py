"""Populations of samaras: sampled around a specimen, or read from a table of measured ones.

A :class:`Population` holds one column of parameters and inputs per member.
It is drawn once, up front, from a seed (:meth:`Population.sample`), so the
members do not depend on how a study is later chunked or which engine runs
it; or it is read from a CSV table of specimens (:meth:`Population.from_table`).

Spreads (:func:`parse_vary`, :class:`Distribution`):

``mass=10%``            normal, standard deviation 10 % of the nominal value
``mass=normal:0.002``   normal, standard deviation 0.002 (the parameter's unit)
``chord=uniform:5%``    uniform on nominal * (1 +- 0.05)
``f=lognormal:10%``     lognormal with median the nominal and log-sd 0.10 (also ``lognormal:0.1``)
``psi=normal:2deg``     the feathering input, sd 2 degrees (``psi`` only)

Members that are not physical (``mass <= 0``, ``r0 >= rf``, an effect
parameter outside its range) are refused up front with the parameter named,
or -- only when asked (``resample=True``) -- redrawn from the same
distribution, and the population says how many were.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from samara_ctrl.errors import InputError
from samara_ctrl.plant.model import INPUTS, PARAM_NAMES
from samara_ctrl.plant.params import POSITIVE, SamaraParams, SpecimenError

from .chunk import DEFAULT_CHUNK, Chunk

__all__ = ["Distribution", "Population", "PopulationError", "parse_vary"]

KINDS = ("normal", "lognormal", "uniform")
#: What can vary: every model parameter and the three inputs.
VARIABLE = PARAM_NAMES + INPUTS
#: Redraw rounds before a resampling population gives up.
MAX_RESAMPLE_ROUNDS = 100


class PopulationError(InputError):
    """A population cannot be built as asked (the message names the parameter and why)."""


@dataclass(frozen=True)
class Distribution:
    """The spread of one parameter around its nominal value.

    Attributes
    ----------
    kind : {"normal", "lognormal", "uniform"}
        ``normal``: nominal + s z; ``lognormal``: nominal exp(s z) (median
        the nominal, ``relative`` only); ``uniform``: nominal + s U(-1, 1).
    spread : float
        ``s``: a fraction of the nominal when ``relative``, else in the
        parameter's unit.
    relative : bool
        Spread relative to the nominal value.
    """

    kind: str = "normal"
    spread: float = 0.0
    relative: bool = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise PopulationError(f"unknown distribution {self.kind!r}; use one of {KINDS}")
        if not (isinstance(self.spread, (int, float)) and math.isfinite(self.spread)
                and self.spread >= 0):
            raise PopulationError(f"a spread must be a finite number >= 0, got {self.spread!r}")
        if self.kind == "lognormal" and not self.relative:
            raise PopulationError("a lognormal spread is relative (e.g. lognormal:10%)")

    def draw(self, nominal: float, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` values around ``nominal`` (one normal or uniform draw per value).

        Parameters
        ----------
        nominal : float
            The specimen's value.
        rng : numpy.random.Generator
            The source of randomness.
        n : int
            Number of values.

        Returns
        -------
        ndarray, shape (n,)
        """
        s = self.spread * (abs(nominal) if self.relative and self.kind != "lognormal" else 1.0)
        if self.kind == "uniform":
            return nominal + s * rng.uniform(-1.0, 1.0, n)
        z = rng.standard_normal(n)
        return nominal * np.exp(s * z) if self.kind == "lognormal" else nominal + s * z

    def describe(self) -> str:
        """The spread as the ``--vary`` syntax reads it (``normal:10%``)."""
        s = f"{self.spread * 100:g}%" if self.relative else f"{self.spread:g}"
        return f"{self.kind}:{s}"


def _spread(key: str, text: str) -> Distribution:
    kind, _, amount = text.rpartition(":")
    kind = kind.strip() or "normal"
    amount = amount.strip()
    relative, scale = False, 1.0
    if amount.endswith("%"):
        relative, amount, scale = True, amount[:-1], 0.01
    elif amount.endswith("deg"):
        if key != "psi":
            raise PopulationError(f"--vary {key}={text}: 'deg' is for psi only")
        amount, scale = amount[:-3], math.pi / 180
    try:
        value = float(amount) * scale
    except ValueError:
        raise PopulationError(f"--vary {key}={text}: the spread {amount!r} is not a number "
                              f"(e.g. {key}=10% or {key}=uniform:0.01)") from None
    if kind.strip() == "lognormal":      # its spread is a log standard deviation either way
        relative = True
    try:
        return Distribution(kind, value, relative)
    except PopulationError as exc:
        raise PopulationError(f"--vary {key}={text}: {exc}") from None


def parse_vary(text) -> dict:
    """``{name: Distribution}`` from ``"mass=10%,chord=uniform:5%"`` (or a dict).

    Parameters
    ----------
    text : str or dict
        Comma-separated ``NAME=[KIND:]SPREAD`` (see the module docstring), or a
        dict of names to :class:`Distribution` or to such strings.

    Returns
    -------
    dict

    Raises
    ------
    PopulationError
        For an unknown name, kind or a spread that is not a number.
    """
    items = text.items() if isinstance(text, dict) else (
        tuple(part.split("=", 1)) if "=" in part else (part, None)
        for part in str(text).split(",") if part.strip())
    out = {}
    for key, val in items:
        key = str(key).strip()
        if key not in VARIABLE:
            raise PopulationError(f"--vary: unknown parameter {key!r}; use one of "
                                  f"{', '.join(VARIABLE)}")
        if val is None:
            raise PopulationError(f"--vary {key}: give a spread, e.g. {key}=10%")
        out[key] = val if isinstance(val, Distribution) else _spread(key, str(val))
    return out


def _unphysical(row: dict) -> dict:
    """``{name: (mask, reason)}`` for members breaking a rule of :class:`SamaraParams`."""
    from samara_ctrl.plant.effects import EFFECTS
    bad = {}
    for key, unit in POSITIVE:
        if key not in row:
            continue
        v = row[key]
        m = ~(np.isfinite(v) & (v > 0))
        if m.any():
            bad[key] = (m, f"must be > 0{' ' + unit if unit else ''}")
    m = (~((row["r0"] >= 0) & (row["r0"] < row["rf"]) & (row["rf"] <= 1))
         if "r0" in row and "rf" in row else np.zeros(1, dtype=bool))
    if m.any():
        bad["r0/rf"] = (m, "need 0 <= r0 < rf <= 1 (fractions of the radius)")
    for e in EFFECTS.values():
        if e.kind == "parameter" and e.symbol in row:
            vals, inv = np.unique(row[e.symbol], return_inverse=True)
            why = np.array([bool(e.check(float(v))) for v in vals])[inv]
            if why.any():
                first = float(row[e.symbol][np.flatnonzero(why)[0]])
                bad[e.symbol] = (why, e.check(first))
    if "cd0_input" in row:
        m = ~(np.isfinite(row["cd0_input"]) & (row["cd0_input"] > 0))
        if m.any():
            bad["cd0_input"] = (m, "(the profile drag input) must be > 0")
    if "psi" in row:
        m = ~(np.abs(row["psi"]) < math.pi / 2)
        if m.any():
            bad["psi"] = (m, "must be in (-90, 90) deg")
    return bad


@dataclass(frozen=True)
class Population:
    """Parameters and inputs of N samaras, one column per member.

    Attributes
    ----------
    base : SamaraParams
        The specimen the members vary around (or the first row of a table).
    p : ndarray, shape (len(PARAM_NAMES), N)
        Parameter vectors.
    u : ndarray, shape (3, N)
        Inputs ``psi`` (rad), ``cd0``, ``w`` (m/s).
    vary : dict
        ``{name: Distribution}`` (empty for a table).
    seed : int
        The sampling seed (also seeds every study's random draws).
    resampled : dict
        ``{name: members redrawn}`` when built with ``resample=True``.
    source : str
        Where the members come from, in words.
    """

    base: SamaraParams
    p: np.ndarray
    u: np.ndarray
    vary: dict = field(default_factory=dict)
    seed: int = 0
    resampled: dict = field(default_factory=dict)
    source: str = ""

    def __len__(self) -> int:
        return self.p.shape[1]

    def __repr__(self) -> str:
        return f"Population({len(self)} members: {self.source})"

    @property
    def varied(self) -> tuple:
        """Names of the parameters and inputs that differ between members."""
        rows = np.vstack([self.p, self.u])
        return tuple(k for k, r in zip(VARIABLE, rows) if r.size and np.ptp(r) > 0)

    def column(self, name: str) -> np.ndarray:
        """One parameter or input over the members.

        Parameters
        ----------
        name : str
            A parameter name (``PARAM_NAMES``) or an input (``psi``, ``cd0``, ``w``).

        Returns
        -------
        ndarray, shape (N,)
        """
        if name in PARAM_NAMES:
            return self.p[PARAM_NAMES.index(name)]
        if name in INPUTS:
            return self.u[INPUTS.index(name)]
        raise PopulationError(f"unknown parameter {name!r}; use one of {', '.join(VARIABLE)}")

    def member(self, i: int) -> SamaraParams:
        """Member ``i`` as validated :class:`SamaraParams`.

        Parameters
        ----------
        i : int
            Member index.

        Returns
        -------
        SamaraParams
            Named ``"<base> #i"``, with the member's C_D0 input as its nominal C_D0.
        """
        return SamaraParams(name=f"{self.base.name} #{i}", cd0=float(self.u[1, i]),
                            **dict(zip(PARAM_NAMES, map(float, self.p[:, i]))))

    def chunks(self, size: int = DEFAULT_CHUNK, options: dict | None = None,
               n_nodes: int | None = None) -> list:
        """The population cut into :class:`Chunk` s of ``size`` members (the last may be shorter).

        Parameters
        ----------
        size : int, optional
            Members per chunk.
        options : dict, optional
            Study options carried by every chunk.
        n_nodes : int, optional
            Quadrature node count (default ``DEFAULT_NODES``).

        Returns
        -------
        list of Chunk
        """
        from samara_ctrl.plant.model import DEFAULT_NODES
        n_nodes = DEFAULT_NODES if n_nodes is None else n_nodes
        size = int(size)
        if size < 1:
            raise PopulationError(f"chunk size must be >= 1, got {size}")
        return [Chunk(start=s, p=self.p[:, s:s + size].copy(), u=self.u[:, s:s + size].copy(),
                      seed=self.seed, n_nodes=n_nodes, options=dict(options or {}))
                for s in range(0, len(self), size)]

    # ------------------------------------------------------------------
    @classmethod
    def sample(cls, base, n: int, vary=None, *, seed: int = 0, psi: float = 0.0,
               cd0: float | None = None, w: float = 0.0, resample: bool = False) -> "Population":
        """Draw ``n`` members around a specimen.

        Parameters
        ----------
        base : str, Path or SamaraParams
            The specimen (catalogue name, TOML path or parameters).
        n : int
            Number of members (>= 1).
        vary : str or dict, optional
            Spreads (see :func:`parse_vary`); none gives ``n`` copies.
        seed : int, optional
            Seed; the same seed gives the same members.
        psi, cd0, w : float, optional
            Nominal inputs (rad, -, m/s); ``cd0`` defaults to the specimen's.
        resample : bool, optional
            Redraw non-physical members from the same distribution instead
            of refusing the population.

        Returns
        -------
        Population

        Raises
        ------
        PopulationError
            If ``n`` or a spread is invalid, or members are not physical
            (the parameter, how many and the worst value are named).
        """
        from samara_ctrl.plant import as_params
        base = as_params(base)
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise PopulationError(f"a population needs n >= 1 members (an integer), got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise PopulationError(f"seed must be an integer >= 0, got {seed!r}")
        vary = parse_vary(vary or {})
        nominal = dict(zip(PARAM_NAMES, base.vector()))
        nominal.update(psi=float(psi), cd0_input=base.cd0_input(cd0), w=float(w))
        rng = np.random.default_rng(int(seed))
        rows = {k: np.full(int(n), v) for k, v in nominal.items()}
        for key, dist in vary.items():        # in the order given: part of the seed's meaning
            slot = "cd0_input" if key == "cd0" and key in INPUTS and key not in PARAM_NAMES else key
            rows[slot] = dist.draw(nominal[slot], rng, int(n))
        resampled = {}
        for _ in range(MAX_RESAMPLE_ROUNDS + 1):
            bad = _unphysical(rows)
            if not bad:
                break
            if not resample:
                key, (mask, why) = next(iter(bad.items()))
                vals = rows[key.split("/")[0]][mask]
                name = "cd0" if key == "cd0_input" else key
                spread = [k for k in vary if k in name.split("/")] or list(vary)
                raise PopulationError(
                    f"{int(mask.sum())} of {n} members are not physical: {name!r} {why} (e.g. "
                    f"{float(vals[0]):.4g}); narrow the spread of {', '.join(map(repr, spread))}"
                    f", use a lognormal spread, or resample=True (--resample) to redraw them")
            for key, (mask, _why) in bad.items():
                names = [k for k in ("cd0" if key == "cd0_input" else key).split("/")
                         if k in vary] or list(vary)
                for k in names:
                    slot = "cd0_input" if k == "cd0" else k
                    rows[slot][mask] = vary[k].draw(nominal[slot], rng, int(mask.sum()))
                    resampled[k] = resampled.get(k, 0) + int(mask.sum())
        else:
            raise PopulationError(f"could not draw physical members in {MAX_RESAMPLE_ROUNDS} "
                                  f"rounds (still not physical: {', '.join(bad)}); the spread "
                                  f"puts most members outside the physical range")
        p = np.vstack([rows[k] for k in PARAM_NAMES])
        u = np.vstack([rows["psi"], rows["cd0_input"], rows["w"]])
        what = ", ".join(f"{k} {d.describe()}" if k != "psi" or d.relative else
                         f"psi {d.kind}:{math.degrees(d.spread):g}deg"
                         for k, d in vary.items()) or "no spread"
        return cls(base, p, u, vary, int(seed), resampled,
                   f"{n} members around {base.name!r} ({what}; seed {seed})")

    @classmethod
    def from_table(cls, path, base=None) -> "Population":
        """Members from a CSV table of specimens, one row each (the file is only read).

        Columns are parameter names (``mass``, ``chord``, ...; SI units) and
        optionally the inputs ``psi`` (rad), ``cd0_input`` and ``w``; a
        ``name`` column is allowed.  Missing parameters come from ``base``.

        Parameters
        ----------
        path : str or Path
            The CSV file.
        base : str, Path or SamaraParams, optional
            Values of the parameters the table leaves out (required unless
            the table has every required parameter).

        Returns
        -------
        Population

        Raises
        ------
        PopulationError
            For an unreadable file, an unknown column, a value that is not a
            number, or a row that is not physical (the row and key named).
        """
        from samara_ctrl.plant import as_params
        path = Path(path)
        try:
            with path.open(newline="", encoding="utf-8-sig") as fh:
                rows = list(csv.DictReader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise PopulationError(f"{path}: cannot read the specimen table ({exc})") from None
        if not rows:
            raise PopulationError(f"{path}: the specimen table has no rows")
        known = set(PARAM_NAMES) | {"name", "psi", "cd0_input", "w"}
        unknown = [c for c in rows[0] if c not in known]
        if unknown:
            raise PopulationError(f"{path}: unknown column(s) {unknown}; use {sorted(known)}")
        base_p = as_params(base) if base is not None else None
        cols, inputs = [], []
        for i, row in enumerate(rows, start=2):
            vals = {}
            for k, v in row.items():
                if k == "name":
                    continue
                try:
                    vals[k] = float(v)
                except (TypeError, ValueError):
                    raise PopulationError(f"{path}, line {i}: {k!r} is not a number: {v!r}") \
                        from None
            params = {k: vals[k] for k in PARAM_NAMES if k in vals}
            try:
                sp = (base_p.replace(**params) if base_p is not None
                      else SamaraParams(name=row.get("name") or f"row {i}",
                                        cd0=vals.get("cd0_input", math.nan), **params))
            except (SpecimenError, TypeError) as exc:
                raise PopulationError(f"{path}, line {i}: {exc}") from None
            cols.append(sp.vector())
            inputs.append([vals.get("psi", 0.0), vals.get("cd0_input", sp.cd0), vals.get("w", 0.0)])
        p, u = np.array(cols).T, np.array(inputs).T
        bad = _unphysical({"psi": u[0]})
        if bad:
            m, why = bad["psi"]
            raise PopulationError(f"{path}, line {int(np.flatnonzero(m)[0]) + 2}: 'psi' {why}")
        first = base_p or SamaraParams(name=rows[0].get("name") or "row 2", cd0=float(u[1, 0]),
                                       **dict(zip(PARAM_NAMES, p[:, 0])))
        return cls(first, p, u, {}, 0, {}, f"{len(rows)} specimens from {path.name}")
