"""Convergence study of the Gauss-Legendre blade-element quadrature.

Recorded result (Norberg, relative to 64 nodes): the trim error falls from
2e-5 (4 nodes) to 4e-10 (8) and 5e-14 (12); a 2 s transient from rest agrees
to the integrator tolerance (~2e-10) from 8 nodes on.  DEFAULT_NODES = 12
is the smallest count with a trim error below 1e-12.
"""

import numpy as np
import pytest

from samara_ctrl.plant import DEFAULT_NODES, simulate, trim


def _rel(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-12))


def test_default_node_count_is_recorded():
    assert DEFAULT_NODES == 12


def test_trim_converges_exponentially(norberg):
    ref = trim(norberg, n_nodes=64).x
    errs = {n: _rel(trim(norberg, n_nodes=n).x, ref) for n in (4, 6, 8, 12)}
    assert errs[4] > 1e-6                 # too few nodes visibly wrong
    assert errs[6] < errs[4] / 30 and errs[8] < errs[6] / 30
    assert errs[DEFAULT_NODES] < 1e-12
    # 10 nodes would not meet the 1e-12 target: 12 is the smallest that does
    assert _rel(trim(norberg, n_nodes=10).x, ref) > 1e-12


def test_converged_at_other_psi(norberg):
    for psi in (-0.2, 0.2):
        assert _rel(trim(norberg, psi=psi, n_nodes=DEFAULT_NODES).x,
                    trim(norberg, psi=psi, n_nodes=64).x) < 1e-11


def _rel_channel(a, b):
    """Largest deviation of each channel relative to that channel's range."""
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.max(np.abs(a - b), axis=1) / np.max(np.abs(b), axis=1))


def test_transient_from_rest_converged(norberg):
    ref = simulate(norberg, t_end=2.0, n_nodes=64).states
    sim = simulate(norberg, t_end=2.0).states
    assert _rel_channel(sim, ref) < 1e-8
    coarse = simulate(norberg, t_end=2.0, n_nodes=4).states
    assert _rel_channel(coarse, ref) > 1e-6
