"""The paper's measured steady states (McConnell & Das 2023, Table 2) as flight data.

Table 2 prints, for each catalogue specimen, the measured steady
autorotation (coning angle in degrees, spin in rev/s, sink speed in m/s);
the catalogue stores it with the specimen (:func:`samara_ctrl.plant.specimen_info`).
:func:`experimental_steady` gives one specimen's row in SI units and
:func:`experimental_rows` the rows as steady :class:`Flight` records for the
discrepancy workflow.
"""

from __future__ import annotations

import math

from samara_ctrl.plant import CATALOGUE, specimen_info

from .record import Flight

__all__ = ["experimental_steady", "experimental_rows"]


def experimental_steady(name) -> tuple[float, float, float]:
    """Table 2's experimental ``(theta, phi_dot, v0)`` of a catalogue specimen, SI.

    Parameters
    ----------
    name : str
        Catalogue specimen.

    Returns
    -------
    tuple of float
        ``theta`` (rad), ``phi_dot`` (rad/s), ``v0`` (m/s, negative).

    Raises
    ------
    SpecimenError
        If ``name`` is not a catalogue specimen.
    """
    t2 = specimen_info(name)["table2"]
    return (math.radians(t2["theta_exp_deg"]), 2 * math.pi * t2["phi_dot_exp_rev_s"],
            float(t2["v0_exp"]))


def experimental_rows(names=None) -> list:
    """Table 2's experimental steady states as steady rows for the discrepancy workflow.

    Parameters
    ----------
    names : sequence of str, optional
        Catalogue specimens (default all of :data:`samara_ctrl.plant.CATALOGUE`).

    Returns
    -------
    list of Flight
        One steady :class:`Flight` per specimen (SI ``theta``, ``phi_dot``,
        ``v0``; ``source`` ``"table2:<name>"``), in order; pass
        ``specimens=names`` to :meth:`samara_ctrl.discovery.Discovery.fit`.
    """
    rows = []
    for name in (CATALOGUE if names is None else names):
        theta, phi_dot, v0 = experimental_steady(name)
        rows.append(Flight(t=None, channels={"theta": theta, "phi_dot": phi_dot, "v0": v0},
                           source=f"table2:{name}"))
    return rows
