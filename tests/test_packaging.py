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
