"""The unit of work of a population study: a chunk of members, and its trims.

A study never sees the whole population.  An engine (serial, local
processes, Dask) hands each worker a :class:`Chunk` -- the parameter and
input columns of members ``start .. start + m - 1`` -- so a worker's memory
is O(chunk), not O(N).  The compiled CasADi functions a chunk needs are
loaded per worker from the machine's verified code cache (module-level
caches), never pickled with a task.

Every random draw inside a study (a gust realisation, sensor noise) comes
from :meth:`Chunk.rng`, a generator seeded by the population seed and the
member's index only, so a member's record is the same whichever engine, chunk
size or worker computes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from samara_ctrl.plant.model import DEFAULT_NODES, INPUTS, PARAM_NAMES

__all__ = ["Chunk", "ChunkTrim", "StudyOutput", "DEFAULT_CHUNK"]

#: Members per chunk.  Fixed by the study, not by the engine: the batch trim
#: seeds its columns from anchors inside a batch, so the same chunking is
#: what makes every engine's results identical bit for bit.
DEFAULT_CHUNK = 4096


@dataclass(frozen=True)
class Chunk:
    """Members ``start .. start + m - 1`` of a population.

    Attributes
    ----------
    start : int
        Index of the chunk's first member in the population.
    p : ndarray, shape (len(PARAM_NAMES), m)
        Parameter vectors as columns (order of ``PARAM_NAMES``).
    u : ndarray, shape (3, m)
        Inputs ``psi`` (rad), ``cd0``, ``w`` (m/s) per member.
    seed : int
        The population's seed (see :meth:`rng`).
    n_nodes : int
        Quadrature node count.
    options : dict
        Study options (release state, controller, scenario, ...), the same
        for every chunk of a study.
    """

    start: int
    p: np.ndarray
    u: np.ndarray
    seed: int = 0
    n_nodes: int = DEFAULT_NODES
    options: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return self.p.shape[1]

    @property
    def ids(self) -> np.ndarray:
        """Population indices of the chunk's members, shape (m,)."""
        return np.arange(self.start, self.start + len(self), dtype=np.int64)

    def rng(self, j: int, stream: int = 0) -> np.random.Generator:
        """The random generator of member ``j`` of this chunk (0-based within the chunk).

        Parameters
        ----------
        j : int
            Member within the chunk.
        stream : int, optional
            Independent stream number (one per study that draws), so that
            adding a study does not change another study's draws.

        Returns
        -------
        numpy.random.Generator
            Seeded by ``(seed, start + j, stream)`` only.
        """
        return np.random.default_rng([int(self.seed), int(self.start + j), 1000 + int(stream)])

    def param(self, name: str) -> np.ndarray:
        """One parameter row by name.

        Parameters
        ----------
        name : str
            A name of ``PARAM_NAMES``.

        Returns
        -------
        ndarray, shape (m,)
        """
        return self.p[PARAM_NAMES.index(name)]

    def input(self, name: str) -> np.ndarray:
        """One input row by name.

        Parameters
        ----------
        name : {"psi", "cd0", "w"}

        Returns
        -------
        ndarray, shape (m,)
        """
        return self.u[INPUTS.index(name)]


@dataclass
class ChunkTrim:
    """The autorotation equilibria of a chunk's members (computed once, shared by the studies).

    Attributes
    ----------
    x : ndarray, shape (4, m)
        Trim states ``theta, theta_dot, phi_dot, v0``; NaN where the trim failed.
    lam : ndarray, shape (m,)
        Inflow ratio lambda; NaN where the trim failed.
    residual : ndarray, shape (m,)
        Scaled residual of the model at the trim; NaN where it failed.
    ok : ndarray of bool, shape (m,)
        The member has an equilibrium.
    error : list of str
        ``""`` or the :class:`~samara_ctrl.plant.TrimError` message, per member.
    """

    x: np.ndarray
    lam: np.ndarray
    residual: np.ndarray
    ok: np.ndarray
    error: list


@dataclass
class StudyOutput:
    """What one study returns for one chunk.

    Attributes
    ----------
    columns : dict of str to ndarray
        Each shape (m,), float (NaN where the member has no value), int or
        bool.  Names are unique across studies (a study prefixes its own).
    errors : list of str
        ``""`` or why the member has no values in this study (the study's
        name first), per member.
    """

    columns: dict
    errors: list
