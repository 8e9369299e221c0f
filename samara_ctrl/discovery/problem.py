"""The discovery problem interface: what the estimator asks of the data.

:class:`~samara_ctrl.discovery.Discovery` runs the same workflow on two
kinds of data, each behind one :class:`Problem`:

* :class:`~samara_ctrl.discovery.transient.TransientProblem`: flights
  (time series), predicted by CVODES with forward sensitivities;
* :class:`~samara_ctrl.discovery.steady.SteadyProblem`: rows of measured
  equilibria, predicted by the trim with implicit-function sensitivities.

The estimator never looks inside the data: it asks the problem for its
held-out folds, fits each candidate, scores it on held-out data, localises
the baseline's residual and builds the augmented plant.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from samara_ctrl.errors import SamaraError

__all__ = ["Problem", "DiscoveryError", "EQUATIONS"]

#: Equation of motion -> the measured channels that show its misfit.
EQUATIONS = {"pitch": ("theta", "theta_dot"), "yaw": ("phi_dot", "phi"), "heave": ("v0", "z")}


class DiscoveryError(SamaraError, ValueError):
    """The data or the settings cannot support the discrepancy workflow (the message says why)."""


def equation_summary(channels: dict) -> tuple:
    """Per equation of motion, the worst channel's ratio, and the worst equation.

    Parameters
    ----------
    channels : dict
        RMS ratio (residual / noise) per measured channel.

    Returns
    -------
    tuple
        ``(equations, worst)``: ``{equation: ratio or None}`` and the name of
        the equation with the largest ratio.
    """
    equations = {eq: max([channels[c] for c in cs if c in channels], default=None)
                 for eq, cs in EQUATIONS.items()}
    worst = max((e for e in equations if equations[e] is not None), key=lambda e: equations[e])
    return equations, worst


class Problem(ABC):
    """One kind of data, as the discovery estimator sees it.

    A problem holds the (checked, prepared) data and the nominal specimen;
    it knows how its data are held out (:attr:`holdout`, :meth:`folds`).

    Attributes
    ----------
    kind : str
        ``"transient"`` or ``"steady"`` (the ``data`` entry of the report).
    holdout : str
        How data are held out, in words (the ``holdout`` entry of the report).
    """

    kind: str = ""
    holdout: str = ""

    @abstractmethod
    def folds(self) -> list:
        """The held-out splits of the data.

        Returns
        -------
        list
            One ``(train, test)`` pair per fold, in the problem's own index
            type (flight indices and sample masks, or row indices).
        """

    @abstractmethod
    def fit(self, name: str, train=None):
        """Fit candidate ``name`` (with the calibration tunables) on training data.

        Parameters
        ----------
        name : str
            ``"none"`` (the recalibrated baseline) or an effect name.
        train : optional
            Training part (default the estimation data: all of it, or the
            training part of a single split).

        Returns
        -------
        FitResult
        """

    @abstractmethod
    def residuals(self, fit, test=None) -> list:
        """Model minus data of a fitted model.

        Parameters
        ----------
        fit : FitResult
            A fit of this problem.
        test : optional
            Which data (default all).

        Returns
        -------
        list
            Residuals per flight (dict by channel) or per row.
        """

    @abstractmethod
    def gap(self, residuals, test=None) -> dict:
        """Normalised RMS gap per channel and over all channels (key ``"all"``).

        Parameters
        ----------
        residuals : list
            As returned by :meth:`residuals` (or held-out predictions).
        test : optional
            The data they belong to.

        Returns
        -------
        dict
        """

    @abstractmethod
    def localise(self, fit) -> dict:
        """Where a fit (the baseline) misses: by channel, phase and equation of motion.

        Parameters
        ----------
        fit : FitResult
            The recalibrated baseline.

        Returns
        -------
        dict
            ``unit``, ``channels``, ``phases``, ``equations``,
            ``worst_channel``, ``worst_phase``, ``worst_equation`` (and
            per-row errors for steady data).
        """

    @abstractmethod
    def score(self, name: str, fit) -> dict:
        """Held-out score of candidate ``name`` over every fold.

        Parameters
        ----------
        name : str
            Candidate.
        fit : FitResult
            Its fit on the estimation data (warm start, BIC).

        Returns
        -------
        dict
            ``bic``, ``holdout_chi2``, ``gap``, ``parameters`` (and
            ``truth_gap`` when the data carry their clean values).
        """

    #: Channels measured anywhere in the data (a sensor bias needs its channel).
    measured: set = set()

    def identifiable(self, name: str) -> bool:
        """Whether candidate ``name`` can move the predictions of this data at all.

        A sensor bias needs its channel measured (:attr:`measured`).

        Parameters
        ----------
        name : str
            Candidate.

        Returns
        -------
        bool
        """
        from .candidates import candidate_effects
        return all(e.channel in self.measured for e in candidate_effects(name)
                   if e.kind == "sensor")

    def not_identifiable(self, name: str) -> dict:
        """The score entry of a candidate that :meth:`identifiable` rejects.

        Parameters
        ----------
        name : str
            Candidate.

        Returns
        -------
        dict
            ``identifiable`` False, the scores None and a ``note``.
        """
        from .candidates import candidate_effects
        sensor = [e.channel for e in candidate_effects(name) if e.kind == "sensor"
                  and e.channel not in self.measured]
        why = (f"{name}: channel {', '.join(sensor)} is not measured" if sensor else
               f"{name} does not move the predictions")
        return {"identifiable": False, "bic": None, "holdout_chi2": None, "gap": None,
                "parameters": None, "note": why}

    def screen(self, fit, names) -> dict:
        """Predicted chi2 drop of adding each of ``names`` to ``fit`` (the score test).

        Parameters
        ----------
        fit : FitResult
            A fitted model.
        names : list of str
            Single effects.

        Returns
        -------
        dict
            ``{name: drop}``; this default says nothing (every drop infinite).
        """
        return {n: float("inf") for n in names}

    def equivalences(self, fit, names) -> list:
        """Candidates that predict the same data as ``fit``'s effects (none by default).

        Parameters
        ----------
        fit : FitResult
            A fitted model with effects.
        names : list of str
            Every single-effect candidate.

        Returns
        -------
        list of dict
            See :func:`~samara_ctrl.discovery.structure.equivalences`.
        """
        return []

    def noise_model(self, fit):
        """The noise model from ``fit``'s residual, or None (not a time series).

        Parameters
        ----------
        fit : FitResult
            A fitted model (the one the selection chose).

        Returns
        -------
        dict or None
            ``{channel: {"sigma", "rho", ...}}`` (see
            :func:`~samara_ctrl.discovery.noise.ar1_noise_model`).
        """
        return None

    @abstractmethod
    def truth_gap(self, scores: dict, effect: str):
        """``{"before", "after"}`` held-out gaps against the clean signal, or None.

        Parameters
        ----------
        scores : dict
            Scores by candidate (from :meth:`score`).
        effect : str
            The selected candidate.

        Returns
        -------
        dict or None
            None unless the data carry their clean values (generated data).
        """

    @abstractmethod
    def noise_floor(self, final) -> dict:
        """The noise level in the unit of :meth:`gap`.

        Parameters
        ----------
        final : FitResult
            The selected fit.

        Returns
        -------
        dict
        """

    @abstractmethod
    def augmented(self, final):
        """The plant with the selected fit's parameters.

        Parameters
        ----------
        final : FitResult
            The selected fit.

        Returns
        -------
        SamaraParams or dict of SamaraParams
        """
