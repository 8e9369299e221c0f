"""The sampled-data loop keeps its set-up out of the garbage collector while it runs.

Full collections over every CasADi/numpy object alive were the 4-5 ms p99 spikes of the
~1 ms compiled MPC step; ``simulate_closed_loop`` freezes the set-up for the loop's
duration and unfreezes it afterwards, also when the loop raises.
"""

import gc

import numpy as np
import pytest

from samara_ctrl.closed_loop import simulate_closed_loop
from samara_ctrl.closed_loop.scenarios import OpenLoop
from samara_ctrl.controllers import controlled_plant
from samara_ctrl.errors import SolverError
from samara_ctrl.plant import trim


class _Recorder(OpenLoop):
    frozen = ()

    def __call__(self, t, x, ref):
        self.frozen = self.frozen + (gc.get_freeze_count(),)
        return super().__call__(t, x, ref)


def test_the_set_up_is_frozen_during_the_loop_and_released_after():
    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    before = gc.get_freeze_count()
    ctrl = _Recorder(cp, tr)
    simulate_closed_loop(cp, ctrl, 0.1, trim=tr)
    assert len(ctrl.frozen) == 5 and min(ctrl.frozen) > 1000
    assert gc.get_freeze_count() == before


def test_released_after_an_error_too():
    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    before = gc.get_freeze_count()

    def bad(t, x, ref):
        return np.array([np.nan, 0.1])
    with pytest.raises(SolverError, match="expected 2 finite commands"):
        simulate_closed_loop(cp, bad, 0.1, trim=tr)
    assert gc.get_freeze_count() == before
