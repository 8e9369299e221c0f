"""The compiled sensitivity integrators (issue #10 item 8: compile what is hot, cached).

The discovery fits spend about 85 % of their CPU in the forward-sensitivity
integrations.  Their augmented systems are compiled once per machine into the
verified cache; these tests check that the numbers are the interpreted ones
bit for bit, that large systems stay interpreted, and that without a compiler
the interpreted path runs with one warning.
"""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from samara_ctrl.controllers import codegen
from samara_ctrl.plant import sensitivity as sens
from samara_ctrl.plant import specimen

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
GRID = tuple(np.arange(61) / 40.0)


def _inputs(with_position=False):
    p = specimen("norberg")
    x0 = np.array([0.3, 0.0, 60.0, -1.0] + ([0.0, 0.0] if with_position else []))
    return x0, np.concatenate([[0.02, p.cd0, 0.05], p.vector()])


def _clear():
    sens._library.cache_clear()
    sens.sensitivity_integrator.cache_clear()
    codegen._LOADED.clear()


@pytest.fixture
def own_cache(monkeypatch, tmp_path):
    d = tmp_path / "cache"
    monkeypatch.setenv(codegen.CACHE_ENV, str(d))
    _clear()
    yield d
    monkeypatch.undo()
    _clear()


@needs_gcc
@pytest.mark.parametrize("fit, nuisance, pos", [
    ((), (), False), ((), (0, 1, 2, 3), False), (("f", "cd0"), (0, 1, 2, 3), False),
    (("f", "cd0", "w", "k_lev"), (0, 3), False), (("f", "cd0", "psi0"), (0, 1, 2, 3, 4, 5), True),
])
def test_compiled_equals_interpreted_bit_for_bit(fit, nuisance, pos):
    x0, up = _inputs(pos)
    F = sens.sensitivity_integrator(GRID, fit, nuisance, with_position=pos)
    G = sens.sensitivity_integrator(GRID, fit, nuisance, with_position=pos, compiled=False)
    assert sens.sensitivity_library(fit, nuisance, with_position=pos) is not None
    for a, b in zip(F(x0, up), G(x0, up)):
        assert np.array_equal(np.array(a), np.array(b))


def test_large_systems_stay_interpreted(monkeypatch):
    called = []
    monkeypatch.setattr(sens, "sensitivity_library", lambda *a: called.append(a))
    fit = ("f", "cd0", "k_lev", "k_levl", "k_levd", "k_lspan", "psi0")
    assert len(fit) + 4 > sens.COMPILE_MAX_COLUMNS
    sens.sensitivity_integrator.cache_clear()
    F = sens.sensitivity_integrator(GRID, fit, (0, 1, 2, 3))
    x0, up = _inputs()
    assert np.all(np.isfinite(np.array(F(x0, up)[1])))
    assert called == []
    sens.sensitivity_integrator.cache_clear()


def test_no_compiler_falls_back_with_one_warning(own_cache, monkeypatch):
    monkeypatch.setenv("CC", str(own_cache.parent / "no-such-compiler"))
    x0, up = _inputs()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        F = sens.sensitivity_integrator(GRID, ("f", "cd0"), (0, 1, 2, 3))
        a = F(x0, up)
    msgs = [str(w.message) for w in rec if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "sensitivity model" in msgs[0]
    assert sens.sensitivity_library(("f", "cd0"), (0, 1, 2, 3)) is None
    b = sens.sensitivity_integrator(GRID, ("f", "cd0"), (0, 1, 2, 3), compiled=False)(x0, up)
    for u, v in zip(a, b):
        assert np.array_equal(np.array(u), np.array(v))
    assert not list(own_cache.glob("samara_sens_*.so"))


def test_unknown_entry_is_an_input_error():
    from samara_ctrl.errors import InputError
    with pytest.raises(InputError, match="cannot differentiate by"):
        sens.sensitivity_integrator(GRID, ("mass_typo",), ())
