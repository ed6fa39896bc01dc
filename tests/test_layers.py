"""Import layers of armrepro: a module imports modules of its own layer or lower ones, never higher."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "armrepro"

#: Layers, lowest first; a module may import its own layer and the layers below it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("armrepro.arm", "armrepro.version",  # version: the package version string, imports nothing
     "armrepro.paths"),  # paths: the default outputs root and runs tree (names only)
    ("armrepro.task",),
    ("armrepro.config", "armrepro.algorithms",
     "armrepro.cli", "armrepro.study.sweep",  # study.sweep: a sweep's jobs from its overrides (hydra only); cli: the override check before Hydra runs, the primary config's defaults
     "armrepro.validation"),  # validation: the checks added beside config.validate (not fingerprinted)
    ("armrepro.publish.tables", "armrepro.logs", "armrepro.storage",  # data formats
     "armrepro.analysis.behaviour",  # behaviour: pure analysis of evaluation tables
     "armrepro.publish.study_join"),  # study_join: published study tables of several stage runs as one
    ("armrepro.rl",),
    ("armrepro.batched",),
    ("armrepro.runs",),
    ("armrepro.study.spec", "armrepro.study.expand", "armrepro.study.store"),  # the study plan: its record, the
    # one expansion of a sweep that builds it, and plan.json (above runs: a run's identity is runs.identity's)
    ("armrepro.report",
     "armrepro.diagnosis"),  # diagnosis: measurements on finished runs' final state (issue 34); report quotes it
    ("armrepro.stages",),
    ("armrepro.__main__",
     "armrepro.controllers",  # export, replay, animation, named_run, output_guard: using a trained controller
     "armrepro.analysis",  # probes (a CLI); its behaviour module sits in the data-format layer
     "armrepro.demo",  # demo, joint_controller
     "armrepro.study",  # study.plan: python -m armrepro --plan (its sweep module sits in the config layer)
     "armrepro.publish",  # publish (make publish); its tables and study_join sit in the data-format layer
     "armrepro.arm.__main__",  # the command that prints a composed config's arm: a CLI, not the model
     "armrepro"),
)

#: (importing package, imported package) pairs that are known and being removed; keep this short.
KNOWN_VIOLATIONS: set[tuple[str, str]] = set()  # (package, package it may import upward): none


def module_name(path: Path, root: Path = SRC) -> str:
    """Dotted module name of a file under ``src/armrepro`` (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def all_modules(root: Path = SRC) -> dict[str, Path]:
    """Every module of the package, by dotted name."""
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


MODULES = all_modules()


def layer_of(module: str) -> tuple[int, str]:
    """(layer index, layer entry) of a module: the longest entry it equals or lies under."""
    best: tuple[int, str] | None = None
    for i, entries in enumerate(LAYERS):
        for entry in entries:
            under = entry != "armrepro" and module.startswith(entry + ".")
            if (module == entry or under) and (best is None or len(entry) > len(best[1])):
                best = (i, entry)
    if best is None:
        raise LookupError(f"{module} is in no layer: add it to LAYERS in tests/test_layers.py")
    return best


def imports_of(module: str, source: str, is_package: bool = False,
               known: set[str] | frozenset[str] = frozenset(MODULES)) -> list[tuple[int, str]]:
    """(line, imported armrepro module) of every import in ``source``, at any depth (functions too)."""
    package = module if is_package else module.rpartition(".")[0]
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.append((node.lineno, sub if sub in known else base))
    ours = {(line, name) for line, name in found if name == "armrepro" or name.startswith("armrepro.")}
    return sorted(ours)


def upward_imports(module: str, source: str, is_package: bool = False,
                   known: set[str] | frozenset[str] = frozenset(MODULES)) -> list[tuple[int, str, str, str]]:
    """(line, imported module, own layer entry, its layer entry) of each import of a higher layer."""
    own, own_entry = layer_of(module)
    out = []
    for line, target in imports_of(module, source, is_package, known):
        layer, entry = layer_of(target)
        if layer > own:
            out.append((line, target, own_entry, entry))
    return out


def violations(module: str, source: str, is_package: bool = False,
               known: set[str] | frozenset[str] = frozenset(MODULES),
               allowed: set[tuple[str, str]] = KNOWN_VIOLATIONS) -> list[str]:
    """One message per import of ``module`` that reaches a higher layer (minus ``allowed`` pairs)."""
    return [f"{module} ({own}, layer {layer_of(module)[0] + 1}) imports {target} ({entry}, layer "
            f"{layer_of(target)[0] + 1}) at line {line}"
            for line, target, own, entry in upward_imports(module, source, is_package, known)
            if (own, entry) not in allowed]


def test_every_module_is_in_a_layer() -> None:
    unplaced = []
    for name in MODULES:
        try:
            layer_of(name)
        except LookupError as err:
            unplaced.append(str(err))
    assert not unplaced, "\n".join(unplaced)


def test_no_module_imports_a_higher_layer() -> None:
    found = []
    for name, path in MODULES.items():
        found += violations(name, path.read_text(), is_package=path.name == "__init__.py")
    assert not found, "imports of a higher layer:\n" + "\n".join(found)


def test_known_violations_are_still_there() -> None:
    """An entry of KNOWN_VIOLATIONS that no longer occurs must be deleted."""
    seen = {(own, entry) for name, path in MODULES.items()
            for _line, _target, own, entry in upward_imports(name, path.read_text(),
                                                             path.name == "__init__.py")}
    gone = KNOWN_VIOLATIONS - seen
    assert not gone, f"no longer violated, delete from KNOWN_VIOLATIONS: {sorted(gone)}"


def test_the_check_is_not_vacuous() -> None:
    n = sum(len(imports_of(name, path.read_text(), path.name == "__init__.py"))
            for name, path in MODULES.items())
    assert n > 100, f"only {n} armrepro imports found: the parser misses imports"
    crafted = (
        "from armrepro.arm import ArmParams\n"
        "import numpy as np\n"
        "from armrepro.publish import tables\n"
        "def f():\n"
        "    from armrepro.stages import report\n"
        "    import armrepro.runs.layout\n"
        "    from . import env\n"
        "    from ..report.figures import plot\n"
    )
    known = set(MODULES) | {"armrepro.task.env"}
    found = violations("armrepro.task.foo", crafted, known=known)
    assert len(found) == 4, found  # tables, stages.report, runs.layout, report.figures
    assert "armrepro.task.foo (armrepro.task, layer 2) imports armrepro.stages.report" in found[1]
    assert any("imports armrepro.report.figures" in f for f in found), found
    assert not violations("armrepro.stages.foo", crafted, known=known)  # all of them are lower or equal
    assert not violations("armrepro.__main__", crafted, known=known)
    # an upward import is reported, unless its package pair is explicitly allowed
    assert violations("armrepro.batched.trainer", "from armrepro.runs import layout\n")
    assert not violations("armrepro.batched.trainer", "from armrepro.runs import layout\n",
                          allowed={("armrepro.batched", "armrepro.runs")})
