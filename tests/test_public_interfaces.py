"""The tests use the project's public interfaces: no test touches another object's or module's private name.

A private name (one leading underscore: ``obj._x``, ``module._f``) is the code's own business; a test that reaches
into it breaks when the code is reorganised for no reason a user would see. Where a test must see a value from
inside, it goes through a documented hook instead (:class:`controllers.control.nmpc_probe.NmpcProbe`,
:func:`cosim.cli.parser_options`, the navigation filter's ``scaled_state``...). This test reads every
``tests/*.py`` with :mod:`ast` and reports each reach:

- an attribute ``x._name`` on anything but ``self`` or ``cls`` (read, written or deleted);
- ``from module import _name`` and ``import package._module``;
- a private name as a string: ``getattr(x, "_name")`` (and ``setattr``, ``hasattr``, ``delattr``),
  ``monkeypatch.setattr(x, "_name", ...)``, ``monkeypatch.setattr("package.module._name", ...)``, ``mock.patch``
  targets, and ``vars(x)["_name"]`` or ``x.__dict__["_name"]``.

Dunder names (``__dict__``, ``__notes__``) are Python's, not private. A test module's own private helpers
(``_series()``) are names, not attributes, and stay allowed.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
# "file.py: the source text of the reach" -> why it is allowed. Keep it empty: add a documented hook instead.
ALLOWED: dict[str, str] = {}
# Calls whose string arguments name an attribute or a dotted path: getattr(x, "_y"), monkeypatch.setattr(...).
_NAMING_CALLS = frozenset({"getattr", "setattr", "hasattr", "delattr", "patch", "object"})
_DOTTED = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_path(text: str) -> bool:
    """A private identifier, or a dotted path with a private part ("package.module._name")."""
    return bool(_DOTTED.fullmatch(text)) and any(_private(part) for part in text.split("."))


def _call_name(func: ast.expr) -> str:
    if isinstance(func, ast.Name):
        return func.id
    return func.attr if isinstance(func, ast.Attribute) else ""


def _is_namespace(node: ast.expr) -> bool:
    """``vars(x)`` or ``x.__dict__``: a subscript of it names an attribute."""
    if isinstance(node, ast.Call):
        return _call_name(node.func) == "vars"
    return isinstance(node, ast.Attribute) and node.attr == "__dict__"


def private_reaches(source: str) -> list[tuple[int, str]]:
    """(line, source text) of every reach into a private name in ``source`` (see the module docstring)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        reach = None
        if isinstance(node, ast.Attribute) and _private(node.attr):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                reach = node
        elif isinstance(node, ast.ImportFrom):
            if any(_private(alias.name) for alias in node.names) or _private_path(node.module or ""):
                reach = node
        elif isinstance(node, ast.Import):
            if any(_private_path(alias.name) for alias in node.names):
                reach = node
        elif isinstance(node, ast.Call) and _call_name(node.func) in _NAMING_CALLS:
            strings = [a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)]
            if any(_private_path(s) for s in strings):
                reach = node
        elif isinstance(node, ast.Subscript) and _is_namespace(node.value):
            key = node.slice
            if isinstance(key, ast.Constant) and isinstance(key.value, str) and _private(key.value):
                reach = node
        if reach is not None:
            found.append((reach.lineno, ast.get_source_segment(source, reach) or ast.unparse(reach)))
    return sorted(found)


def test_no_test_touches_a_private_name():
    reaches = []
    for path in sorted(TESTS.glob("*.py")):
        for line, text in private_reaches(path.read_text(encoding="utf-8")):
            if f"{path.name}: {text}" not in ALLOWED:
                reaches.append(f"tests/{path.name}:{line}: {text}")
    assert not reaches, "tests reach into private names (use the public API or a documented hook):\n" + "\n".join(
        reaches
    )


@pytest.mark.parametrize(
    "source",
    [
        "nmpc._problem.layout",
        "nmpc._outputs['x'][7] = 1.0",
        "del plant._temp_dir",
        "build._check_toolchain({})",
        "from cosim.runner import _Progress",
        "from controllers.control import _private_module",
        "import fmu._build.tools",
        "getattr(x, '_p')",
        "setattr(nmpc, '_run_solver', f)",
        "monkeypatch.setattr(compile_cache, '_find_compiler', lambda: None)",
        "monkeypatch.setattr('controllers.kernel.compile_cache._find_compiler', lambda: None)",
        "mock.patch('cosim.runner._HEADLINES', {})",
        "vars(nmpc)['_run_solver'] = f",
        "nmpc.__dict__['_run_solver'] = f",
    ],
)
def test_each_kind_of_reach_is_found(source):
    """The check itself: each form above is reported (a scanner that missed one would pass vacuously)."""
    assert len(private_reaches(source)) == 1


@pytest.mark.parametrize(
    "source",
    [
        "self._plan = None",
        "cls._cache.clear()",
        "getattr(info.value, '__notes__', [])",
        "obj.__dict__",
        "_series()",
        "from cosim.runner import ConsoleProgress",
        "monkeypatch.setattr(tempfile, 'tempdir', path)",
        "monkeypatch.setattr('fmu.build.build_fmu', f)",
        "print('_not a name')",
        "sorted(names, key=str.lower)",
    ],
)
def test_public_names_are_not_reported(source):
    assert private_reaches(source) == []
