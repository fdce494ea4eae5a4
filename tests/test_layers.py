"""The import layers of docs/architecture.md: every module's imports (parsed, not run) point down.

A package imports only packages of a lower layer (and itself); the services do not import one another;
a pure core (the modules mypy checks, tests/test_lint.py) reaches, through everything it imports,
no third-party module but numpy (and numba, the planner's compiler).
"""

from __future__ import annotations

import ast
import functools
import sys
from pathlib import Path

import pytest

from tests.test_lint import PURE_PROTOCOL, TYPED

ROOT = Path(__file__).resolve().parents[1]
#: bottom to top; a unit is a top-level package, or ``services.<name>``
LAYERS: tuple[frozenset[str], ...] = (
    frozenset({"protocol"}),
    frozenset({"services", "services.geometry"}),
    frozenset({"services.planner", "services.estimator", "services.controller", "services.dvl"}),
    frozenset({"sim"}),
    frozenset({"sitl"}),
    frozenset({"deploy"}),
    frozenset({"bench", "tests"}),
)
#: imports between units of one layer that are allowed, and why
ALLOWED: dict[tuple[str, str], str] = {
    ("tests", "bench"): "the tests test the benchmarks' own code",
}
#: third-party modules a pure core may reach (numba compiles the planner's kernels; tomli is the
#: standard library's tomllib before 3.11)
CORE_THIRD_PARTY = frozenset({"numpy", "numba", "tomli"})
FIRST_PARTY = frozenset(u.split(".")[0] for layer in LAYERS for u in layer)
SKIP_DIRS = frozenset({".venv", ".git", "build", "node_modules"})


def unit_of(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "services" and len(parts) > 1 else parts[0]


def layer_of(unit: str) -> int | None:
    return next((i for i, layer in enumerate(LAYERS) if unit in layer), None)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@functools.cache
def module_file(module: str) -> Path | None:
    base = ROOT.joinpath(*module.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


@functools.cache
def imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute import in ``path``; ``from M import N`` gives ``M.N`` when
    that is a first-party module, else ``M``. Relative imports resolve against the file's package."""
    out: list[tuple[int, str]] = []
    pkg = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((node.lineno, sub if module_file(sub) is not None else base))
    return out


def project_files() -> list[Path]:
    return sorted(p for top in FIRST_PARTY for p in (ROOT / top).rglob("*.py")
                  if not SKIP_DIRS.intersection(p.relative_to(ROOT).parts))


def test_every_package_is_in_a_layer():
    tops = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file() and p.name not in SKIP_DIRS}
    tops |= {f"services.{p.name}" for p in (ROOT / "services").iterdir() if (p / "__init__.py").is_file()}
    missing = sorted(t for t in tops if layer_of(t) is None)
    assert not missing, f"packages in no layer (add them to LAYERS and docs/architecture.md): {missing}"


def test_imports_point_down_the_layers():
    offenders: list[str] = []
    for path in project_files():
        src = unit_of(module_name(path))
        src_layer = layer_of(src)
        if src_layer is None:
            continue  # reported by test_every_package_is_in_a_layer
        for line, mod in imports(path):
            if mod.split(".")[0] not in FIRST_PARTY:
                continue
            dst = unit_of(mod)
            dst_layer = layer_of(dst)
            if dst == src or (dst_layer is not None and dst_layer < src_layer) or (src, dst) in ALLOWED:
                continue
            where = "the same layer" if dst_layer == src_layer else "a layer above"
            offenders.append(f"{path.relative_to(ROOT)}:{line}: {src} imports {mod} ({where})")
    assert not offenders, "imports against docs/architecture.md's layers:\n" + "\n".join(offenders)


def reach(module: str) -> dict[str, str]:
    """Every module ``module`` imports, directly or through first-party modules: name -> who imports it."""
    seen: dict[str, str] = {}
    todo = [module]
    while todo:
        m = todo.pop()
        f = module_file(m)
        if f is None:
            continue
        for _, dep in imports(f):
            if dep not in seen:
                seen[dep] = m
                if dep.split(".")[0] in FIRST_PARTY:
                    todo.append(dep)
                    # importing a.b.c runs a/__init__ and a/b/__init__ first
                    parts = dep.split(".")
                    todo += [".".join(parts[:k]) for k in range(1, len(parts))]
    return seen


#: sans-IO protocol machines that speak MAVLink: they take and return pymavlink's message objects
#: (the dialect's classes, data without IO): the emulator on the vehicle's side, the session on the
#: companion's
SANS_IO_CODECS: dict[str, tuple[str, ...]] = {"sim.emulator": ("pymavlink",),
                                              "protocol.vehicle_session": ("pymavlink",)}
#: standard-library modules that read a clock, wait, log or talk to the outside: no pure core reaches
#: one (time is its ``now`` argument)
CLOCK_AND_IO = frozenset({"time", "datetime", "socket", "select", "selectors", "threading", "multiprocessing",
                          "subprocess", "signal", "asyncio", "logging", "urllib", "http"})
#: the pure cores: the modules mypy checks one by one, and the contract's pure modules
PURE_CORES = [module_name(ROOT / p) for p in (*TYPED, *PURE_PROTOCOL) if p.endswith(".py")]


@pytest.mark.parametrize("core", PURE_CORES)
def test_a_pure_core_reaches_numpy_and_the_standard_library_only_and_no_clock_or_io(core: str):
    offenders: list[str] = []
    for dep, via in sorted(reach(core).items()):
        top = dep.split(".")[0]
        if top in CLOCK_AND_IO:
            offenders.append(f"{core} reaches {dep} (imported by {via}): a clock or IO")
        elif not (top in FIRST_PARTY or top in sys.stdlib_module_names or top in CORE_THIRD_PARTY
                  or top == "__future__" or top in SANS_IO_CODECS.get(core, ())):
            offenders.append(f"{core} reaches {dep} (imported by {via})")
    assert not offenders, "a pure core importing IO or other libraries:\n" + "\n".join(offenders)


def test_the_import_check_sees_a_clock_and_a_library():
    """The check above catches what it is for: services.controller.service reads the clock (through
    threading, time) and reaches zenoh."""
    reached = {d.split(".")[0] for d in reach("services.controller.service")}
    assert {"time", "threading"} & reached and "zenoh" in reached, reached


def diagram_layers() -> list[frozenset[str]]:
    """The layers as docs/architecture.md draws them, bottom to top: on each row of its first code block,
    the names before the first word that is no package of the project."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = text.split("```")[1]
    known = {u for layer in LAYERS for u in layer} | {
        module_name(p.parent) for p in ROOT.glob("services/*/__init__.py")}
    rows: list[frozenset[str]] = []
    for line in block.splitlines():
        names: list[str] = []
        for word in line.split():
            if word not in known:
                break
            names.append(word)
        if names:
            rows.append(frozenset(names))
    return rows[::-1]


def test_the_diagram_of_docs_architecture_is_the_layers_the_test_enforces():
    assert diagram_layers() == list(LAYERS), (
        "docs/architecture.md's picture and LAYERS differ:\n"
        f"picture (bottom up): {[sorted(r) for r in diagram_layers()]}\n"
        f"LAYERS: {[sorted(r) for r in LAYERS]}")
