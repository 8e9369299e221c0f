"""samara-ctrl: control-oriented modelling, stability analysis and control of
autorotating samaras (McConnell & Das, ASME JDSMC 2023).

The package import is light: CasADi functions are built on first use.
Start with :mod:`samara_ctrl.plant`.

Running from a source checkout.  ``plant/`` and ``controllers/`` sit at the
top of the repository and install as ``samara_ctrl.plant`` and
``samara_ctrl.controllers``.  When Python is started in the repository root,
the checkout's ``samara_ctrl/`` folder shadows the installed package; so that
``import samara_ctrl.plant`` (and ``python -m pytest``, ``python -m
samara_ctrl``, the benchmarks) still work there and run the checkout's code,
a finder maps those two names to the checkout's folders when, and only
when, this file sits in a checkout (a ``pyproject.toml``, ``plant/`` and
``controllers/`` beside it).  An installed copy is not affected.
"""

import sys as _sys
from importlib.util import spec_from_file_location as _spec
from pathlib import Path as _Path

__version__ = "0.1.0"


class _CheckoutFinder:
    """Finds ``samara_ctrl.plant`` and ``samara_ctrl.controllers`` in a source checkout."""

    def __init__(self, folders):
        self.folders = folders

    def find_spec(self, name, path=None, target=None):
        folder = self.folders.get(name)
        if folder is None:
            return None
        return _spec(name, folder / "__init__.py", submodule_search_locations=[str(folder)])


def _install_checkout_finder():
    here = _Path(__file__).resolve().parent
    root = here.parent
    folders = {f"samara_ctrl.{n}": root / n for n in ("plant", "controllers")}
    in_checkout = ((root / "pyproject.toml").is_file() and not (here / "plant").exists()
                   and all((f / "__init__.py").is_file() for f in folders.values()))
    if in_checkout and not any(isinstance(f, _CheckoutFinder) for f in _sys.meta_path):
        _sys.meta_path.insert(0, _CheckoutFinder(folders))


_install_checkout_finder()
