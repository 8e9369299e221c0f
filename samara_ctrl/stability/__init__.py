"""Stability analysis of the autorotation equilibrium (paper Secs. 4, 5 and Appendix).

Everything starts from ``A_e``, the exact AD Jacobian of the one model at the
trim (Eq. 29).  The package has five modules; every public name is
re-exported here, so ``from samara_ctrl.stability import analyse,
eigen_sweep, routh_array, check_appendix`` works.

=============================================  ==========================================
module                                         contents
=============================================  ==========================================
:mod:`~samara_ctrl.stability.analysis`         :func:`analyse` and
                                               :class:`StabilityAnalysis`; ``A_e*`` and
                                               ``A_bar_e`` (:func:`decompose`, Eq. 31),
                                               eigenvalues, rise time, Eq. 30
:mod:`~samara_ctrl.stability.criteria`         :class:`Criterion`, the criteria list
                                               (:func:`evaluate_criteria`) and the C_D0
                                               bounds of Eqs. 26, 42 and 44
:mod:`~samara_ctrl.stability.sweeps`           Fig. 10 (:func:`eigen_sweep`) and
                                               Figs. 5-6 (:func:`psi_sweep`)
:mod:`~samara_ctrl.stability.routh`            the Routh-Hurwitz test
                                               (:func:`routh_array`): floating point by
                                               default, exact rational eps series
                                               behind its ``exact`` option
:mod:`~samara_ctrl.stability.appendix`         the Appendix (A1-A12) checked against the
                                               exact Jacobian (:func:`check_appendix`)
=============================================  ==========================================

Importing the package builds no CasADi function; the first analysis does.
"""

from .analysis import (Eigenvalue, StabilityAnalysis, analyse, charpoly_eq30, decompose,
                       eigen_table, rise_time)
from .appendix import (ENTRIES, ERRATA, ERRATUM_TOL, NOTES, ZERO_FLOOR, AppendixCheck,
                       EntryCheck, check_appendix, corrected_entries, printed_entries)
from .criteria import (PSI0_NOTE, ROLES, Criterion, cd0_bound_eq26, cd0_bound_eq42,
                       cd0_bound_eq44, cd0_bounds, evaluate_criteria)
from .routh import RouthResult, routh_array
from .sweeps import EigenSweep, PsiSweep, eig_distance, eigen_sweep, psi_sweep

__all__ = [
    # analysis
    "Eigenvalue", "StabilityAnalysis", "analyse", "decompose", "charpoly_eq30",
    "eigen_table", "rise_time",
    # criteria
    "Criterion", "evaluate_criteria", "cd0_bounds", "ROLES", "PSI0_NOTE",
    "cd0_bound_eq26", "cd0_bound_eq42", "cd0_bound_eq44",
    # sweeps
    "EigenSweep", "eigen_sweep", "eig_distance", "PsiSweep", "psi_sweep",
    # routh
    "RouthResult", "routh_array",
    # appendix
    "ENTRIES", "ERRATA", "NOTES", "ZERO_FLOOR", "ERRATUM_TOL",
    "printed_entries", "corrected_entries", "check_appendix", "EntryCheck", "AppendixCheck",
]
