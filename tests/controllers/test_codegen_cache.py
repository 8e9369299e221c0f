"""The compiled-code cache (samara_ctrl.controllers.codegen, issue #15 defects 2, 3, 8):
a private folder, artefacts keyed by content and verified before loading,
corrupt or mismatched artefacts rebuilt with one warning, ``CC`` as a command
line, and the interpreted fallback without a compiler.

Every test points the cache at its own folder.  Artefacts that this process
has loaded are never corrupted (a mapped library truncated under a running
process would SIGBUS): the tests copy verified artefacts from a pristine
folder into their own and damage the copies.
"""

import json
import os
import shutil
import stat
import subprocess
import sys
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from samara_ctrl.controllers import codegen, controlled_plant
from samara_ctrl.controllers.mpc import compiled_stage_function, stage_function

CFLAGS = "-O0"          # the fastest build; the cache logic is the same for any flags
DT = 0.02

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def _stage(spec):
    return stage_function(controlled_plant(spec), DT, 1)


@pytest.fixture(scope="module")
def F_norberg():
    return _stage("norberg")


@pytest.fixture(scope="module")
def F_holden():
    return _stage("holden-1")


def _points(seed=0, n=5):
    rng = np.random.default_rng(seed)
    x0 = np.array([0.3, 0.1, -60.0, -0.9, 0.05, 0.3])
    return [(x0 * (1 + 0.05 * rng.standard_normal(6)),
             np.array([0.05, 0.3]) * (1 + 0.1 * rng.standard_normal(2))) for _ in range(n)]


def _eval(f, pts):
    return np.array([np.asarray(f(x, u)).ravel() for x, u in pts])


def _compile(monkeypatch, cache, F, **env):
    monkeypatch.setenv(codegen.CACHE_ENV, str(cache))
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        ext = compiled_stage_function(F, CFLAGS)
    return ext, [w for w in rec if issubclass(w.category, RuntimeWarning)]


def _pristine(tmp_path_factory, F, tag):
    d = tmp_path_factory.mktemp(f"pristine_{tag}") / "cache"
    old = os.environ.get(codegen.CACHE_ENV)
    os.environ[codegen.CACHE_ENV] = str(d)
    try:
        ext = compiled_stage_function(F, CFLAGS)
    finally:
        if old is None:
            del os.environ[codegen.CACHE_ENV]
        else:
            os.environ[codegen.CACHE_ENV] = old
    assert ext is not F, "the pristine build did not compile"
    (lib,) = d.glob("*.so")
    return d, lib, ext


@pytest.fixture(scope="module")
def pristine_norberg(tmp_path_factory, F_norberg):
    return _pristine(tmp_path_factory, F_norberg, "norberg")


@pytest.fixture(scope="module")
def pristine_holden(tmp_path_factory, F_holden):
    return _pristine(tmp_path_factory, F_holden, "holden")


def _copy_cache(src: Path, dst: Path) -> Path:
    dst.mkdir(mode=0o700)
    for f in src.iterdir():
        if f.suffix in (".so", ".json"):
            shutil.copy2(f, dst / f.name)
    (lib,) = dst.glob("*.so")
    return lib


def _evil_library(tmp_path, marker: Path) -> bytes:
    """A shared library whose constructor leaves ``marker`` (proof that it ran)."""
    src = tmp_path / "evil.c"
    src.write_text('#include <stdio.h>\n__attribute__((constructor)) static void pwn(void) {\n'
                   f'  FILE *f = fopen("{marker}", "w"); if (f) {{ fputs("ran", f); fclose(f); }}\n'
                   '}\n')
    out = tmp_path / "evil.so"
    subprocess.run(["gcc", "-shared", "-fPIC", str(src), "-o", str(out)], check=True)
    return out.read_bytes()


