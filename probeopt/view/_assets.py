"""The viewer's package data: the page's own files and the vendored three.js."""

from importlib import resources
from pathlib import Path

#: The three.js release the page is written for (npm `three`; r170). `probeopt.view.vendor`
#: fetches it; the copy under static/three/ is committed.
THREE_VERSION = "0.170.0"
#: The files taken from the npm package, by their path in it.
THREE_FILES = (
    "LICENSE",
    "build/three.module.min.js",
    "examples/jsm/loaders/GLTFLoader.js",
    "examples/jsm/utils/BufferGeometryUtils.js",
    "examples/jsm/controls/OrbitControls.js",
)
#: The page's own files (static/), copied as they are.
PAGE_FILES = ("index.html", "viewer.css", "viewer.js")


def static_folder() -> Path:
    """The package's static/ folder (the page and three/)."""
    return Path(str(resources.files("probeopt.view") / "static"))


def three_folder() -> Path:
    """static/three/: the vendored three.js, under its npm package paths."""
    return static_folder() / "three"
