"""The samara plant as a python-control :class:`~control.NonlinearIOSystem`.

The update and output functions call the compiled CasADi functions of
:mod:`samara_ctrl.plant.model` (the one model definition); the physical
parameters travel in python-control's ``params`` dict.  python-control is
imported when a system is built, not with this module.
"""

from __future__ import annotations

import numpy as np

from .model import DEFAULT_NODES, INPUTS, PARAM_NAMES, get_model
from .params import SamaraParams
from .specimens import as_params

__all__ = ["samara_system", "resolve_params"]


#: Former name of :func:`samara_ctrl.plant.as_params`.
resolve_params = as_params


class _ParamCache:
    """Turn a python-control ``params`` dict into a validated vector, once per change."""

    def __init__(self, base: SamaraParams):
        self.base = base
        self.key = None
        self.vec = base.vector()

    def __call__(self, params) -> np.ndarray:
        if not params:
            return self.base.vector()
        key = tuple(sorted((k, float(v)) for k, v in params.items() if k != "name"))
        if key != self.key:
            if "cd0" in params and float(params["cd0"]) != self.base.cd0:
                from samara_ctrl.errors import InputError
                raise InputError(f"params['cd0'] = {params['cd0']!r}: C_D0 is the system's "
                                 f"input 'cd0' (the paper's drag coefficient as a control "
                                 f"input), not a parameter; set it through the input "
                                 f"signal (U) instead")
            self.vec = SamaraParams.from_params(self.base, dict(params)).vector()
            self.key = key
        return self.vec


def samara_system(spec="norberg", *, with_position: bool = False, n_nodes: int = DEFAULT_NODES,
                  name: str | None = None) -> ct.NonlinearIOSystem:
    """Build the samara plant as a python-control nonlinear I/O system.

    Parameters
    ----------
    spec : str, Path or SamaraParams, optional
        Catalogue name, specimen TOML path, or parameters (default
        ``"norberg"``).
    with_position : bool, optional
        Add the yaw angle ``phi`` (rad) and altitude ``z`` (m) states.
    n_nodes : int, optional
        Gauss-Legendre node count.
    name : str, optional
        System name (default: the specimen name).

    Returns
    -------
    control.NonlinearIOSystem
        States ``theta, theta_dot, phi_dot, v0`` (``phi, z``), inputs
        ``psi, cd0, w``, outputs the states and ``lambda``.  Its ``params``
        dict holds the physical parameters (:data:`PARAM_NAMES`); pass a
        partial dict to ``input_output_response(..., params=...)`` to change
        some of them.

    Notes
    -----
    ``cd0`` is an input, not a parameter: give the specimen's nominal
    value (``params.cd0``) as the input to reproduce the paper.

    Examples
    --------
    >>> import control as ct
    >>> from samara_ctrl.plant import samara_system, trim, specimen
    >>> sys = samara_system("norberg")
    >>> tr = trim(specimen("norberg"))
    >>> xe, ue = ct.find_operating_point(sys, tr.x, tr.u)
    """
    import control as ct

    base = as_params(spec)
    model = get_model(n_nodes, with_position)
    f, h = model.f, model.h
    pvec = _ParamCache(base)

    def updfcn(t, x, u, params):
        return np.asarray(f(x, u, pvec(params))).ravel()

    def outfcn(t, x, u, params):
        return np.asarray(h(x, u, pvec(params))).ravel()

    return ct.nlsys(
        updfcn, outfcn,
        states=list(model.states), inputs=list(INPUTS), outputs=list(model.outputs),
        params=base.params_dict(), name=name or base.name,
    )


__all__ += ["PARAM_NAMES"]
