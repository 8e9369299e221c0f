"""One home for each piece of knowledge (issue #9), checked on the source.

* CVODES is constructed in one module (``ca.integrator(``);
* effect names are defined in one module (no string literal naming an
  effect in code outside ``plant/effects.py``; docstrings don't count);
* the ``cd0`` default is decided in one place (``SamaraParams.cd0_input``);
* the CLI catches only the toolbox's errors (``SamaraError``) and file errors;
* every error class of the toolbox derives from ``SamaraError``;
* module names that are also function names resolve to the function;
* source modules stay short enough to read (the few longer ones are listed
  with the reason).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(p for d in ("samara_ctrl", "plant", "controllers") for p in (ROOT / d).rglob("*.py")
                 if "data" not in p.relative_to(ROOT).parts)
#: modules allowed over the size limit, with the reason
LONG_OK = {}
MAX_LINES = 520


def rel(p: Path) -> str:
    return str(p.relative_to(ROOT))


def _code_strings(tree):
    """String constants of a module that are not docstrings."""
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
    return [n for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and id(n) not in docs]


def test_cvodes_is_built_in_one_module():
    homes = [rel(p) for p in SOURCES if "ca.integrator(" in p.read_text()]
    assert homes == ["plant/simulation.py"], homes


def test_effect_names_are_defined_in_one_module():
    from samara_ctrl.plant.effects import EFFECT_NAMES
    found = []
    for p in SOURCES:
        if rel(p) == "plant/effects.py":
            continue
        for node in _code_strings(ast.parse(p.read_text())):
            if node.value in EFFECT_NAMES:
                found.append(f"{rel(p)}:{node.lineno}: {node.value!r}")
    assert not found, "\n".join(found)


def test_cd0_default_is_decided_once():
    found = [f"{rel(p)}:{i}" for p in SOURCES if rel(p) != "plant/params.py"
             for i, line in enumerate(p.read_text().splitlines(), 1)
             if "cd0 is None else" in line or "if cd0 is None else" in line]
    assert found == [], found


def test_cli_catches_only_toolbox_and_file_errors():
    tree = ast.parse((ROOT / "samara_ctrl" / "cli.py").read_text())
    caught = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ExceptHandler) and node.type is not None:
            names = node.type.elts if isinstance(node.type, ast.Tuple) else [node.type]
            caught |= {n.id if isinstance(n, ast.Name) else ast.unparse(n) for n in names}
    assert caught <= {"SamaraError", "OSError", "BrokenPipeError", "ValueError"}, caught
    # ValueError may only appear inside argparse type converters (usage errors, exit 2)
    main = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main")
    in_main = {ast.unparse(h.type) for h in ast.walk(main) if isinstance(h, ast.ExceptHandler)}
    assert in_main == {"SamaraError", "BrokenPipeError", "OSError"}, in_main


def _all_modules():
    import samara_ctrl
    for info in pkgutil.walk_packages(samara_ctrl.__path__, "samara_ctrl."):
        if not info.name.endswith("__main__"):          # running it would start the CLI
            yield importlib.import_module(info.name)


def test_every_error_class_derives_from_samara_error():
    from samara_ctrl.errors import SamaraError
    bad = []
    for mod in _all_modules():
        for name, obj in vars(mod).items():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__ == mod.__name__ and not issubclass(obj, SamaraError)
                    and not name.startswith("_")):
                bad.append(f"{mod.__name__}.{name}")
    assert not bad, bad


def test_module_and_function_names_do_not_clash():
    import samara_ctrl.plant as plant
    import samara_ctrl.plant.equilibrium as m
    assert isinstance(m, types.ModuleType)
    from samara_ctrl.plant import linearize, simulate, trim
    assert plant.trim is trim and callable(trim) and not isinstance(trim, types.ModuleType)
    assert callable(simulate) and callable(linearize)


@pytest.mark.parametrize("path", SOURCES, ids=rel)
def test_module_is_short_enough(path):
    n = len(path.read_text().splitlines())
    assert n <= MAX_LINES or rel(path) in LONG_OK, f"{rel(path)}: {n} lines"
