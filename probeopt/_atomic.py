"""Atomic file output: write to a temporary file beside the target, then rename over it.

A reader never sees a half-written file, and an error while writing leaves the target untouched.
"""

import contextlib
import os
import pathlib
import shutil
import tempfile
from collections.abc import Iterator

#: The temporary files and staging folders being written now: what `remove_staging` removes
#: when a program must stop at once (the command line on Ctrl-C during a long computation).
_STAGING: set[pathlib.Path] = set()


def remove_staging() -> None:
    """Remove every temporary file and staging folder still being written (targets untouched)."""
    for path in list(_STAGING):
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
        _STAGING.discard(path)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str | None = None) -> Iterator[pathlib.Path]:
    """Yield a temporary path in the target's folder; on success rename it to ``path``.

    ``suffix`` defaults to the target's own suffix, so libraries that pick the format from the
    file name (OpenCV, trimesh) write the right one.
    """
    path = pathlib.Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"output folder {str(path.parent)!r} does not exist")
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix if suffix is None else suffix
    )
    os.close(fd)
    tmp_path = pathlib.Path(tmp)
    _STAGING.add(tmp_path)
    try:
        yield tmp_path
        # mkstemp makes the file private (0600); give it the permissions of a normal new file.
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)
        _STAGING.discard(tmp_path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    write_bytes(path, text.encode("utf-8"))


def check_output_folder(path: str | os.PathLike, *, force: bool = False) -> None:
    """Refuse (`FileExistsError`) an existing ``path`` that is a file or a non-empty folder,
    unless ``force``: the check `atomic_folder` makes, for callers to make before long work."""
    path = pathlib.Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())) and not force:
        raise FileExistsError(
            f"output folder {str(path)!r} exists and is not empty (`force=True` replaces it)"
        )


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike, *, force: bool = False) -> Iterator[pathlib.Path]:
    """Yield an empty staging folder beside ``path``; on success it replaces ``path`` whole.

    A non-empty existing ``path`` is refused with `FileExistsError` unless ``force``. On error
    the staging folder is removed and ``path`` is left as it was.
    """
    path = pathlib.Path(path)
    check_output_folder(path, force=force)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = pathlib.Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    _STAGING.add(staging)
    try:
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes it private
        yield staging
        if path.exists():
            old = pathlib.Path(tempfile.mkdtemp(prefix=f".{path.name}.old.", dir=path.parent))
            os.replace(path, old / path.name)
            os.replace(staging, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        _STAGING.discard(staging)
