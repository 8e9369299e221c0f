"""Model-discrepancy workflow: find where the model and measured data disagree,
name the missing physical effect, add it, and show the gap shrink.

``Discovery(spec).fit(data)`` takes transient flights (CSV with ``t``) or
steady rows (measured equilibria, CSV without ``t``, also of several
specimens), and

1. **calibrates the baseline**: fits the paper's two tunables ``f`` and
   ``C_D0`` (and, for flights, every initial state as a nuisance per flight);
2. **localises** the baseline's residual by channel, by phase (first
   transient, settling, steady state) and by equation of motion (pitch,
   yaw, heave), each as an RMS ratio to the channel's noise;
3. **tests the named candidates** (:data:`CANDIDATES`, a view of the effect
   registry :mod:`samara_ctrl.plant.effects`), each an option of the one
   model fitted together with ``f`` and ``C_D0``;
4. **selects** with held-out data *and* an information criterion (BIC), and
   reports ``none`` unless a candidate wins on both by the stated margins
   (:data:`SELECTION_RULE`); qualifying candidates that the data cannot
   separate are reported together;
5. models the **noise** per channel (white or AR(1), from the selected
   model's residual; :mod:`~samara_ctrl.discovery.noise`) and scores
   chi2 and BIC on the prewhitened residual;
6. tests the **adequacy** of the selected model's held-out residual (chi2/N
   and whiteness per channel and phase): the verdict is ``explained``,
   ``partially explained`` or ``unexplained``, and an effect is named only
   when its model is adequate (:mod:`~samara_ctrl.discovery.adequacy`);
7. while the model is not adequate, **adds effects** by the same rule
   (forward selection, at most ``MAX_EFFECTS``), fitting in full only the
   candidates the score test ranks best; effect *families* (four LEV forms,
   two seed drags, a bias per measured channel) are registry entries;
8. reports **equivalences** found from the model (a rank-deficient joint
   sensitivity: a v0 sensor bias and an updraft) with the measurement that
   would separate them, and the **calibration shift** of ``f`` and ``C_D0``;
9. returns the **augmented plant** parameters with the effects' estimates,
   their standard errors (also the sandwich, which does not assume the model
   right) and correlations with ``f`` and ``C_D0``, and the held-out
   **gap** (normalised RMS per channel) before and after;
10. when nothing is adequate, fits a **sparse correction** of the named
    equation (a hypothesis with uncertainty, :mod:`~samara_ctrl.discovery.sparse`),
    and on request **suggests the next experiment** that best separates the
    open hypotheses (:meth:`Discovery.suggest_experiment`).

Before any fit the data are checked against the specimen
(:func:`samara_ctrl.flightdata.check_flights`).  A fitted parameter that ends
at a bound of its search range is listed in ``at_bound`` and named in the
verdict.

Layout
------
=====================  ==========================================================
module                 what it holds
=====================  ==========================================================
``estimator``          :class:`Discovery`: settings, ``fit(data)``, results ``*_``
``problem``            :class:`Problem`, the interface (``fit``, ``residuals``,
                       ``gap``, ``localise``, ``folds``, ``score``, ...);
                       :class:`DiscoveryError`
``transient``          :class:`TransientProblem`: flights, CVODES with forward
                       sensitivities (:func:`~samara_ctrl.plant.simulation.sensitivity_integrator`)
``equilibria``         :class:`SteadyRows`: trim predictions, implicit-function
                       sensitivities and the one steady least-squares fit
``prepared``           a flight's channels, noise levels and release state for the fits
``noise``              the noise model: second-difference sigma, AR(1) rho, prewhitening
``adequacy``           chi2/N and whiteness of the held-out residual; the three verdicts
``threads``            one BLAS thread around the fits (optional ``threadpoolctl``)
``steady``             :class:`SteadyProblem` (a :class:`SteadyRows`): the interface
``calibration``        the paper's Table 1 / Table 4 refit (:func:`fit_steady`), on
                       :class:`SteadyRows` (formerly ``samara_ctrl.fitting``)
``splitters``          held-out data: leave one flight / row / specimen out, time split
``selection``          the rule, BIC, held-out chi2, indistinguishability, the verdict
``candidates``         :data:`CANDIDATES` and bounds/scales, read from the registry
``results``            :class:`FitResult`, :class:`DiscoveryResult` (JSON)
``plotting``           the figures of :meth:`Discovery.plot` and ``plot_localisation``
``structure``          score-test screening, equivalences, sandwich standard errors
``sparse``             sparse correction of one equation with stability selection
``experiment``         the next flight that separates the open hypotheses
``followup``           what the estimator runs after its verdict (correction, suggestion)
=====================  ==========================================================
"""

from .calibration import fit_catalogue, fit_steady, SteadyFit, experimental_rows
from .candidates import AT_BOUND_TOL, CANDIDATES
from .equilibria import STEADY_CHANNELS, SteadyRows
from .estimator import Discovery
from .problem import DiscoveryError, Problem
from .results import DiscoveryResult, FitResult
from .adequacy import ADEQUACY_RULE, VERDICTS
from .selection import SELECTION_RULE
from .splitters import (MAX_STEADY_FOLDS, LeaveOneFlightOut, LeaveOneRowOut,
                        LeaveOneSpecimenOut, TimeSplit)
from .steady import SteadyProblem
from .transient import TransientProblem, noise_estimate
from .experiment import ExperimentSuggestion, suggest_experiment
from .sparse import LIBRARY, LibraryTerm, SparseCorrection, sparse_correction
from .structure import EQUIVALENCE_TOL

__all__ = ["CANDIDATES", "Discovery", "noise_estimate", "SELECTION_RULE", "AT_BOUND_TOL",
           "ADEQUACY_RULE", "VERDICTS",
           "MAX_STEADY_FOLDS", "SteadyProblem", "STEADY_CHANNELS", "SteadyRows",
           "TransientProblem", "Problem", "DiscoveryError", "FitResult", "DiscoveryResult",
           "LeaveOneFlightOut", "TimeSplit", "LeaveOneRowOut", "LeaveOneSpecimenOut",
           "fit_steady", "fit_catalogue", "SteadyFit", "experimental_rows",
           "ExperimentSuggestion", "suggest_experiment", "LIBRARY", "LibraryTerm",
           "SparseCorrection", "sparse_correction", "EQUIVALENCE_TOL"]
