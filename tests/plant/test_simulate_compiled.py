"""simulate() on the compiled model library (issue #14): the same numbers as the interpreted
path, the library built once into the verified cache and reused, the interpreted path as
the fallback without a compiler, no python-control for the array result.

Nothing here is timed (benchmarks/bench_simulate.py prints the figures).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from samara_ctrl.controllers import codegen
from samara_ctrl.plant import catalogue, specimen
from samara_ctrl.plant import simulation as sim
from samara_ctrl.plant.simulation import H_BLOCK, integrator, simulate, simulate_arrays

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-10
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _clear():
    """Forget every compiled function this process built or loaded."""
    sim._library.cache_clear()
    sim._grid_pieces.cache_clear()
    integrator.cache_clear()
    codegen._LOADED.clear()


@pytest.fixture
def own_cache(monkeypatch, tmp_path):
    """An empty private cache folder for this test; the process's caches forgotten around it."""
    d = tmp_path / "cache"
    monkeypatch.setenv(codegen.CACHE_ENV, str(d))
    _clear()
    yield d
    monkeypatch.undo()
    _clear()


def _agree(a, b):
    assert np.array_equal(a.time, b.time)
    assert np.max(np.abs(a.states - b.states)) <= TOL
    assert np.max(np.abs(a.outputs - b.outputs)) <= TOL
    assert np.array_equal(a.inputs, b.inputs)


@needs_gcc
def test_the_default_path_is_compiled():
    dae, h_block = sim.model_library()
    assert dae.class_name() == "External" and h_block.class_name() == "External"
    assert sim.model_library(compiled=False)[1] is None


@pytest.mark.parametrize("name", sorted(catalogue()))
def test_compiled_and_interpreted_agree_on_the_catalogue(name):
    p = specimen(name)
    _agree(simulate(p, t_end=2.0), simulate(p, t_end=2.0, compiled=False))


@pytest.mark.parametrize("kw", [
    dict(t_end=0.5, x0=[0.2, -1.0, 40.0, -0.3], psi=0.1, cd0=0.3, w=0.2),
    dict(t_end=1.0, with_position=True),
    dict(t_end=1.0, n_points=2),
    dict(t_end=1.0, n_points=H_BLOCK),               # whole blocks of the output map
    dict(t_end=1.0, n_points=H_BLOCK + 1),           # one padded block more
    dict(t_eval=np.linspace(0.0, 1.2, 77) ** 2),
    dict(t_end=1.0, n_nodes=6),
    dict(t_end=1.0, rtol=1e-6, atol=1e-8),
], ids=["inputs", "position", "two-points", "block", "block+1", "t_eval", "nodes", "tol"])
def test_compiled_and_interpreted_agree(norberg, kw):
    a, b = simulate(norberg, **kw), simulate(norberg, compiled=False, **kw)
    _agree(a, b)
    assert a.states.shape == b.states.shape and a.outputs.shape == b.outputs.shape
    assert list(a.state_labels) == list(b.state_labels)
    assert list(a.output_labels) == list(b.output_labels)


def test_outputs_are_the_states_and_lambda(norberg):
    r = simulate_arrays(norberg, t_end=1.0, n_points=H_BLOCK + 3)
    assert np.array_equal(r.outputs[:4], r.states)
    assert r.output_labels[-1] == "lambda" and np.all(np.isfinite(r.outputs))


def test_integrator_function_agrees():
    holden = specimen("holden-1")
    grid = tuple(np.linspace(0.5, 1.5, 301))
    up = np.concatenate([[0.05, holden.cd0, 0.1], holden.vector()])
    x0 = np.array([0.1, 0.2, 30.0, -0.5, 0.0, 0.0])
    a = integrator(grid, with_position=True)(x0, up)
    b = integrator(grid, with_position=True, compiled=False)(x0, up)
    for i in range(2):
        assert np.asarray(a[i]).shape == np.asarray(b[i]).shape
        assert np.max(np.abs(np.asarray(a[i]) - np.asarray(b[i]))) <= TOL


