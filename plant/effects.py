"""The one registry of optional physical effects (and of the calibration tunables).

An *effect* is an option of the one model (:mod:`samara_ctrl.plant.model`):
a named model parameter, or a model input held constant, whose neutral
value switches the effect off.  Everything that needs to know about effects
reads this module and nothing else: the model's parameter defaults, the
synthetic-flight generator, the discrepancy workflow (candidate list,
bounds, optimiser scales, the neutral starting point) and the Appendix
check.  A new effect is one entry of :data:`EFFECTS`.

Effects come in *families* (``family``): different plausible forms of one
physical effect, each a one-parameter entry, so that discovery can name the
family when the data cannot tell its forms apart, and combine forms
(forward selection) when one form is not enough.

================  ===========  =========  =======  ==========  ===========================
effect            symbol       kind       neutral  family      size (what ``size`` means)
================  ===========  =========  =======  ==========  ===========================
``lev_lift``      ``k_lev``    parameter  1        lev         LEV gain on C_L in lift and
                                                               induced drag (-)
``lev_lift_only`` ``k_levl``   parameter  1        lev         LEV gain on the lift terms
                                                               only (-)
``lev_drag``      ``k_levd``   parameter  1        lev         gain on the induced drag
                                                               ``C_L sin(alpha)`` only (-)
``lev_span``      ``k_lspan``  parameter  0        lev         spanwise LEV: C_L times
                                                               ``1 + s (1 - r/R)`` (s, -)
``roll_offset``   ``psi0``     parameter  0        roll_offset the offset itself (rad)
``seed_drag``     ``cds``      parameter  0        seed_drag   quadratic seed drag / weight
                                                               at the trim sink speed
``seed_drag_lin`` ``cdl``      parameter  0        seed_drag   linear seed drag / weight
                                                               at the trim sink speed
``added_mass``    ``m_a``      parameter  0        added_mass  m_a / m (-)
``updraft``       ``w``        input      0        updraft     the updraft (m/s, up)
``theta_bias``    ``b_theta``  sensor     0        sensor_bias bias of measured theta (rad)
``phi_dot_bias``  ``b_phi_dot`` sensor    0        sensor_bias bias of measured phi_dot
                                                               (rad/s)
``v0_bias``       ``b_v0``     sensor     0        sensor_bias bias of measured v0 (m/s)
================  ===========  =========  =======  ==========  ===========================

A *sensor* effect is not part of the equations of motion: it adds a
constant to one measured channel (``channel``) in the measurement model of
the discovery fits.

The *calibration tunables* (:data:`CALIBRATION`) are the specimen values that
a fit may retune before anything is called a missing effect: ``f`` and
``cd0`` (and, for the paper's Table 4, the feathering angle ``psi``).  Their
bounds live here too, so every fit uses the same ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Effect", "Tunable", "EFFECTS", "EFFECT_NAMES", "CALIBRATION", "effect",
           "neutral_parameters", "FAMILIES", "sensor_effects"]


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
    family : str
        The physical effect this entry is one form of (``"lev"`` for every
        LEV form); default the effect's name.
    channel : str or None
        Sensor effects: the measured channel the bias is added to.
    valid : tuple or None
        Physical range of a parameter-kind effect, checked when a specimen
        is built: ``("gt", a)`` (> a) or ``("ge", a)`` (>= a); None: any
        finite value.
    sense : str or None
        The physical sense of the effect, checked before discovery names it:
        ``"adds_lift"`` (a LEV adds lift) means the blade's out-of-plane
        aerodynamic force at the fitted trim must not be significantly
        smaller with the fitted values of the candidate's ``adds_lift``
        entries than with them neutral (a LEV gain below 1 is a lift
        *loss*, such as tip loss, not a LEV); None: any value in :attr:`valid`.
    """

    name: str = ""
    kind: str = "parameter"
    neutral: float = 0.0
    description: str = ""
    size_unit: str = ""
    default_size: float = 0.0
    steady_identifiable: bool = True
    family: str = ""
    channel: str | None = None
    valid: tuple | None = None
    sense: str | None = None

    def __post_init__(self):
        if not self.family:
            object.__setattr__(self, "family", self.name)

    def check(self, value: float) -> str | None:
        """Why ``value`` is outside the physical range :attr:`valid` (None if inside).

        Parameters
        ----------
        value : float
            A value of :attr:`symbol` (SI).

        Returns
        -------
        str or None
        """
        if self.valid is None:
            return None
        op, a = self.valid
        if (op == "gt" and value > a) or (op == "ge" and value >= a):
            return None
        return (f"{self.symbol!r} ({self.description}) must be {'>' if op == 'gt' else '>='} "
                f"{a:g}{'' if self.unit == '-' else ' ' + self.unit}, got {value!r}")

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
        if self.size_per == "sink_speed":
            if sink_speed is None:
                from .equilibrium import trim
                sink_speed = abs(trim(params, psi, params.cd0_input(cd0)).v0)
            weight = params.mass * params.g
            if self.symbol == "cds":            # 1/2 rho cds v^2 = size m g
                return size * 2.0 * weight / (params.rho * sink_speed * sink_speed)
            return size * weight / sink_speed   # cdl v = size m g
        if self.size_per == "mass":
            return size * params.mass
        return size

    @property
    def size_per(self) -> str | None:
        """What a size is relative to: ``"sink_speed"`` (seed drags), ``"mass"`` or None."""
        if self.symbol in ("cds", "cdl"):
            return "sink_speed"
        return "mass" if self.per == "mass" else None


