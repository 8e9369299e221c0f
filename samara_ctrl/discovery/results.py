"""Result dataclasses of the discrepancy workflow (JSON via :class:`~samara_ctrl.results.JSONResult`).

:class:`FitResult`
    one fitted model (the baseline or a candidate);
:class:`DiscoveryResult`
    the whole outcome, as :meth:`Discovery.report` returns it (its
    :meth:`~samara_ctrl.results.JSONResult.to_dict` is the ``discover
    --json`` file).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from samara_ctrl.results import JSONResult

__all__ = ["FitResult", "DiscoveryResult"]


@dataclass
class FitResult(JSONResult):
    """One fitted model (baseline or a candidate).

    Attributes
    ----------
    name : str
        Candidate name (``"none"`` for the baseline).
    parameters : dict
        Estimates by label (SI).
    stderr : dict
        Standard errors by label.
    correlation : dict
        ``"a~b"``: correlation of two estimates.
    chi2 : float
        Sum of squared normalised residuals (RSS for steady data without sigma).
    n : int
        Number of residuals.
    k : int
        Number of fitted values (with the per-flight initial states).
    bic : float
        Bayesian information criterion.
    success : bool
        The optimiser converged.
    message : str
        The optimiser's message.
    nuisance : list
        Per flight, the fitted initial-state offsets (not in the JSON).
    at_bound : list of dict
        Fitted parameters at (within ``AT_BOUND_TOL`` of) a bound of the
        search range: ``{"parameter", "estimate", "bound", "limit"}``.
    stderr_robust : dict
        Sandwich (Newey-West) standard errors by label, which assume neither
        the model right nor the noise white (:mod:`~.structure`); empty
        where not computed (steady rows, held-out folds).
    design : dict or None
        Flights, all-data fits: the scaled solution, residual and Jacobian
        (not in the JSON), for the one-step held-out refits
        (:func:`~samara_ctrl.discovery.structure.loo_values`).
    """

    name: str
    parameters: dict
    stderr: dict
    correlation: dict
    chi2: float
    n: int
    k: int
    bic: float
    success: bool
    message: str
    nuisance: list = field(default_factory=list, metadata={"json": False})
    at_bound: list = field(default_factory=list)
    stderr_robust: dict = field(default_factory=dict)
    design: object = field(default=None, repr=False, compare=False, metadata={"json": False})


@dataclass
class DiscoveryResult(JSONResult):
    """The outcome of :meth:`Discovery.fit`, field by field as in its JSON report.

    Attributes
    ----------
    effect : str
        Selected effect, or ``"none"``; several effects are joined by ``+``.
    effects : list of str
        The named effects (empty for ``"none"``).
    verdict : str
        ``"explained"``, ``"partially explained"`` or ``"unexplained"``.
    verdict_text : str
        The outcome in words (what the selection and the adequacy test saw).
    hypothesis : str or None
        The best candidate when it is not named (the verdict is not ``explained``).
    selected : str
        The selection rule's choice before the adequacy test.
    adequacy : dict
        chi2/N of the held-out residual (whitened), its threshold, whiteness
        and the same by channel (and phase); ``where`` structure remains.
    adequacy_rule : dict
        The adequacy test's settings.
    noise_model : dict
        Per channel ``{"sigma", "rho"}`` (AR(1); ``rho`` None for steady rows).
    indistinguishable_from : list of str
        Qualifying candidates the data cannot tell apart from ``effect``.
    equivalences : list of dict
        Pairs of the named (or best) effects and candidates that predict the
        same outputs, with the unmeasured channels that would separate them
        (:func:`~samara_ctrl.discovery.structure.equivalences`).
    at_bound : list of dict
        The selected fit's parameters at a bound of the search range.
    parameters : dict
        ``{label: {"estimate", "stderr", "stderr_robust"}}`` of the selected fit
        (``stderr_robust``: the sandwich, which does not assume the model right).
    effect_parameter : str or None
        The model symbol(s) the effect(s) add (joined by ``+``).
    calibration_shift : dict
        ``f`` and ``cd0`` of the baseline and of the model with the effects,
        and their change (also in robust standard errors): calibration and
        discrepancy are confounded.
    correlation : dict
        Correlations of the selected fit's estimates.
    gap_before, gap_after : dict
        Held-out normalised RMS per channel (and ``all``), baseline and selection.
    gap_shrink : float or None
        ``gap_before["all"] / gap_after["all"]``.
    noise_floor : dict
        The noise level in the unit of the gap.
    gap_vs_truth : dict or None
        ``before``/``after`` gaps against the clean signal (generated data).
    holdout : str
        How data were held out.
    selection_rule : dict
        The rule applied.
    data : str
        ``"transient"`` or ``"steady"``.
    candidates : list of dict
        Per candidate: score, ``delta_bic``, ``holdout_improvement``, gap,
        parameters, ``at_bound`` (and ``identifiable``/``note``); models that
        add an effect to a ``parent`` also the comparison with it; candidates
        screened out by the score test their ``predicted_chi2_drop``.
    path : list of dict
        The forward selection: each stage's model and whether it was adequate.
    localisation : dict
        Where the baseline misses.
    elapsed_s : float
        Run time (s).
    correction : dict or None
        When the verdict is not ``explained`` (flights): a sparse correction
        of the named equation, a hypothesis with uncertainty, not a named
        effect (:func:`~samara_ctrl.discovery.sparse.sparse_correction`).
    suggestion : dict or None
        The next experiment, when asked (:meth:`Discovery.suggest_experiment`).
    """

    effect: str
    effects: list
    verdict: str
    verdict_text: str
    hypothesis: object
    selected: str
    adequacy: dict
    adequacy_rule: dict
    noise_model: dict
    indistinguishable_from: list
    equivalences: list
    at_bound: list
    parameters: dict
    effect_parameter: object
    calibration_shift: dict
    correlation: dict
    gap_before: dict
    gap_after: dict
    gap_shrink: object
    noise_floor: dict
    gap_vs_truth: object
    holdout: str
    selection_rule: dict
    data: str
    candidates: list
    path: list
    localisation: dict
    elapsed_s: float
    correction: object = None
    suggestion: object = None
