"""Population studies: many samaras, sampled around a specimen or read from a table.

See :mod:`samara_ctrl.population.members` (distributions, populations),
:mod:`~samara_ctrl.population.registry` (studies by name),
:mod:`~samara_ctrl.population.engines` (serial, processes, Dask) and
:mod:`~samara_ctrl.population.basin` (the release-basin map).
"""
