"""Exact linearisation of the samara model about a trim.

A, B (for every input), C and D are the CasADi AD Jacobians of the one
model definition, evaluated at the equilibrium; nothing is differenced.
"""

from __future__ import annotations

import numpy as np

from .model import DEFAULT_NODES, INPUTS, get_model, parallel_map
from .params import SamaraParams
from .equilibrium import BatchTrim, TrimResult, trim
from samara_ctrl.errors import InputError

__all__ = ["linearize", "linearize_batch", "jacobians"]


def jacobians(x, u, params: SamaraParams, *, n_nodes: int = DEFAULT_NODES,
              with_position: bool = False):
    """Exact Jacobians ``(A, B, C, D)`` of the model at ``(x, u)``.

    Parameters
    ----------
    x : array_like
        State (4, or 6 with ``with_position``).
    u : array_like, shape (3,)
        Inputs ``(psi, cd0, w)``.
    params : SamaraParams
        The specimen.
    n_nodes : int, optional
        Quadrature node count.
    with_position : bool, optional
        Include the ``phi`` and ``z`` states.

    Returns
    -------
    tuple of ndarray
        ``A`` (nx, nx), ``B`` (nx, 3), ``C`` (ny, nx), ``D`` (ny, 3).
    """
    model = get_model(n_nodes, with_position)
    x = np.asarray(x, dtype=float).ravel()
    if x.shape != (model.nx,):
        raise InputError(f"x must have {model.nx} entries {model.states}, got shape {x.shape}")
    out = model.jac(x, np.asarray(u, dtype=float).ravel(), params.vector())
    return tuple(np.array(m) for m in out)


def linearize(spec, psi: float = 0.0, cd0: float | None = None, w: float = 0.0, *,
              n_nodes: int | None = None, with_position: bool = False,
              name: str | None = None):
    """Linearise the samara model exactly about a steady autorotation.

    Parameters
    ----------
    spec : TrimResult or SamaraParams or str
        A trim (used as is), or a specimen to trim first at
        ``(psi, cd0, w)``.
    psi, cd0, w : float, optional
        Inputs for the trim when ``spec`` is not a :class:`TrimResult`.
    n_nodes : int, optional
        Quadrature node count (default: the trim's own, else DEFAULT_NODES).
    with_position : bool, optional
        Include the ``phi`` and ``z`` integrator states (set to 0 at the
        operating point; they do not enter the dynamics).
    name : str, optional
        System name (default ``"<specimen>_lin"``).

    Returns
    -------
    control.StateSpace
        Named states, inputs (``psi, cd0, w``) and outputs (states and
        ``lambda``), for deviations from the trim.  The trim is attached as
        ``sys.trim``.

    Examples
    --------
    >>> from samara_ctrl.plant import linearize
    >>> lin = linearize("norberg")
    >>> lin.nstates, lin.ninputs
    (4, 3)
    """
    if isinstance(spec, TrimResult):
        tr = spec
        n_nodes = tr.n_nodes if n_nodes is None else n_nodes
    else:
        n_nodes = DEFAULT_NODES if n_nodes is None else n_nodes
        tr = trim(spec, psi, cd0, w, n_nodes=n_nodes)
    import control as ct             # python-control only when a StateSpace is asked for
    model = get_model(n_nodes, with_position)
    x = tr.x if not with_position else np.concatenate([tr.x, [0.0, 0.0]])
    A, B, C, D = jacobians(x, tr.u, tr.params, n_nodes=n_nodes, with_position=with_position)
    sys = ct.ss(A, B, C, D, states=list(model.states), inputs=list(INPUTS),
                outputs=list(model.outputs), name=name or f"{tr.specimen}_lin")
    sys.trim = tr
    return sys


def linearize_batch(bt: BatchTrim, *, n_nodes: int = DEFAULT_NODES):
    """Exact ``A`` and ``B`` for every column of a :class:`BatchTrim` (vectorised).

    Parameters
    ----------
    bt : BatchTrim
        Trims from :func:`samara_ctrl.plant.trim_batch`.
    n_nodes : int, optional
        Quadrature node count.

    Returns
    -------
    A : ndarray, shape (N, 4, 4)
    B : ndarray, shape (N, 4, 3)
    """
    n = len(bt)
    from ._trim_fused import _COMPILE_MIN, compiled_function
    if n >= _COMPILE_MIN:                 # compiled once to C (same numbers), cached on disk
        jac = parallel_map(compiled_function(get_model(n_nodes).jac, "batch linearisation"), n)
    else:
        jac = get_model(n_nodes).map("jac", n)
    out = jac(bt.x, bt.u, bt.p)
    A = np.asarray(out[0]).reshape(4, n, 4).transpose(1, 0, 2)
    B = np.asarray(out[1]).reshape(4, n, 3).transpose(1, 0, 2)
    return A, B
