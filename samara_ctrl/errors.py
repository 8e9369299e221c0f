"""The toolbox's exceptions: one base class, :class:`SamaraError`.

Every error samara-ctrl raises on purpose derives from :class:`SamaraError`,
so a caller (the CLI, a notebook, a flight script) can catch the toolbox's
errors, and only those, with one ``except SamaraError``.  Each class also
derives from the built-in exception a Python user would expect
(``ValueError`` for a bad value, ``TypeError`` for a wrong type,
``RuntimeError`` for a solver that could not finish), so existing
``except ValueError`` code keeps working.

This module imports nothing, so importing it is free (the CLI imports it
before it knows which subcommand will run).

=====================  ==============================  =======================
class                  raised when                     also a
=====================  ==============================  =======================
``InputError``         an argument has a bad value     ``ValueError``
``InputTypeError``     an argument has the wrong type  ``TypeError``
``SolverError``        a numerical method gave up      ``RuntimeError``
=====================  ==============================  =======================

The domain errors (``SpecimenError``, ``TrimError``, ``SimulationError``,
``FlightDataError``, ``ReportError``, ``OutputFileError``, ...) derive from
these and live beside the code that raises them; all are re-exported here
lazily by name for ``from samara_ctrl.errors import TrimError``.
"""

from __future__ import annotations

__all__ = ["SamaraError", "InputError", "InputTypeError", "SolverError"]


class SamaraError(Exception):
    """Base class of every error samara-ctrl raises on purpose."""


class InputError(SamaraError, ValueError):
    """An argument, a file value or a setting has a bad value (the message says which)."""


class InputTypeError(SamaraError, TypeError):
    """An argument has the wrong type (the message says which and what is expected)."""


class SolverError(SamaraError, RuntimeError):
    """A numerical method could not finish (the message says what was tried)."""


#: domain errors re-exported by name: ``from samara_ctrl.errors import TrimError``
_DOMAIN = {
    "SpecimenError": "samara_ctrl.plant.params",
    "TrimError": "samara_ctrl.plant.equilibrium",
    "SimulationError": "samara_ctrl.plant.simulation",
    "FlightDataError": "samara_ctrl.flightdata",
    "ReportError": "samara_ctrl.report",
    "OutputFileError": "samara_ctrl.output_files",
    "UnreachableReference": "samara_ctrl.controllers.reachability",
}


def __getattr__(name):
    if name in _DOMAIN:
        import importlib
        return getattr(importlib.import_module(_DOMAIN[name]), name)
    raise AttributeError(f"module 'samara_ctrl.errors' has no attribute {name!r}")
