"""Safe output files: never overwrite an input, never lose data.

Every command that writes files goes through this module:

* :func:`check_outputs` refuses, *before any work is done*, an output path
  that is one of the command's inputs (compared as files, so a symlink or a
  hard link to an input is caught too), that is given for two outputs, that
  is a folder, whose folder does not exist, or that already exists and was
  not explicitly allowed to be replaced (``force=True``, the CLI's
  ``--force``).
* :func:`atomic_write` writes to a temporary file in the target's own folder
  and renames it into place, so an interrupted run leaves the old file (or
  nothing) and never a half-written one.
* :class:`Manifest` records which files of an output folder a command wrote
  (name and SHA-256).  A folder the report owns is recognised by its
  manifest, not by searching a file's text for a marker: a file is replaced
  without ``force`` only if the manifest lists it and it is unchanged since.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path

from samara_ctrl.errors import SamaraError

__all__ = ["OutputFileError", "check_outputs", "atomic_write", "atomic_write_text",
           "save_figure", "sha256_file", "Manifest", "MANIFEST_NAME"]

#: File name of the manifest an owned output folder carries.
MANIFEST_NAME = ".samara-ctrl-manifest.json"


class OutputFileError(SamaraError, ValueError):
    """An output path is unsafe to write (the message says why and what to do)."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def check_outputs(outputs: dict, inputs=(), *, force: bool = False) -> dict:
    """Check the output paths of one command before it runs.

    Parameters
    ----------
    outputs : dict
        ``{label: path or None}``; the label names the option in messages
        (e.g. ``"--csv"``).  ``None`` entries are skipped.
    inputs : iterable of path-like, optional
        Files the command reads.  Entries that are not existing files (a
        catalogue name, say) are ignored.
    force : bool, optional
        Allow replacing an existing file that is not an input.

    Returns
    -------
    dict
        ``{label: Path}`` for the outputs that were given.

    Raises
    ------
    OutputFileError
        If an output is an input, is given twice, is a folder, lies in a
        folder that does not exist, or exists and ``force`` is False.
    """
    ins = [Path(p) for p in inputs if p is not None and Path(str(p)).is_file()]
    seen = {}
    out = {}
    for label, path in outputs.items():
        if path is None:
            continue
        p = Path(path)
        for q in ins:
            if _same_file(p, q):
                raise OutputFileError(f"{label} {p}: is also an input of this command; refusing "
                                      f"to overwrite it (choose another output path)")
        for other, q in seen.items():
            if _same_file(p, q) or os.path.abspath(p) == os.path.abspath(q):
                raise OutputFileError(f"{label} {p}: is also given for {other}; each output "
                                      f"needs its own path")
        if p.is_dir():
            raise OutputFileError(f"{label} {p}: is a folder, not a file")
        folder = p.parent if str(p.parent) else Path(".")
        if not folder.is_dir():
            raise OutputFileError(f"{label} {p}: folder {folder} does not exist")
        if (p.exists() or p.is_symlink()) and not force:
            raise OutputFileError(f"{label} {p}: exists; refusing to overwrite it (use --force "
                                  f"to replace it, or choose another path)")
        seen[label] = p
        out[label] = p
    return out


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", **open_kw):
    """Open a temporary file beside ``path``; rename it into place on success.

    Parameters
    ----------
    path : path-like
        The final file.
    mode : {"w", "wb"}, optional
        Text or binary.
    **open_kw
        Passed to :func:`open` (``newline``, ``encoding``).

    Yields
    ------
    file object
        Write to it; when the ``with`` block ends without an exception the
        file replaces ``path`` atomically.  On an exception the temporary
        file is removed and ``path`` is untouched.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)          # mkstemp makes 0600; give a normal file's mode
        if "b" not in mode:
            open_kw.setdefault("encoding", "utf-8")
        with os.fdopen(fd, mode, **open_kw) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_write`.

    Parameters
    ----------
    path : path-like
        The file to write.
    text : str
        Its new contents.

    Returns
    -------
    Path
    """
    with atomic_write(path) as fh:
        fh.write(text)
    return Path(path)