def test_the_same_grid_is_built_once(norberg):
    simulate_arrays(norberg, t_end=0.7)
    before = sim._grid_pieces.cache_info()
    for _ in range(3):
        simulate_arrays(norberg, t_end=0.7, psi=0.05)
    after = sim._grid_pieces.cache_info()
    assert after.misses == before.misses and after.hits == before.hits + 3


def test_results_are_fresh_arrays(norberg):
    a = simulate_arrays(norberg, t_end=0.3)
    a.states[:] = 0.0
    b = simulate_arrays(norberg, t_end=0.3)
    assert np.any(b.states != 0.0)


def test_cvodes_failure_is_a_simulation_error(norberg):
    for compiled in (True, False):
        with pytest.raises(sim.SimulationError, match="CVODES failed"):
            simulate(norberg, t_end=0.1, rtol=1e-30, atol=1e-30, compiled=compiled)


@needs_gcc
def test_library_is_built_once_and_reused_from_disk(own_cache, norberg):
    ref = simulate(norberg, t_end=1.0, compiled=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # a first build warns nothing
        r = simulate(norberg, t_end=1.0)
    _agree(r, ref)
    libs = sorted(own_cache.glob("samara_sim_*.so"))
    assert len(libs) == 1
    record = json.loads(libs[0].with_suffix(".json").read_text())
    assert record["sha256"] == codegen._sha256_file(libs[0])
    stat0 = libs[0].stat()
    # a new process verifies and loads the same artefact: no rebuild
    code = ("import sys; from samara_ctrl.plant.simulation import model_library\n"
            "print(model_library()[0].class_name())\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=300, env={**_env(), codegen.CACHE_ENV: str(own_cache)})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "External"
    stat1 = libs[0].stat()
    assert (stat1.st_ino, stat1.st_mtime_ns) == (stat0.st_ino, stat0.st_mtime_ns)


@needs_gcc
def test_corrupt_library_is_rebuilt_with_a_warning(own_cache, monkeypatch, norberg):
    ref = simulate(norberg, t_end=0.5)
    lib = next(own_cache.glob("samara_sim_*.so"))
    fresh = own_cache.parent / "fresh"
    fresh.mkdir(mode=0o700)
    for f in own_cache.iterdir():               # damage a copy, never the mapped file
        shutil.copy2(f, fresh / f.name)
    (fresh / lib.name).write_bytes(b"\0" * 64)
    monkeypatch.setenv(codegen.CACHE_ENV, str(fresh))
    _clear()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        r = simulate(norberg, t_end=0.5)
    msgs = [str(w.message) for w in rec if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "failed verification" in msgs[0]
    assert sim.model_library()[0].class_name() == "External"
    _agree(r, ref)


def test_no_compiler_falls_back_to_the_interpreted_path(own_cache, monkeypatch, norberg):
    monkeypatch.setenv("CC", str(own_cache.parent / "no-such-compiler"))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        r = simulate(norberg, t_end=1.0)
    msgs = [str(w.message) for w in rec if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "simulation model" in msgs[0] and "virtual machine" in msgs[0]
    dae, h_block = sim.model_library()
    assert dae.class_name() != "External" and h_block is None
    _agree(r, simulate(norberg, t_end=1.0, compiled=False))
    assert not list(own_cache.glob("samara_sim_*.so"))


def _env():
    return {k: v for k, v in os.environ.items() if k != codegen.CACHE_ENV}


def test_simulate_arrays_imports_no_python_control():
    code = ("import sys, json\n"
            "from samara_ctrl.plant.simulation import simulate_arrays\n"
            "r = simulate_arrays('norberg', t_end=0.2)\n"
            "assert r.states.shape == (4, 201)\n"
            "print(json.dumps(sorted(m for m in ('control', 'matplotlib', 'scipy.signal')"
            " if m in sys.modules)))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.splitlines()[-1]) == []


@pytest.mark.parametrize("name, value", [("rtol", -1e-8), ("rtol", 0.0), ("atol", float("nan"))])
def test_bad_tolerances_are_input_errors(name, value):
    from samara_ctrl.errors import InputError
    with pytest.raises(InputError, match=name):
        simulate(specimen("norberg"), **{name: value})
