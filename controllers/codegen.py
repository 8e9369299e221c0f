"""The compiled-code cache: CasADi functions generated as C, compiled once, verified
before every load.

Trust rules (issue #15: "the compiled cache is trusted only when verified"):

* **a private folder** - ``$SAMARA_CTRL_CACHE`` if set (and only that one),
  else ``$XDG_CACHE_HOME/samara_ctrl`` (``~/.cache/samara_ctrl``), else a
  folder under the temporary directory that this process creates itself
  with mode 0700.  Each candidate is checked with :func:`os.lstat`: it must
  be a real directory (not a symlink), owned by the current user and not
  group- or world-writable; a folder that fails is refused (with the reason
  in a warning) and the next candidate is tried - an explicitly configured
  ``$SAMARA_CTRL_CACHE`` has no next candidate.  Without an acceptable
  folder nothing is compiled or loaded: the caller gets the interpreted
  CasADi function (same numbers, slower);
* **content keys** - an artefact's file name carries the SHA-256 of the
  generated C source, the compiler command line (``$CC`` split as a shell
  command line, so ``CC="ccache gcc"`` works), the flags, the CasADi
  version and the platform;
* **verified loads** - next to each ``.so`` a JSON record written at build
  time holds the key and the SHA-256 of the ``.so``.  Before ``dlopen`` the
  file is hashed and compared with the record; a missing, corrupt,
  truncated, zero-byte or mismatched artefact (e.g. another specimen's
  library renamed into place) is rebuilt, with one warning line;
* **atomic builds** - the compiler writes a temporary file in the cache
  folder which is renamed into place (:func:`os.replace`), so a file that a
  running process has mapped is never truncated or overwritten; concurrent
  builders serialise on an ``fcntl.flock`` lock file per artefact.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shlex
import stat
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from samara_ctrl.errors import InputError, SamaraError
from samara_ctrl.output_files import sha256_file as _sha256_file

try:                                   # POSIX only; without it builds are still atomic
    import fcntl
except ImportError:                    # pragma: no cover - Windows
    fcntl = None

__all__ = ["CacheRefused", "CompilerError", "cache_dir", "compiler_command", "artefact_key", "compile_source",
           "compile_functions", "generate_source", "CACHE_ENV"]

#: Environment variable naming the cache folder explicitly.
CACHE_ENV = "SAMARA_CTRL_CACHE"
#: Format version of the sidecar record (part of the key).
_RECORD_VERSION = 1
_BUILD_TIMEOUT = 900.0

# artefacts loaded by this process: key -> casadi external (never reloaded from disk)
_LOADED: dict = {}


class CacheRefused(SamaraError, OSError):
    """A cache folder that is not private to the current user."""


class CompilerError(SamaraError, OSError):
    """The compiler could not be run or its library could not be verified (the message says why)."""


def _uid():
    return os.getuid() if hasattr(os, "getuid") else None


def _check_private(d: Path) -> None:
    """Raise :class:`CacheRefused` unless ``d`` is a real directory owned by us and
    writable by nobody else."""
    try:
        st = os.lstat(d)
    except OSError as exc:
        raise CacheRefused(f"cache folder {str(d)!r} cannot be inspected: {exc.strerror or exc}")
    if stat.S_ISLNK(st.st_mode):
        raise CacheRefused(f"cache folder {str(d)!r} is a symbolic link")
    if not stat.S_ISDIR(st.st_mode):
        raise CacheRefused(f"cache folder {str(d)!r} is not a directory")
    uid = _uid()
    if uid is not None and st.st_uid != uid:
        raise CacheRefused(f"cache folder {str(d)!r} is owned by uid {st.st_uid}, not by the "
                           f"current user (uid {uid})")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise CacheRefused(f"cache folder {str(d)!r} is group- or world-writable "
                           f"(mode {stat.S_IMODE(st.st_mode):04o})")


def _make_private(d: Path, *, parents: bool) -> None:
    """Create ``d`` with mode 0700 if missing, then check it is private."""
    created = False
    if parents:
        d.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.mkdir(d, 0o700)
        created = True
    except FileExistsError:
        pass
    if created:
        os.chmod(d, 0o700)             # independent of the umask
    _check_private(d)


def _candidates():
    env = os.environ.get(CACHE_ENV)
    if env:
        return [(Path(env), True)]
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    uid = _uid()
    tmp = Path(tempfile.gettempdir()) / f"samara_ctrl-{uid if uid is not None else 'user'}"
    return [(Path(base) / "samara_ctrl", True), (tmp, False)]


def cache_dir() -> Path:
    """The private cache folder (created with mode 0700 if missing).

    Returns
    -------
    Path

    Raises
    ------
    CacheRefused
        When no candidate folder is private to the current user; the message
        names every folder tried and why it was refused.
    """
    reasons = []
    for d, parents in _candidates():
        try:
            _make_private(d, parents=parents)
            return d
        except CacheRefused as exc:
            reasons.append(str(exc))
        except OSError as exc:
            reasons.append(f"cache folder {str(d)!r} cannot be created: {exc.strerror or exc}")
    raise CacheRefused("no private cache folder for compiled code: " + "; ".join(reasons))


def compiler_command() -> list:
    """``$CC`` split as a shell command line (default ``gcc``)."""
    cc = os.environ.get("CC", "").strip()
    try:
        argv = shlex.split(cc) if cc else []
    except ValueError as exc:
        raise CompilerError(f"CC={cc!r} is not a valid command line: {exc}") from None
    return argv or ["gcc"]


def _cflags(cflags: str) -> list:
    try:
        return shlex.split(cflags)
    except ValueError as exc:
        raise InputError(f"compiler flags {cflags!r} are not a valid command line: {exc}") from None


def artefact_key(source: str, cc: list, cflags: list) -> str:
    """SHA-256 (hex) of everything that determines a compiled artefact."""
    parts = [f"record-v{_RECORD_VERSION}", source, json.dumps(cc), json.dumps(cflags),
             ca.__version__, sys.platform, platform.machine()]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def _verify(lib: Path, rec: Path, key: str):
    """None if ``lib`` is the verified artefact for ``key``, else the reason it is not.

    ``"missing"`` when neither file exists (a first build, not a defect).
    """
    if not lib.exists() and not rec.exists():
        return "missing"
    try:
        st = os.lstat(lib)
    except FileNotFoundError:
        return f"{lib.name} is missing but its record exists"
    if not stat.S_ISREG(st.st_mode):
        return f"{lib.name} is not a regular file"
    if st.st_size == 0:
        return f"{lib.name} is empty (0 bytes)"
    try:
        record = json.loads(rec.read_text())
    except FileNotFoundError:
        return f"{lib.name} has no build record {rec.name}"
    except (OSError, ValueError) as exc:
        return f"its build record {rec.name} is unreadable ({exc})"
    if not isinstance(record, dict) or record.get("key") != key:
        return f"its build record {rec.name} is for another source or compiler"
    if record.get("size") != st.st_size:
        return (f"{lib.name} has {st.st_size} bytes, its build record says "
                f"{record.get('size')} (truncated or replaced)")
    if _sha256_file(lib) != record.get("sha256"):
        return f"the SHA-256 of {lib.name} does not match its build record (corrupt or replaced)"
    return None


class _Lock:
    """An exclusive ``flock`` on ``path`` (a no-op without fcntl)."""

    def __init__(self, path: Path):
        self.path = path
        self.fd = None

    def __enter__(self):
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
        if fcntl is not None:
            fcntl.flock(self.fd, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if fcntl is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _build(d: Path, stem: str, source: str, cc: list, flags: list, lib: Path, rec: Path,
           key: str) -> None:
    csrc = d / f"{stem}.c"
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{stem}.", suffix=".so")
    os.close(fd)
    try:
        _write_atomic(csrc, source.encode())
        cmd = [*cc, "-shared", "-fPIC", *flags, str(csrc), "-o", tmp, "-lm"]
        try:
            subprocess.run(cmd, check=True, capture_output=True, timeout=_BUILD_TIMEOUT)
        except subprocess.CalledProcessError as exc:
            msg = (exc.stderr or b"").decode(errors="replace").strip().splitlines()
            raise CompilerError(f"{shlex.join(cmd[:len(cc)])} exited with status {exc.returncode}"
                               + (f": {msg[-1]}" if msg else "")) from None
        size = os.path.getsize(tmp)
        if size == 0:
            raise CompilerError(f"{shlex.join(cc)} produced an empty library")
        record = {"key": key, "sha256": _sha256_file(Path(tmp)), "size": size,
                  "compiler": cc, "flags": flags, "casadi": ca.__version__,
                  "platform": [sys.platform, platform.machine()]}
        os.chmod(tmp, 0o700)
        os.replace(tmp, lib)          # never in place: a mapped old file stays intact
        _write_atomic(rec, json.dumps(record, indent=1).encode())
    finally:
        Path(tmp).unlink(missing_ok=True)
        csrc.unlink(missing_ok=True)


def generate_source(functions, name: str) -> str:
    """C source of ``functions`` (CasADi functions) in one translation unit."""
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for f in functions:
        cg.add(f)
    return cg.dump()


def compile_source(name: str, source: str, fallback: ca.Function, cflags: str = "-O1",
                   what: str = "compiled function") -> ca.Function:
    """Load the compiled ``source`` from the cache, building and recording it if needed.

    Parameters
    ----------
    name : str
        Name of the function to load from the library (``ca.external``).
    source : str
        Generated C source (:func:`generate_source`).
    fallback : casadi.Function
        Returned when nothing can be compiled or loaded (no private cache
        folder, no working compiler): the interpreted function, same numbers.
    cflags : str
        Compiler flags (split as a shell command line).
    what : str
        Description used in warnings.

    Returns
    -------
    casadi.Function
        The external, or ``fallback`` (with one warning line saying why).
    """
    return _compile(name, source, {name: fallback}, cflags, what)[name]


def compile_functions(stem: str, source: str, fallbacks: dict, cflags: str = "-O1",
                      what: str = "compiled functions") -> dict:
    """Several functions of one compiled ``source``, from one verified library.

    The same cache, key, verification and build as :func:`compile_source`;
    the library is loaded once and every function named in ``fallbacks`` is
    taken from it.

    Parameters
    ----------
    stem : str
        File-name stem of the artefact (the key is appended).
    source : str
        Generated C source (:func:`generate_source`) defining every function
        named in ``fallbacks``.
    fallbacks : dict
        ``{name: casadi.Function}``: the interpreted function for each name,
        returned (all of them) when nothing can be compiled or loaded.
    cflags : str
        Compiler flags (split as a shell command line).
    what : str
        Description used in warnings.

    Returns
    -------
    dict
        ``{name: casadi.Function}``: the externals (all from the one
        library), or the fallbacks (with one warning line saying why).
    """
    return dict(_compile(stem, source, dict(fallbacks), cflags, what))


def _compile(stem: str, source: str, fallbacks: dict, cflags: str, what: str) -> dict:
    flags = _cflags(cflags)
    try:
        cc = compiler_command()
        key = artefact_key(source, cc, flags)
        d = cache_dir()
    except OSError as exc:
        warnings.warn(f"not compiling the {what}: {exc}; using CasADi's virtual machine "
                      "instead (same numbers, slower)", RuntimeWarning, stacklevel=4)
        return fallbacks
    names = tuple(fallbacks)
    memo = (key, str(d), names)
    if memo in _LOADED:
        return _LOADED[memo]
    stem = f"{stem}_{key[:32]}"
    lib, rec = d / f"{stem}.so", d / f"{stem}.json"
    try:
        bad = _verify(lib, rec, key)
        if bad is not None:
            with _Lock(d / f"{stem}.lock"):
                bad = _verify(lib, rec, key)       # another builder may have finished
                if bad is not None:
                    if bad != "missing":
                        warnings.warn(f"compiled-code cache: {str(lib)!r} failed verification "
                                      f"({bad}); rebuilding it", RuntimeWarning, stacklevel=4)
                    _build(d, stem, source, cc, flags, lib, rec, key)
                    bad = _verify(lib, rec, key)
                    if bad is not None:
                        raise CompilerError(f"the fresh build failed verification ({bad})")
        library = ca.Importer(str(lib), "dll")      # loaded once, after the check
        loaded = {n: ca.external(n, library) for n in names}
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        where = f" ({exc.filename})" if isinstance(exc, OSError) and exc.filename else ""
        warnings.warn(f"could not compile the {what} with {shlex.join(cc)!r}: "
                      f"{reason}{where}; using CasADi's virtual machine instead (same numbers, "
                      "slower)".replace("\n", " "), RuntimeWarning, stacklevel=4)
        return fallbacks
    _LOADED[memo] = loaded
    return loaded