def save_figure(fig, path, **savefig_kw) -> Path:
    """``fig.savefig`` through :func:`atomic_write` (format from the suffix, default PNG).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : path-like
        The image file.
    **savefig_kw
        Passed to :meth:`~matplotlib.figure.Figure.savefig` (e.g. ``dpi``).

    Returns
    -------
    Path
    """
    path = Path(path)
    fmt = path.suffix[1:].lower() or "png"
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig_kw)
    return path


def sha256_file(path) -> str:
    """The SHA-256 (hex) of a file's bytes, read in blocks.

    The one file hasher of samara-ctrl: the output manifests and the
    compiled-code cache (:mod:`samara_ctrl.controllers.codegen`) use it.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class Manifest:
    """The record of the files a command wrote into a folder it owns.

    Parameters
    ----------
    folder : path-like
        The output folder.
    tool : str
        Who writes it (e.g. ``"samara-ctrl report"``); a manifest written
        by another tool does not give ownership.
    """

    def __init__(self, folder, tool: str):
        self.folder = Path(folder)
        self.tool = tool
        self.path = self.folder / MANIFEST_NAME
        self.files = {}
        self.foreign = self.path.exists() or self.path.is_symlink()
        if self.path.is_file() and not self.path.is_symlink():
            try:
                d = json.loads(self.path.read_text(encoding="utf-8"))
                if d.get("tool") == tool and isinstance(d.get("files"), dict):
                    self.files = {str(k): str(v) for k, v in d["files"].items()}
                    self.foreign = False
            except (OSError, ValueError, AttributeError):
                self.files = {}

    def owns(self, name: str) -> bool:
        """True if ``name`` was written by ``tool`` and is unchanged since.

        Parameters
        ----------
        name : str
            A file name inside the folder.
        """
        p = self.folder / name
        digest = self.files.get(name)
        if digest is None or not p.is_file() or p.is_symlink():
            return False
        try:
            return sha256_file(p) == digest
        except OSError:
            return False

    def check(self, names, *, inputs=(), force: bool = False, what: str = "--out") -> list:
        """Refuse to write ``names`` into the folder unless each is ours, new or forced.

        Parameters
        ----------
        names : iterable of str
            File names to be written inside the folder.
        inputs : iterable of path-like, optional
            The command's input files (never to be overwritten).
        force : bool, optional
            Allow replacing files the manifest does not own.
        what : str, optional
            The option naming the folder, for messages (``"--out"``).

        Returns
        -------
        list of Path
            The target paths.

        Raises
        ------
        OutputFileError
            If the folder is a file, a target is an input or a folder, or a
            target exists, is not recorded unchanged in the manifest and
            ``force`` is False.
        """
        if self.folder.exists() and not self.folder.is_dir():
            raise OutputFileError(f"{what} {self.folder}: exists and is not a folder")
        if self.foreign and not force:
            raise OutputFileError(f"{self.path}: exists and is not a {self.tool} manifest; "
                                  f"refusing to overwrite it (use --force, or choose another "
                                  f"{what} folder)")
        ins = [Path(p) for p in inputs if p is not None and Path(str(p)).is_file()]
        paths = []
        for name in names:
            p = self.folder / name
            for q in ins:
                if _same_file(p, q):
                    raise OutputFileError(f"{what} {self.folder}: {p} is also an input of this "
                                          f"command; refusing to overwrite it")
            if p.is_dir():
                raise OutputFileError(f"{p}: is a folder; cannot write the {name} file there")
            if (p.exists() or p.is_symlink()) and not force and not self.owns(name):
                why = ("was changed since samara-ctrl wrote it" if name in self.files
                       else "was not written by samara-ctrl into this folder")
                raise OutputFileError(f"{p}: exists and {why}; refusing to overwrite it (use "
                                      f"--force to replace it, or choose another {what} folder)")
            paths.append(p)
        return paths

    def record(self, paths) -> None:
        """Add the written ``paths`` (inside the folder) and save the manifest atomically.

        Parameters
        ----------
        paths : iterable of path-like
            Files just written into the folder.
        """
        for p in paths:
            p = Path(p)
            self.files[p.name] = sha256_file(p)
        atomic_write_text(self.path, json.dumps({"tool": self.tool, "files": self.files},
                                                indent=1, sort_keys=True))
