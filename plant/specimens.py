"""The specimen catalogue (Table 1 of the paper) and chord inference.

The eight specimens live as TOML data files in ``plant/data/specimens``,
each with its provenance: Table 1 (m, L, R, f_opt, C_D0,opt), Table 2
(experimental and modelled steady states), Table 4 (the variable-psi fit),
and the blade chord, which the paper does not publish and which is inferred
from the paper's modelled theta by :func:`infer_chord`.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path, PurePath

import numpy as np

from .model import DEFAULT_NODES
from .params import SamaraParams, SpecimenError, load_specimen_toml
from samara_ctrl.errors import InputError

__all__ = ["CATALOGUE", "DEFAULT_SPECIMEN", "as_params", "specimen", "specimen_info", "catalogue",
           "infer_chord"]

#: Catalogue names, in the order of Table 1.
CATALOGUE = ("samara-1", "samara-2", "samara-3", "samara-4", "samara-5",
             "norberg", "holden-1", "holden-2")
#: The built-in default specimen.
DEFAULT_SPECIMEN = "norberg"


def _data_dir():
    return resources.files("samara_ctrl.plant") / "data" / "specimens"


def _resolve(name_or_path) -> Path:
    if isinstance(name_or_path, Path) or str(name_or_path).endswith(".toml") or "/" in str(name_or_path):
        return Path(name_or_path)
    name = str(name_or_path).lower()
    if name not in CATALOGUE:
        raise SpecimenError(
            f"unknown specimen {name_or_path!r}: use a catalogue name ({', '.join(CATALOGUE)}) "
            f"or the path of a specimen .toml file")
    with resources.as_file(_data_dir() / f"{name}.toml") as path:
        return Path(path)


def specimen(name_or_path="norberg", **overrides) -> SamaraParams:
    """Load a specimen from the catalogue or from a TOML file.

    Parameters
    ----------
    name_or_path : str or Path
        A catalogue name (``samara-1`` ... ``samara-5``, ``norberg``,
        ``holden-1``, ``holden-2``) or the path of a specimen ``.toml``.
    **overrides
        Parameter values to replace (validated), e.g. ``cd0=0.2``.

    Returns
    -------
    SamaraParams

    Raises
    ------
    SpecimenError
        Unknown name, unreadable file, missing/unknown key or bad value.

    Examples
    --------
    >>> from samara_ctrl.plant import specimen
    >>> specimen("norberg").mass
    0.00013
    """
    params, _ = load_specimen_toml(_resolve(name_or_path))
    return params.replace(**overrides) if overrides else params


def as_params(spec, **overrides) -> SamaraParams:
    """The one resolver of a specimen argument: a name, a TOML path or a params object.

    Every public entry point of samara-ctrl that takes a specimen passes it
    through this function.

    Parameters
    ----------
    spec : str, Path or SamaraParams
        A catalogue name, the path of a specimen ``.toml`` file, or a
        :class:`SamaraParams` (returned as it is).
    **overrides
        Parameter values to replace (validated), e.g. ``cd0=0.2``.

    Returns
    -------
    SamaraParams

    Raises
    ------
    SpecimenError
        Unknown name, unreadable file or bad value, or a ``spec`` of another
        type (the message names the type and what is accepted).

    Examples
    --------
    >>> from samara_ctrl.plant import as_params
    >>> as_params("norberg") is as_params(as_params("norberg"))
    False
    >>> p = as_params("norberg"); as_params(p) is p
    True
    """
    if isinstance(spec, SamaraParams):
        return spec.replace(**overrides) if overrides else spec
    if isinstance(spec, (str, PurePath)):
        return specimen(spec, **overrides)
    raise SpecimenError(f"specimen must be a catalogue name, a .toml path or a SamaraParams "
                        f"(see samara_ctrl.plant.specimen), got {type(spec).__name__}")


def specimen_info(name_or_path) -> dict:
    """The descriptive tables of a specimen file (``provenance``, ``table2``, ...).

    Parameters
    ----------
    name_or_path : str or Path
        A catalogue name or the path of a specimen ``.toml``.

    Returns
    -------
    dict
        The file's tables other than the parameters.
    """
    return load_specimen_toml(_resolve(name_or_path))[1]


def catalogue() -> dict:
    """All catalogue specimens, ``{name: SamaraParams}``, in Table 1 order."""
    return {name: specimen(name) for name in CATALOGUE}


def infer_chord(params: SamaraParams, theta: float, psi: float = 0.0, cd0: float | None = None,
                *, n_nodes: int = DEFAULT_NODES) -> float:
    """Blade chord that puts the equilibrium pitch at ``theta``.

    The tip-speed ratio of Eq. 20 does not depend on a constant chord (it
    cancels), and at that lambda ``tan(theta)`` is proportional to the
    chord (Eq. 16/17), so the chord follows in closed form from C_D0, f,
    psi and a measured or modelled theta.

    Parameters
    ----------
    params : SamaraParams
        Specimen; its ``chord`` is ignored.
    theta : float
        Equilibrium pitch angle (rad), in (0, pi/2).
    psi, cd0 : float, optional
        Inputs at that equilibrium (defaults 0 and ``params.cd0``).

    n_nodes : int, optional
        Quadrature node count.

    Returns
    -------
    float
        Chord (m).

    Raises
    ------
    TrimError
        If no equilibrium exists for these inputs.
    ValueError
        If ``theta`` is not in (0, 90) deg or no positive chord gives it.
    """
    if not (0.0 < theta < math.pi / 2):
        raise InputError(f"theta must be in (0, pi/2) rad for chord inference, got {theta!r}")
    cd0 = params.cd0_input(cd0)
    p = params.replace(chord=1.0).vector()[:, None]
    u = np.array([[psi], [cd0], [0.0]])
    from .equilibrium import solve_lambda
    lam, g = solve_lambda(p, u, n_nodes=n_nodes, names=[params.name], return_g=True)
    g_unit = float(g[0])
    if not g_unit > 0:
        raise InputError(f"{params.name!r}: no positive chord gives theta={math.degrees(theta):.3f} deg "
                         f"(pitch moment has the wrong sign at lambda={lam[0]:.4g})")
    return math.tan(theta) / g_unit


