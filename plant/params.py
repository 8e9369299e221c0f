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
import re
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from .model import PARAM_DEFAULTS, PARAM_NAMES
from samara_ctrl.errors import SamaraError
from samara_ctrl.results import JSONResult

__all__ = ["SamaraParams", "SpecimenError", "load_specimen_toml", "SPECIMEN_KEYS"]


class SpecimenError(SamaraError, ValueError):
    """A specimen's parameters or file are invalid (the message says which and why)."""


#: Largest specimen file read (bytes); a specimen file is a few hundred bytes.
MAX_FILE_BYTES = 1 << 20
_BOM = b"\xef\xbb\xbf"
_NUMBER_TYPES = (int, float, np.floating, np.integer)


def _show(val) -> str:
    """A short repr of ``val`` for a message (huge integers by their size)."""
    if isinstance(val, (int, np.integer)) and not isinstance(val, bool) and abs(int(val)) >= 10**30:
        try:
            return f"an integer of {len(str(abs(int(val))))} digits"
        except ValueError:           # beyond Python's int-to-str digit limit
            digits = int(abs(int(val)).bit_length() * math.log10(2)) + 1
            return f"an integer of about {digits} digits"
    try:
        text = repr(val)
    except Exception:                # noqa: BLE001 - a repr that fails is still shown
        text = f"<{type(val).__name__}>"
    return text if len(text) <= 80 else text[:77] + "..."


def _as_number(where: str, key: str, val) -> float:
    """``val`` as a finite float, or a :class:`SpecimenError` naming ``key`` and why."""
    if isinstance(val, bool) or not isinstance(val, _NUMBER_TYPES):
        raise SpecimenError(f"{where}: {key!r} must be a number, got {_show(val)}")
    try:
        out = float(val)
    except (OverflowError, ValueError):
        raise SpecimenError(f"{where}: {key!r} must be finite, got {_show(val)} "
                            f"(too large for a float)") from None
    if not math.isfinite(out):
        raise SpecimenError(f"{where}: {key!r} must be finite, got {_show(val)}")
    return out


#: Parameters that must be > 0, with their units (also checked column-wise by populations).
POSITIVE = (("mass", "kg"), ("radius", "m"), ("chord", "m"), ("f", ""), ("rho", "kg/m^3"),
            ("g", "m/s^2"))

#: Keys a specimen TOML file may carry at top level (required ones first).
SPECIMEN_KEYS = {
    "required": ("name", "mass", "radius", "chord", "f", "cd0"),
    "optional": ("r0", "rf", "rho", "g", "k_lev", "psi0", "cds", "m_a", "k_levl", "k_levd",
                 "k_lspan", "cdl"),
    # descriptive keys and tables (catalogue provenance), not used by the model
    "info": ("label", "species", "length", "provenance", "table1", "table2", "table4"),
}


