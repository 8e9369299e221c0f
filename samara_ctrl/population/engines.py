"""Where a population study runs: in this process, in local processes, or on a Dask cluster.

:func:`run_tasks` maps a module-level function over a list of tasks (in
practice :class:`~samara_ctrl.population.chunk.Chunk` objects) and returns
``[fn(task) for task in tasks]`` in task order, whichever engine computed
them:

* ``"serial"`` -- in this process, one task after the other;
* ``"processes"`` -- a pool of ``n_jobs`` local worker processes (the default
  when ``n_jobs > 1``, as in joblib), started with the ``forkserver`` method
  (``spawn`` where there is no forkserver), never ``fork``: CasADi and BLAS
  keep threads that a forked child would inherit in an undefined state.  The
  pool is kept alive for the next call (:func:`shutdown_pools` stops it);

Every worker process (pool or Dask) runs BLAS and the toolbox's CasADi maps on
one thread, so that the workers, not threads inside each of them, share the
cores.
* ``"dask"`` -- the workers of a Dask cluster (the default when a
  ``scheduler`` is given: a ``dask.distributed.Client`` or an address such as
  ``"tcp://host:8786"``).

A worker receives only ``fn`` (pickled by reference: its module and name) and
its task; it never receives a compiled CasADi function.  The compiled code a
task needs is loaded in the worker by the toolbox's module-level caches, from
the machine's verified code cache.  A result depends only on its task, so the
three engines give the same results bit for bit.

Running on a real cluster
-------------------------
What a Dask cluster needs for a population study:

* **samara-ctrl on every worker**, the same version as on the client (the
  workers import ``fn`` by name), with the ``population`` extra on the client
  (``pip install 'samara-ctrl[population]'``: Dask, tqdm, pandas, pyarrow);
* **a C compiler or a warm code cache on every worker**: the compiled CasADi
  functions are built per machine, on first use, into the private cache
  folder (``$SAMARA_CTRL_CACHE`` if set, else ``~/.cache/samara-ctrl``).
  Without a compiler, copy a cache filled by the same samara-ctrl and CasADi
  versions on the same platform, and point ``SAMARA_CTRL_CACHE`` at it;
* **no shared filesystem**: a task carries its chunk's parameter and input
  columns (a few kB per thousand members), so a worker's memory is
  O(chunk), and the results travel back to the client, which writes the
  table.

Connect with ``scheduler="tcp://host:8786"`` (``run_tasks`` opens a client and
closes it afterwards) or pass your own ``Client`` (left open).  A worker that
dies mid-task has its task re-run elsewhere by the scheduler; ``retries``
re-runs a task that raised.  In the processes engine a broken pool (a worker
killed, e.g. by the out-of-memory killer) is replaced once by a fresh pool for
the unfinished tasks, then those run serially here; each step is announced
with a :class:`RuntimeWarning`.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import pickle
import sys
import time
import warnings
from collections.abc import Sized
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as _futures_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from samara_ctrl.errors import InputError
from ._main_guard import check_main_guard

__all__ = ["run_tasks", "shutdown_pools", "EngineInfo", "ENGINES", "CONNECT_TIMEOUT"]

#: The engine names ``run_tasks`` accepts.
ENGINES = ("auto", "serial", "processes", "dask")
#: Seconds to wait for a Dask scheduler given by address.
CONNECT_TIMEOUT = 10.0
_INSTALL = "install the population extra: pip install 'samara-ctrl[population]'"


@dataclass(frozen=True)
class EngineInfo:
    """What :func:`run_tasks` ran.

    Attributes
    ----------
    engine : str
        ``"serial"``, ``"processes"`` or ``"dask"``.
    workers : int
        Worker processes (processes), worker threads of the cluster (dask), 1 (serial).
    tasks : int
        Number of tasks.
    seconds : float
        Wall time, pool or client start-up included.
    restarts : int
        Process pools replaced after one broke (processes engine), else 0.
    address : str or None
        The Dask scheduler's address (dask engine), else None.
    """

    engine: str
    workers: int
    tasks: int
    seconds: float
    restarts: int = 0
    address: str | None = None


def run_tasks(fn, tasks, *, engine="auto", n_jobs=1, scheduler=None, progress=False,
              description="study", retries=2, return_info=False):
    """``[fn(task) for task in tasks]``, computed by the chosen engine, in task order.

    Parameters
    ----------
    fn : callable
        A module-level function of one task (the workers import it by name).
    tasks : iterable
        Picklable task objects, typically :class:`~samara_ctrl.population.chunk.Chunk`.
    engine : {"auto", "serial", "processes", "dask"}, optional
        ``"auto"`` (default) picks ``"dask"`` if ``scheduler`` is given,
        ``"processes"`` if ``n_jobs > 1``, else ``"serial"``.
    n_jobs : int, optional
        Worker processes of the processes engine (``-1``: one per CPU);
        never more than there are tasks.  Ignored by the other engines.
    scheduler : dask.distributed.Client or str, optional
        The Dask cluster: a connected client (left open) or a scheduler
        address such as ``"tcp://host:8786"`` (connected within
        :data:`CONNECT_TIMEOUT` seconds, closed afterwards).
    progress : bool, optional
        Show a progress bar on stderr (tqdm if installed, else a line per
        10 %), counting members when the tasks have a length (chunks).
    description : str, optional
        The bar's label.
    retries : int, optional
        Dask engine: times a task that raised is re-run before its error is
        final (a task whose worker died is re-run by the scheduler anyway).
    return_info : bool, optional
        Also return an :class:`EngineInfo`.

    Returns
    -------
    list or (list, EngineInfo)
        The results in the order of ``tasks``; with ``return_info``, a pair.

    Raises
    ------
    InputError
        A bad ``engine``, ``n_jobs``, ``scheduler`` or ``retries``, a ``fn``
        that cannot be sent to worker processes, Dask not installed, or a
        scheduler address that cannot be reached (the message names the
        argument and says what to do).
    Exception
        The first exception a task raised, of its own class and message
        (the remaining tasks are cancelled).
    """
    tasks = list(tasks)
    engine = _resolve_engine(engine, n_jobs, scheduler)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise InputError(f"retries must be an integer >= 0, got {retries!r}")
    t0 = time.perf_counter()
    bar = _progress_bar(progress, tasks, str(description))
    restarts, address = 0, None
    try:
        if not tasks:
            results, workers = [], 0
        elif engine == "serial":
            results, workers = _run_serial(fn, tasks, range(len(tasks)), [None] * len(tasks), bar), 1
        elif engine == "processes":
            _check_picklable(fn)
            check_main_guard("engine='processes'")
            workers = min(_resolve_n_jobs(n_jobs), len(tasks))
            results, restarts = _run_processes(fn, tasks, workers, bar)
        else:
            results, workers, address = _run_dask(fn, tasks, scheduler, retries, bar)
    finally:
        bar.close()
    if not return_info:
        return results
    return results, EngineInfo(engine, workers, len(tasks), time.perf_counter() - t0, restarts, address)


# -- arguments ---------------------------------------------------------------------------------

def _resolve_engine(engine, n_jobs, scheduler):
    if engine not in ENGINES:
        raise InputError(f"engine must be one of {', '.join(map(repr, ENGINES))}, got {engine!r}")
    n = _resolve_n_jobs(n_jobs)
    if (scheduler is not None and not isinstance(scheduler, str)
            and type(scheduler).__module__.split(".")[0] != "distributed"):
        raise InputError(f"scheduler must be a dask.distributed.Client or an address string such "
                         f"as 'tcp://host:8786', got {type(scheduler).__name__}")
    if engine == "auto":
        return "dask" if scheduler is not None else ("processes" if n > 1 else "serial")
    if engine == "dask" and scheduler is None:
        raise InputError("engine='dask' needs scheduler=: a dask.distributed.Client or an address "
                         "such as 'tcp://host:8786' (for local workers use engine='processes')")
    if engine != "dask" and scheduler is not None:
        raise InputError(f"scheduler is only used by engine='dask', but engine={engine!r}; "
                         "drop scheduler= or use engine='dask'")
    return engine


def _resolve_n_jobs(n_jobs):
    """Worker count for ``n_jobs`` (``-1`` is one per CPU)."""
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int) or (n_jobs < 1 and n_jobs != -1):
        raise InputError(f"n_jobs must be an integer >= 1, or -1 for one worker per CPU, "
                         f"got {n_jobs!r}")
    return (os.cpu_count() or 1) if n_jobs == -1 else n_jobs


def _check_picklable(fn):
    try:
        pickle.dumps(fn)
    except Exception as exc:
        raise InputError(f"fn {getattr(fn, '__qualname__', fn)!r} cannot be sent to worker processes "
                         f"({type(exc).__name__}: {exc}); use a function defined at the top level "
                         "of an importable module, or engine='serial'") from None


# -- progress ----------------------------------------------------------------------------------

def _size(task):
    """Members in a task (its length if it is a sized object such as a Chunk), else 1."""
    if isinstance(task, Sized) and not isinstance(task, (str, bytes, tuple)):
        return len(task)
    return 1


def _tqdm():
    """``tqdm.tqdm``, or None if tqdm is not installed."""
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


class _PlainBar:
    """A line on stderr at each 10 % of the work (when tqdm is not installed)."""

    def __init__(self, total, unit, description):
        self.total, self.unit, self.description = total, unit, description
        self.done, self.shown, self.t0 = 0, 0, time.perf_counter()

    def update(self, n):
        self.done += n
        tenth = 10 * self.done // max(self.total, 1)
        if tenth > self.shown:
            self.shown = tenth
            print(f"{self.description}: {10 * tenth:3d}% ({self.done}/{self.total} {self.unit}, "
                  f"{time.perf_counter() - self.t0:.1f} s)", file=sys.stderr, flush=True)

    def close(self):
        pass


def _progress_bar(progress, tasks, description):
    if not progress or not tasks:
        return _NoBar()
    sized = all(isinstance(t, Sized) and not isinstance(t, (str, bytes, tuple)) for t in tasks)
    total, unit = sum(_size(t) for t in tasks), "member" if sized else "task"
    tqdm = _tqdm()
    if tqdm is None:
        return _PlainBar(total, unit, description)
    return tqdm(total=total, unit=unit, desc=description, file=sys.stderr, dynamic_ncols=True)


# -- serial ------------------------------------------------------------------------------------

def _run_serial(fn, tasks, indices, results, bar):
    for i in indices:
        results[i] = fn(tasks[i])
        bar.update(_size(tasks[i]))
    return results


# -- local processes ---------------------------------------------------------------------------

_MISSING = object()


def _mp_context():
    """``forkserver`` where it exists, else ``spawn`` (never ``fork``)."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


