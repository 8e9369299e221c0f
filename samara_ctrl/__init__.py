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
the repository root is added to this package's search path when, and only
when, this file sits in a checkout (a ``pyproject.toml`` and ``plant/`` beside
it).  An installed copy is not affected.
"""

from pathlib import Path as _Path

__version__ = "0.1.0"


def _add_checkout_root():
    here = _Path(__file__).resolve().parent
    root = here.parent
    if ((root / "pyproject.toml").is_file() and (root / "plant" / "__init__.py").is_file()
            and (root / "controllers" / "__init__.py").is_file()
            and not (here / "plant").exists() and str(root) not in __path__):
        __path__.append(str(root))


_add_checkout_root()
