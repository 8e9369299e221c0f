"""Physical parameters of a samara, validated when they are built.

A :class:`SamaraParams` is a frozen dataclass.  Every value is checked in
``__post_init__`` so that a bad value fails here, with its name and the
reason, and never deep inside a solver.  Specimen TOML files are read with
:func:`load_specimen_toml`; the same checks apply, and the error names the
file and the key.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .model import PARAM_DEFAULTS, PARAM_NAMES

__all__ = ["SamaraParams", "SpecimenError", "load_specimen_toml", "SPECIMEN_KEYS"]


class SpecimenError(ValueError):
    """A specimen's parameters or file are invalid (the message says which and why)."""


#: Keys a specimen TOML file may carry at top level (required ones first).
SPECIMEN_KEYS = {
    "required": ("name", "mass", "radius", "chord", "f", "cd0"),
    "optional": ("r0", "rf", "rho", "g", "k_lev", "psi0", "cds", "m_a"),
    # descriptive keys and tables (catalogue provenance), not used by the model
    "info": ("label", "species", "length", "provenance", "table1", "table2", "table4"),
}


@dataclass(frozen=True)
class SamaraParams:
    """Physical parameters of one samara (SI units).

    Parameters
    ----------
    name : str
        Specimen name.
    mass : float
        Mass m (kg), > 0.
    radius : float
        Blade radius R (m), > 0.
    chord : float
        Constant blade chord w (m), > 0.
    f : float
        Inertia factor of Eq. 10, ``I = f m R^2 / 3``, > 0.
    cd0 : float
        Nominal drag coefficient C_D0 (Eq. 19).  It is also the ``cd0``
        *input* of the dynamic system; this is its nominal value.  Any
        finite value is accepted here (C_D0 <= 0 is caught by trim, which
        explains why no autorotation exists).
    r0, rf : float, optional
        Aerodynamic span limits as fractions of R, ``0 <= r0 < rf <= 1``
        (defaults 0.2 and 0.9, Table 3).
    rho : float, optional
        Air density (kg/m^3), > 0 (default 1.225, Table 3).
    g : float, optional
        Gravity (m/s^2), > 0 (default 9.81).
    k_lev, psi0, cds, m_a : float, optional
        Optional effect parameters of the model (see
        :mod:`samara_ctrl.plant.model`); neutral by default.

    Raises
    ------
    SpecimenError
        If a value is not a finite number or is out of its range.

    Examples
    --------
    >>> from samara_ctrl.plant import SamaraParams
    >>> p = SamaraParams("demo", mass=1.3e-4, radius=0.035, chord=0.01,
    ...                  f=0.238, cd0=0.124)
    >>> p.inertia > 0
    True
    """

    name: str
    mass: float
    radius: float
    chord: float
    f: float
    cd0: float
    r0: float = PARAM_DEFAULTS["r0"]
    rf: float = PARAM_DEFAULTS["rf"]
    rho: float = PARAM_DEFAULTS["rho"]
    g: float = PARAM_DEFAULTS["g"]
    k_lev: float = PARAM_DEFAULTS["k_lev"]
    psi0: float = PARAM_DEFAULTS["psi0"]
    cds: float = PARAM_DEFAULTS["cds"]
    m_a: float = PARAM_DEFAULTS["m_a"]
    source: str = field(default="", compare=False)

    def __post_init__(self):
        # a file's errors start with the file; the API's with the specimen name
        where = self.source if self.source else f"specimen {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise SpecimenError(f"{where}: 'name' must be a non-empty string, got {self.name!r}")
        for fl in fields(self):
            if fl.name in ("name", "source"):
                continue
            val = getattr(self, fl.name)
            if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
                raise SpecimenError(f"{where}: {fl.name!r} must be a number, got {val!r}")
            if not math.isfinite(float(val)):
                raise SpecimenError(f"{where}: {fl.name!r} must be finite, got {val!r}")
            object.__setattr__(self, fl.name, float(val))
        for key, unit in (("mass", "kg"), ("radius", "m"), ("chord", "m"), ("f", ""),
                          ("rho", "kg/m^3"), ("g", "m/s^2")):
            if getattr(self, key) <= 0:
                raise SpecimenError(
                    f"{where}: {key!r} must be > 0{' ' + unit if unit else ''}, "
                    f"got {getattr(self, key)!r}")
        if not (0.0 <= self.r0 < self.rf <= 1.0):
            raise SpecimenError(
                f"{where}: need 0 <= r0 < rf <= 1 (fractions of the radius), "
                f"got r0={self.r0!r}, rf={self.rf!r}")
        if self.k_lev <= 0:
            raise SpecimenError(f"{where}: 'k_lev' must be > 0, got {self.k_lev!r}")
        if self.cds < 0:
            raise SpecimenError(f"{where}: 'cds' (seed drag area) must be >= 0 m^2, got {self.cds!r}")
        if self.m_a < 0:
            raise SpecimenError(f"{where}: 'm_a' (added mass) must be >= 0 kg, got {self.m_a!r}")

    # ------------------------------------------------------------------
    @property
    def inertia(self) -> float:
        """Pitch/yaw moment of inertia ``I = f m R^2 / 3`` (kg m^2), Eq. 10."""
        return self.f * self.mass * self.radius**2 / 3.0

    def params_dict(self) -> dict:
        """Parameters as a python-control ``params`` dict (keys of ``PARAM_NAMES``)."""
        return {name: getattr(self, name) for name in PARAM_NAMES}

    def vector(self) -> np.ndarray:
        """Parameter vector ``p`` in the order of ``PARAM_NAMES``."""
        return np.array([getattr(self, name) for name in PARAM_NAMES], dtype=float)

    def replace(self, **changes) -> "SamaraParams":
        """Return a copy with ``changes`` applied (validated again).

        The copy no longer claims to come from the source file, so an error
        in ``changes`` names the specimen, not the (blameless) file.
        """
        return replace(self, **{"source": "", **changes})

    def to_dict(self) -> dict:
        """Plain dict of every field (JSON-serialisable)."""
        d = asdict(self)
        d.pop("source", None)
        return d

    @classmethod
    def from_params(cls, base: "SamaraParams", params: dict | None) -> "SamaraParams":
        """Return ``base`` updated by a python-control ``params`` dict.

        Raises
        ------
        SpecimenError
            If ``params`` has a key that is not a model parameter.
        """
        if not params:
            return base
        unknown = sorted(set(params) - set(PARAM_NAMES) - {"cd0", "name"})
        if unknown:
            raise SpecimenError(
                f"unknown parameter(s) {unknown}; the model's parameters are {list(PARAM_NAMES)}")
        return base.replace(**params)


