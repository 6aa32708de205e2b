"""The package map of `probeopt/__init__.py` holds: every import between subpackages follows the
data flow, and no library module imports a heavy optional engine outside its home."""

import ast
import pathlib

import pytest

import probeopt

ROOT = pathlib.Path(probeopt.__file__).resolve().parent

#: What each subpackage may import from the others: the data flow of the package docstring,
#: sphere → partition → design → model → optimize → fabricate / prt → render → capture → view,
#: with
#: solar and lighting feeding the model and plot drawing what the layers below it produce.
_MODEL = {"sphere", "solar", "partition", "design", "lighting"}
_EXPORT = {"_atomic", "_progress", *_MODEL, "model", "fabricate", "prt"}
ALLOWED = {
    "_atomic": set(),
    "_progress": set(),
    "_jax_cache": set(),
    "sphere": set(),
    "solar": {"sphere"},
    "partition": {"sphere"},
    "design": {"_atomic", "sphere", "solar", "partition"},
    "lighting": {"_atomic", "sphere", "solar", "partition"},
    "model": {"_atomic", *_MODEL},
    "optimize": {"_progress", *_MODEL, "model"},
    # lighting: export scores a printed geometry on held-out samples of the priors.
    "fabricate": {"_atomic", "_progress", "sphere", "partition", "design", "lighting", "model"},
    "prt": {"_atomic", "_progress", "sphere", "partition", "design", "model", "fabricate"},
    "plot": {"_atomic", *_MODEL, "model"},
    "render": _EXPORT | {"plot", "optimize"},
    "capture": _EXPORT | {"render", "optimize"},
    "view": _EXPORT | {"render", "capture"},
}

#: Heavy engines, and the only subpackages that may import them.
ENGINE_HOMES = {
    "trimesh": {"fabricate", "prt", "render", "capture"},
    "manifold3d": {"fabricate", "prt", "render"},
    "matplotlib": {"plot"},
    "OpenEXR": {"lighting"},
}


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT).parts
        package = parts[0].removesuffix(".py") if parts else ""
        yield package, path


def _imports(path: pathlib.Path, package: str):
    """(top-level probeopt subpackage or external module) for each import in a file."""
    depth = len(path.relative_to(ROOT).parts) - 1  # folders below probeopt/
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                yield node.module or ""
            elif node.level > depth:  # reaches probeopt/ itself
                rest = (node.module or "").split(".")[0]
                names = [rest] if rest else [a.name for a in node.names]
                for name in names:
                    yield f"probeopt.{name}"
            elif node.level == depth and depth > 0 and node.level >= 1:
                yield f"probeopt.{package}"


def test_subpackages_import_only_the_layers_below():
    violations = []
    for package, path in _modules():
        if package not in ALLOWED:
            continue
        for name in _imports(path, package):
            if not name.startswith("probeopt."):
                continue
            target = name.split(".")[1]
            if target != package and target not in ALLOWED[package]:
                violations.append(f"{path.relative_to(ROOT)} imports probeopt.{target}")
    assert not violations, "\n".join(violations)


def test_every_subpackage_has_a_place_in_the_map():
    packages = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    packages |= {p.stem for p in ROOT.glob("_*.py") if p.stem != "__init__"}
    assert packages - {"_cli"} == set(ALLOWED), "update ALLOWED and the package docstring"


@pytest.mark.parametrize("engine", sorted(ENGINE_HOMES))
def test_heavy_engines_are_imported_only_in_their_homes(engine):
    where = sorted(
        str(path.relative_to(ROOT))
        for package, path in _modules()
        if package not in ENGINE_HOMES[engine] | {"_cli"}
        and any(n.split(".")[0] == engine for n in _imports(path, package))
    )
    assert not where, f"{engine} imported outside {sorted(ENGINE_HOMES[engine])}: {where}"
