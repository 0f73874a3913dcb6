"""Imports run one way (``idol_lightning.layers``): nothing imports a layer above its own, and no two
modules import each other, directly or round a longer circle. Every ``import`` statement counts, those
inside functions too (a lazy import is still a dependency)."""
from __future__ import annotations

import ast
from pathlib import Path

from idol_lightning.layers import LAYERS

PACKAGE = Path(__file__).resolve().parents[1] / "idol_lightning"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The ``idol_lightning`` modules ``path`` imports (``from a.b import c`` counts as ``a.b.c`` when
    that is a module, else as ``a.b``)."""
    names: set[str] = set()
    module = _module_name(path) if PACKAGE in path.parents else path.stem
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("idol_lightning"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            if not target.startswith("idol_lightning"):
                continue
            for alias in node.names:
                candidate = f"{target}.{alias.name}"
                names.add(candidate if candidate in MODULES else target)
    return {n for n in names if n != module}


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
GRAPH = {name: {i for i in _imports(path) if i in MODULES} for name, path in MODULES.items()}


def _layer(module: str) -> int:
    top = module.split(".")[1] if "." in module else ""
    for level, names in enumerate(LAYERS):
        if top in names:
            return level
    return -1


def test_every_module_has_a_layer():
    unplaced = sorted(m for m in MODULES if m != "idol_lightning" and _layer(m) < 0)
    assert not unplaced, f"modules in no layer of idol_lightning/layers.py: {unplaced}"


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``"<module> (layer i) imports <module> (layer j)"`` for every import of a layer above (j < i)."""
    return sorted(f"{m} (layer {_layer(m)}) imports {i} (layer {_layer(i)})"
                  for m, deps in graph.items() if m != "idol_lightning"
                  for i in deps if i != "idol_lightning" and _layer(i) < _layer(m))


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph``: its strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_a_layer_above_its_own():
    upward = upward_imports(GRAPH)
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_no_import_circles():
    found = circles(GRAPH)
    assert not found, "import circles: " + "; ".join(" ↔ ".join(c) for c in found)


def test_a_function_level_import_counts(tmp_path):
    """A lazy import inside a function is an edge of the graph like a top-level one."""
    module = tmp_path / "lazy.py"
    module.write_text("def f():\n    from idol_lightning.methods import registry\n")
    assert "idol_lightning.methods.registry" in _imports(module)


def test_the_checks_catch_an_upward_import_and_a_circle():
    up = {"idol_lightning.data.trajectory": {"idol_lightning.methods.registry"}, "idol_lightning.methods.registry": set()}
    assert upward_imports(up) == ["idol_lightning.data.trajectory (layer 4) imports idol_lightning.methods.registry "
                                  "(layer 2)"]
    loop = {"idol_lightning.data.a": {"idol_lightning.data.b"}, "idol_lightning.data.b": {"idol_lightning.data.c"},
            "idol_lightning.data.c": {"idol_lightning.data.a"}, "idol_lightning.data.d": {"idol_lightning.data.a"}}
    assert circles(loop) == [["idol_lightning.data.a", "idol_lightning.data.b", "idol_lightning.data.c"]]


def test_a_run_written_before_the_move_names_its_classes_by_their_new_modules():
    """Run folders and checkpoints written before methods moved keep working: their ``_target_``
    paths are renamed when read (``idol_lightning.runs.upgrade_targets``), and each resolves."""
    import hydra
    from omegaconf import OmegaConf

    from idol_lightning.runs import upgrade_targets

    old = OmegaConf.create({"data": {"orientation_source": {
        "_target_": "idol_lightning.orientation_sources.GroundTruthOrientation"}},
        "methods": [{"_target_": "idol_lightning.evaluation.orientation_methods.ApiMethod"},
                    {"_target_": "idol_lightning.methods.tlio.TlioMethod"}], "other": {"_target_": "torch.nn.Linear"}})
    new = upgrade_targets(old)
    assert new.data.orientation_source._target_ == "idol_lightning.methods.orientation.sources.GroundTruthOrientation"
    assert [m._target_ for m in new.methods] == ["idol_lightning.methods.orientation.ApiMethod",
                                                 "idol_lightning.methods.position.tlio.TlioMethod"]
    assert new.other._target_ == "torch.nn.Linear"
    for target in (new.data.orientation_source._target_, *(m._target_ for m in new.methods)):
        hydra.utils.get_class(target)
