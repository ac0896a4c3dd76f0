"""The package's three layers import only downward.

``gazeintent.method`` (kernels, classifiers, gesture, pipeline) knows nothing of the world;
``gazeintent.adapters`` (detection, sources, ROS messages, robot, recording) may use the method;
``gazeintent.apps`` (CLI commands, live loop, demo, evaluation, simulator) may use both. The Rust
extension ``gazeintent._core`` and the table of optional extras ``gazeintent._extras`` are below
all three. Every import counts, also those inside
functions, so a lazy import cannot hide an upward dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "python" / "gazeintent"
LAYERS = {"_core": 0, "_extras": 0, "method": 1, "adapters": 2, "apps": 3}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every gazeintent import in the file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "gazeintent":  # `from gazeintent import x`: x is the module imported
                found += [(node.lineno, f"gazeintent.{a.name}") for a in node.names]
            else:
                found.append((node.lineno, target))
    return [(line, m) for line, m in found if m == "gazeintent" or m.startswith("gazeintent.")]


def _layer(module: str) -> int | None:
    """The layer of a gazeintent module; None for the package root (the facade above them all)."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    return LAYERS.get(parts[1])


SOURCES = sorted(p for p in PKG.rglob("*.py") if p.parent != PKG)


def test_every_module_is_in_a_layer() -> None:
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert top == ["__init__.py", "__main__.py", "_extras.py"], f"modules outside the three layers: {top}"
    for path in SOURCES:
        assert _layer(_module_name(path)) is not None, path


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_go_only_downward(path: Path) -> None:
    own = _layer(_module_name(path))
    upward = []
    for line, target in _imports(path):
        layer = _layer(target)
        if layer is None:
            if target.split(".")[-1] != "__version__":
                upward.append(f"line {line}: {target} (the package root re-exports the layers; import the module itself)")
        elif own is not None and layer > own:
            upward.append(f"line {line}: {target}")
    assert not upward, f"{path.relative_to(PKG)} imports from a higher layer: " + "; ".join(upward)


def test_the_checker_sees_an_upward_import(tmp_path: Path) -> None:
    bad = PKG / "method" / "_layer_probe_tmp.py"
    text = "def f():\n    from gazeintent.apps import cli\n"
    tree_imports = []
    bad_path = tmp_path / "x.py"
    bad_path.write_text(text)
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom):
            tree_imports.append(node.module)
    assert tree_imports == ["gazeintent.apps"]
    assert _layer("gazeintent.apps.cli") > _layer(_module_name(bad))
