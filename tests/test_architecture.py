"""The layering of the package: dependencies point one way, down to jaxlm.contracts, and no
module imports itself back in a cycle (imports inside functions and for typing count too).
Also: every package folder is installed (pyproject's explicit package list)."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIRS = {name: ROOT / path for name, path in PYPROJECT["tool"]["setuptools"]["package-dir"].items()}
# Each subpackage of jaxlm and the rank of its layer: a module may import its own
# subpackage and any of lower rank, never one of the same or a higher rank.
LAYERS = {
    "contracts": 0,
    "baker": 1, "merging": 1, "blocks": 1, "bc": 1,
    "pipeline": 2,
    "verification": 3, "rendering": 3, "reference": 3, "exporting": 3,
    "studies": 4, "viewer": 4,
    "report": 5,
    "cli": 6,
    "__main__": 7,   # python -m jaxlm: runs the CLI
}


def package_path(package: str) -> Path:
    """The folder a dotted package name installs from (package-dir mapping, else jaxlm/...)."""
    for name, path in PACKAGE_DIRS.items():
        if package == name or package.startswith(name + "."):
            return path.joinpath(*package[len(name):].split(".")[1:])
    return ROOT.joinpath(*package.split("."))


def modules() -> dict[str, Path]:
    """Every module of every installed package: dotted name -> file."""
    found = {}
    for package in PYPROJECT["tool"]["setuptools"]["packages"]:
        for path in sorted(package_path(package).glob("*.py")):
            found[package if path.stem == "__init__" else f"{package}.{path.stem}"] = path
    return found


MODULES = modules()


def imports(name: str, path: Path) -> set[str]:
    """The project modules `name` imports anywhere in its file ('from pkg import mod' counts
    as importing pkg.mod when that is a module)."""
    package = name if path.stem == "__init__" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[:len(package.split(".")) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                found.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base)
    return {m for m in found if m in MODULES}


GRAPH = {name: imports(name, path) for name, path in MODULES.items()}


def layer(module: str) -> str | None:
    """The jaxlm subpackage (LAYERS key) a module belongs to; None for jaxlm itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_package_folder_is_installed():
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    on_disk = {"jaxlm"}
    for top in [ROOT / "jaxlm", *PACKAGE_DIRS.values()]:
        for init in top.rglob("__init__.py"):
            rel = init.parent.relative_to(top).parts
            base = next((n for n, p in PACKAGE_DIRS.items() if p == top), "jaxlm")
            on_disk.add(".".join([base, *rel]))
    assert listed == on_disk


def test_every_subpackage_has_a_layer():
    assert {layer(m) for m in MODULES} - {None} == set(LAYERS)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module):
    own = layer(module)
    if own is None:
        return  # jaxlm/__init__ names the API by string and imports it on first use
    wrong = sorted(m for m in GRAPH[module] if layer(m) != own and (layer(m) is None or LAYERS[layer(m)] >= LAYERS[own]))
    assert not wrong, f"{module} (layer {own}) imports {wrong}"


def test_contracts_import_nothing_else_of_jaxlm():
    for module, deps in GRAPH.items():
        if layer(module) == "contracts":
            assert all(layer(d) == "contracts" for d in deps), (module, deps)


def test_no_import_cycles():
    state: dict[str, int] = {}     # 1: on the current path, 2: done

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for dep in sorted(GRAPH[module]):
            if state.get(dep) == 1:
                pytest.fail("import cycle: " + " -> ".join(path[path.index(dep):] + [module, dep]))
            if dep not in state:
                visit(dep, path + [module])
        state[module] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module, [])


BANNED = re.compile(r"^\s*(from bake[. ]|import bake\b|.*importlib\.util|.*unittest\.mock|.*sys\.path\.insert)", re.M)


def test_no_top_level_bake_package_and_no_script_loading():
    offenders = [(module, m.group(0).strip()) for module, path in MODULES.items()
                 for m in BANNED.finditer(path.read_text())]
    assert not offenders
