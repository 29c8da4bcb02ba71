"""The import layering of the whole package, read statically from the source with :mod:`ast`.

Every ``import`` / ``from … import`` in every module under ``src/lieskill`` counts, at
module level or inside a function, a ``TYPE_CHECKING`` block or a ``try`` (relative
imports resolved; ``from pkg import mod`` counts as importing ``pkg.mod``), and so does
``importlib.import_module("lieskill.…")`` with a literal name. The layers, lowest first
(placed by what each package imports today; a package imports only packages of a
*lower* rank, never one of its own rank or a higher one):

======  =====================================  ===========================================
rank    layer                                  may import (besides its own modules)
======  =====================================  ===========================================
0       utilities: ``lieskill`` (the root,     each other
        ``__version__``), ``lieskill.errors``,
        ``lieskill.atomic``, ``lieskill.digest``
1       ``lie``                                nothing of lieskill, not even the utilities
1       ``datasets``                           utilities
1       ``fidelity``                           nothing of lieskill (NumPy only: the
                                               distances the report, model selection and
                                               the benchmarks share)
2       ``skill``                              ``lie``, ``fidelity`` (its NumPy geometry of
                                               loops) + utilities only
3       ``runtime``                            ``skill``, ``lie`` + utilities only
4       ``sim``, ``ros``, ``schemas``          lower ranks (sim and ros run a runtime skill;
                                               the artifact manifest schema takes the
                                               runtime's manifest constants)
5       ``stages``                             lower ranks
6       ``reports``                            lower ranks, and of ``stages`` only the public
                                               modules ``lieskill.stages.<x>`` (a stage
                                               package or a top-level stage module), never
                                               an internal ``lieskill.stages.<x>.<y>``
7       ``pipeline``                           lower ranks
8       ``artifacts``                          lower ranks (what the artifact commands do)
9       ``cli``                                everything
======  =====================================  ===========================================

So ``lie ← skill ← runtime ← stages ← reports ← pipeline ← artifacts ← cli``. Breaches, if any, are
listed in :data:`ALLOWED`, each with its reason; a test checks that every entry is still a
real import that still breaks a rule, so the list can only shrink. The runtime's isolation
is also checked at run time, in ``tests/runtime/test_isolation.py``.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "lieskill"
UTILITIES = "utilities"
UTILITY_MODULES = frozenset({"errors", "atomic", "digest"})  # top-level modules lieskill.<name>
RANK: dict[str, int] = {
    UTILITIES: 0,
    "lie": 1,
    "datasets": 1,
    "fidelity": 1,
    "skill": 2,
    "runtime": 3,
    "sim": 4,
    "ros": 4,
    "schemas": 4,
    "stages": 5,
    "reports": 6,
    "pipeline": 7,
    "artifacts": 8,
    "cli": 9,
}
# layers restricted to a list of what they may import, beyond the order
ONLY: dict[str, frozenset[str]] = {
    "lie": frozenset(),
    "fidelity": frozenset(),
    "skill": frozenset({"lie", "fidelity", UTILITIES}),
    "runtime": frozenset({"skill", "lie", UTILITIES}),
}
STAGE_INTERNALS_DEPTH = 4  # lieskill.stages.<x>.<y>: internal to stage <x>

# importer module -> imported module: breaches allowed for now, each with its reason. Empty:
# the last one (model selection scoring with the report's fidelity distances) went when the
# distances moved below the stages into lieskill.fidelity.
ALLOWED: dict[tuple[str, str], str] = {}


@dataclass(frozen=True)
class Edge:
    """One import of a lieskill module by a lieskill module."""

    importer: str
    imported: str
    line: int


def module_name(path: Path, src: Path = SRC) -> str:
    """Dotted module name of a source file (a package's ``__init__.py`` names the package)."""
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def package_modules(src: Path = SRC) -> dict[str, Path]:
    """Every module of the package, by dotted name."""
    return {module_name(p, src): p for p in sorted((src / PACKAGE).rglob("*.py"))}


def _resolve_from(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    """The absolute module a ``from … import`` reads from (relative levels resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _literal_import_module(node: ast.Call) -> str | None:
    """The literal name of ``importlib.import_module("…")`` / ``__import__("…")``, if any."""
    f = node.func
    named = (isinstance(f, ast.Attribute) and f.attr == "import_module") or (
        isinstance(f, ast.Name) and f.id in {"import_module", "__import__"}
    )
    if named and node.args and isinstance(node.args[0], ast.Constant):
        value = node.args[0].value
        return value if isinstance(value, str) else None
    return None


def imports_of(source: str, module: str, is_package: bool, known: set[str]) -> list[Edge]:
    """The lieskill modules one module's source imports (every import statement, any depth).

    Args:
        source: The module's source text.
        module: Its dotted name.
        is_package: Whether it is a package's ``__init__``.
        known: Every module name of the package (``from pkg import name`` imports ``pkg.name``
            when that is a module, else ``pkg``).

    Returns:
        One edge per imported lieskill module and statement.
    """
    edges: list[Edge] = []

    def add(target: str, line: int) -> None:
        edge = Edge(module, target, line)
        if (target == PACKAGE or target.startswith(PACKAGE + ".")) and edge not in edges:
            edges.append(edge)

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve_from(node, module, is_package)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                add(sub if sub in known else base, node.lineno)
        elif isinstance(node, ast.Call):
            name = _literal_import_module(node)
            if name is not None:
                add(name, node.lineno)
    return edges


def import_graph(src: Path = SRC) -> list[Edge]:
    """Every lieskill-internal import edge of the package under ``src``."""
    modules = package_modules(src)
    known = set(modules)
    edges: list[Edge] = []
    for name, path in modules.items():
        edges += imports_of(path.read_text(encoding="utf-8"), name, path.name == "__init__.py", known)
    return edges


def layer(module: str) -> str:
    """The layer of a module: its top-level subpackage, or :data:`UTILITIES`."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in UTILITY_MODULES:
        return UTILITIES
    return parts[1]


def broken_rules(edge: Edge) -> list[str]:
    """The layering rules one import breaks (empty if it is fine)."""
    src, dst = layer(edge.importer), layer(edge.imported)
    if src == dst:
        return []
    out = []
    if src in ONLY and dst not in ONLY[src]:
        only = ", ".join(sorted(ONLY[src]))
        out.append(f"{src} may import only {only}" if only else f"{src} imports nothing of lieskill")
    if RANK[dst] >= RANK[src]:
        out.append(f"{src} (rank {RANK[src]}) imports {dst} (rank {RANK[dst]}): not a lower layer")
    parts = edge.imported.split(".")
    if src == "reports" and parts[1] == "stages" and len(parts) >= STAGE_INTERNALS_DEPTH:
        out.append("reports imports a stage's internals (lieskill.stages.<x>.<y>)")
    return out


def violations(edges: list[Edge]) -> dict[tuple[str, str], list[str]]:
    """Each breaching (importer, imported) pair with the rules it breaks and where."""
    out: dict[tuple[str, str], list[str]] = {}
    for e in edges:
        rules = broken_rules(e)
        if rules:
            out.setdefault((e.importer, e.imported), []).extend(f"line {e.line}: {r}" for r in rules)
    return out


@pytest.fixture(scope="module")
def graph() -> list[Edge]:
    return import_graph()


# ------------------------------------------------------------------ the rules
def test_every_layer_is_placed() -> None:
    """Each top-level subpackage or module has a rank (a new one must be placed here first)."""
    top = {p.stem for p in (SRC / PACKAGE).iterdir() if p.suffix == ".py" or (p / "__init__.py").exists()}
    unplaced = {t for t in top - {"__init__"} if layer(f"{PACKAGE}.{t}") not in RANK}
    assert not unplaced, f"place {sorted(unplaced)} in RANK of tests/test_layering.py"
    assert top - {"__init__"} - UTILITY_MODULES <= set(RANK), "every layer has a rank"


def test_no_import_breaks_the_layering(graph: list[Edge]) -> None:
    found = violations(graph)
    new = {pair: why for pair, why in found.items() if pair not in ALLOWED}
    report = "\n".join(f"{a} -> {b}: {'; '.join(why)}" for (a, b), why in sorted(new.items()))
    assert not new, f"imports that break the layering (see the module docstring):\n{report}"


def test_allowed_entries_are_still_real_breaches(graph: list[Edge]) -> None:
    """ALLOWED can only shrink: an entry whose import is gone (or now fine) must be deleted."""
    found = violations(graph)
    stale = sorted(pair for pair in ALLOWED if pair not in found)
    assert not stale, f"remove from ALLOWED (no longer imported, or no longer a breach): {stale}"
    assert all(reason.startswith("issue 14") for reason in ALLOWED.values())


def test_lie_imports_nothing_of_the_package(graph: list[Edge]) -> None:
    outside = sorted({e.imported for e in graph if layer(e.importer) == "lie" and layer(e.imported) != "lie"})
    assert outside == []


def test_the_graph_sees_the_layers(graph: list[Edge]) -> None:
    """The parser finds the imports the layering is about (it is not vacuously empty)."""
    pairs = {(layer(e.importer), layer(e.imported)) for e in graph}
    for expected in [
        ("skill", "lie"),
        ("runtime", "skill"),
        ("stages", "skill"),
        ("pipeline", "stages"),
        ("cli", "pipeline"),
    ]:
        assert expected in pairs, expected


# ------------------------------------------------------------------ the checker itself
def test_parser_sees_every_kind_of_import() -> None:
    source = "\n".join(
        [
            "import os",
            "import lieskill.lie.so3 as s",
            "from lieskill.skill import field, not_a_module",
            "from . import sibling",
            "from ..lie import base",
            "from .. import errors",
            "def f():",
            "    from lieskill.stages.train.loop import data_hash",
            "    import importlib",
            "    return importlib.import_module('lieskill.stages.train')",
            "try:",
            "    from lieskill.runtime import skill as rs",
            "except ImportError:",
            "    pass",
        ]
    )
    known = {
        "lieskill.lie.so3",
        "lieskill.skill.field",
        "lieskill.reports.sibling",
        "lieskill.lie.base",
        "lieskill.errors",
        "lieskill.runtime.skill",
    }
    got = {e.imported for e in imports_of(source, "lieskill.reports.fidelity", False, known)}
    assert got == {
        "lieskill.lie.so3",
        "lieskill.skill.field",
        "lieskill.skill",
        "lieskill.reports.sibling",
        "lieskill.lie.base",
        "lieskill.errors",
        "lieskill.stages.train.loop",
        "lieskill.stages.train",
        "lieskill.runtime.skill",
    }
    # a package's __init__ resolves "." to itself
    init = {
        e.imported for e in imports_of("from .base import x", "lieskill.lie", True, {"lieskill.lie.base"})
    }
    assert init == {"lieskill.lie.base"}


@pytest.mark.parametrize(
    ("importer", "imported", "rule"),
    [
        ("lieskill.lie.so3", "lieskill.errors", "lie imports nothing of lieskill"),
        ("lieskill.lie.so3", "lieskill.skill.field", "not a lower layer"),
        ("lieskill.skill.field", "lieskill.schemas.skill", "skill may import only"),
        ("lieskill.runtime.skill", "lieskill.datasets.store", "runtime may import only"),
        ("lieskill.runtime.skill", "lieskill.stages.package", "not a lower layer"),
        ("lieskill.stages.prepare", "lieskill.pipeline.cache", "not a lower layer"),
        ("lieskill.pipeline.cache", "lieskill.cli.app", "not a lower layer"),
        ("lieskill.sim.door", "lieskill.ros.node", "not a lower layer"),
        ("lieskill.reports.report", "lieskill.stages.train.loop", "stage's internals"),
        ("lieskill.errors", "lieskill.lie", "not a lower layer"),
    ],
)
def test_checker_flags_breaches(importer: str, imported: str, rule: str) -> None:
    assert any(rule in r for r in broken_rules(Edge(importer, imported, 1)))


@pytest.mark.parametrize(
    ("importer", "imported"),
    [
        ("lieskill.skill.field", "lieskill.lie.so3"),
        ("lieskill.skill.field", "lieskill.errors"),
        ("lieskill.runtime.skill", "lieskill.skill"),
        ("lieskill.reports.report", "lieskill.stages.skilldata"),
        ("lieskill.reports.report", "lieskill.stages.train"),
        ("lieskill.cli.app", "lieskill.stages.train.loop"),
        ("lieskill.lie.so3", "lieskill.lie.base"),
        ("lieskill.datasets.store", "lieskill"),
    ],
)
def test_checker_accepts_the_layering(importer: str, imported: str) -> None:
    assert broken_rules(Edge(importer, imported, 1)) == []
