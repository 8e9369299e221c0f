"""The closed-loop study: each member under each controller, scenario and its own gust.

Per member, every controller x scenario of the options is flown with
:func:`samara_ctrl.closed_loop.run_scenario` on the member's parameters
(its ``cd0`` input as nominal C_D0; the controller sets psi and the wind is
the scenario's, so the member's ``psi`` and ``w`` inputs are not used).  The
scenarios' criteria are those of :mod:`samara_ctrl.closed_loop.scenarios`.

Gust realisation: one Dryden realisation per member
(:func:`~samara_ctrl.closed_loop.dryden_turbulence`), its seed drawn from
``chunk.rng(j, stream=RNG_STREAM)`` -- so it depends only on the population
seed and the member's index -- and the same for every controller and
scenario of the member (a fair comparison between controllers).  It
replaces the default disturbance of the scenarios in ``gust_in`` (the 1-cos
gust of ``gust``); the others fly their default (still air for the steps).

Options (keys of ``chunk.options``; the dict is shared with the other
studies, so every key is named for this study and the others are ignored):

``controllers``
    Sequence of ``"open"``, ``"lqr"``, ``"mpc"`` (default ``("lqr",)``).
``scenarios``
    Sequence of :data:`~samara_ctrl.closed_loop.SCENARIOS` (default
    ``("heave-step", "gust")``).
``gust_sigma``
    RMS of the Dryden gust (m/s), >= 0 (default 0.3).
``gust_length_scale``
    Its scale length (m), > 0 (default 5).
``gust_in``
    The scenarios flown through the member's Dryden gust (default
    ``("gust",)``; add ``"heave-step"`` for a step in turbulence).
``closed_loop_t_end``, ``closed_loop_dt``
    Run length (s, > 2, default 4) and sample time (s, > 0, default 0.02).
``mpc_solver``
    MPC solver (:data:`samara_ctrl.controllers.SOLVERS`; default the MPC's).
``mpc_options``
    More :class:`~samara_ctrl.controllers.MPCController` options (default
    ``{"codegen": False}``: every member is its own model, and compiling
    its prediction model costs ~10-15 s and one cached library per member,
    against ~1 s of CasADi's virtual machine over a 4 s run).
``margins``
    Write the LQR's loop margins (default True; about 20-60 ms a design).

Columns: ``cl_<controller>_<scenario>_<field>`` (scenario with ``_`` for
``-``), see :meth:`ClosedLoopStudy.columns_for`; they depend on the options,
:attr:`ClosedLoopStudy.columns` lists those of the defaults.  A member
whose trim failed, or a combination that raises a toolbox error
(TrimError, ActuatorRangeError, UnreachableReference, a solver failure),
has NaN / False values and the error
``"closed-loop <controller>/<scenario>: <message>"`` (several joined by
``"; "``).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from samara_ctrl.errors import InputError, SamaraError

from .chunk import StudyOutput
from .registry import Column, Study, register
from .transient import member_params

__all__ = ["ClosedLoopStudy", "CONTROLLERS", "DEFAULTS", "RNG_STREAM", "combination_prefix",
           "member_gust", "scenario_record"]

#: The controllers a study can fly.
CONTROLLERS = ("open", "lqr", "mpc")
#: Option defaults.
DEFAULTS = {"controllers": ("lqr",), "scenarios": ("heave-step", "gust"), "gust_sigma": 0.3,
            "gust_length_scale": 5.0, "gust_in": ("gust",), "closed_loop_t_end": 4.0,
            "closed_loop_dt": 0.02, "mpc_solver": None, "mpc_options": {"codegen": False},
            "margins": True}
#: The :meth:`Chunk.rng` stream of the gust seeds.
RNG_STREAM = 2
#: Per combination: field, unit, description.
_FIELDS = (
    ("settled", "bool", "the scenario's settling criterion holds"),
    ("settling_time", "s", "time after the step/gust onset to stay within tolerance (NaN: never)"),
    ("peak_dev_theta_deg", "deg", "largest |theta - trim theta|"),
    ("peak_dev_v0", "m/s", "largest |v0 - trim v0|"),
    ("limit_violation", "", "worst excursion of a command or actuator beyond its limit "
                            "(rad for psi, - for C_D0; 0 inside)"),
    ("saturated_fraction", "", "fraction of controller samples with a command at a limit"),
    ("fallbacks", "", "samples where the controller fell back (count)"),
    ("criteria_hold", "bool", "the scenario's pass/fail criteria hold"),
)
_MARGIN_FIELDS = (
    ("disk_margin", "", "LQR disk margin (the MIMO bound for a 2-input loop, else the channel's)"),
    ("gain_margin_db", "dB", "LQR smallest classical gain-increase margin over the channels "
                             "(inf: unbounded)"),
    ("phase_margin_deg", "deg", "LQR smallest classical phase margin over the channels "
                                "(inf: unbounded)"),
)


def combination_prefix(controller: str, scenario: str) -> str:
    """Column prefix of one controller x scenario, e.g. ``cl_lqr_heave_step_``.

    Parameters
    ----------
    controller : str
        One of :data:`CONTROLLERS`.
    scenario : str
        A scenario name.

    Returns
    -------
    str
    """
    return f"cl_{controller}_{scenario.replace('-', '_')}_"


def _names(options, key, allowed):
    val = options.get(key, DEFAULTS[key])
    val = (val,) if isinstance(val, str) else val
    if not isinstance(val, (list, tuple)) or not all(isinstance(v, str) for v in val):
        raise InputError(f"closed-loop option {key!r} must be a sequence of names from "
                         f"{', '.join(allowed)}, got {val!r}")
    bad = [v for v in val if v not in allowed]
    if bad:
        raise InputError(f"closed-loop option {key!r}: unknown {bad}; use {', '.join(allowed)}")
    if len(set(val)) != len(val):
        raise InputError(f"closed-loop option {key!r} names one twice: {list(val)}")
    return tuple(val)


def _number(options, key, *, gt=None, ge=None, unit=""):
    val = options.get(key, DEFAULTS[key])
    ok = not isinstance(val, bool) and isinstance(val, numbers.Real) and math.isfinite(val) \
        and (gt is None or val > gt) and (ge is None or val >= ge)
    if not ok:
        need = f"> {gt:g}" if gt is not None else f">= {ge:g}"
        raise InputError(f"closed-loop option {key!r} must be a number {need} ({unit}), "
                         f"got {val!r}")
    return float(val)


def _settings(options: dict) -> dict:
    from samara_ctrl.closed_loop import SCENARIOS
    from samara_ctrl.closed_loop.scenarios import T_CHECK

    s = {"controllers": _names(options, "controllers", CONTROLLERS),
         "scenarios": _names(options, "scenarios", SCENARIOS),
         "gust_in": _names(options, "gust_in", SCENARIOS),
         "gust_sigma": _number(options, "gust_sigma", ge=0.0, unit="m/s"),
         "gust_length_scale": _number(options, "gust_length_scale", gt=0.0, unit="m"),
         "closed_loop_t_end": _number(options, "closed_loop_t_end", gt=T_CHECK, unit="s"),
         "closed_loop_dt": _number(options, "closed_loop_dt", gt=0.0, unit="s")}
    if not s["controllers"] or not s["scenarios"]:
        raise InputError("closed-loop options 'controllers' and 'scenarios' must each name at "
                         "least one")
    solver = options.get("mpc_solver", DEFAULTS["mpc_solver"])
    if solver is not None:
        from samara_ctrl.controllers.ocp import SOLVERS
        if solver not in SOLVERS:
            raise InputError(f"closed-loop option 'mpc_solver' must be one of "
                             f"{', '.join(SOLVERS)}, got {solver!r}")
    s["mpc_solver"] = solver
    mpc = options.get("mpc_options", DEFAULTS["mpc_options"])
    if not isinstance(mpc, dict):
        raise InputError(f"closed-loop option 'mpc_options' must be a dict of MPCController "
                         f"options, got {mpc!r}")
    from samara_ctrl.controllers.ocp import split_options
    try:
        split_options(mpc)
    except SamaraError as exc:
        raise InputError(f"closed-loop option 'mpc_options': {exc}") from None
    if "solver" in mpc:
        raise InputError("closed-loop option 'mpc_options' must not set 'solver'; use the "
                         "'mpc_solver' option")
    s["mpc_options"] = dict(mpc)
    margins = options.get("margins", DEFAULTS["margins"])
    if not isinstance(margins, bool):
        raise InputError(f"closed-loop option 'margins' must be True or False, got {margins!r}")
    s["margins"] = margins
    return s


def member_gust(chunk, j: int, sigma: float, length_scale: float = 5.0, t_end: float = 10.0):
    """The Dryden gust realisation of member ``j`` (seeded by its :meth:`Chunk.rng`).

    Parameters
    ----------
    chunk : Chunk
        The members.
    j : int
        Member within the chunk (0-based).
    sigma : float
        RMS vertical gust (m/s).
    length_scale : float, optional
        Scale length (m).
    t_end : float, optional
        Length of the record (s); later times hold the last value.

    Returns
    -------
    Gust
    """
    from samara_ctrl.closed_loop import dryden_turbulence

    seed = int(chunk.rng(j, stream=RNG_STREAM).integers(0, 2 ** 63 - 1))
    return dryden_turbulence(sigma, length_scale=length_scale, t_end=t_end, seed=seed)


def _saturated_fraction(limits, res) -> float:
    lo, hi = (np.asarray(v, dtype=float)[:, None] for v in limits)
    eps = 1e-9 * (hi - lo)
    u = res.u_samples
    at = (u <= lo + eps) | (u >= hi - eps)
    return float(np.mean(at.any(axis=0)))


def _margins(ctrl) -> dict:
    m = ctrl.margins()
    chans = [v for v in m.values() if isinstance(v, dict) and "phase_margin_deg" in v]
    inf = (lambda v: math.inf if v is None else float(v))
    disk = m["mimo_disk_margin"]["disk_margin"] if "mimo_disk_margin" in m \
        else min(c["disk_margin"] for c in chans)
    return {"disk_margin": float(disk),
            "gain_margin_db": min(inf(c["gain_margin_up_db"]) for c in chans),
            "phase_margin_deg": min(inf(c["phase_margin_deg"]) for c in chans)}


def scenario_record(out: dict, limits, margins: bool = False) -> dict:
    """The per-combination fields of one :func:`run_scenario` result (unprefixed).

    Parameters
    ----------
    out : dict
        What :func:`samara_ctrl.closed_loop.run_scenario` returned.
    limits : (array_like, array_like)
        Lower and upper command limits ``(psi_cmd, cd0_cmd)`` of the plant
        it flew (:func:`samara_ctrl.controllers.loops.box_limits`).
    margins : bool, optional
        Add the LQR's margins (the controller must have ``margins()``).

    Returns
    -------
    dict
        Field name -> value (float or bool).
    """
    m, res = out["metrics"], out["result"]
    st = m["settling_time"]
    rec = {"settled": bool(m["settled"]),
           "settling_time": math.nan if st is None else float(st),
           "peak_dev_theta_deg": float(m["peak_deviation"]["theta_deg"]),
           "peak_dev_v0": float(m["peak_deviation"]["v0"]),
           "limit_violation": float(m["input_limit_violation"]),
           "saturated_fraction": _saturated_fraction(limits, res),
           "fallbacks": float(m["fallbacks"]),
           "criteria_hold": bool(m["criteria_hold"])}
    if margins:
        rec.update(_margins(out["controller"]))
    return rec


class ClosedLoopStudy(Study):
    """Fly each member under each controller x scenario through its own gust.

    See the module docstring for the options, the gust and the error records.

    Attributes
    ----------
    name : str
        ``"closed-loop"``.
    columns : tuple of Column
        The columns for the default options; the table writer should ask
        :meth:`columns_for` with the study's options.
    """

    name = "closed-loop"
    needs_trim = True

    def __init__(self):
        self.columns = self.columns_for({})

    def columns_for(self, options: dict) -> tuple:
        """The columns :meth:`run` writes with ``options`` (declared before any work).

        Parameters
        ----------
        options : dict
            The study options.

        Returns
        -------
        tuple of Column
            Per controller, per scenario: the :data:`_FIELDS`, then the
            margins for ``lqr`` when ``margins`` is on.

        Raises
        ------
        InputError
            If an option is bad (see :meth:`check_options`).
        """
        s = _settings(options)
        cols = []
        for c in s["controllers"]:
            for sc in s["scenarios"]:
                pre = combination_prefix(c, sc)
                fields = _FIELDS + (_MARGIN_FIELDS if c == "lqr" and s["margins"] else ())
                cols += [Column(pre + f, unit, f"{c} / {sc}: {d}") for f, unit, d in fields]
        return tuple(cols)

    def check_options(self, options: dict) -> None:
        """Refuse a bad option before any work.

        Parameters
        ----------
        options : dict
            The study options (keys of other studies are ignored).

        Raises
        ------
        InputError
            Naming the option and what it must be (an unknown controller or
            scenario, a negative ``gust_sigma``, ``closed_loop_t_end`` <= 2 s, ...).
        """
        _settings(options)

    def run(self, chunk, trim) -> StudyOutput:
        """The closed-loop records of one chunk.

        Parameters
        ----------
        chunk : Chunk
            The members and the options.
        trim : ChunkTrim
            Their trims (a member without one gets an error record).

        Returns
        -------
        StudyOutput
            The columns of :meth:`columns_for` and an error string per member.
        """
        from samara_ctrl.closed_loop import run_scenario

        from samara_ctrl.controllers import controlled_plant
        from samara_ctrl.controllers.loops import box_limits

        s = _settings(chunk.options)
        m = len(chunk)
        # run_scenario flies the default actuators: their box is the same for every member
        limits = box_limits(controlled_plant(n_nodes=chunk.n_nodes))
        cols = {col.name: np.zeros(m, dtype=bool) if col.unit == "bool" else np.full(m, np.nan)
                for col in self.columns_for(chunk.options)}
        errors = [""] * m
        t_end, dt = s["closed_loop_t_end"], s["closed_loop_dt"]
        for j in range(m):
            if not trim.ok[j]:
                errors[j] = f"closed-loop: {trim.error[j] or 'the member has no trim'}"
                continue
            try:
                params = member_params(chunk, j)
            except SamaraError as exc:
                errors[j] = f"closed-loop: {exc}"
                continue
            gust = member_gust(chunk, j, s["gust_sigma"], s["gust_length_scale"],
                               max(10.0, t_end + dt))
            errs = []
            for c in s["controllers"]:
                for sc in s["scenarios"]:
                    try:
                        out = run_scenario(params, sc, c, t_end=t_end, dt=dt,
                                           solver=s["mpc_solver"] if c == "mpc" else None,
                                           gust=gust if sc in s["gust_in"] else None,
                                           n_nodes=chunk.n_nodes,
                                           mpc_options=s["mpc_options"] if c == "mpc" else None)
                        rec = scenario_record(out, limits, margins=c == "lqr" and s["margins"])
                    except (SamaraError, RuntimeError, np.linalg.LinAlgError) as exc:
                        errs.append(f"closed-loop {c}/{sc}: {exc}")
                        continue
                    pre = combination_prefix(c, sc)
                    for k, v in rec.items():
                        cols[pre + k][j] = v
            errors[j] = "; ".join(errs)
        return StudyOutput(cols, errors)


register(ClosedLoopStudy())
