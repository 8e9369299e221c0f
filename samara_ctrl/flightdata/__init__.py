"""Flight data: the flight record, reading and checking CSV files, synthetic flights.

This is the data layer of the model-discrepancy workflow
(:mod:`samara_ctrl.discovery`), in five modules:

=====================================  =========================================
module                                 what it holds
=====================================  =========================================
:mod:`~samara_ctrl.flightdata.record`     :class:`Flight`, the columns and their
                                          SI units, :data:`X0_DEFAULTS`,
                                          :class:`FlightDataError`, writing CSV
:mod:`~samara_ctrl.flightdata.readers`    :func:`read_flight_csv`,
                                          :func:`read_steady_csv`,
                                          :func:`read_data_csv` and the checks
                                          of each file (header, cells, units)
:mod:`~samara_ctrl.flightdata.checks`     :func:`check_flights`: frozen sensors,
                                          duplicates, unit factors against the
                                          specimen's trim
:mod:`~samara_ctrl.flightdata.synthetic`  :func:`generate_flight`,
                                          :func:`generate_steady`,
                                          :func:`effect_signature`,
                                          :func:`effect_parameters` (effects
                                          from :mod:`samara_ctrl.plant.effects`)
:mod:`~samara_ctrl.flightdata.paper`      the paper's measured Table 2 as rows
=====================================  =========================================

Every name is re-exported here: ``from samara_ctrl.flightdata import
read_data_csv, generate_flight``.

Examples
--------
>>> from samara_ctrl.flightdata import generate_flight
>>> f = generate_flight("norberg", "updraft", seed=1)
>>> f.channels.keys(), f.metadata["parameters"]
(dict_keys(['theta', 'theta_dot', 'phi_dot', 'v0']), {'w': 0.15})
"""

from .record import (CHANNELS, INPUT_COLUMNS, MAX_SPAN_S, MIN_SAMPLES, MIN_SPAN_S,
                     MIN_STEADY_PHI_DOT, SCALE_FLOOR, STEADY_CHANNELS, UNITS, X0_DEFAULTS,
                     Flight, FlightDataError, write_steady_csv)
from .checks import (STEADY_ROW_BAND, UNIT_FACTORS, check_against_trim, check_duplicates,
                     check_flights, check_frozen)
from .readers import (STEADY_DRIFT_MIN_ROWS, STEADY_DRIFT_Z, read_data_csv, read_flight_csv,
                      read_steady_csv)
from .synthetic import (DEFAULT_EFFECT_SIZE, DEFAULT_X0, EFFECT_PARAMETER, EFFECT_SIZE_UNIT,
                        EFFECTS, effect_parameters, effect_signature, generate_flight,
                        generate_steady)
from .paper import experimental_rows, experimental_steady

__all__ = [
    "CHANNELS", "INPUT_COLUMNS", "STEADY_CHANNELS", "UNITS", "X0_DEFAULTS",
    "MIN_SAMPLES", "MIN_SPAN_S", "MAX_SPAN_S", "MIN_STEADY_PHI_DOT", "SCALE_FLOOR",
    "EFFECTS", "EFFECT_PARAMETER", "EFFECT_SIZE_UNIT", "DEFAULT_EFFECT_SIZE", "DEFAULT_X0",
    "FlightDataError", "Flight", "read_flight_csv", "read_steady_csv", "read_data_csv",
    "write_steady_csv", "UNIT_FACTORS", "STEADY_DRIFT_MIN_ROWS", "STEADY_DRIFT_Z",
    "STEADY_ROW_BAND", "check_frozen", "check_duplicates", "check_against_trim", "check_flights",
    "effect_parameters", "generate_flight", "generate_steady", "effect_signature",
    "experimental_steady", "experimental_rows",
]
