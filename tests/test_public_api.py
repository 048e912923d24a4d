"""The API the docs state: the packages re-export their public names, booleans are
keyword-only, results that hold arrays compare by identity, and bad input is one error class."""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import pkgutil
import typing
from pathlib import Path

import numpy as np
import pytest

import vinescout
from vinescout.errors import VinescoutError

SRC = Path(vinescout.__file__).parent


@pytest.mark.parametrize("package", ["vinescout.planning", "vinescout.world", "vinescout.sensing"])
def test_every_name_in_all_is_importable_and_a_package_attribute(package):
    m = importlib.import_module(package)
    assert m.__all__
    for name in m.__all__:
        assert getattr(m, name) is not None, f"{package}.{name}"


def test_the_routing_core_is_reachable_from_the_planning_package():
    from vinescout import planning
    from vinescout.planning.costs import cell_costs
    from vinescout.planning.coverage import plan_coverage
    from vinescout.planning.local import path_blocked, replan

    assert callable(planning.astar) and not inspect.ismodule(planning.astar)
    for fn in (plan_coverage, cell_costs, replan, path_blocked):
        assert getattr(planning, fn.__name__) is fn and fn.__name__ in planning.__all__
    assert typing.get_args(planning.Metric) == ("W", "S")


def _public_functions():
    """(module, qualified name, node) of every public function or method in the package."""
    for info in pkgutil.walk_packages([str(SRC)], "vinescout."):
        path = SRC.joinpath(*info.name.split(".")[1:])
        file = path / "__init__.py" if info.ispkg else path.with_suffix(".py")
        if not file.exists() or any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        tree = ast.parse(file.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
                yield info.name, node


def test_no_public_library_function_takes_a_boolean_by_position():
    """``f(x, True)`` says nothing at the call site; ``f(x, include_safety=True)`` does.
    The CLI's command functions are exempt: typer passes their options by name."""
    offenders = []
    for module, node in _public_functions():
        if module.endswith(".cli") or module == "vinescout.cli":
            continue
        a = node.args
        positional = a.posonlyargs + a.args
        defaults = [None] * (len(positional) - len(a.defaults)) + list(a.defaults)
        for arg, default in zip(positional, defaults):
            ann = ast.unparse(arg.annotation) if arg.annotation is not None else ""
            if ann == "bool" or (isinstance(default, ast.Constant) and isinstance(default.value, bool)):
                offenders.append(f"{module}.{node.name}({arg.arg})")
    assert offenders == []


def test_a_positional_boolean_is_refused_where_it_was_once_taken():
    from vinescout.planning.local import path_blocked

    with pytest.raises(TypeError):
        path_blocked(None, np.zeros((2, 2)), True)


def _array_dataclasses():
    """Dataclasses of the package with a field annotated as an ndarray or a tensor."""
    for info in pkgutil.walk_packages([str(SRC)], "vinescout."):
        if info.name.split(".")[-1].startswith("_") or info.name.startswith("vinescout.onboard.build"):
            continue
        try:
            m = importlib.import_module(info.name)
        except ImportError:  # an optional extra that is not installed
            continue
        for _, cls in inspect.getmembers(m, inspect.isclass):
            if cls.__module__ != m.__name__ or not dataclasses.is_dataclass(cls):
                continue
            if any("ndarray" in str(f.type) or "Tensor" in str(f.type) for f in dataclasses.fields(cls)):
                yield cls


def test_dataclasses_that_hold_arrays_compare_by_identity():
    """A generated ``__eq__`` compares arrays element-wise and raises on ``a == b``."""
    found = list(_array_dataclasses())
    assert len(found) >= 10
    assert [f"{c.__module__}.{c.__qualname__}" for c in found if c.__eq__ is not object.__eq__] == []


def test_bad_input_errors_are_one_class():
    """Every ``raise ValueError`` of the library would escape the CLI's exit-2 handler as a
    traceback; the library raises ``VinescoutError`` (a ValueError) instead."""
    bare = []
    for file in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(exc, ast.Name) and exc.id == "ValueError":
                    bare.append(f"{file.relative_to(SRC)}:{node.lineno}")
            if isinstance(node, ast.ClassDef) and any(isinstance(b, ast.Name) and b.id == "ValueError"
                                                      for b in node.bases) and node.name != "VinescoutError":
                bare.append(f"{file.relative_to(SRC)}:{node.lineno} class {node.name}")
    assert bare == []
    assert issubclass(VinescoutError, ValueError)