#: The effects, by name, in the order discovery tries them.
EFFECTS = {
    e.name: e for e in (
        Effect(symbol="k_lev", lower=0.2, upper=4.0, scale=0.2, name="lev_lift",
               neutral=1.0, description="leading-edge-vortex gain on C_L (lift and induced drag)",
               size_unit="k_lev, LEV lift gain (-)", default_size=1.25, family="lev",
               valid=("gt", 0.0), sense="adds_lift"),
        Effect(symbol="k_levl", lower=0.2, upper=4.0, scale=0.2, name="lev_lift_only",
               neutral=1.0, description="leading-edge-vortex gain on the lift terms only",
               size_unit="k_levl, LEV gain on lift only (-)", default_size=1.25, family="lev",
               valid=("gt", 0.0), sense="adds_lift"),
        Effect(symbol="k_levd", lower=0.0, upper=10.0, scale=0.2, name="lev_drag",
               neutral=1.0, description="gain on the induced drag C_L sin(alpha) only",
               size_unit="k_levd, induced-drag gain (-)", default_size=1.5, family="lev",
               valid=("ge", 0.0)),
        Effect(symbol="k_lspan", lower=-0.95, upper=10.0, scale=0.2, name="lev_span",
               neutral=0.0, description="spanwise LEV: C_L times 1 + s (1 - r/R), stronger "
               "inboard", size_unit="s, inboard LEV slope (-)", default_size=0.5,
               family="lev", valid=("gt", -1.0),
               sense="adds_lift"),
        Effect(symbol="psi0", lower=-0.4, upper=0.4, scale=0.02, unit="rad",
               name="roll_offset", description="roll/feathering offset added to psi",
               size_unit="psi0, roll offset (rad)", default_size=math.radians(1.5)),
        Effect(symbol="cds", lower=0.0, upper=0.01, scale=1e-4, unit="m^2",
               name="seed_drag", description="seed-body drag area C_d S (quadratic drag)",
               size_unit="seed drag / weight at the effect-free trim sink speed (-)",
               default_size=0.10, family="seed_drag", valid=("ge", 0.0)),
        Effect(symbol="cdl", lower=0.0, upper=100.0, scale=1.0, per="mass", unit="N s/m",
               name="seed_drag_lin", description="linear seed-body drag coefficient",
               size_unit="linear seed drag / weight at the effect-free trim sink speed (-)",
               default_size=0.10, family="seed_drag", valid=("ge", 0.0)),
        Effect(symbol="m_a", lower=0.0, upper=20.0, scale=0.2, per="mass", unit="kg",
               name="added_mass", description="apparent (added) mass in heave",
               size_unit="m_a / m (-)", default_size=0.30, steady_identifiable=False,
               valid=("ge", 0.0)),
        Effect(symbol="w", lower=-3.0, upper=3.0, scale=0.1, unit="m/s", kind="input",
               name="updraft", description="constant vertical wind (updraft)",
               size_unit="w, constant updraft (m/s, positive up)", default_size=0.15),
        Effect(symbol="b_theta", lower=-0.3, upper=0.3, scale=0.01, unit="rad", kind="sensor",
               name="theta_bias", description="constant bias of the measured theta",
               size_unit="bias (rad)", default_size=math.radians(2.0), family="sensor_bias",
               channel="theta"),
        Effect(symbol="b_phi_dot", lower=-30.0, upper=30.0, scale=0.5, unit="rad/s",
               kind="sensor", name="phi_dot_bias",
               description="constant bias of the measured phi_dot", size_unit="bias (rad/s)",
               default_size=5.0, family="sensor_bias", channel="phi_dot"),
        Effect(symbol="b_v0", lower=-2.0, upper=2.0, scale=0.05, unit="m/s", kind="sensor",
               name="v0_bias", description="constant bias of the measured v0",
               size_unit="bias (m/s)", default_size=0.1, family="sensor_bias", channel="v0"),
    )
}
#: What each :attr:`Effect.sense` asks, in words.
SENSES = {"adds_lift": "a LEV adds lift (a gain below 1 is a lift loss, such as tip loss)"}
#: Effect names (without ``"none"``).
EFFECT_NAMES = tuple(EFFECTS)
#: Family -> the names of its forms, in registry order.
FAMILIES = {}
for _e in EFFECTS.values():
    FAMILIES.setdefault(_e.family, []).append(_e.name)
FAMILIES = {k: tuple(v) for k, v in FAMILIES.items()}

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


def sensor_effects() -> dict:
    """``{channel: Effect}`` of the sensor-kind effects (biases on measured channels)."""
    return {e.channel: e for e in EFFECTS.values() if e.kind == "sensor"}