@dataclass(frozen=True)
class SamaraParams(JSONResult):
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
    k_lev, psi0, cds, m_a, k_levl, k_levd, k_lspan, cdl : float, optional
        Optional effect parameters of the model (see
        :mod:`samara_ctrl.plant.model` and the effect registry
        :mod:`samara_ctrl.plant.effects`); neutral by default.
    source : str, optional
        Where the values came from (a file path), named in error messages;
        not compared.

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
    k_levl: float = PARAM_DEFAULTS["k_levl"]
    k_levd: float = PARAM_DEFAULTS["k_levd"]
    k_lspan: float = PARAM_DEFAULTS["k_lspan"]
    cdl: float = PARAM_DEFAULTS["cdl"]
    source: str = field(default="", compare=False, metadata={"json": False})

    def __post_init__(self):
        # a file's errors start with the file; the API's with the specimen name
        where = self.source if self.source else f"specimen {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise SpecimenError(f"{where}: 'name' must be a non-empty string, got {_show(self.name)}")
        for fl in fields(self):
            if fl.name in ("name", "source"):
                continue
            object.__setattr__(self, fl.name, _as_number(where, fl.name, getattr(self, fl.name)))
        for key, unit in POSITIVE:
            if getattr(self, key) <= 0:
                raise SpecimenError(
                    f"{where}: {key!r} must be > 0{' ' + unit if unit else ''}, "
                    f"got {getattr(self, key)!r}")
        if not (0.0 <= self.r0 < self.rf <= 1.0):
            raise SpecimenError(
                f"{where}: need 0 <= r0 < rf <= 1 (fractions of the radius), "
                f"got r0={self.r0!r}, rf={self.rf!r}")
        from .effects import EFFECTS          # each effect's physical range, from the registry
        for e in EFFECTS.values():
            why = e.check(getattr(self, e.symbol)) if e.kind == "parameter" else None
            if why:
                raise SpecimenError(f"{where}: {why}")
        # derived quantities of the model must be finite and positive too (a float power
        # raises OverflowError where a product gives inf)
        for label, fn in (("inertia f m R^2 / 3", lambda: self.inertia),
                          ("weight m g", lambda: self.mass * self.g),
                          ("blade area R w", lambda: self.radius * self.chord)):
            try:
                value = fn()
            except OverflowError:
                value = math.inf
            if not (math.isfinite(value) and value > 0):
                raise SpecimenError(
                    f"{where}: the {label} is {value!r}, not a positive finite number "
                    f"(the values are too extreme for floating point)")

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

    def cd0_input(self, cd0=None) -> float:
        """The ``cd0`` input to use: ``cd0`` when given, else this specimen's nominal C_D0.

        The one place that decides it, so that every function taking an
        optional ``cd0`` argument reads the same default.

        Parameters
        ----------
        cd0 : float, optional
            An explicit C_D0 input.

        Returns
        -------
        float
        """
        return self.cd0 if cd0 is None else cd0

    def replace(self, **changes) -> "SamaraParams":
        """Return a copy with ``changes`` applied (validated again).

        The copy no longer claims to come from the source file, so an error
        in ``changes`` names the specimen, not the (blameless) file.

        Parameters
        ----------
        **changes
            New values by parameter name (``mass=1.4e-4``).

        Returns
        -------
        SamaraParams
        """
        names = [fl.name for fl in fields(self) if fl.name != "source"]
        unknown = sorted(set(changes) - set(names), key=str)
        if unknown:
            hints = "".join(f"; did you mean {m[0]!r} for {k!r}?" for k in unknown
                            for m in [difflib.get_close_matches(str(k), names, n=1)] if m)
            raise SpecimenError(f"specimen {self.name!r}: unknown parameter(s) {unknown}{hints}; "
                                f"the parameters are {names}")
        return replace(self, **{"source": "", **changes})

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
        With the file, the key and the problem: unreadable file (missing, a
        directory, not UTF-8, too large), TOML syntax error, a missing or
        unknown key, a non-number (bools, strings, tables, arrays), a number
        too large for a float, a non-finite or out-of-range value, or a
        descriptive table of the wrong type.  A UTF-8 byte-order mark is
        accepted.
    """
    data = _read_toml(path)
    path = Path(path)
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
            raise SpecimenError(f"{path}: key {key!r} must be a number, got {_show(val)}")
    params = SamaraParams(source=str(path), **kw)
    info = {k: data[k] for k in SPECIMEN_KEYS["info"] if k in data}
    _check_info(path, info)
    return params, info


def _read_toml(path) -> dict:
    """The TOML table of a specimen file, or a :class:`SpecimenError` saying why not.

    A UTF-8 byte-order mark is accepted (as the CSV reader does).
    """
    try:
        path = Path(path)
    except TypeError:
        raise SpecimenError(f"a specimen file must be given as a path (str or Path), "
                            f"got {_show(path)}") from None
    if "\0" in str(path):
        raise SpecimenError(f"{str(path)!r}: specimen file not found (a path cannot contain "
                            f"a NUL byte)")
    try:
        if path.is_dir():
            raise SpecimenError(f"{path}: specimen file not found (it is a directory)")
        if not path.exists():
            raise SpecimenError(f"{path}: specimen file not found")
        if not path.is_file():
            raise SpecimenError(f"{path}: specimen file not found (it is not a regular file)")
        with path.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except (OSError, ValueError) as exc:
        if isinstance(exc, SpecimenError):
            raise
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise SpecimenError(f"{path}: cannot read specimen file ({why})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise SpecimenError(f"{path}: cannot read specimen file (larger than "
                            f"{MAX_FILE_BYTES} bytes; a specimen file is a few hundred)")
    if raw.startswith(_BOM):
        raw = raw[len(_BOM):]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecimenError(f"{path}: cannot read specimen file (not UTF-8 text: byte "
                            f"0x{raw[exc.start]:02x} at offset {exc.start}; TOML must be "
                            f"UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecimenError(f"{path}: not valid TOML ({exc})") from None
    except ValueError as exc:       # an integer beyond Python's digit limit
        where = ""
        for k, line in enumerate(text.splitlines(), 1):
            m = re.match(r"\s*([^=\s]+)\s*=\s*[+-]?[0-9_]{1000,}", line)
            if m:
                where = f"key {m.group(1)!r} at line {k}: "
                break
        raise SpecimenError(f"{path}: not valid TOML ({where}{str(exc).split(';')[0]})") from None
    except RecursionError:
        raise SpecimenError(f"{path}: not valid TOML (arrays or tables nested too deeply)") from None


def _check_info(path, info: dict) -> None:
    """The descriptive keys: strings where text is expected, finite numbers in the tables."""
    for key in ("label", "species"):
        if key in info and not isinstance(info[key], str):
            raise SpecimenError(f"{path}: key {key!r} must be a string, got {_show(info[key])}")
    if "length" in info:
        _as_number(str(path), "length", info["length"])
    for key in ("provenance", "table1", "table2", "table4"):
        if key not in info:
            continue
        table = info[key]
        if not isinstance(table, dict):
            raise SpecimenError(f"{path}: {key!r} must be a table ([{key}]), got {_show(table)}")
        for sub, val in table.items():
            if key == "provenance":
                if not isinstance(val, str):
                    raise SpecimenError(f"{path}: '{key}.{sub}' must be a string, got {_show(val)}")
            else:
                _as_number(str(path), f"{key}.{sub}", val)