_SET_UP = False


def _worker_setup():
    """Once per worker process: one thread for BLAS and for the toolbox's CasADi maps.

    The workers already share the cores between them; a worker that also
    runs its BLAS and its batch maps on every core oversubscribes them (on
    2 cores the closed-loop study ran slower on 2 workers than serially).
    """
    global _SET_UP
    if _SET_UP:
        return
    _SET_UP = True
    # a BLAS loaded later (SciPy brings its own OpenBLAS) reads these when it loads ...
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    from samara_ctrl.plant import model
    model.MAP_THREADS = 1
    try:                            # ... and threadpoolctl limits the ones already loaded
        from threadpoolctl import threadpool_limits
    except ImportError:             # without threadpoolctl BLAS keeps its threads
        return
    threadpool_limits(1)


def _in_worker(fn, task):
    """``fn(task)`` in a worker process, after :func:`_worker_setup`."""
    _worker_setup()
    return fn(task)


def _init_worker(module):
    """Pool initializer: import ``fn``'s module (and so NumPy, the toolbox) before the first task."""
    try:
        _worker_setup()
        __import__(module)
    except Exception:      # the task itself will raise the import error with its context
        pass


def _call(fn, task):
    """``fn(task)`` in a worker; an exception that cannot be pickled back becomes a RuntimeError."""
    try:
        return fn(task)
    except Exception as exc:
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:
            raise RuntimeError(f"{type(exc).__module__}.{type(exc).__qualname__}: {exc} "
                               "(raised by a task; the exception itself could not be pickled)") from None
        raise


