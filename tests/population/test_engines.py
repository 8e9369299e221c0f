"""The execution engines of population studies (issue #12): serial, local processes, Dask.

The toy task is :func:`samara_ctrl.population.engines._selftest_task` (the
workers must import it by name, which a function of this module is not under
``--import-mode=importlib``).  One Dask ``LocalCluster`` (2 worker processes)
serves the whole module.
"""

from __future__ import annotations

import logging
import os
import time

import numpy as np
import pytest

from samara_ctrl.errors import InputError, SolverError
from samara_ctrl.population import engines
from samara_ctrl.population.chunk import Chunk
from samara_ctrl.population.engines import _selftest_task, run_tasks


def values(results):
    return [r["value"] for r in results]


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.ERROR)
    c = distributed.Client(cluster, set_as_default=False)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def test_serial_processes_and_dask_give_the_same_results(client):
    tasks = list(range(7))
    serial, info_s = run_tasks(_selftest_task, tasks, return_info=True)
    procs, info_p = run_tasks(_selftest_task, tasks, n_jobs=2, return_info=True)
    dask, info_d = run_tasks(_selftest_task, tasks, scheduler=client, return_info=True)
    assert values(serial) == values(procs) == values(dask)
    assert [r["seed"] for r in dask] == tasks
    assert (info_s.engine, info_p.engine, info_d.engine) == ("serial", "processes", "dask")
    assert info_p.workers == 2 and info_d.workers == 2
    # the work really ran elsewhere
    assert {r["pid"] for r in serial} == {os.getpid()}
    assert os.getpid() not in {r["pid"] for r in procs} and len({r["pid"] for r in procs}) <= 2
    assert os.getpid() not in {r["pid"] for r in dask}
    assert info_d.address == client.scheduler.address
    assert client.status == "running"          # a client we passed in is left open


def test_dask_by_address_opens_and_closes_its_own_client(client):
    out = run_tasks(_selftest_task, [3, 4], scheduler=client.scheduler.address)
    assert values(out) == values(run_tasks(_selftest_task, [3, 4]))


@pytest.mark.parametrize("engine", ["processes", "dask"])
def test_order_is_task_order_when_tasks_finish_out_of_order(engine, request):
    # task 0 sleeps while the other worker finishes tasks 1..3 first
    tasks = [("sleep", 0.8, 0), ("sleep", 0.0, 1), ("sleep", 0.0, 2), ("sleep", 0.0, 3)]
    kw = {"scheduler": request.getfixturevalue("client")} if engine == "dask" else {"n_jobs": 2}
    out = run_tasks(_selftest_task, tasks, **kw)
    assert [r["seed"] for r in out] == [0, 1, 2, 3]
    assert values(out) == values(run_tasks(_selftest_task, [0, 1, 2, 3]))


@pytest.mark.parametrize("engine", ["serial", "processes", "dask"])
def test_a_task_error_reaches_the_caller_with_its_class_and_message(engine, request):
    tasks = [("sleep", 0.2, 0), ("raise", "trim 17 failed: no equilibrium"), 2, 3, 4]
    kw = {"serial": {}, "processes": {"n_jobs": 2},
          "dask": {"scheduler": request.getfixturevalue("client") if engine == "dask" else None,
                   "retries": 0}}[engine]
    t0 = time.perf_counter()
    with pytest.raises(SolverError, match=r"^trim 17 failed: no equilibrium$") as err:
        run_tasks(_selftest_task, tasks, engine=engine, **kw)
    assert type(err.value) is SolverError
    assert time.perf_counter() - t0 < 30           # no hang


def test_processes_replaces_a_broken_pool_and_results_match_serial(tmp_path):
    marker = tmp_path / "died"
    tasks = [0, ("die", str(marker), 1), 2, 3]
    with pytest.warns(RuntimeWarning, match="a worker process died.*fresh pool"):
        out, info = run_tasks(_selftest_task, tasks, n_jobs=2, return_info=True)
    assert marker.exists()                          # a worker did die
    assert info.restarts == 1
    assert values(out) == values(run_tasks(_selftest_task, [0, 1, 2, 3]))


def test_processes_falls_back_to_serial_when_the_fresh_pool_breaks_too():
    tasks = [0, ("die", None, 1), 2]                # kills every worker process that runs it
    with pytest.warns(RuntimeWarning) as record:
        out, info = run_tasks(_selftest_task, tasks, n_jobs=2, return_info=True)
    messages = [str(w.message) for w in record]
    assert any("fresh pool" in m for m in messages)
    assert any("serially in this process" in m for m in messages)
    assert info.restarts == 2
    assert values(out) == values(run_tasks(_selftest_task, [0, 1, 2]))
    assert out[1]["pid"] == os.getpid()


def test_dask_reruns_the_task_of_a_worker_that_died(client, tmp_path):
    marker = tmp_path / "died"
    tasks = [0, ("die", str(marker), 1), 2, 3]
    out = run_tasks(_selftest_task, tasks, scheduler=client, retries=0)   # not a retry: a reschedule
    assert marker.exists()
    assert values(out) == values(run_tasks(_selftest_task, [0, 1, 2, 3]))


def test_a_lost_dask_worker_reruns_its_chunk_with_the_same_records(client, tmp_path):
    from samara_ctrl.population import Population
    from samara_ctrl.population.studies import run_chunk
    pop = Population.sample("norberg", 60, "mass=10%,chord=5%", seed=11)
    chunks = pop.chunks(20, {"studies": ("trim", "stability")})
    marker = tmp_path / "died"
    tasks = [chunks[0], ("die-then-study", str(marker), chunks[1]), chunks[2]]
    out = run_tasks(_selftest_task, [tasks[1]], scheduler=client, retries=0)
    assert marker.exists()                     # the first worker died with the chunk
    want = run_chunk(chunks[1])
    assert set(out[0]) == set(want)
    for k in want:
        assert np.array_equal(out[0][k], want[k]), k


