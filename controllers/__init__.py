"""Controllers for the samara plant (installed as ``samara_ctrl.controllers``).

* :mod:`.actuators` - flap servo, drag actuator, the controlled plant;
* :mod:`.reachability` - steady input-to-output maps and reachable references;
* :mod:`.lqr` - discrete LQR with integral action (pitch, heave, MIMO);
* :mod:`.mpc` - nonlinear MPC with CasADi (IPOPT and a fast SQP option);
* :mod:`.codegen` - the compiled-code cache (private folder, verified artefacts).
"""

from .actuators import CL_INPUTS, CL_STATES, ControlledPlant, DragActuator, FlapServo, controlled_plant
from .lqr import LQRController, design_lqr, loop_margins
from .reachability import LOOPS, UnreachableReference, reference_trim, steady_map

__all__ = ["CL_INPUTS", "CL_STATES", "ControlledPlant", "DragActuator", "FlapServo",
           "controlled_plant", "LQRController", "design_lqr", "loop_margins", "LOOPS",
           "UnreachableReference", "reference_trim", "steady_map"]
