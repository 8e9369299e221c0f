"""Population studies: many samaras, sampled around a specimen or read from a table.

>>> from samara_ctrl.population import Population, run_study
>>> pop = Population.sample("norberg", 2000, "mass=10%,chord=5%,f=lognormal:10%", seed=1)
>>> res = run_study(pop, "trim,stability")
>>> res.fraction("stable").value                                  # doctest: +SKIP
1.0

* :mod:`~samara_ctrl.population.members`: distributions and :class:`Population`;
* :mod:`~samara_ctrl.population.registry`: the studies by name (``trim``,
  ``stability``, ``transient``, ``closed-loop``) and their columns;
* :mod:`~samara_ctrl.population.run`: :func:`run_study`;
* :mod:`~samara_ctrl.population.engines`: serial, local processes, Dask;
* :mod:`~samara_ctrl.population.result`, ``plots``, ``outputs``: the table,
  figures and the study folder;
* :mod:`~samara_ctrl.population.basin`: the release-basin map.

Names are imported on first use, so importing the package builds nothing.
"""

from samara_ctrl._lazy import lazy_names as _lazy_names

__all__ = ["Population", "PopulationError", "Distribution", "parse_vary", "run_study",
           "PopulationResult", "Fraction", "run_tasks", "write_study", "basin", "BasinMap",
           "plot_distributions", "plot_scatter", "plot_fractions", "STUDY_NAMES"]

_LAZY = {"Population": "members", "PopulationError": "members", "Distribution": "members",
         "parse_vary": "members", "run_study": "run", "PopulationResult": "result",
         "Fraction": "result", "run_tasks": "engines", "write_study": "outputs",
         "basin": "basin", "BasinMap": "basin", "plot_distributions": "plots",
         "plot_scatter": "plots", "plot_fractions": "plots", "STUDY_NAMES": "registry"}
_SUBMODULES = frozenset({"members", "registry", "chunk", "studies", "run", "result", "plots",
                         "outputs", "engines", "basin", "transient", "closed_loop_study"})

__getattr__, __dir__ = _lazy_names(__name__, globals(), _LAZY, _SUBMODULES)
