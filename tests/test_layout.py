"""The package layout is the pipeline: every import runs down the stage order, never up.

Every ``import``/``from ... import`` of every module (module level and inside functions) is
read with :mod:`ast`; a module may import its own stage and the stages before it only.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import casretarget

PACKAGE = Path(casretarget.__file__).parent

# stage order, ground floor first; a module may import only from its own or earlier stages
STAGES = [
    "base",
    "io",
    "robots",
    "config",
    "smoothing",
    "check",
    "output",
    "pipeline",
    "sweep",
    "peers",
    "batch",
    "fpca",
    "cli",
]


def _stage(module: str) -> str:
    parts = module.split(".")
    assert parts[0] == "casretarget"
    return parts[1] if len(parts) > 1 else "__init__"


def _modules() -> list[tuple[str, Path]]:
    out = []
    for f in sorted(PACKAGE.rglob("*.py")):
        rel = f.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts)
        out.append((name.removesuffix(".__init__"), f))
    return out


def _imports(module: str, path: Path) -> set[str]:
    found: set[str] = set()
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("casretarget")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name == "casretarget":
                # ``from casretarget import x``: x is a subpackage or module
                found |= {f"casretarget.{a.name}" for a in node.names if a.name != "__version__"}
            elif name.startswith("casretarget"):
                found.add(name)
    return found


def test_every_module_belongs_to_a_stage():
    for module, _ in _modules():
        stage = _stage(module)
        assert stage == "__init__" or stage in STAGES, f"{module}: not in a stage {STAGES}"


def test_imports_run_down_the_stage_order():
    upward = []
    for module, path in _modules():
        stage = _stage(module)
        if stage == "__init__":
            continue  # the public API re-exports lazily from every stage
        for target in _imports(module, path):
            t = _stage(target)
            if t == "__init__":
                continue
            if STAGES.index(t) > STAGES.index(stage):
                upward.append(f"{module} -> {target}")
    assert not upward, "imports running back up the pipeline:\n" + "\n".join(upward)


def test_no_private_name_crosses_modules():
    crossing = []
    for module, path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("casretarget"):
                crossing += [
                    f"{module}: {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_") and a.name != "__version__"
                ]
    assert not crossing, crossing


@pytest.mark.parametrize("name", casretarget.__all__)
def test_public_api_resolves(name):
    assert getattr(casretarget, name) is not None


def test_package_docstring_names_only_existing_modules():
    import importlib
    import re

    for mod in re.findall(r":mod:`(casretarget[\w.]*)`", casretarget.__doc__ or ""):
        importlib.import_module(mod)
