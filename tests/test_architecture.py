"""The import graph keeps the layout of ARCHITECTURE.md: no circles, short modules, layers.

Imports are read with ``ast`` (every ``import``/``from … import`` anywhere in a module, function
bodies included) across ``photometry``, ``bound`` and ``startrack_jax``; nothing is imported.
An edge goes to the deepest project module an import names (``from .x import y`` → ``x.y`` if
that is a module, else ``x``, the package's ``__init__`` when ``x`` is a package).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("photometry", "bound", "startrack_jax")
MAX_LINES = 450
APPLICATION = (
    "startrack_jax.cli",
    "startrack_jax.cli_solve",
    "startrack_jax.config",
    "startrack_jax.results",
    "startrack_jax.report",
    "startrack_jax.runners",
    "startrack_jax.presets",
)

# bound's catalogue glue and argument checks import startrack_jax's catalogue table and its
# UsageError (the starting design allowed ``startrack_jax.catalog <- bound``). Until those move
# to a floor below bound, these are the only startrack_jax modules bound may import.
BOUND_MAY_IMPORT = {"startrack_jax", "startrack_jax.catalog", "startrack_jax.errors"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The deepest project module named by ``name`` (a dotted path), or None."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in MODULES:
            return ".".join(parts[:k])
    return None


def _imports(module: str) -> set[str]:
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names]  # a module, or a name in base
        else:
            continue
        for n in names:
            target = _resolve(n)
            if target is not None and target != module:
                out.add(target)
    return out


GRAPH = {m: _imports(m) for m in MODULES}


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return comps


def _within(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def test_the_graph_is_read():
    assert {"startrack_jax.observe", "startrack_jax.xla_cpu", "bound.sky"} <= set(GRAPH)
    assert "startrack_jax.xla_cpu" in GRAPH["startrack_jax.observe"]
    assert "startrack_jax.observation_curves" in GRAPH["startrack_jax.sensor.curves"]


def test_no_import_circles():
    assert _cycles() == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_length(module):
    rel = MODULES[module].relative_to(ROOT).as_posix()
    n = len(MODULES[module].read_text().splitlines())
    assert n <= MAX_LINES, f"{rel} has {n} lines (at most {MAX_LINES})"


def test_layers():
    bad = []
    for m, targets in GRAPH.items():
        for t in targets:
            if m.startswith("photometry") and not t.startswith("photometry"):
                bad.append((m, t))  # photometry imports neither bound nor startrack_jax
            if (
                m.startswith("bound")
                and t.startswith("startrack_jax")
                and t not in BOUND_MAY_IMPORT
            ):
                bad.append((m, t))
            if (
                m.startswith("startrack_jax")
                and not _within(m, APPLICATION)
                and _within(t, APPLICATION)
            ):
                bad.append((m, t))  # the library never imports the application layer
    assert bad == []


def test_ruff_check_and_format_are_clean():
    """The lint and format gates of the style guide, run by the suite (so by CI)."""
    ruff = [sys.executable, "-m", "ruff"]
    for args in (["check", "."], ["format", "--check", "."]):
        run = subprocess.run(ruff + args, cwd=ROOT, capture_output=True, text=True)
        assert run.returncode == 0, f"ruff {' '.join(args)}:\n{run.stdout}{run.stderr}"
