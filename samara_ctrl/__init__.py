"""samara-ctrl: control-oriented modelling, stability analysis and control of
autorotating samaras (McConnell & Das, ASME JDSMC 2023).

The package import is light: CasADi functions are built on first use.
Start with :mod:`samara_ctrl.plant`.
"""

__version__ = "0.1.0"
