"""Result objects that print readably and serialise to JSON: one mixin, one converter.

Every result class of samara-ctrl (a trim, a stability analysis, a
discovery result, a closed-loop run's metrics) derives from
:class:`JSONResult`.  Its :meth:`~JSONResult.to_dict` is built from the
dataclass fields by :func:`jsonable`, which turns numpy arrays and scalars
into lists and numbers, complex numbers into ``{"real", "imag"}``,
non-finite floats into ``None`` (JSON has no NaN), and nested results into
their own dictionaries.  A class adds derived entries (a value in degrees,
say) by overriding :meth:`~JSONResult._extra_dict`, and leaves fields out
of the JSON with ``field(metadata={"json": False})``.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

__all__ = ["JSONResult", "jsonable"]


def jsonable(obj):
    """A JSON-ready copy of ``obj`` (see the module docstring for the rules).

    Parameters
    ----------
    obj : object
        Numbers, strings, None, sequences, dicts, numpy arrays and scalars,
        complex numbers, or objects with a ``to_dict`` method.

    Returns
    -------
    object
        Built of dict, list, str, int, float, bool and None only.
    """
    if hasattr(obj, "to_dict") and not isinstance(obj, type):
        return jsonable(obj.to_dict())
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (complex, np.complexfloating)):
        return {"real": jsonable(obj.real), "imag": jsonable(obj.imag)}
    return obj


class JSONResult:
    """Mixin of a dataclass result: ``to_dict`` from the fields, ``to_json``."""

    def _extra_dict(self) -> dict:
        """Derived entries added after the fields (override in a subclass)."""
        return {}

    def to_dict(self) -> dict:
        """The result as a JSON-ready dictionary (fields, then derived entries)."""
        out = {f.name: jsonable(getattr(self, f.name)) for f in dataclasses.fields(self)
               if f.metadata.get("json", True)}
        out.update(jsonable(self._extra_dict()))
        return out

    def to_json(self, **kw) -> str:
        """:meth:`to_dict` as a JSON string (keyword arguments go to :func:`json.dumps`)."""
        return json.dumps(self.to_dict(), allow_nan=False, **kw)
