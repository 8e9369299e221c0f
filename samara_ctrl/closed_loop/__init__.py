"""The closed-loop wing: the sampled-data loop, gusts and scenarios.

* :mod:`.loop` - :func:`simulate_closed_loop`: a discrete controller, a
  zero-order hold and the continuous controlled plant between samples;
  :class:`ClosedLoopResult`;
* :mod:`.gusts` - vertical wind profiles (step, 1-cos, seeded Dryden);
* :mod:`.scenarios` - the heave-step, pitch-step and gust scenarios with
  their pass/fail criteria (:func:`run_scenario`, used by
  ``samara-ctrl closed-loop``).

Every public name is importable from ``samara_ctrl.closed_loop``.
"""

from .gusts import Gust, dryden_turbulence, gust_one_minus_cos, gust_step, no_gust
from .loop import ClosedLoopResult, simulate_closed_loop, tracked_outputs
from .scenarios import (DEFAULT_LOOP, LOOP_CHANNELS, SCENARIO_CHANNEL, SCENARIOS, OpenLoop,
                        ScenarioLoopError, check_scenario_loop, make_controller, run_scenario,
                        scenario_reference)

__all__ = ["Gust", "gust_step", "gust_one_minus_cos", "dryden_turbulence", "no_gust",
           "simulate_closed_loop", "ClosedLoopResult", "tracked_outputs",
           "SCENARIOS", "DEFAULT_LOOP", "SCENARIO_CHANNEL", "LOOP_CHANNELS", "ScenarioLoopError",
           "OpenLoop", "make_controller", "run_scenario", "scenario_reference",
           "check_scenario_loop"]