def _run_processes(fn, tasks, workers, bar):
    """Results of all tasks, and the number of pools replaced after one broke."""
    results = [_MISSING] * len(tasks)
    todo = list(range(len(tasks)))
    for attempt in range(2):
        if not _pool_round(fn, tasks, todo, workers, results, bar):
            return results, attempt
        todo = [i for i in todo if results[i] is _MISSING]
        if attempt == 0:
            warnings.warn(f"a worker process died (pool broken); re-running the {len(todo)} "
                          f"unfinished task(s) of {len(tasks)} in a fresh pool", RuntimeWarning,
                          stacklevel=3)
    warnings.warn(f"the fresh process pool broke too; running the {len(todo)} unfinished task(s) "
                  "serially in this process", RuntimeWarning, stacklevel=3)
    _run_serial(fn, tasks, todo, results, bar)
    return results, 2


#: Pools kept alive between calls, by worker count (joblib/loky keep theirs too): a
#: notebook that runs several studies pays the workers' start-up once.
_POOLS: dict = {}


def _pool(workers, module):
    pool = _POOLS.get(workers)
    if pool is None:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                                   initializer=_init_worker, initargs=(module,))
        _POOLS[workers] = pool
    return pool


def _drop_pool(pool, *, wait=True):
    for k, v in list(_POOLS.items()):
        if v is pool:
            del _POOLS[k]
    pool.shutdown(wait=wait, cancel_futures=True)