def params_vector(base: SamaraParams, params: dict | None = None) -> np.ndarray:
    """Parameter vector of ``base`` updated by a ``params`` dict (fast path)."""
    if not params:
        return base.vector()
    return SamaraParams.from_params(base, params).vector()


def load_specimen_toml(path) -> tuple[SamaraParams, dict]:
    """Read a specimen TOML file.

    Parameters
    ----------
    path : str or Path
        File with the keys ``name``, ``mass`` (kg), ``radius`` (m),
        ``chord`` (m), ``f``, ``cd0`` and optionally ``r0``, ``rf``
        (fractions of R), ``rho``, ``g``.

    Returns
    -------
    params : SamaraParams
    info : dict
        The descriptive keys and tables (``provenance``, ``table2``, ...).

    Raises
    ------
    SpecimenError
        With the file, the key and the problem: unreadable file, TOML syntax
        error, a missing or unknown key, a non-number, or an invalid value.
    """
    path = Path(path)
    if not path.is_file():
        raise SpecimenError(f"{path}: specimen file not found")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise SpecimenError(f"{path}: not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecimenError(f"{path}: cannot read specimen file ({exc})") from None
    missing = [k for k in SPECIMEN_KEYS["required"] if k not in data]
    allowed = set(SPECIMEN_KEYS["required"]) | set(SPECIMEN_KEYS["optional"]) | set(SPECIMEN_KEYS["info"])
    unknown = sorted(set(data) - allowed)
    model_keys = list(SPECIMEN_KEYS["required"]) + list(SPECIMEN_KEYS["optional"])
    if unknown:
        hints = {k: difflib.get_close_matches(k, model_keys, n=1) for k in unknown}
        hint = "".join(f"; did you mean {m[0]!r} for {k!r}?" for k, m in hints.items() if m)
    if missing:
        extra = f"; unknown key(s) {unknown}{hint}" if unknown else ""
        raise SpecimenError(f"{path}: missing required key(s) {missing}{extra}")
    if unknown:
        raise SpecimenError(f"{path}: unknown key(s) {unknown}{hint}; allowed keys are {model_keys}")
    kw = {k: data[k] for k in SPECIMEN_KEYS["required"] + SPECIMEN_KEYS["optional"] if k in data}
    for key, val in kw.items():
        if key == "name":
            continue
        if isinstance(val, bool) or not isinstance(val, (int, float)):
            raise SpecimenError(f"{path}: key {key!r} must be a number, got {val!r}")
    params = SamaraParams(source=str(path), **kw)
    info = {k: data[k] for k in SPECIMEN_KEYS["info"] if k in data}
    return params, info
