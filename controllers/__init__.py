"""Controllers for the samara plant (installed as ``samara_ctrl.controllers``).

* :mod:`.actuators` - flap servo, drag actuator, the controlled plant;
* :mod:`.loops` - the loop tables: channels, box and rate limits, default
  scales, the actuator-range check, :class:`LimitedCommands`;
* :mod:`.reachability` - steady input-to-output maps, reachable references
  and the reachable-reference table;
* :mod:`.lqr` - discrete LQR with integral action (pitch, heave, MIMO);
* :mod:`.iosys` - the ZOH-discretised plant and the LQR as discrete
  python-control systems for ``ct.interconnect``, and any sampled controller
  (the MPC) through :func:`sampled_iosystem`;
* :mod:`.ocp` - the MPC problem description (:class:`MPCProblem`), the solver
  settings (:class:`SolverSettings`) and :func:`build_solver`;
* :mod:`.prediction`, :mod:`.transcription`, :mod:`.mpc_solver` - the
  prediction model, the multiple-shooting layout and the built solver;
* :mod:`.mpc` - the MPC runtime (:class:`MPCController`: call, reset,
  fallback, statistics, plan);
* :mod:`.codegen` - the compiled-code cache (private folder, verified artefacts).

The names below are imported on first use (PEP 562): ``import
samara_ctrl.controllers`` costs nothing, and ``from samara_ctrl.controllers
import design_lqr`` imports the LQR's modules only, not the MPC's.
"""

from samara_ctrl._lazy import lazy_names as _lazy_names

#: public names, by the submodule that defines them (imported on first use)
_LAZY = {
    **dict.fromkeys(("CL_INPUTS", "CL_STATES", "ControlledPlant", "DragActuator", "FlapServo",
                     "controlled_plant"), "actuators"),
    **dict.fromkeys(("CHANNELS", "DEFAULT_MPC_SCALES", "DEFAULT_SCALES", "INPUT_NAMES", "LOOPS",
                     "MIMO_SCALES", "OUTPUT_NAMES", "ActuatorRangeError", "LimitedCommands",
                     "box_limits", "channels", "check_actuator_range", "check_loop",
                     "rate_limits"), "loops"),
    **dict.fromkeys(("LQRController", "design_lqr", "loop_margins"), "lqr"),
    **dict.fromkeys(("REF_NAMES", "discrete_plant", "lqr_iosystem", "sampled_iosystem"), "iosys"),
    "MPCController": "mpc",
    **dict.fromkeys(("MPCSolver", "StepFailure"), "mpc_solver"),
    **dict.fromkeys(("DEFAULT_QPSOL", "DEFAULT_SOLVER", "QP_SOLVERS", "SOLVERS", "MPCProblem",
                     "SolverSettings", "build_solver"), "ocp"),
    **dict.fromkeys(("ReachableTable", "ReferenceTargets", "UnreachableReference",
                     "reference_trim", "steady_map"), "reachability"),
}
#: submodules reachable as attributes (``samara_ctrl.controllers.lqr``) before an import
_SUBMODULES = frozenset({"actuators", "codegen", "iosys", "loops", "lqr", "margins", "mpc",
                         "mpc_solver", "ocp", "prediction", "reachability", "transcription"})

__all__ = ["CL_INPUTS", "CL_STATES", "ControlledPlant", "DragActuator", "FlapServo",
           "controlled_plant", "LQRController", "design_lqr", "loop_margins", "LOOPS",
           # python-control block-diagram systems (sampled-data interconnection)
           "discrete_plant", "lqr_iosystem", "sampled_iosystem", "REF_NAMES",
           "UnreachableReference", "reference_trim", "steady_map",
           # the loop tables
           "CHANNELS", "INPUT_NAMES", "OUTPUT_NAMES", "DEFAULT_SCALES", "DEFAULT_MPC_SCALES",
           "MIMO_SCALES", "ActuatorRangeError", "check_actuator_range", "check_loop", "channels",
           "box_limits", "rate_limits", "LimitedCommands", "ReachableTable", "ReferenceTargets",
           # MPC: description + settings -> solver -> runtime
           "MPCProblem", "SolverSettings", "build_solver", "MPCSolver", "StepFailure",
           "MPCController", "SOLVERS", "DEFAULT_SOLVER", "QP_SOLVERS", "DEFAULT_QPSOL"]


__getattr__, __dir__ = _lazy_names(__name__, globals(), _LAZY, _SUBMODULES)
