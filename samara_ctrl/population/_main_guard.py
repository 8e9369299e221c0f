"""Refuse worker processes started from an unguarded script's top level.

The processes engine starts its workers with ``forkserver`` (or ``spawn``):
each worker imports the main script again.  A script that calls a study at
its top level, outside ``if __name__ == "__main__":``, would run the study
again in every worker - multiprocessing then breaks the pool, and the study
used to fall back to serial after two tracebacks.  :func:`check_main_guard`
finds that case before a pool starts and raises one clear error naming the
script's line.
"""

from __future__ import annotations

import ast
import os
import sys

from samara_ctrl.errors import InputError

__all__ = ["check_main_guard", "unguarded_call_site"]


def _is_main_test(test) -> bool:
    """``__name__ == "__main__"`` (either order)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1
            and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    names = [s for s in sides if isinstance(s, ast.Name) and s.id == "__name__"]
    consts = [s for s in sides if isinstance(s, ast.Constant) and s.value == "__main__"]
    return len(names) == 1 and len(consts) == 1


def _guarded(path: str, line: int) -> bool:
    """Whether ``line`` of the script lies inside a top-level ``if __name__ == "__main__":``
    (True when the file cannot be read or parsed: then nothing is claimed)."""
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), filename=path)
    except (OSError, SyntaxError, ValueError, UnicodeDecodeError):
        return True
    for node in tree.body:
        if isinstance(node, ast.If) and _is_main_test(node.test):
            if node.lineno <= line <= (node.end_lineno or node.lineno):
                return True
    return False


def unguarded_call_site():
    """``(script, line)`` of the main script's top-level line that led to this call, if
    that line is outside ``if __name__ == "__main__":``; else None.

    None too for an interactive session, ``python -c``, a notebook, a package's
    ``__main__`` (``python -m pkg``: multiprocessing does not import it again, as
    ``spawn`` skips it) or a call made from a function the script did not call at
    its top level.

    Returns
    -------
    tuple of (str, int) or None
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or not path or not os.path.isfile(path):
        return None
    spec = getattr(main, "__spec__", None)
    name = spec.name if spec is not None else os.path.splitext(os.path.basename(path))[0]
    if name == "__main__" or name.endswith(".__main__"):
        return None            # multiprocessing does not re-run a package's __main__
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_globals is vars(main) and frame.f_code.co_name == "<module>":
            line = frame.f_lineno
            return None if _guarded(path, line) else (path, line)
        frame = frame.f_back
    return None


def check_main_guard(what: str) -> None:
    """Raise if worker processes would re-run the calling script's top level.

    Parameters
    ----------
    what : str
        What is starting workers (for the message).

    Raises
    ------
    InputError
        Naming the script and line, and the two ways out.
    """
    site = unguarded_call_site()
    if site is not None:
        path, line = site
        raise InputError(
            f"{what} starts worker processes, which import {os.path.basename(path)} again; "
            f"its line {line} runs at the top level, outside 'if __name__ == \"__main__\":', "
            "so every worker would start the study again: put the call under that guard "
            "(or use engine='serial')")