@pytest.mark.parametrize("kwargs, words", [
    ({"engine": "threads"}, ["engine", "'threads'", "'serial'", "'processes'", "'dask'"]),
    ({"n_jobs": 0}, ["n_jobs", ">= 1", "-1"]),
    ({"n_jobs": 2.0}, ["n_jobs", "integer"]),
    ({"n_jobs": True}, ["n_jobs"]),
    ({"scheduler": 8786}, ["scheduler", "Client", "tcp://", "int"]),
    ({"engine": "dask"}, ["engine='dask' needs scheduler="]),
    ({"engine": "processes", "scheduler": "tcp://127.0.0.1:8786"}, ["scheduler", "engine='dask'"]),
    ({"retries": -1}, ["retries", ">= 0"]),
])
def test_bad_arguments_are_named_in_the_message(kwargs, words):
    with pytest.raises(InputError) as err:
        run_tasks(_selftest_task, [1, 2], **kwargs)
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_a_function_workers_cannot_import_is_refused_by_name():
    with pytest.raises(InputError, match=r"fn .*<lambda>.*cannot be sent to worker processes.*top level"):
        run_tasks(lambda t: t, [1, 2], n_jobs=2)


def test_an_unreachable_scheduler_is_an_input_error(monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(engines, "CONNECT_TIMEOUT", 1.5)
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"scheduler: cannot connect .*'tcp://127\.0\.0\.1:9'.*1\.5 s"):
        run_tasks(_selftest_task, [1], scheduler="tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 15


def test_a_missing_dask_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "distributed", None)   # import fails
    with pytest.raises(InputError, match=r"scheduler: .*not installed.*pip install 'samara-ctrl\[population\]'"):
        run_tasks(_selftest_task, [1], scheduler="tcp://127.0.0.1:8786")


def _chunks(sizes):
    starts = np.cumsum([0] + sizes[:-1])
    return [Chunk(start=int(s), p=np.zeros((3, m)), u=np.zeros((3, m))) for s, m in zip(starts, sizes)]


def test_progress_bar_counts_members_on_stderr(capsys):
    pytest.importorskip("tqdm")
    out = run_tasks(_selftest_task, _chunks([4, 4, 5]), progress=True, description="trim-study")
    err = capsys.readouterr().err
    assert "trim-study" in err and "13/13" in err and "member" in err
    assert [r["seed"] for r in out] == [0, 4, 8]


def test_progress_without_tqdm_prints_a_line_per_ten_percent(capsys, monkeypatch):
    monkeypatch.setattr(engines, "_tqdm", lambda: None)
    run_tasks(_selftest_task, list(range(20)), progress=True, description="stab")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("stab:  10% (2/20 task") and lines[-1].startswith("stab: 100% (20/20 task")


def test_no_progress_no_output(capsys):
    run_tasks(_selftest_task, [1, 2])
    assert capsys.readouterr().err == ""


def test_n_jobs_minus_one_is_one_worker_per_cpu_and_never_more_than_the_tasks():
    assert engines._resolve_n_jobs(-1) == (os.cpu_count() or 1)
    _, info = run_tasks(_selftest_task, [5], n_jobs=4, return_info=True)
    assert info.engine == "processes" and info.workers == 1


def test_no_tasks_no_work():
    assert run_tasks(_selftest_task, [], n_jobs=2) == []


def _trim_population():
    """3 chunks of Norberg's samara, mass varied (seeded); one member without a trim."""
    from samara_ctrl.plant import specimen
    s = specimen("norberg")
    v, rng, chunks, start = s.vector(), np.random.default_rng(12), [], 0
    for m in (4, 4, 5):
        p = np.repeat(v[:, None], m, axis=1)
        p[0] *= rng.uniform(0.7, 1.3, m)
        u = np.vstack([np.zeros(m), np.full(m, s.cd0_input()), np.zeros(m)])
        if start == 4:
            u[1, 2] = -0.5          # C_D0 <= 0: no equilibrium, a record with NaN and its error
        chunks.append(Chunk(start=start, p=p, u=u, options={"studies": ("trim", "stability")}))
        start += m
    return chunks


def test_the_real_study_is_identical_bit_for_bit_on_every_engine(client):
    studies = pytest.importorskip("samara_ctrl.population.studies")
    chunks = _trim_population()
    runs = {"serial": run_tasks(studies.run_chunk, chunks),
            "processes": run_tasks(studies.run_chunk, chunks, n_jobs=2),
            "dask": run_tasks(studies.run_chunk, chunks, scheduler=client)}
    ref = runs["serial"]
    assert np.isnan(ref[1]["theta"][2]) and ref[1]["error"][2] != ""
    assert np.isfinite(ref[0]["theta"]).all()
    for engine, out in runs.items():
        for a, b in zip(ref, out):
            assert a.keys() == b.keys(), engine
            for k in a:
                if a[k].dtype.kind == "f":
                    assert np.array_equal(a[k], b[k], equal_nan=True), (engine, k)
                else:
                    assert a[k].dtype == b[k].dtype and list(a[k]) == list(b[k]), (engine, k)


def test_worker_processes_are_never_forked():
    assert engines._mp_context().get_start_method() in ("forkserver", "spawn")
