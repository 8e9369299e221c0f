"""The wheel installs every package of the tree (a missing entry breaks `pip install .`).

``pyproject.toml`` lists the packages explicitly (``plant/`` and
``controllers/`` install inside the ``samara_ctrl`` namespace).  Every folder
with an ``__init__.py`` under ``samara_ctrl/``, ``plant/`` and
``controllers/`` must be in that list, and every entry must exist.
"""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP = {"samara_ctrl": "samara_ctrl", "plant": "samara_ctrl.plant",
       "controllers": "samara_ctrl.controllers"}


def _tree_packages():
    out = set()
    for folder, dotted in TOP.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            out.add(".".join([dotted, *rel.parts]) if rel.parts else dotted)
    return out


def test_every_package_is_installed():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(cfg["tool"]["setuptools"]["packages"])
    assert _tree_packages() <= listed, sorted(_tree_packages() - listed)
    assert listed <= _tree_packages(), sorted(listed - _tree_packages())


def test_checkout_root_imports_the_checkout(tmp_path):
    """From the repository root the checkout's code is imported, whatever is installed
    (issue #11's import trap: the checkout's samara_ctrl/ shadows the installed package)."""
    import subprocess
    import sys
    code = ("import samara_ctrl.plant, samara_ctrl.controllers, samara_ctrl.stability;"
            "print(samara_ctrl.plant.__file__); print(samara_ctrl.controllers.__file__)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(ROOT / "plant" / "__init__.py"),
                                  str(ROOT / "controllers" / "__init__.py")]
    cli = subprocess.run([sys.executable, "-m", "samara_ctrl", "--help"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0 and "samara-ctrl" in cli.stdout, cli.stderr
