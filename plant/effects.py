"""The one registry of optional physical effects (and of the calibration tunables).

An *effect* is an option of the one model (:mod:`samara_ctrl.plant.model`):
a named model parameter, or a model input held constant, whose neutral
value switches the effect off.  Everything that needs to know about effects
reads this module and nothing else: the model's parameter defaults, the
synthetic-flight generator, the discrepancy workflow (candidate list,
bounds, optimiser scales, the neutral starting point) and the Appendix
check.  A new effect is one entry of :data:`EFFECTS`.

=============  ========  =========  =======  ==============================
effect         symbol    kind       neutral  size (what ``size`` means)
=============  ========  =========  =======  ==============================
``lev_lift``   ``k_lev`` parameter  1        the LEV lift gain itself (-)
``roll_offset`` ``psi0`` parameter  0        the offset itself (rad)
``seed_drag``  ``cds``   parameter  0        seed drag / weight at the
                                             effect-free trim sink speed
``added_mass`` ``m_a``   parameter  0        m_a / m (-)
``updraft``    ``w``     input      0        the updraft itself (m/s, up)
=============  ========  =========  =======  ==============================

The *calibration tunables* (:data:`CALIBRATION`) are the specimen values that
a fit may retune before anything is called a missing effect: ``f`` and
``cd0`` (and, for the paper's Table 4, the feathering angle ``psi``).  Their
bounds live here too, so every fit uses the same ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Effect", "Tunable", "EFFECTS", "EFFECT_NAMES", "CALIBRATION", "effect",
           "neutral_parameters"]


@dataclass(frozen=True)
class Tunable:
    """A fitted quantity: bounds and optimiser scale, possibly relative to the specimen.

    Parameters
    ----------
    symbol : str
        Model parameter or input name.
    lower, upper : float
        Bounds, multiplied by the specimen's value of ``per`` when it is set.
    scale : float
        Optimiser scale (typical size of a change), multiplied likewise.
    per : str or None
        Specimen attribute (``"mass"``, ``"f"``, ``"cd0"``) the bounds are
        relative to, or None for absolute bounds.
    unit : str
        SI unit of the symbol.
    scale_per : str or None, optional
        Specimen attribute the scale is relative to; default ``per``.
    """

    symbol: str
    lower: float
    upper: float
    scale: float
    per: str | None = None
    unit: str = "-"
    scale_per: str | None = ""

    @staticmethod
    def _ref(params, attr) -> float:
        return 1.0 if attr is None else float(getattr(params, attr))

    def bounds(self, params) -> tuple:
        """``(lower, upper)`` for the specimen ``params`` (SI units).

        Parameters
        ----------
        params : SamaraParams
            The specimen.
        """
        r = self._ref(params, self.per)
        return (self.lower * r, self.upper * r)

    def optimiser_scale(self, params) -> float:
        """Typical size of a change for the specimen ``params`` (SI units).

        Parameters
        ----------
        params : SamaraParams
            The specimen.
        """
        return self.scale * self._ref(params, self.per if self.scale_per == "" else self.scale_per)


@dataclass(frozen=True)
class Effect(Tunable):
    """One optional effect of the model.

    Parameters
    ----------
    symbol, lower, upper, scale, per, unit
        As :class:`Tunable` (the fitting bounds of the effect's value).
    name : str
        The effect's name (``"lev_lift"``).
    kind : {"parameter", "input"}
        Whether ``symbol`` is a model parameter or a model input held
        constant.
    neutral : float
        The value that switches the effect off.
    description : str
        One line: what the effect is.
    size_unit : str
        Meaning and unit of a *size* (see :meth:`value`).
    default_size : float
        Size of the synthetic flights' hidden effect, chosen for
        detectability (justified in :mod:`samara_ctrl.flightdata`).
    steady_identifiable : bool
        False when the effect does not move an equilibrium (added mass).
    """

    name: str = ""
    kind: str = "parameter"
    neutral: float = 0.0
    description: str = ""
    size_unit: str = ""
    default_size: float = 0.0
    steady_identifiable: bool = True

    def value(self, size: float, params, *, sink_speed: float | None = None,
              psi: float = 0.0, cd0: float | None = None) -> float:
        """Model value of ``symbol`` for an effect of the given ``size``.

        Parameters
        ----------
        size : float
            In the unit of :attr:`size_unit`.
        params : SamaraParams
            The specimen (with neutral effect parameters).
        sink_speed : float, optional
            ``|v0|`` (m/s) of the effect-free trim, needed by ``seed_drag``
            only; computed from ``params`` (at ``psi`` and ``cd0``) when not
            given.
        psi, cd0 : float, optional
            Inputs of that trim (default 0 rad and the specimen's C_D0).

        Returns
        -------
        float
        """
        size = float(size)
        if self.name == "seed_drag":
            if sink_speed is None:
                from .equilibrium import trim
                sink_speed = abs(trim(params, psi, params.cd0_input(cd0)).v0)
            return size * 2.0 * params.mass * params.g / (params.rho * sink_speed * sink_speed)
        if self.name == "added_mass":
            return size * params.mass
        return size


#: The effects, by name, in the order discovery tries them.
EFFECTS = {
    e.name: e for e in (
        Effect(symbol="k_lev", lower=0.2, upper=4.0, scale=0.2, name="lev_lift",
               neutral=1.0, description="leading-edge-vortex lift gain",
               size_unit="k_lev, LEV lift gain (-)", default_size=1.25),
        Effect(symbol="psi0", lower=-0.4, upper=0.4, scale=0.02, unit="rad",
               name="roll_offset", description="roll/feathering offset added to psi",
               size_unit="psi0, roll offset (rad)", default_size=math.radians(1.5)),
        Effect(symbol="cds", lower=0.0, upper=0.01, scale=1e-4, unit="m^2",
               name="seed_drag", description="seed-body drag area C_d S",
               size_unit="seed drag / weight at the effect-free trim sink speed (-)",
               default_size=0.10),
        Effect(symbol="m_a", lower=0.0, upper=20.0, scale=0.2, per="mass", unit="kg",
               name="added_mass", description="apparent (added) mass in heave",
               size_unit="m_a / m (-)", default_size=0.30, steady_identifiable=False),
        Effect(symbol="w", lower=-3.0, upper=3.0, scale=0.1, unit="m/s", kind="input",
               name="updraft", description="constant vertical wind (updraft)",
               size_unit="w, constant updraft (m/s, positive up)", default_size=0.15),
    )
}
#: Effect names (without ``"none"``).
EFFECT_NAMES = tuple(EFFECTS)

#: The calibration tunables and their bounds, shared by every fit.
CALIBRATION = {
    "f": Tunable(symbol="f", lower=0.02, upper=20.0, scale=1.0, per="f"),
    # absolute bounds (a C_D0 of 10 is far past any drag device), scale relative
    "cd0": Tunable(symbol="cd0", lower=1e-4, upper=10.0, scale=1.0, per=None, scale_per="cd0"),
    "psi": Tunable(symbol="psi", lower=-math.radians(15.0), upper=math.radians(15.0),
                   scale=0.02, unit="rad"),
}


def effect(name: str) -> Effect:
    """The registry entry of effect ``name``.

    Raises
    ------
    InputError
        If ``name`` is not an effect (the message lists the known ones).
    """
    try:
        return EFFECTS[name]
    except (KeyError, TypeError):
        from samara_ctrl.errors import InputError
        raise InputError(f"unknown effect {name!r}; known effects: "
                         f"{', '.join(EFFECT_NAMES)}") from None


def neutral_parameters() -> dict:
    """``{symbol: neutral}`` of every parameter-kind effect (the model's defaults)."""
    return {e.symbol: e.neutral for e in EFFECTS.values() if e.kind == "parameter"}
