"""Exact linearisation: named StateSpace, agreement with python-control's
finite-difference linearize, batch form."""

import control as ct
import numpy as np
import pytest

from samara_ctrl.plant import (CATALOGUE, linearize, linearize_batch, samara_system, specimen,
                               trim, trim_batch)


def test_statespace_names(norberg_trim):
    lin = linearize(norberg_trim)
    assert isinstance(lin, ct.StateSpace)
    assert lin.state_labels == ["theta", "theta_dot", "phi_dot", "v0"]
    assert lin.input_labels == ["psi", "cd0", "w"]
    assert lin.output_labels == ["theta", "theta_dot", "phi_dot", "v0", "lambda"]
    assert lin.trim is norberg_trim
    assert np.allclose(lin.A[0], [0, 1, 0, 0])


@pytest.mark.parametrize("name", CATALOGUE)
def test_matches_python_control_finite_differences(name, catalogue_trims):
    tr = catalogue_trims[name]
    lin = linearize(tr)
    sys = samara_system(tr.params)
    fd = sys.linearize(tr.x, tr.u)          # forward differences, eps=1e-6
    for M, F in ((lin.A, fd.A), (lin.B, fd.B), (lin.C, fd.C), (lin.D, fd.D)):
        scale = np.maximum(np.abs(M), np.max(np.abs(M)) * 1e-6)
        assert np.max(np.abs(M - F) / scale) < 1e-3   # forward-difference truncation


def test_catalogue_equilibria_are_stable(catalogue_trims):
    for tr in catalogue_trims.values():
        assert np.all(np.linalg.eigvals(linearize(tr).A).real < 0)


def test_with_position_adds_integrators(norberg_trim):
    lin = linearize(norberg_trim, with_position=True)
    assert lin.state_labels[-2:] == ["phi", "z"]
    assert lin.A[4, 2] == 1.0 and lin.A[5, 3] == 1.0


def test_linearize_from_name_and_psi():
    lin = linearize("norberg", psi=0.05)
    assert lin.trim.psi == 0.05


def test_batch_equals_single():
    ps = [specimen(n) for n in CATALOGUE]
    bt = trim_batch(np.column_stack([p.vector() for p in ps]), 0.0, [p.cd0 for p in ps])
    A, B = linearize_batch(bt)
    for k, p in enumerate(ps):
        lin = linearize(trim(p))
        assert np.allclose(A[k], lin.A, rtol=1e-12, atol=1e-9)
        assert np.allclose(B[k], lin.B, rtol=1e-12, atol=1e-9)