def test_fresh_build_is_private_recorded_and_exact(monkeypatch, tmp_path, F_norberg,
                                                   pristine_norberg):
    d, lib, ext = pristine_norberg
    assert stat.S_IMODE(os.lstat(d).st_mode) == 0o700
    record = json.loads(lib.with_suffix(".json").read_text())
    assert record["sha256"] == codegen._sha256_file(lib) and record["size"] == lib.stat().st_size
    assert record["casadi"] == ca.__version__ and record["flags"] == [CFLAGS]
    np.testing.assert_allclose(_eval(ext, _points()), _eval(F_norberg, _points()), rtol=1e-12,
                               atol=1e-13)
    # a verified copy elsewhere loads without any warning or rebuild
    lib2 = _copy_cache(d, tmp_path / "copy")
    before = lib2.stat().st_mtime_ns
    ext2, ws = _compile(monkeypatch, tmp_path / "copy", F_norberg)
    assert ext2 is not F_norberg and ws == [] and lib2.stat().st_mtime_ns == before
    assert not list((tmp_path / "copy").glob("*.tmp")) and not list((tmp_path / "copy").glob(".*so"))


@pytest.mark.parametrize("damage", ["truncated", "zero-byte", "garbage", "no-record"])
def test_damaged_artefact_is_rebuilt_with_one_warning(monkeypatch, tmp_path, F_norberg,
                                                      pristine_norberg, damage):
    d, _, ext0 = pristine_norberg
    cache = tmp_path / "cache"
    lib = _copy_cache(d, cache)
    data = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(data[:len(data) // 2])
    elif damage == "zero-byte":
        lib.write_bytes(b"")
    elif damage == "garbage":
        lib.write_bytes(np.random.default_rng(1).bytes(len(data)))
    else:
        lib.with_suffix(".json").unlink()
    ext, ws = _compile(monkeypatch, cache, F_norberg)
    assert len(ws) == 1, [str(w.message) for w in ws]
    msg = str(ws[0].message)
    assert "failed verification" in msg and "rebuilding" in msg and lib.name in msg
    assert "\n" not in msg
    assert ext is not F_norberg                       # compiled again, not the slow fallback
    assert codegen._sha256_file(lib) == json.loads(lib.with_suffix(".json").read_text())["sha256"]
    np.testing.assert_array_equal(_eval(ext, _points()), _eval(ext0, _points()))
    # repaired for good: the next load is silent
    codegen._LOADED.clear()
    _, ws2 = _compile(monkeypatch, cache, F_norberg)
    assert ws2 == []


def test_other_specimens_library_under_this_name_is_detected(monkeypatch, tmp_path, F_norberg,
                                                            F_holden, pristine_norberg,
                                                            pristine_holden):
    _, _, ext_n = pristine_norberg
    dh, lib_h, ext_h = pristine_holden
    pts = _points(2)
    assert np.max(np.abs(_eval(ext_h, pts) - _eval(ext_n, pts))) > 1e-3   # the models differ
    cache = tmp_path / "cache"
    lib = _copy_cache(pristine_norberg[0], cache)
    shutil.copy2(lib_h, lib)                           # holden-1's .so under norberg's name
    ext, ws = _compile(monkeypatch, cache, F_norberg)
    assert len(ws) == 1 and "does not match its build record" in str(ws[0].message)
    np.testing.assert_array_equal(_eval(ext, pts), _eval(ext_n, pts))
    # and holden-1's library together with its own record is not norberg's either
    cache2 = tmp_path / "cache2"
    lib2 = _copy_cache(pristine_norberg[0], cache2)
    shutil.copy2(lib_h, lib2)
    shutil.copy2(lib_h.with_suffix(".json"), lib2.with_suffix(".json"))
    ext2, ws2 = _compile(monkeypatch, cache2, F_norberg)
    assert len(ws2) == 1 and "another source or compiler" in str(ws2[0].message)
    np.testing.assert_array_equal(_eval(ext2, pts), _eval(ext_n, pts))


def test_replaced_library_never_runs(monkeypatch, tmp_path, F_norberg, pristine_norberg):
    marker = tmp_path / "pwned"
    cache = tmp_path / "cache"
    lib = _copy_cache(pristine_norberg[0], cache)
    lib.write_bytes(_evil_library(tmp_path, marker))   # the record still describes the real one
    ext, ws = _compile(monkeypatch, cache, F_norberg)
    assert len(ws) == 1 and "failed verification" in str(ws[0].message)
    assert not marker.exists()
    assert ext is not F_norberg


@pytest.mark.parametrize("how", ["world-writable", "group-writable", "foreign-owner", "symlink"])
def test_unsafe_cache_folder_is_refused(monkeypatch, tmp_path, F_norberg, pristine_norberg, how):
    marker = tmp_path / "pwned"
    cache = tmp_path / "cache"
    lib = _copy_cache(pristine_norberg[0], cache)
    # a planted library with a record that matches it: only the folder check protects
    evil = _evil_library(tmp_path, marker)
    lib.write_bytes(evil)
    rec = json.loads(lib.with_suffix(".json").read_text())
    rec.update(sha256=codegen._sha256_file(lib), size=len(evil))
    lib.with_suffix(".json").write_text(json.dumps(rec))
    target = cache
    if how == "world-writable":
        os.chmod(cache, 0o777)
        expect = "group- or world-writable (mode 0777)"
    elif how == "group-writable":
        os.chmod(cache, 0o770)
        expect = "group- or world-writable (mode 0770)"
    elif how == "foreign-owner":
        if os.getuid() == 0:
            os.chown(cache, 4242, 4242)
        else:
            real = os.lstat

            def fake(p, *a, **k):
                st = real(p, *a, **k)
                if Path(p) == cache:
                    return os.stat_result((st.st_mode, st.st_ino, st.st_dev, st.st_nlink, 4242,
                                           4242, st.st_size, st.st_atime, st.st_mtime,
                                           st.st_ctime))
                return st
            monkeypatch.setattr(codegen.os, "lstat", fake)
        expect = "owned by uid 4242"
    else:
        target = tmp_path / "link"
        target.symlink_to(cache, target_is_directory=True)
        expect = "symbolic link"
    ext, ws = _compile(monkeypatch, target, F_norberg)
    assert ext is F_norberg                            # nothing loaded from there
    assert not marker.exists()
    assert len(ws) == 1
    msg = str(ws[0].message)
    assert expect in msg and str(target) in msg and "virtual machine" in msg
    np.testing.assert_array_equal(_eval(ext, _points()), _eval(F_norberg, _points()))


def _use_tmp_fallback(monkeypatch, tmp_path):
    """No $SAMARA_CTRL_CACHE and an unusable ~/.cache: the temp-dir candidate is next."""
    monkeypatch.delenv(codegen.CACHE_ENV, raising=False)
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("a file where the cache home should be")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    tmp = tmp_path / "shared_tmp"
    tmp.mkdir()
    os.chmod(tmp, 0o1777)
    monkeypatch.setattr(codegen.tempfile, "tempdir", str(tmp))
    return tmp / f"samara_ctrl-{os.getuid()}"


def test_planted_tmp_fallback_folder_is_never_loaded(monkeypatch, tmp_path, F_norberg,
                                                     pristine_norberg):
    folder = _use_tmp_fallback(monkeypatch, tmp_path)
    marker = tmp_path / "pwned"
    # another user (here: a permissive umask) created the predictable folder first
    folder.mkdir()
    os.chmod(folder, 0o777)
    src_lib = next(pristine_norberg[0].glob("*.so"))
    planted = folder / src_lib.name
    planted.write_bytes(_evil_library(tmp_path, marker))
    rec = json.loads(src_lib.with_suffix(".json").read_text())
    rec.update(sha256=codegen._sha256_file(planted), size=planted.stat().st_size)
    planted.with_suffix(".json").write_text(json.dumps(rec))
    with warnings.catch_warnings(record=True) as rec_w:
        warnings.simplefilter("always")
        ext = compiled_stage_function(F_norberg, CFLAGS)
    ws = [w for w in rec_w if issubclass(w.category, RuntimeWarning)]
    assert ext is F_norberg and not marker.exists()
    assert len(ws) == 1
    msg = str(ws[0].message)
    assert str(folder) in msg and "world-writable" in msg and "not_a_dir" in msg


def test_tmp_fallback_folder_is_created_private(monkeypatch, tmp_path, F_norberg):
    folder = _use_tmp_fallback(monkeypatch, tmp_path)
    old = os.umask(0o000)                               # even with a permissive umask
    try:
        d = codegen.cache_dir()
    finally:
        os.umask(old)
    assert d == folder and stat.S_IMODE(os.lstat(folder).st_mode) == 0o700


def test_cc_is_a_command_line(monkeypatch, tmp_path, F_norberg, pristine_norberg):
    launcher = "ccache gcc" if shutil.which("ccache") else "env gcc"
    ext, ws = _compile(monkeypatch, tmp_path / "cache", F_norberg, CC=launcher)
    assert ws == [], [str(w.message) for w in ws]
    assert ext is not F_norberg
    (lib,) = (tmp_path / "cache").glob("*.so")
    assert json.loads(lib.with_suffix(".json").read_text())["compiler"] == launcher.split()
    # another compiler command is another key: not the pristine artefact's file
    assert lib.name != next(pristine_norberg[0].glob("*.so")).name
    np.testing.assert_array_equal(_eval(ext, _points()), _eval(pristine_norberg[2], _points()))


def test_missing_compiler_falls_back_with_same_numbers(monkeypatch, tmp_path, F_norberg):
    ext, ws = _compile(monkeypatch, tmp_path / "cache", F_norberg,
                       CC="/nonexistent/samara-cc --flag")
    assert ext is F_norberg
    assert len(ws) == 1
    msg = str(ws[0].message)
    assert "/nonexistent/samara-cc" in msg and "virtual machine" in msg and "\n" not in msg
    assert list((tmp_path / "cache").iterdir()) == [] or all(
        p.suffix == ".lock" for p in (tmp_path / "cache").iterdir())
    # the interpreted fallback runs the MPC with the same numbers
    from samara_ctrl.controllers.mpc import MPCController
    from samara_ctrl.plant import trim
    cp = controlled_plant("norberg")
    tr = trim(cp.params)
    x, _ = cp.equilibrium(tr)
    x = x.copy()
    x[0] += 0.05
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        slow = MPCController(cp, "pitch", trim=tr, horizon=10, cflags=CFLAGS)
    assert not slow.compiled
    monkeypatch.delenv("CC")
    fast = MPCController(cp, "pitch", trim=tr, horizon=10, cflags=CFLAGS)
    assert fast.compiled
    a, b = slow.plan(x, (tr.theta, tr.v0)), fast.plan(x, (tr.theta, tr.v0))
    np.testing.assert_allclose(a["u"], b["u"], rtol=0, atol=1e-10)


def test_concurrent_builders_share_one_artefact(tmp_path):
    cache = tmp_path / "cache"
    code = ("import warnings, sys\n"
            "from samara_ctrl.controllers import controlled_plant\n"
            "from samara_ctrl.controllers.mpc import stage_function, compiled_stage_function\n"
            f"F = stage_function(controlled_plant('norberg'), {DT}, 1)\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            f"    ext = compiled_stage_function(F, {CFLAGS!r})\n"
            "assert ext is not F and not w, [str(x.message) for x in w]\n"
            "print(float(ext([0.3, 0.1, -60, -0.9, 0.05, 0.3], [0.05, 0.3])[0]))\n")
    env = dict(os.environ, **{codegen.CACHE_ENV: str(cache)})
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    assert outs[0][0] == outs[1][0]
    assert len(list(cache.glob("*.so"))) == 1 and len(list(cache.glob("*.json"))) == 1
    assert not [p for p in cache.iterdir() if p.suffix not in (".so", ".json", ".lock")]
