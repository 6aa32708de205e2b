"""Vendor three.js into the viewer's package data (run at build time, not at import):

    python -m probeopt.view.vendor            # the pinned THREE_VERSION
    python -m probeopt.view.vendor --check    # verify the committed copy against the pin

It runs ``npm pack three@THREE_VERSION`` (the npm registry's tarball; npm verifies its
integrity), and copies the module build and the three example modules the page imports, with
three.js's MIT licence, into ``probeopt/view/static/three/`` under their package paths, so that
GLTFLoader's relative import of BufferGeometryUtils resolves as it does in the package. A
``VENDOR.json`` beside them records the version, the tarball's SHA-512 integrity and each
file's SHA-256. The page never reaches a CDN: the copy is committed and ships in the wheel.
"""

import argparse
import base64
import hashlib
import json
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from ._assets import THREE_FILES, THREE_VERSION, three_folder


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def vendor(version: str = THREE_VERSION, target: Path | None = None) -> dict:
    """Fetch three@`version` with npm and write `THREE_FILES` and VENDOR.json into `target`
    (default: the package's static/three/). Returns the VENDOR.json document."""
    target = three_folder() if target is None else Path(target)
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(
            ["npm", "pack", f"three@{version}", "--json", "--pack-destination", tmp],
            check=True,
            capture_output=True,
            text=True,
            cwd=tmp,
        )
        info = json.loads(out.stdout)[0]
        tarball = Path(tmp) / info["filename"]
        digest = base64.b64encode(hashlib.sha512(tarball.read_bytes()).digest()).decode()
        if info.get("integrity") and info["integrity"] != f"sha512-{digest}":
            raise RuntimeError(f"three@{version}: the tarball does not match npm's integrity")
        files = {}
        with tarfile.open(tarball) as archive:
            for name in THREE_FILES:
                member = archive.extractfile(f"package/{name}")
                if member is None:
                    raise RuntimeError(f"three@{version} has no {name}")
                data = member.read()
                path = target / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
                files[name] = _sha256(data)
    document = {
        "package": "three",
        "version": version,
        "source": f"npm pack three@{version} (https://registry.npmjs.org/three)",
        "integrity": f"sha512-{digest}",
        "licence": "MIT, see LICENSE",
        "files": files,
    }
    (target / "VENDOR.json").write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")
    return document


def check(target: Path | None = None) -> list[str]:
    """Problems with the vendored copy (empty when it matches VENDOR.json and the pin)."""
    target = three_folder() if target is None else Path(target)
    record = target / "VENDOR.json"
    if not record.is_file():
        return [f"{record} is missing: run python -m probeopt.view.vendor"]
    document = json.loads(record.read_text(encoding="utf-8"))
    problems = []
    if document.get("version") != THREE_VERSION:
        problems.append(f"vendored three {document.get('version')}, pinned {THREE_VERSION}")
    for name in THREE_FILES:
        path = target / name
        if not path.is_file():
            problems.append(f"{name} is missing")
        elif _sha256(path.read_bytes()) != document["files"].get(name):
            problems.append(f"{name} differs from VENDOR.json")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m probeopt.view.vendor", description=__doc__)
    parser.add_argument("--version", default=THREE_VERSION, help="three's npm version")
    parser.add_argument("--check", action="store_true", help="only verify the vendored copy")
    args = parser.parse_args(argv)
    if args.check:
        problems = check()
        for line in problems:
            sys.stderr.write(f"vendor: {line}\n")
        return 1 if problems else 0
    document = vendor(args.version)
    sys.stdout.write(f"vendored three {document['version']}: {', '.join(document['files'])}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
