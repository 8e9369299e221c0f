"""Startup stays light (issue #14): what a command does not use, it does not import.

python-control imports scipy.signal (hence scipy.stats) and matplotlib.pyplot
when it is imported, about 1.5-3 s of CPU; ``samara-ctrl trim`` used to pay for
it because ``samara_ctrl.plant`` imported the linearisation and the
python-control system factory eagerly.  Each check runs in a fresh
interpreter started in the repository root (so the checkout's code is the
one imported) and looks at ``sys.modules`` afterwards; nothing is timed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: modules that cost most of python-control's import
HEAVY = ("control", "matplotlib", "matplotlib.pyplot", "scipy.signal", "scipy.stats")

_REPORT = ("import json, sys\n"
           "json.dump(sorted(m for m in {heavy!r} if m in sys.modules), sys.stderr)\n")


def _heavy_after(code: str) -> list[str]:
    """The :data:`HEAVY` modules in ``sys.modules`` after running ``code`` in a new interpreter."""
    script = code + "\n" + _REPORT.format(heavy=HEAVY)
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stderr.splitlines()[-1])


@pytest.mark.parametrize("code", [
    "import samara_ctrl.errors",
    "import samara_ctrl.cli",
    "import samara_ctrl.cli; samara_ctrl.cli.build_parser().parse_args(['trim', 'norberg'])",
    "import samara_ctrl.plant",
    "import samara_ctrl.controllers",
    "import samara_ctrl.stability",
    "from samara_ctrl.plant import specimen, trim, trim_batch, TrimError, SpecimenError",
    "from samara_ctrl.errors import SamaraError, TrimError, SpecimenError",
])
def test_import_is_light(code):
    assert _heavy_after(code) == []


def test_trim_subcommand_imports_no_python_control():
    code = ("import contextlib, io, json\n"
            "from samara_ctrl.cli import main\n"
            "buf = io.StringIO()\n"
            "with contextlib.redirect_stdout(buf):\n"
            "    assert main(['trim', 'norberg', '--json']) == 0\n"
            "assert json.loads(buf.getvalue())['specimen'] == 'norberg'\n")
    assert _heavy_after(code) == []


def test_simulate_subcommand_imports_no_python_control():
    code = ("import contextlib, io, json\n"
            "from samara_ctrl.cli import main\n"
            "buf = io.StringIO()\n"
            "with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):\n"
            "    assert main(['simulate', 'norberg', '--json', '-']) == 0\n"
            "assert json.loads(buf.getvalue())['peak_descent_speed'] > 0\n")
    assert [m for m in _heavy_after(code) if m != "matplotlib"] == []


def test_analyse_takes_a_from_the_jacobians(catalogue_trims):
    """``analyse`` gets A without building a StateSpace: bit-identical to ``linearize(tr).A``."""
    import numpy as np

    from samara_ctrl.plant import linearize
    from samara_ctrl.stability import analyse
    for name, tr in catalogue_trims.items():
        A = analyse(tr).A
        assert isinstance(A, np.ndarray) and A.dtype == float, name
        assert np.array_equal(A, np.asarray(linearize(tr).A)), name


@pytest.mark.parametrize("pkg", ["samara_ctrl.plant", "samara_ctrl.controllers"])
def test_lazy_names_resolve_to_the_defining_objects(pkg):
    """Every public name of a lazy package is importable as before, and is the object its
    submodule defines (so ``isinstance``/``issubclass`` and monkeypatching see one object)."""
    import importlib
    mod = importlib.import_module(pkg)
    for name in mod.__all__:
        obj = getattr(mod, name)
        home = getattr(mod, "_LAZY", {}).get(name)
        if home is not None:
            assert getattr(importlib.import_module(f"{pkg}.{home}"), name) is obj, name
        assert name in dir(mod), name
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018


def test_lazy_names_work_with_from_import_and_star():
    ns = {}
    exec("from samara_ctrl.plant import *; from samara_ctrl.controllers import *", ns)
    from samara_ctrl.controllers.lqr import design_lqr
    from samara_ctrl.errors import SamaraError
    from samara_ctrl.plant.simulation import SimulationError, simulate
    from samara_ctrl.plant.system import samara_system
    assert ns["simulate"] is simulate and ns["samara_system"] is samara_system
    assert ns["design_lqr"] is design_lqr
    assert issubclass(ns["SimulationError"], SamaraError) and ns["SimulationError"] is SimulationError
    import samara_ctrl.controllers as controllers
    import samara_ctrl.plant as plant
    assert plant.linearization.linearize is plant.linearize          # submodules as attributes
    assert controllers.margins.classical_margins is not None
