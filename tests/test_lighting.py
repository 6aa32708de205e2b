"""probeopt.lighting's layers: images <- outdoor <- rooms <- priors, read from the source.

Every import statement of every module (including the lazy ones inside functions) is parsed with
`ast` and resolved to an absolute module name, so that a lower layer importing a higher one fails
here even if no test happens to execute that import.
"""

import ast
import importlib
import pathlib
import types

import pytest

import probeopt.lighting

ROOT = pathlib.Path(probeopt.lighting.__file__).parent
LAYERS = ("images", "outdoor", "rooms", "priors")
# Below the four layers: scalar argument checks that every layer may use.
SHARED = {"probeopt.lighting._checks"}
# Outside lighting, the packages lighting may use (all lower in probeopt's map).
OUTSIDE = ("probeopt.sphere", "probeopt.solar", "probeopt.partition", "probeopt._atomic")


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT.parent.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(source: str, module: str, *, is_package: bool) -> set[str]:
    """Absolute names of the modules that `source` (the text of `module`) imports."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            found.add(name)
    return {name for name in found if name.split(".")[0] == "probeopt"}


def _layer(name: str) -> int | None:
    """The rank of a lighting module's layer (0 for SHARED), None outside the layers."""
    if name in SHARED:
        return 0
    parts = name.split(".")
    if parts[:2] == ["probeopt", "lighting"] and len(parts) > 2 and parts[2] in LAYERS:
        return LAYERS.index(parts[2]) + 1
    return None


def _violations(source: str, module: str, *, is_package: bool) -> list[str]:
    own = _layer(module)
    bad = []
    for name in sorted(_imports(source, module, is_package=is_package)):
        if name.startswith("probeopt.lighting"):
            rank = _layer(name)
            if rank is None or rank > own:
                bad.append(f"{module} imports {name}")
        elif not name.startswith(OUTSIDE):
            bad.append(f"{module} imports {name} (outside lighting's allowed packages)")
    return bad


def _layer_modules() -> list[pathlib.Path]:
    paths = [ROOT / "_checks.py"]
    for layer in LAYERS:
        paths += sorted((ROOT / layer).glob("*.py"))
    return paths


def test_every_module_belongs_to_a_layer():
    loose = sorted(p.name for p in ROOT.glob("*.py") if p.name not in ("__init__.py", "_checks.py"))
    assert loose == [], f"modules outside the layers: {loose}"
    assert sorted(p.name for p in ROOT.iterdir() if p.is_dir() and p.name[0] != "_") == sorted(
        LAYERS
    )


@pytest.mark.parametrize("path", _layer_modules(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_lower_layers_never_import_higher_ones(path):
    module = _module_name(path)
    source = path.read_text(encoding="utf-8")
    assert _violations(source, module, is_package=path.name == "__init__.py") == []


def test_the_import_check_can_fail():
    """The checker itself flags an upward import, a relative one included."""
    module = "probeopt.lighting.outdoor._sky"
    assert _violations("from ..priors import IndoorPrior", module, is_package=False)
    assert _violations("from probeopt.lighting.rooms import Room", module, is_package=False)
    assert _violations("from .. import EnvMap", module, is_package=False)
    assert _violations("def f():\n    from ...model import x\n", module, is_package=False)
    assert not _violations("from ..images import EnvMap", module, is_package=False)
    assert not _violations("from ...sphere import dot", module, is_package=False)


@pytest.mark.parametrize("layer", LAYERS)
def test_each_face_has_a_docstring_and_explicit_reexports(layer):
    face = importlib.import_module(f"probeopt.lighting.{layer}")
    assert face.__doc__ and face.__doc__.startswith(f"probeopt.lighting.{layer}:")
    tree = ast.parse((ROOT / layer / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body[1:]:
        assert isinstance(node, ast.ImportFrom) and node.level == 1, ast.dump(node)
        assert all(alias.asname == alias.name for alias in node.names)


def test_top_level_reexports_only_the_common_names():
    # Modules are left out: the layers, and the `jaxtyping` that the test hook injects.
    names = {
        name
        for name, value in vars(probeopt.lighting).items()
        if not name.startswith("_") and not isinstance(value, types.ModuleType)
    }
    assert names == {
        "EnvMap",
        "load_envmap",
        "save_envmap",
        "AbstractPrior",
        "EnvironmentBatch",
        "IndoorPrior",
        "SunPathPrior",
        "HDRIPrior",
    }
    # The sky at a site is the outdoor model, not a prior.
    from probeopt.lighting import outdoor, priors

    assert hasattr(outdoor, "sky_environment") and hasattr(outdoor, "sky_envmap")
    assert not hasattr(priors, "sky_environment") and not hasattr(priors, "sky_envmap")
