"""Controllers exported as C (issue #13): the C step matches the Python controller.

The LQR of norberg (heave and mimo loops), the EKF and the MPC's RTI step
(HPIPM, the default; qrqp on a smaller set) are exported, compiled with the
system C compiler and run by the generated harness on >= 1,000 controller
inputs recorded from Python closed-loop runs (for the LQR plus random
perturbations that drive the commands into the box limits and the
anti-windup branch); the outputs must match the Python functions to 1e-9
relative.  The tests compile at -O0 (the 2 MB EKF and MPC sources build in
~4 s instead of 10-25 s at -O1/-O2): the numbers do not depend on the level
(C99 without -ffast-math or -march: IEEE double arithmetic in source order;
the -O0 and -O2 harness outputs were checked to be bit-identical), and
``benchmarks/bench_export.py`` times the -O2 build.  Each export is compiled
once per module (fixtures) and shared by the assertions on it.  Bad input:
no compiler, a foreign file in the folder, the MPC without a compiled step,
CLI errors.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess

import numpy as np
import pytest

from samara_ctrl.controllers import controlled_plant, design_lqr
from samara_ctrl.controllers.export import (ExportCompilerError, MPCExportUnavailable,
                                            export_controller, lqr_step_function)
from samara_ctrl.errors import InputError, SamaraError, SolverError
from samara_ctrl.output_files import OutputFileError

HAS_CC = bool(shutil.which("gcc") or shutil.which("cc"))
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no system C compiler (gcc/cc)")
RTOL = 1e-9


@pytest.fixture(scope="module")
def cplant():
    return controlled_plant("norberg")


class _Recorder:
    """Wraps the Python controller; records (x, ref, z) before each call."""

    def __init__(self, ctrl):
        self.ctrl, self.rows = ctrl, []
        self.name = ctrl.name

    def reset(self):
        self.ctrl.reset()

    def __call__(self, t, x, ref):
        self.rows.append(np.concatenate([x, ref, self.ctrl.z]))
        return self.ctrl(t, x, ref)


def _recorded_inputs(cplant, ctrl, n_min=1000, seed=13):
    """Closed-loop samples of a heave step, then perturbed copies (saturation, anti-windup)."""
    from samara_ctrl.closed_loop import simulate_closed_loop
    from samara_ctrl.closed_loop.scenarios import scenario_reference
    ref, _ = scenario_reference("heave-step", cplant, ctrl.trim, ctrl.loop)
    rec = _Recorder(ctrl)
    simulate_closed_loop(cplant, rec, 3.0, dt=ctrl.dt, trim=ctrl.trim, reference=ref)
    base = np.array(rec.rows)
    rng = np.random.default_rng(seed)
    nz = len(ctrl.outputs)
    rows = [base]
    scale = np.array([0.03, 0.3, 3.0, 0.03, 0.03, 0.05])
    while sum(len(r) for r in rows) < n_min:
        p = base.copy()
        k = rng.uniform(0.1, 3.0, size=(len(p), 1))
        p[:, :6] += k * scale * rng.standard_normal((len(p), 6))
        p[:, 8:8 + nz] += rng.choice([0.0, 0.01, 0.1], size=(len(p), 1)) \
            * rng.standard_normal((len(p), nz))
        rows.append(p)
    return np.vstack(rows)


def _python_outputs(ctrl, rows):
    nz = len(ctrl.outputs)
    out = []
    for r in rows:
        ctrl.z = r[8:8 + nz].copy()
        u = ctrl(0.0, r[:6], r[6:8])
        out.append(np.concatenate([u, ctrl.z]))
    ctrl.reset()
    return np.array(out)


def _run_harness(folder, step, rows, tmp_path):
    inp, outp = tmp_path / f"{step}_rec_in.csv", tmp_path / f"{step}_rec_out.csv"
    np.savetxt(inp, rows, delimiter=",", fmt="%.17g", header="recorded", comments="# ")
    r = subprocess.run([str(folder / "harness"), step, str(inp), str(outp), "1"],
                       capture_output=True, text=True, check=True)
    assert "median" in r.stdout
    return np.loadtxt(outp, delimiter=",", ndmin=2), r.stdout


def _assert_close(c, py, what, floor=1e-6):
    """|c - py| <= 1e-9 |py|, with |py| floored (1e-6: 1e-15 absolute near zero)."""
    scale = np.maximum(np.abs(py), floor)
    err = np.abs(c - py)
    bound = RTOL * scale
    worst = np.max(err / scale)
    assert np.all(err <= bound), f"{what}: worst relative error {worst:.3g}"


def _has_ekf():
    try:
        from samara_ctrl.estimation.ekf import EKF  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """One compiled export per loop (the mimo one with the EKF when there is one)."""
    made = {}

    def get(loop):
        if loop not in made:
            out = tmp_path_factory.mktemp(f"export_{loop}")
            est = "ekf" if loop == "mimo" and _has_ekf() else None
            made[loop] = export_controller("norberg", "lqr", loop=loop, estimator=est,
                                           out=out / "c", repeats=2, opt="-O0")
        return made[loop]
    return get


def _evaluate(fn, rows):
    """``fn`` (CasADi, in Python) on each row of concatenated inputs; outputs concatenated."""
    sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
    out = []
    for r in rows:
        args, k = [], 0
        for i, n in enumerate(sizes):
            args.append(np.asarray(r[k:k + n]).reshape(fn.size_in(i), order="F"))
            k += n
        try:
            res = fn(*args)
        except RuntimeError:                      # the call failed (a QP solver's error)
            out.append(np.full(sum(fn.nnz_out(i) for i in range(fn.n_out())), np.nan))
            continue
        res = res if isinstance(res, (list, tuple)) else [res]
        out.append(np.concatenate([np.asarray(ca_dense(v)).ravel(order="F") for v in res]))
    return np.array(out)


def ca_dense(v):
    import casadi as ca
    return ca.densify(ca.DM(v)).full()


@needs_cc
@pytest.mark.parametrize("loop", ["heave", "mimo"])
def test_exported_lqr_matches_python_on_recorded_inputs(cplant, loop, exported, tmp_path):
    """The compiled C step gives the Python controller's u and z_next to 1e-9 relative
    on >= 1,000 recorded and perturbed inputs, including saturated commands and the
    anti-windup branch (both are counted: the test fails if they are not exercised)."""
    ctrl = design_lqr(cplant, loop)
    rows = _recorded_inputs(cplant, ctrl)
    assert len(rows) >= 1000
    py = _python_outputs(ctrl, rows)
    res = exported(loop)
    assert res.compiled and "samara_lqr_step" in res.step_time_us
    c, stdout = _run_harness(res.out, "samara_lqr_step", rows, tmp_path)
    nz = len(ctrl.outputs)
    assert c.shape == (len(rows), 2 + nz + 1)
    assert np.all(c[:, -1] == 0), "every recorded reference is reachable"
    _assert_close(c[:, :2], py[:, :2], "u")
    _assert_close(c[:, 2:2 + nz], py[:, 2:], "z_next")
    # the rows exercise both branches of the law
    from samara_ctrl.controllers.loops import box_limits
    lo, hi = box_limits(cplant)
    held = np.all(py[:, 2:] == rows[:, 8:8 + nz], axis=1)
    at_limit = np.any((py[:, :2] <= lo) | (py[:, :2] >= hi), axis=1)
    assert held.sum() >= 50 and (~held).sum() >= 50
    assert at_limit.sum() >= 50


@needs_cc
@pytest.mark.skipif(not _has_ekf(), reason="no samara_ctrl.estimation.ekf")
def test_exported_ekf_matches_python_on_recorded_inputs(cplant, exported, tmp_path):
    """The C EKF step gives the Python ``EKF.function``'s outputs (estimate, covariance,
    innovation, S) to 1e-9 relative on >= 1,000 inputs recorded along a heave step."""
    from samara_ctrl.controllers.export_steps import record_ekf_inputs
    from samara_ctrl.estimation.ekf import EKF
    est = EKF(cplant, None, 0.02)
    rows = record_ekf_inputs(est, t_end=20.0)
    assert len(rows) >= 1000
    py = _evaluate(est.function, rows)
    res = exported("mimo")
    assert "samara_ekf_step" in res.step_time_us
    c, _ = _run_harness(res.out, "samara_ekf_step", rows, tmp_path)
    assert c.shape == py.shape
    _assert_close(c, py, "EKF outputs", floor=1e-9 * np.max(np.abs(py), axis=0))


def _has_mpc_step():
    from samara_ctrl.controllers import mpc_solver
    return hasattr(mpc_solver.MPCSolver, "step_function")


needs_mpc_step = pytest.mark.skipif(not _has_mpc_step(),
                                    reason="the MPC has no compiled RTI step yet")


def _mpc_rows(ctrl, n_min, t_end=2.0, seed=3):
    """Step inputs recorded in a heave-step closed loop, then copies with perturbed states."""
    from samara_ctrl.controllers.export_steps import record_mpc_inputs
    base = record_mpc_inputs(ctrl, t_end=t_end)
    rng = np.random.default_rng(seed)
    rows = [base]
    while sum(len(r) for r in rows) < n_min:
        p = base.copy()
        p[:, :6] += 0.2 * np.array([0.01, 0.05, 1.0, 0.005, 0.005, 0.01]) \
            * rng.standard_normal((len(p), 6))
        rows.append(p)
    return np.vstack(rows)[:max(n_min, len(base))]


def _mpc_case(cplant, qpsol, n_min, folder, tmp_path):
    """Python ``step_function()`` and the exported C step (-O0: see the module doc) on
    the same recorded rows; a failed call is a row of nan on either side."""
    from samara_ctrl.controllers.mpc import MPCController
    ctrl = MPCController(cplant, "mimo", dt=0.02, solver="rti-compiled", qpsol=qpsol,
                         codegen=False)
    rows = _mpc_rows(ctrl, n_min)
    fn = ctrl.ocp_solver.step_function()
    py = _evaluate(fn, rows)
    res = export_controller("norberg", "mpc", loop="mimo", out=folder, repeats=1,
                            qpsol=qpsol, opt="-O0")
    c, stdout = _run_harness(folder, "samara_mpc_step", rows, tmp_path)
    sizes = [fn.nnz_out(i) for i in range(fn.n_out())]
    return {"rows": rows, "py": py, "c": c, "res": res, "stdout": stdout, "sizes": sizes,
            "offsets": np.concatenate([[0], np.cumsum(sizes)])}


@pytest.fixture(scope="module")
def mpc_hpipm(cplant, tmp_path_factory):
    """The default export (HPIPM), compiled once, run on >= 1,000 recorded inputs."""
    tmp = tmp_path_factory.mktemp("mpc_hpipm")
    return _mpc_case(cplant, "hpipm", 1000, tmp / "m", tmp)


@needs_cc
@needs_mpc_step
def test_exported_mpc_hpipm_matches_python_step_on_recorded_inputs(mpc_hpipm):
    """The C RTI step with HPIPM (the default) gives ``MPCSolver.step_function()``'s
    outputs on >= 1,000 step inputs recorded in a heave-step closed loop (and perturbed
    states): no call fails on either side, and every output - the move u0, the status,
    the shifted warm start and the multipliers - matches to 1e-9 relative (measured:
    bit for bit; CasADi's HPIPM plugin and the generated code call the same libhpipm)."""
    m = mpc_hpipm
    c, py, off = m["c"], m["py"], m["offsets"]
    assert len(m["rows"]) >= 1000 and c.shape == py.shape
    assert not np.isnan(py).any(), "Python's step solves every recorded input"
    assert not np.isnan(c).any(), "the C step fails no call"
    assert m["res"].failed_calls["samara_mpc_step"] == 0
    assert "0 failed" in m["stdout"]
    _assert_close(c[:, :off[1]], py[:, :off[1]], "u0")
    assert np.array_equal(c[:, off[4]], py[:, off[4]]) and np.all(py[:, off[4]] == 0), "status"
    for k, name in enumerate(("u0", "w_next", "lam_x_next", "lam_g_next", "status", "w",
                              "lam_x", "lam_g")):
        _assert_close(c[:, off[k]:off[k + 1]], py[:, off[k]:off[k + 1]], name)


@needs_cc
@needs_mpc_step
def test_exported_mpc_reports_heap_libraries_and_fallback(mpc_hpipm):
    """The HPIPM step's heap use is measured (malloc in every call, freed before return)
    and reported, never claimed 0; the header names the libraries and the fallback."""
    res = mpc_hpipm["res"]
    assert not res.heap_free
    peak, n, left = res.heap["samara_mpc_step"]
    assert peak > 0 and n > 0 and left == 0
    line = next(ln for ln in res.summary().splitlines() if ln.startswith("samara_mpc_step"))
    assert "heap USED" in line and "heap 0" not in line
    h = (res.out / "samara_ctrl_controller.h").read_text()
    for text in ("HEAP:", "malloc", "libhpipm", "libblasfeo", "from source for", "fallback (the LQR",
                 "FAILED"):
        assert text in h, text
    assert "hpipm_options.dual_gap_max" in (res.out / "samara_ctrl_generated.c").read_text()


@needs_cc
@needs_mpc_step
def test_exported_mpc_targets_are_the_python_controllers(cplant, mpc_hpipm, tmp_path):
    """``samara_mpc_target`` gives, in C, the targets the Python MPC uses in its loop
    (steady state, input, terminal weight) for the design point and the scenarios'
    step references, bit for bit, and ``found = 0`` for a reference not stored."""
    from samara_ctrl.controllers.export_lqr import scenario_references
    from samara_ctrl.controllers.mpc import MPCController
    ctrl = MPCController(cplant, "mimo", dt=0.02, solver="rti-compiled", codegen=False)
    refs = [(ctrl.trim.theta, ctrl.trim.v0), *scenario_references(cplant, ctrl)]
    assert len(refs) == 3
    other = [(r[0] + 2e-3, r[1]) for r in refs] + [(refs[0][0], refs[0][1] * 0.9)]
    c, _ = _run_harness(mpc_hpipm["res"].out, "samara_mpc_target", np.array(refs + other),
                        tmp_path)
    na = ctrl.ocp_solver.na
    for row, r in zip(c, refs):
        x_ref, u_ref, P = ctrl.targets.online(r)[:3]
        want = np.concatenate([x_ref, np.asarray(u_ref)[:2], np.asarray(P).ravel(order="F"),
                               [1.0]])
        assert row.size == 6 + 2 + na * na + 1
        np.testing.assert_array_equal(row, want)
    assert np.all(c[len(refs):, -1] == 0) and not np.any(c[len(refs):, :-1])
    h = (mpc_hpipm["res"].out / "samara_ctrl_controller.h").read_text()
    assert "samara_mpc_target" in h and "Stored references" in h


@needs_cc
@needs_mpc_step
def test_exported_mpc_qrqp_failed_calls_are_counted(cplant, tmp_path):
    """qrqp (an option): on 300 recorded inputs the C outputs match Python to 1e-9
    where both solve; the calls the C step fails (Python returns the last iterate there)
    are few, counted by the harness and left as nan rows (the caller's fallback)."""
    m = _mpc_case(cplant, "qrqp", 300, tmp_path / "q", tmp_path)   # 1 C failure today
    c, py, off = m["c"], m["py"], m["offsets"]
    failed_c, failed_py = np.isnan(c[:, 0]), np.isnan(py[:, 0])
    assert f", {int(failed_c.sum())} failed" in m["stdout"]     # the harness counts them
    assert failed_c.sum() <= 0.05 * len(c)
    assert "samara_mpc_step" in m["res"].failed_calls          # reported by the export
    both = ~failed_c & ~failed_py
    assert both.sum() >= 0.9 * len(c)
    _assert_close(c[both, :off[1]], py[both, :off[1]], "u0")
    scale = np.max(np.abs(py[both]), axis=0)
    _assert_close(c[both], py[both], "all outputs", floor=np.maximum(1e-6 * scale, 1e-12))
    assert "qrqp's generated C returns an error" in \
        (m["res"].out / "samara_ctrl_controller.h").read_text()


def test_lqr_function_flags_an_unreachable_reference(cplant):
    """status 1 where the Python controller raises UnreachableReference."""
    from samara_ctrl.controllers.reachability import UnreachableReference
    ctrl = design_lqr(cplant, "heave")
    f = lqr_step_function(ctrl)
    xe, _ = cplant.equilibrium(ctrl.trim)
    ref = (ctrl.trim.theta, 0.2 * ctrl.trim.v0)        # far slower than cd0 = 1 allows
    with pytest.raises(UnreachableReference):
        ctrl(0.0, xe, ref)
    assert float(f(xe, ref, [0.0])[2]) == 1
    assert float(f(xe, (ctrl.trim.theta, ctrl.trim.v0), [0.0])[2]) == 0


def test_export_files_header_and_manifest(cplant, tmp_path):
    """Sources, contract header, harness and README are written and recorded; a second
    export into the same folder replaces them (they are the tool's own)."""
    out = tmp_path / "e"
    r = export_controller("norberg", "lqr", loop="heave", out=out, compile=False)
    names = {p.name for p in r.files}
    assert {"samara_ctrl_generated.c", "samara_ctrl_generated.h", "samara_ctrl_controller.h",
            "harness.c", "README.txt", "samara_lqr_step_inputs.csv"} <= names
    h = (out / "samara_ctrl_controller.h").read_text()
    for text in ("[3] v0 (m/s", "SAMARA_DT 0.02", "SAMARA_CD0_CMD_MAX", "SAMARA_LQR_STEP_SZ_W",
                 "int_v0_err (m)", "status"):
        assert text in h
    assert r.work["samara_lqr_step"][3] > 0
    export_controller("norberg", "lqr", loop="heave", out=out, compile=False)   # owned: ok


def test_foreign_file_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "f"
    out.mkdir()
    (out / "harness.c").write_text("/* mine */\n")
    with pytest.raises(OutputFileError, match="harness.c: exists and was not written"):
        export_controller("norberg", "lqr", loop="heave", out=out, compile=False)
    assert (out / "harness.c").read_text() == "/* mine */\n"
    assert not (out / "samara_ctrl_generated.c").exists()
    export_controller("norberg", "lqr", loop="heave", out=out, compile=False, force=True)
    assert "samara_lqr_step" in (out / "harness.c").read_text()


def test_missing_compiler_writes_sources_and_names_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/bin/no-such-cc")
    out = tmp_path / "nocc"
    with pytest.raises(ExportCompilerError) as ei:
        export_controller("norberg", "lqr", loop="heave", out=out)
    msg = str(ei.value)
    assert isinstance(ei.value, SolverError)
    assert "no-such-cc" in msg and "install gcc" in msg and "$CC" in msg and str(out) in msg
    for name in ("samara_ctrl_generated.c", "samara_ctrl_controller.h", "harness.c"):
        assert (out / name).is_file()
    assert not (out / "harness").exists()


def test_mpc_without_compiled_step_is_a_clear_error(tmp_path, monkeypatch):
    """Without ``MPCSolver.step_function`` (the compiled RTI solver) ``--controller mpc``
    is refused, before anything is written."""
    from samara_ctrl.controllers import mpc_solver
    if hasattr(mpc_solver.MPCSolver, "step_function"):
        monkeypatch.delattr(mpc_solver.MPCSolver, "step_function")
    with pytest.raises(MPCExportUnavailable, match="compiled RTI solver"):
        export_controller("norberg", "mpc", out=tmp_path / "m")
    assert not (tmp_path / "m").exists()


def test_bad_arguments(tmp_path):
    with pytest.raises(InputError, match="controller"):
        export_controller("norberg", "pid", out=tmp_path / "x")
    with pytest.raises(InputError, match="estimator"):
        export_controller("norberg", "lqr", estimator="ukf", out=tmp_path / "x")
    with pytest.raises(InputError):
        export_controller("norberg", "lqr", loop="yaw", out=tmp_path / "x")


def _cli(argv):
    from samara_ctrl import cli_export
    p = argparse.ArgumentParser(prog="samara-ctrl")
    sub = p.add_subparsers()
    cli_export.add_parser(sub)
    args = p.parse_args(argv)
    return args.func(args)


def test_cli_export_and_one_line_errors(tmp_path, monkeypatch, capsys):
    out = tmp_path / "cli"
    assert _cli(["export-controller", "norberg", "--controller", "lqr", "--loop", "heave",
                 "--out", str(out), "--no-compile"]) == 0
    text = capsys.readouterr().out
    assert "samara_lqr_step" in text and "wrote" in text
    (out / "notes.txt").write_text("x")
    (out / "harness.c").write_text("x")
    with pytest.raises(SamaraError) as ei:
        _cli(["export-controller", "norberg", "--loop", "heave", "--out", str(out)])
    assert "\n" not in str(ei.value) and "--force" in str(ei.value)
    monkeypatch.setenv("CC", "no-such-cc-xyz")
    with pytest.raises(SamaraError) as ei:
        _cli(["export-controller", "norberg", "--loop", "heave", "--out", str(out), "--force"])
    assert "\n" not in str(ei.value) and "no-such-cc-xyz" in str(ei.value)
    assert (out / "notes.txt").read_text() == "x"
