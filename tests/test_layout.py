"""The source tree is the architecture: stages as packages, each importing only the stages before it."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "troupe"

#: What each stage may import besides the top-level modules (troupe/__init__.py says why).
ALLOWED = {
    "music": set(),
    "data": {"music"},
    "outputs": {"music"},
    "metrics": {"music", "data", "outputs"},
    "model": {"music", "metrics"},
    "train": {"music", "data", "metrics", "model"},
    "generate": {"music", "data", "outputs", "metrics", "model", "train"},
    "synth": {"music", "data", "outputs", "metrics", "generate"},
    "serve": {"music", "data", "outputs", "metrics", "model", "train", "generate", "synth"},
    "cli": {"music", "data", "outputs", "metrics", "model", "train", "generate", "synth", "serve"},
}
MAX_TOP_LEVEL_MODULES = 10


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in SRC.rglob("*.py")}


def _imports(path: Path) -> set[str]:
    """The troupe modules ``path`` imports anywhere (also inside functions), as dotted names."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n for n in names if n in MODULES}
    return found


GRAPH = {name: _imports(path) - {name} for name, path in MODULES.items()}


def _stage(module: str) -> str | None:
    """The package a module belongs to, or None for a top-level module."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ALLOWED else None


def test_the_top_level_holds_at_most_ten_modules():
    top = sorted(p.name for p in SRC.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top
    stages = sorted(p.name for p in SRC.iterdir() if (p / "__init__.py").is_file())
    assert stages == sorted(ALLOWED)


def test_the_stages_form_no_cycle():
    seen = set()

    def visit(stage, path):
        assert stage not in path, f"stage cycle: {' -> '.join(path + [stage])}"
        if stage not in seen:
            for dep in sorted(ALLOWED[stage]):
                visit(dep, path + [stage])
            seen.add(stage)

    for stage in ALLOWED:
        visit(stage, [])


@pytest.mark.parametrize("module", sorted(MODULES))
def test_a_module_imports_only_earlier_stages(module):
    own = _stage(module)
    wrong = []
    for dep in sorted(GRAPH[module]):
        stage = _stage(dep)
        if stage is None or stage == own:
            continue
        if own is None and module not in ("troupe.__main__",):
            wrong.append(dep)  # top-level modules are shared facts: they import no stage
        elif own is not None and stage not in ALLOWED[own]:
            wrong.append(dep)
    assert not wrong, f"{module} may not import {', '.join(wrong)}"


def test_no_module_import_cycle():
    """No chain of imports, even inside functions, leads a module back to itself (a package's own
    ``__init__`` re-exports excepted: importing a package's module runs its ``__init__``)."""
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for dep in sorted(GRAPH[m]):
            if dep.startswith(m + ".") or m.startswith(dep + "."):
                continue  # a package and its own modules
            if state.get(dep) == "open":
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(dep):] + [dep]))
            if dep not in state:
                visit(dep)
        stack.pop()
        state[m] = "done"

    for m in sorted(MODULES):
        if m not in state:
            visit(m)


def test_the_model_and_loss_configs_hold_no_dead_experiments():
    """ModelConfig + LossConfig stay at most 36 fields (docs/experiments.md has what was removed), and no
    removed option came back."""
    import dataclasses

    from troupe.config import REMOVED, LossConfig, ModelConfig

    fields = {"model": {f.name for f in dataclasses.fields(ModelConfig)},
              "loss": {f.name for f in dataclasses.fields(LossConfig)}}
    assert len(fields["model"]) + len(fields["loss"]) <= 36
    for section, names in fields.items():
        assert not names & set(REMOVED[section])
