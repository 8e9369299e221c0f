"""The studies a population can run, by name, and the columns each one writes.

A study is a function of one chunk of members (and their shared trims) that
returns flat records: :class:`Study` says its name, its columns (with units)
and its ``run(chunk, trim)``.  Studies are registered on import of their
module; :func:`get_study` imports the module that defines a name on first use,
so a trim study does not import python-control.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from samara_ctrl.errors import InputError

__all__ = ["Column", "Study", "register", "get_study", "STUDY_NAMES", "DEFAULT_CHUNKS"]

#: Study name -> module (in this package) that registers it.
_MODULES = {"trim": "studies", "stability": "studies", "transient": "transient",
            "closed-loop": "closed_loop_study"}
#: The study names, in the order their columns appear in a table.
STUDY_NAMES = tuple(_MODULES)
#: Members per chunk by default: a study of several uses the smallest.  Vectorised
#: studies take big chunks (one compiled batch each); per-member simulations take
#: small ones so that the chunks spread over the workers.
DEFAULT_CHUNKS = {"trim": 4096, "stability": 4096, "transient": 64, "closed-loop": 4}
_REGISTRY: dict = {}


@dataclass(frozen=True)
class Column:
    """One column of a study's records.

    Attributes
    ----------
    name : str
        Column name (unique across studies; SI units unless the name says so,
        e.g. ``theta_deg``).
    unit : str
        Unit, ``""`` if dimensionless, ``"bool"`` for a flag.
    description : str
        One line a reader of the table understands.
    """

    name: str
    unit: str
    description: str


class Study:
    """Base class of a study (subclass, set the attributes, implement :meth:`run`).

    Attributes
    ----------
    name : str
        The name users give (``--study NAME``).
    columns : tuple of Column
        The columns :meth:`run` returns, in table order.
    needs_trim : bool
        The study uses the members' trims (default True).
    """

    name: str = ""
    columns: tuple = ()
    needs_trim: bool = True

    def check_options(self, options: dict) -> None:
        """Raise :class:`~samara_ctrl.errors.InputError` naming a bad option (before any work).

        Parameters
        ----------
        options : dict
            The study options.
        """

    def run(self, chunk, trim):
        """The records of one chunk.

        Parameters
        ----------
        chunk : Chunk
            The members (see :mod:`samara_ctrl.population.chunk`).
        trim : ChunkTrim
            Their equilibria.

        Returns
        -------
        StudyOutput
            One value per member for every column in :attr:`columns`.
        """
        raise NotImplementedError


def register(study: Study) -> Study:
    """Add ``study`` to the registry under ``study.name``.

    Parameters
    ----------
    study : Study

    Returns
    -------
    Study
        The same object (so a module can write ``register(MyStudy())``).
    """
    _REGISTRY[study.name] = study
    return study


def get_study(name: str) -> Study:
    """The registered study called ``name``.

    Parameters
    ----------
    name : str

    Returns
    -------
    Study

    Raises
    ------
    InputError
        If there is no such study (the message lists the known ones).
    """
    if name not in _MODULES:
        raise InputError(f"unknown study {name!r}; use one of {', '.join(STUDY_NAMES)}")
    if name not in _REGISTRY:
        importlib.import_module(f".{_MODULES[name]}", __package__)
    return _REGISTRY[name]
