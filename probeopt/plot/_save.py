"""Saving figures atomically."""

import os
import pathlib

from matplotlib.figure import Figure

from .._atomic import atomic_path


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = 150) -> None:
    """Write ``fig`` to ``path`` (format from the suffix) atomically."""
    path = pathlib.Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".").lower() or "png")
