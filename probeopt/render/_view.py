"""A scene seen through a camera: the ray caster and the primary hits, computed once."""

import dataclasses
import os

import numpy as np
from jaxtyping import PRNGKeyArray

from ._camera import Camera
from ._environment import Lighting
from ._gbuffer import GBuffer, background_image, trace_primary
from ._montecarlo import render_monte_carlo
from ._raycast import Tracer
from ._scene import Scene, builtin_scene, scene_from_mesh


@dataclasses.dataclass(frozen=True)
class View:
    """`scene` through `camera`: its `tracer` (Embree) and `gbuffer` (primary hits)."""

    scene: Scene
    camera: Camera
    tracer: Tracer
    gbuffer: GBuffer

    @property
    def surface(self) -> np.ndarray:
        """(H, W) bool, the pixels that see the scene (object or ground)."""
        return self.gbuffer.hit.reshape(self.camera.height, self.camera.width)


def as_scene(scene: "Scene | str | os.PathLike") -> Scene:
    """A `Scene`, a built-in name ("poles", "blob") or a mesh file path."""
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, str) and scene in ("poles", "blob"):
        return builtin_scene(scene)
    if isinstance(scene, str | os.PathLike):
        return scene_from_mesh(scene)
    raise ValueError(f"`scene` must be a Scene, 'poles', 'blob' or a mesh path, got {scene!r}")


def _size(size) -> tuple[int, int]:
    if isinstance(size, int) and not isinstance(size, bool):
        size = (size, size)
    ok = isinstance(size, tuple | list) and len(size) == 2
    ok = ok and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in size)
    if not ok:
        raise ValueError(f"`size` must be (width, height) in pixels or one int, got {size!r}")
    return int(size[0]), int(size[1])


def make_view(
    scene: "Scene | str | os.PathLike",
    *,
    size: int | tuple[int, int] = (256, 256),
    camera: Camera | None = None,
) -> View:
    """Trace the primary rays of `camera` (default: the scene's, at `size` = (W, H))."""
    scene = as_scene(scene)
    width, height = _size(size)
    camera = (scene.camera if camera is None else camera).resized(width, height)
    tracer = Tracer(scene.mesh, smooth=scene.smooth)
    return View(scene, camera, tracer, trace_primary(scene, camera, tracer))


def render_ground_truth(
    view: View,
    lighting: Lighting,
    *,
    spp: int,
    key: PRNGKeyArray,
    bounces: int = 0,
    sun_disk: bool = True,
    progress=None,
) -> np.ndarray:
    """The Monte Carlo ground truth (`probeopt.render` Monte Carlo docstring): (H, W, 3)
    linear RGB radiance, W·sr⁻¹·m⁻², the environment seen directly where pixels miss the
    scene (with the sun disk painted when `sun_disk`). Deterministic in `key`."""
    values = render_monte_carlo(
        view.gbuffer,
        view.tracer,
        lighting,
        view.scene.face_albedo,
        spp=spp,
        bounces=bounces,
        key=key,
        progress=progress,
    )
    return view.gbuffer.image(values, 0.0) + background_image(
        view.gbuffer, lighting, sun_disk=sun_disk
    )
