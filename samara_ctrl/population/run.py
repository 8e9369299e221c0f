"""Run studies over a population: chunk it, hand the chunks to an engine, join the records.

>>> from samara_ctrl.population import Population, run_study
>>> pop = Population.sample("norberg", 1000, "mass=10%,chord=5%", seed=1)
>>> res = run_study(pop, ["trim", "stability"])
>>> str(res.fraction("stable"))                                   # doctest: +SKIP
'stable: 1000/1000 = 100.0% (95% CI 99.6% to 100.0%)'

The population is cut into chunks of a fixed size (:data:`~.chunk.DEFAULT_CHUNK`
members) whatever the engine, and each chunk is computed by the same
function (:func:`~.studies.run_chunk`), so the serial engine, local processes
and a Dask cluster give the same records bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from samara_ctrl.errors import InputError

from .registry import DEFAULT_CHUNKS, STUDY_NAMES, Column, get_study
from .result import PARAM_UNITS, PopulationResult

__all__ = ["run_study", "parse_studies"]


def parse_studies(studies) -> tuple:
    """Study names from ``"trim,stability"`` or a sequence; checked against the registry.

    Parameters
    ----------
    studies : str or sequence of str

    Returns
    -------
    tuple of str
        In registry order, without repeats; ``trim`` is always included.

    Raises
    ------
    InputError
        For an unknown study name (the message lists the known ones).
    """
    names = [s.strip() for s in (studies.split(",") if isinstance(studies, str) else studies)
             if str(s).strip()]
    for s in names:
        get_study(s)
    return tuple(s for s in STUDY_NAMES if s in names or s == "trim")


def _meta(population, names, options) -> dict:
    from .studies import study_columns
    meta = {"member": Column("member", "", "index of the member in the population")}
    for k in population.varied:
        meta[k] = Column(k, PARAM_UNITS.get(k, ""), f"the member's {k} (varied)")
    for c in study_columns(names, options):
        meta[c.name] = c
    meta["error"] = Column("error", "", "why the member lacks values ('' if none)")
    return meta


def run_study(population, studies=("trim", "stability"), *, options: dict | None = None,
              engine: str = "auto", n_jobs: int = 1, scheduler=None,
              chunk_size: int | None = None, progress: bool = False) -> PopulationResult:
    """Run ``studies`` on every member of ``population``.

    Parameters
    ----------
    population : Population
        The members (see :class:`~.members.Population`).
    studies : str or sequence of str, optional
        Study names (``trim``, ``stability``, ``transient``, ``closed-loop``);
        ``trim`` is always run.
    options : dict, optional
        Study options (e.g. ``release``, ``t_end`` for ``transient``;
        ``controllers``, ``scenarios``, ``gust_sigma`` for ``closed-loop``).
    engine : {"auto", "serial", "processes", "dask"}, optional
        Where the chunks run; ``auto`` is Dask when ``scheduler`` is given,
        local processes when ``n_jobs > 1``, else serial.
    n_jobs : int, optional
        Local worker processes (``-1``: one per core).
    scheduler : dask.distributed.Client or str, optional
        A Dask client or scheduler address (``tcp://host:8786``).
    chunk_size : int, optional
        Members per chunk (memory per worker is O(chunk_size)); default the
        smallest of the studies' :data:`~.registry.DEFAULT_CHUNKS` (4096 for
        trim and stability, 64 for transient, 4 for closed-loop).  The
        records do not depend on the engine or the number of workers, only
        (at round-off, through the batch trim's seeding) on the chunk size:
        keep it fixed between runs you compare bit for bit.
    progress : bool, optional
        A progress bar on stderr.

    Returns
    -------
    PopulationResult

    Raises
    ------
    InputError
        For an unknown study or a bad option or engine setting (before any
        member is computed).
    """
    from .engines import run_tasks
    from .studies import run_chunk
    names = parse_studies(studies)
    options = dict(options or {})
    for s in names:
        get_study(s).check_options(options)
    if chunk_size is None:
        chunk_size = min(DEFAULT_CHUNKS[s] for s in names)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) \
            or chunk_size < 1:
        raise InputError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    meta = _meta(population, names, options)
    chunks = population.chunks(int(chunk_size), {**options, "studies": names})
    t0 = time.perf_counter()
    parts, info = run_tasks(run_chunk, chunks, engine=engine, n_jobs=n_jobs,
                            scheduler=scheduler, progress=progress,
                            description=f"{'+'.join(names)} study", return_info=True)
    wall = time.perf_counter() - t0
    cols = {"member": np.concatenate([p["member"] for p in parts])}
    for k in population.varied:
        cols[k] = population.column(k).copy()
    for k in meta:
        if k not in cols:
            cols[k] = np.concatenate([p[k] for p in parts])
    missing = [k for k in parts[0] if k not in meta]
    if missing:                 # a study returned a column it did not declare
        raise InputError(f"study columns {missing} are not declared by their study")
    info = {**dataclasses.asdict(info), "chunks": len(chunks), "chunk_size": int(chunk_size),
            "wall_s": wall, "members_per_s": len(population) / wall if wall > 0 else math.inf}
    return PopulationResult(cols, meta, population, names, options, info)
