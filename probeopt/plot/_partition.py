"""Maps of a design's partition: the equirect map and a 3D view."""

import numpy as np
from jaxtyping import ArrayLike, Float
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..design import ProbeDesign
from ..partition import voronoi_topology, voronoi_vertices
from ._sunpath import plot_sun_path_map


def _azel_deg(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (clockwise from North, in (−180, 180]) and elevation in degrees of ENU vectors."""
    az = np.degrees(np.arctan2(v[..., 0], v[..., 1]))
    el = np.degrees(np.arcsin(np.clip(v[..., 2], -1.0, 1.0)))
    return az, el


def _arc(a: np.ndarray, b: np.ndarray, n: int = 48) -> np.ndarray:
    """Points along the shorter great-circle arc from ``a`` to ``b``."""
    angle = np.arccos(np.clip(a @ b, -1.0, 1.0))
    t = np.linspace(0.0, 1.0, n)[:, None]
    if angle < 1e-9:
        return np.repeat(a[None], n, axis=0)
    return (np.sin((1 - t) * angle) * a + np.sin(t * angle) * b) / np.sin(angle)


def cell_edges(design: ProbeDesign) -> list[np.ndarray]:
    """The Voronoi edges of ``design`` as great-circle polylines, each of shape (n, 3), ENU."""
    directions = np.asarray(design.directions, dtype=np.float64)
    topology = voronoi_topology(directions)
    vertices = np.asarray(voronoi_vertices(directions, topology))
    triangles = np.asarray(topology.triangles)
    # Two Delaunay triangles that share a side have Voronoi vertices joined by an edge.
    owner: dict[tuple[int, int], int] = {}
    edges = []
    for t, tri in enumerate(triangles):
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            key = (min(a, b), max(a, b))
            if key in owner:
                edges.append(_arc(vertices[owner[key]], vertices[t]))
            else:
                owner[key] = t
    return edges


def _plot_polyline_equirect(ax: Axes, points: np.ndarray, **kwargs) -> None:
    az, el = _azel_deg(points)
    # Break the line where it crosses the ±180° seam, so it does not streak across the map.
    breaks = np.flatnonzero(np.abs(np.diff(az)) > 180.0) + 1
    for a, e in zip(np.split(az, breaks), np.split(el, breaks), strict=True):
        ax.plot(a, e, **kwargs)


def plot_partition_map(
    design: ProbeDesign,
    *,
    ax: Axes | None = None,
    sun_path: Float[ArrayLike, "n 3"] | None = None,
    sun_times: np.ndarray | None = None,
    tz: str | None = None,
) -> Axes:
    """Draw the partition on an equirect map in the project's convention.

    The horizontal axis is azimuth in degrees, clockwise from North, from −180° (South, left
    edge) through 0° (North, centre) to 180°; East is right of centre. The vertical axis is
    elevation, zenith at the top. Cell boundaries are great-circle arcs; dots are the directions
    d_i and crosses the patch normals n_i. ``sun_path``, optional ENU unit vectors (n, 3), is drawn
    as a line; with ``sun_times``, the UTC instants of its samples (datetime64, (n,)), and ``tz``,
    their IANA zone (None: UTC), the legend says the days and clock hours of the path and the
    whole hours of its first day are marked (`probeopt.plot.sun_path_label`).
    """
    if ax is None:
        ax = Figure(figsize=(9, 4.5)).add_subplot()
    for edge in cell_edges(design):
        _plot_polyline_equirect(ax, edge, color="0.25", linewidth=0.9)
    if sun_path is not None and len(sun_path):
        plot_sun_path_map(ax, sun_path, times=sun_times, tz=tz, polyline=_plot_polyline_equirect)
    az, el = _azel_deg(np.asarray(design.directions))
    ax.scatter(az, el, s=18, color="tab:blue", zorder=3, label="directions $d_i$")
    for i, (a, e) in enumerate(zip(az, el, strict=True)):
        ax.annotate(str(i), (a, e), textcoords="offset points", xytext=(3, 3), fontsize=7)
    naz, nel = _azel_deg(np.asarray(design.normals))
    ax.scatter(naz, nel, s=22, marker="x", color="tab:red", zorder=3, label="normals $n_i$")
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_xticks([-180, -90, 0, 90, 180], ["S", "W", "N", "E", "S"])
    ax.set_yticks([-90, -45, 0, 45, 90])
    ax.set_xlabel("azimuth (clockwise from North)")
    ax.set_ylabel("elevation (°)")
    ax.set_aspect("equal")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best", fontsize=7)  # the least overlap with the cells and the path
    ax.set_title(f"{design.name}: k = {design.k}")
    return ax


def plot_partition_3d(design: ProbeDesign, *, ax: Axes | None = None) -> Axes:
    """Draw the partition on the unit sphere in 3D (x East, y North, z Up): cell boundaries,
    directions d_i (dots, numbered) and normals n_i (red arrows from the centre), with the
    East, North and zenith axes drawn as arrows (no box or ticks, which add nothing on a unit
    sphere and are clipped in a tight figure)."""
    if ax is None:
        ax = Figure(figsize=(5, 5)).add_subplot(projection="3d")
    u, v = np.mgrid[0 : 2 * np.pi : 40j, 0 : np.pi : 20j]
    ax.plot_surface(
        np.cos(u) * np.sin(v),
        np.sin(u) * np.sin(v),
        np.cos(v),
        color="0.92",
        alpha=0.35,
        linewidth=0,
    )
    for edge in cell_edges(design):
        ax.plot(*edge.T, color="0.25", linewidth=0.8)
    d = np.asarray(design.directions)
    n = np.asarray(design.normals)
    ax.scatter(*d.T, s=14, color="tab:blue", depthshade=False)
    for i, point in enumerate(d):
        ax.text(*(1.08 * point), str(i), fontsize=6, ha="center", va="center")
    ax.quiver(
        *(0.0 * n.T), *n.T, length=1.15, color="tab:red", linewidth=0.6, arrow_length_ratio=0.05
    )
    for axis, name in zip(np.eye(3), ("E", "N", "zenith"), strict=True):
        ax.quiver(*(0.0 * axis), *axis, length=1.45, color="0.35", linewidth=0.8,
                  arrow_length_ratio=0.08)  # fmt: skip
        ax.text(*(1.58 * axis), name, fontsize=7, ha="center", va="center", color="0.2")
    lim = 1.1
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_box_aspect((1, 1, 1), zoom=1.15)
    ax.set_axis_off()
    ax.set_title("on the sphere (x East, y North, z Up)", fontsize=9)
    return ax


def partition_figure(
    design: ProbeDesign,
    *,
    sun_path: Float[ArrayLike, "n 3"] | None = None,
    sun_times: np.ndarray | None = None,
    tz: str | None = None,
) -> Figure:
    """A figure with the equirect map (with ``sun_path``, ``sun_times`` and ``tz`` as in
    `plot_partition_map`) and the 3D view of ``design``'s partition."""
    # Fixed boxes instead of a layout engine: constrained layout measures a 3D axes by its
    # projected box and clipped both the map's title and the 3D view's labels.
    fig = Figure(figsize=(13, 5.0))
    map_ax = fig.add_axes((0.05, 0.11, 0.62, 0.8))
    plot_partition_map(design, ax=map_ax, sun_path=sun_path, sun_times=sun_times, tz=tz)
    plot_partition_3d(design, ax=fig.add_axes((0.68, 0.03, 0.3, 0.9), projection="3d"))
    return fig
