"""Architecture of the library packages (issue 24, docs/architecture.md).

Every source module of ``pipeline/``, ``mechanics/`` and ``contact/`` is read as text and
its ``import`` statements are walked with :mod:`ast` (module-level and function-level
imports alike; nothing is imported):

- no import cycles between modules;
- no module imports an underscore-prefixed *name* of another module (``from x import
  _name``), except from a package's designated kernels module (:data:`KERNEL_MODULES`);
  importing a private *module* (``from pipeline.io import _files``,
  ``import pipeline.io._files``) is fine;
- no source file in ``contact/packing`` exceeds :data:`PACKING_MAX_LINES` lines;
- no docstring or comment records a run measurement (a time such as ``76 s``, "took …
  s", or a count "825 updates instead of 2,930"): those belong in what a benchmark
  prints or in a ``docs/`` note of measured alternatives (STYLE.md).
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pipeline", "mechanics", "contact")

#: The designated shared-kernels modules: compiled kernels that several modules of their
#: package call. Their names may be imported across modules even when underscore-prefixed.
KERNEL_MODULES = frozenset(
    {
        "mechanics._kernel",
        "mechanics.material._kernel",
        "pipeline.ct._kernels",
        "contact.packing._fire",
    }
)
PACKING_MAX_LINES = 600


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


SOURCES = {
    _module_name(path): path
    for package in PACKAGES
    for path in sorted((ROOT / package).rglob("*.py"))
    if "__pycache__" not in path.parts
}


def _relative(module: str) -> str:
    return SOURCES[module].relative_to(ROOT).as_posix()


def _params(modules) -> list:
    return [pytest.param(module, id=_relative(module)) for module in modules]


def _tree(module: str) -> ast.Module:
    return ast.parse(SOURCES[module].read_text(encoding="utf-8"), filename=str(SOURCES[module]))


def _imports(module: str):
    """``(line, imported module, imported name or None)`` of every import statement."""
    package = module if SOURCES[module].name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(_tree(module)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                yield node.lineno, target, alias.name


def _dependencies(module: str) -> set[str]:
    """The source modules that ``module`` imports (a submodule when one is named)."""
    found = set()
    for _, target, name in _imports(module):
        if name is not None and f"{target}.{name}" in SOURCES:
            found.add(f"{target}.{name}")
        elif target in SOURCES:
            found.add(target)
    found.discard(module)
    return found


GRAPH = {module: _dependencies(module) for module in SOURCES}


def _cycle_through(module: str) -> list[str] | None:
    """A shortest import path ``module → … → module``, or None."""
    previous = {module: None}
    frontier = [module]
    while frontier:
        following = []
        for current in frontier:
            for target in sorted(GRAPH[current]):
                if target == module:
                    path = [current]
                    while previous[path[-1]] is not None:
                        path.append(previous[path[-1]])
                    return [*reversed(path), module]
                if target not in previous:
                    previous[target] = current
                    following.append(target)
        frontier = following
    return None


@pytest.mark.parametrize("module", _params(SOURCES))
def test_no_import_cycle(module):
    cycle = _cycle_through(module)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("module", _params(SOURCES))
def test_no_private_names_of_other_modules(module):
    offending = [
        f"line {line}: from {target} import {name}"
        for line, target, name in _imports(module)
        if name is not None
        and name.startswith("_")
        and not name.startswith("__")
        and f"{target}.{name}" not in SOURCES  # a private module, not a name
        and target not in KERNEL_MODULES
        and target != module
    ]
    assert not offending, f"{_relative(module)} imports private names: {offending}"


PACKING = [module for module in SOURCES if module.startswith("contact.packing")]


@pytest.mark.parametrize("module", _params(PACKING))
def test_packing_modules_fit_on_a_few_screens(module):
    n_lines = len(SOURCES[module].read_text(encoding="utf-8").splitlines())
    assert n_lines <= PACKING_MAX_LINES, f"{_relative(module)}: {n_lines} lines"


_MEASUREMENTS = (
    # "the load step took 298 s"
    re.compile(r"\btook\b[^.]*?\d\s?(?:ns|µs|us|ms|s|min|h)\b"),
    # "825 updates instead of 2,930", "0.3 ms instead of 8 ms"
    re.compile(r"\d[\d,.]*\s*[a-zA-Zµ]*\s+instead of\s+\d"),
    # a time: "76 s", "0.3 ns per voxel", "3–4 ns"
    re.compile(
        r"(?<![\w.^{-])\d+(?:\.\d+)?(?:[-–]\d+(?:\.\d+)?)?\s(?:ns|µs|us|ms|s|min)\b(?![\w(}^])"
    ),
)


def _prose(module: str):
    """``(line, text)`` of the docstrings, other string statements and comments."""
    source = SOURCES[module].read_text(encoding="utf-8")
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            for k, line in enumerate(node.value.value.splitlines()):
                yield node.lineno + k, line
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string


@pytest.mark.parametrize("module", _params(SOURCES))
def test_no_run_measurements_in_docstrings(module):
    found = [
        f"line {line}: {text.strip()}"
        for line, text in _prose(module)
        if any(pattern.search(text) for pattern in _MEASUREMENTS)
    ]
    assert not found, f"{_relative(module)} records run measurements: {found}"


def test_the_checks_see_the_packages():
    assert {"pipeline.ct._kernels", "mechanics.calibration._calibrate"} <= set(SOURCES)
    assert KERNEL_MODULES <= set(SOURCES)
