"""Issue 26: no import runs upward. The layer order is the one written in docs/architecture.md;
every `from ..x import` (at module level or inside a function) of every package module is
checked against it."""

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "pneumactl"


def layers() -> dict[str, int]:
    text = (REPO / "docs" / "architecture.md").read_text()
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md has no ```layers block"
    return {name: rank for rank, line in enumerate(block.group(1).splitlines()) for name in line.split()}


def imports(root: Path = PACKAGE):
    """(importing package, imported package, file, line) for every relative import across packages."""
    for f in root.rglob("*.py"):
        rel = f.relative_to(root)
        pkg = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level > 0:
                base = list(rel.parts[:-1])
                target = base[:len(base) - (node.level - 1)]
                full = target + [m for m in (node.module or "").split(".") if m]
                imported = full[0] if full else "__init__"
                if imported != pkg:
                    yield pkg, imported, str(rel), node.lineno


def test_every_package_is_placed_in_the_architecture_page():
    order = layers()
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    assert packages | modules <= set(order), sorted((packages | modules) - set(order))


def test_no_import_runs_upward():
    found = upward()
    assert not found, "\n".join(found)


def upward(root: Path = PACKAGE) -> list[str]:
    order = layers()
    return [f"{file}:{line}: {pkg} imports {imported}" for pkg, imported, file, line in imports(root)
            if order[imported] > order[pkg]]


def test_the_check_finds_an_upward_import_inside_a_function(tmp_path):
    """A lazy import counts: the rig recipe once imported the scenario module inside load_rig."""
    (tmp_path / "rig").mkdir()
    (tmp_path / "rig" / "recipe.py").write_text("def load():\n    from ..sim.scenario import apply\n    return apply\n")
    (tmp_path / "sim").mkdir()
    (tmp_path / "sim" / "engine.py").write_text("from ..rig.recipe import load\n")
    assert upward(tmp_path) == ["rig/recipe.py:2: rig imports sim"]