def shutdown_pools() -> None:
    """Stop the worker processes kept alive between :func:`run_tasks` calls (also at exit)."""
    for pool in list(_POOLS.values()):
        _drop_pool(pool)


atexit.register(shutdown_pools)


def _pool_round(fn, tasks, todo, workers, results, bar):
    """Run tasks ``todo`` in one pool, filling ``results``; True if the pool broke."""
    pool = _pool(min(workers, len(todo)), fn.__module__)
    broken = False
    try:
        futures = {pool.submit(_call, fn, tasks[i]): i for i in todo}
        for fut in _futures_completed(futures):
            i = futures.pop(fut)
            try:
                results[i] = fut.result()
            except BrokenProcessPool:
                broken = True
                continue
            bar.update(_size(tasks[i]))
    except BaseException:
        _drop_pool(pool)
        raise
    if broken:
        _drop_pool(pool)
    return broken


# -- Dask --------------------------------------------------------------------------------------

def _import_distributed():
    try:
        import distributed
    except ImportError as exc:
        raise InputError(f"scheduler: a Dask cluster needs dask.distributed, which is not "
                         f"installed ({exc}); {_INSTALL}") from None
    return distributed


def _client(scheduler, distributed):
    """``(client, opened_here)`` for a Client or an address."""
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    if not isinstance(scheduler, str):
        hint = (f" (for a cluster object pass Client(cluster) or cluster.scheduler_address)"
                if hasattr(scheduler, "scheduler_address") else "")
        raise InputError(f"scheduler must be a dask.distributed.Client or an address string such "
                         f"as 'tcp://host:8786', got {type(scheduler).__name__}{hint}")
    try:
        client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, ValueError, TypeError) as exc:
        raise InputError(f"scheduler: cannot connect to a Dask scheduler at {scheduler!r} within "
                         f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__}: {exc}); check the address "
                         "(e.g. 'tcp://host:8786') and that the scheduler is running and reachable "
                         "from this machine") from None
    return client, True


def _run_dask(fn, tasks, scheduler, retries, bar):
    """Results, worker threads and scheduler address of a run on a Dask cluster."""
    distributed = _import_distributed()
    client, opened = _client(scheduler, distributed)
    futures = []
    try:
        workers = sum(client.nthreads().values())
        if workers == 0:
            warnings.warn("the Dask cluster has no workers yet; the tasks wait until one joins",
                          RuntimeWarning, stacklevel=3)
        futures = [client.submit(_in_worker, fn, task, pure=False, retries=retries)
                   for task in tasks]
        index = {fut.key: i for i, fut in enumerate(futures)}
        results = [None] * len(tasks)
        for fut in distributed.as_completed(futures, loop=client.loop):
            i = index[fut.key]
            results[i] = fut.result()      # the task's own exception, re-raised here
            futures[i] = None              # lets the cluster forget the result
            bar.update(_size(tasks[i]))
        return results, workers, client.scheduler.address
    except BaseException:
        pending = [f for f in futures if f is not None]
        if pending:
            try:
                client.cancel(pending)
            except Exception:              # a closing connection: nothing left to cancel
                pass
        raise
    finally:
        if opened:
            client.close()


# -- self-test ---------------------------------------------------------------------------------

def _selftest_task(task):
    """A deterministic toy task for checking the engines (used by the tests).

    ``task`` is a seed ``n``, a :class:`Chunk` (seed: its ``start``), or a tuple:
    ``("sleep", seconds, n)``, ``("raise", message)`` (raises ``SolverError``),
    ``("die", marker, n)``: in a worker process, kill the process unless the
    file ``marker`` exists (create it first; ``marker=None``: always die);
    ``("die-then-study", marker, chunk)``: the same, then return
    ``run_chunk(chunk)`` (the real study's records).
    Returns ``{"seed", "value", "pid"}``; ``value`` depends on the seed only.
    """
    import numpy as np

    if isinstance(task, tuple):
        kind, *args = task
        if kind == "raise":
            from samara_ctrl.errors import SolverError
            raise SolverError(args[0])
        if kind == "sleep":
            time.sleep(args[0])
        elif kind in ("die", "die-then-study"):
            marker = args[0]
            if multiprocessing.parent_process() is not None and (marker is None or not os.path.exists(marker)):
                if marker is not None:
                    open(marker, "w").close()
                os._exit(1)
            if kind == "die-then-study":          # the real study's records of that chunk
                from .studies import run_chunk
                return run_chunk(args[1])
        seed = args[-1]
    else:
        seed = getattr(task, "start", task)
    return {"seed": seed, "value": float(np.random.default_rng(seed).standard_normal(3).sum()),
            "pid": os.getpid()}
