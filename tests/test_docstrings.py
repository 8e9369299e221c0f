"""Every public function and class documents each of its arguments (numpydoc).

As python-control's ``docstrings_test.py`` does: walk the public API (each
package's ``__all__``), parse each docstring with :mod:`numpydoc.docscrape`
and check that every named argument of the signature has an entry in the
``Parameters`` section (``*args`` / ``**kwargs`` by their starred name), and
that no entry documents an argument that does not exist.  A class is checked
through its ``__init__`` (or its dataclass fields, as ``Parameters`` or
``Attributes``); its public methods are checked too.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect

import pytest

docscrape = pytest.importorskip("numpydoc.docscrape")

PACKAGES = [
    "samara_ctrl.plant",
    "samara_ctrl.controllers",
    "samara_ctrl.stability",
    "samara_ctrl.flightdata",
    "samara_ctrl.discovery",
    "samara_ctrl.closed_loop",
    "samara_ctrl.report",
    "samara_ctrl.output_files",
    "samara_ctrl.errors",
    "samara_ctrl.population",
    "samara_ctrl.estimation",
    *(f"samara_ctrl.population.{m}" for m in (
        "members", "registry", "chunk", "studies", "run", "result", "plots", "outputs",
        "engines", "basin", "basin_output", "transient", "closed_loop_study")),
    "samara_ctrl.cli_population",
    "samara_ctrl.cli_basin",
    "samara_ctrl.cli_args",
    "samara_ctrl.controllers.export",
    "samara_ctrl.controllers.rti",
    "samara_ctrl.controllers.riccati",
    "samara_ctrl.cli_export",
]


def _public_objects():
    seen = set()
    for pkg in PACKAGES:
        try:
            mod = importlib.import_module(pkg)
        except ImportError:            # a wing that does not exist (yet)
            continue
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)) or id(obj) in seen:
                continue
            if not getattr(obj, "__module__", "").startswith("samara_ctrl"):
                continue
            seen.add(id(obj))
            yield f"{pkg}.{name}", obj
            if inspect.isclass(obj) and not issubclass(obj, BaseException):
                for mname, meth in vars(obj).items():
                    if mname.startswith("_") or not inspect.isfunction(meth):
                        continue
                    yield f"{pkg}.{name}.{mname}", meth


def _documented(doc, *sections):
    names = set()
    for sec in sections:
        for p in doc[sec]:
            for part in p.name.split(","):
                names.add(part.strip().lstrip("*") if part.strip().startswith("*")
                          else part.strip())
                if part.strip().startswith("*"):
                    names.add(part.strip())
    return names


def _arguments(fn):
    sig = inspect.signature(fn)
    out = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls"):
            continue
        if p.kind is p.VAR_POSITIONAL:
            out.append("*" + p.name)
        elif p.kind is p.VAR_KEYWORD:
            out.append("**" + p.name)
        else:
            out.append(p.name)
    return out


OBJECTS = dict(_public_objects())


def _problems(qualname, obj):
    if inspect.isclass(obj):
        if issubclass(obj, BaseException):
            return [] if obj.__doc__ else [f"{qualname}: no docstring"]
        if dataclasses.is_dataclass(obj):
            doc = docscrape.ClassDoc(obj, config={"show_class_members": False})
            args = [f.name for f in dataclasses.fields(obj) if f.init]
            have = _documented(doc, "Parameters", "Attributes")
            missing = [a for a in args if a not in have]
            return [f"{qualname}: field {a!r} not documented" for a in missing]
        doc = docscrape.ClassDoc(obj, config={"show_class_members": False})
        init = obj.__init__
        if init is object.__init__:
            return []
        args = _arguments(init)
        init_doc = docscrape.FunctionDoc(init) if init.__doc__ else None
        have = _documented(doc, "Parameters", "Other Parameters")
        if init_doc is not None:
            have |= _documented(init_doc, "Parameters", "Other Parameters")
    else:
        if not obj.__doc__:
            return [f"{qualname}: no docstring"]
        doc = docscrape.FunctionDoc(obj)
        args = _arguments(obj)
        have = _documented(doc, "Parameters", "Other Parameters")
    missing = [a for a in args if a not in have and a.lstrip("*") not in have]
    out = [f"{qualname}: argument {a!r} not documented" for a in missing]
    if not inspect.isclass(obj):
        extra = {h for h in have if h.lstrip("*") not in {a.lstrip("*") for a in args}}
        out += [f"{qualname}: documents {h!r}, which is not an argument" for h in sorted(extra)]
    return out


def test_public_api_is_found():
    assert len(OBJECTS) > 40, sorted(OBJECTS)


@pytest.mark.parametrize("qualname", sorted(OBJECTS))
def test_every_argument_is_documented(qualname):
    obj = OBJECTS[qualname]
    if obj.__doc__ is None and not inspect.isclass(obj):
        pytest.fail(f"{qualname}: no docstring")
    problems = _problems(qualname, obj)
    assert not problems, "\n".join(problems)
