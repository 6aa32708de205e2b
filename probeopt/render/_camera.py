"""The pinhole camera: primary rays in the ENU world frame."""

from collections.abc import Sequence

import equinox as eqx
import numpy as np
from jaxtyping import ArrayLike, Float, Real


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    if not norm > 0:
        raise ValueError(f"`{what}` must be a non-zero vector, got {v.tolist()}")
    return v / norm


class Camera(eqx.Module):
    """A pinhole camera.

    The image plane spans the vertical field of view `fov_deg` over `height` rows; pixels are
    square. Row 0 is the top of the image and column 0 its left: the camera's right vector is
    r = f × u (f the viewing direction, u the up vector made orthogonal to f), so a camera
    looking North with up = +z has East on its right, as the equirect layout does.

    Pixel centre (row i, column j) looks along normalise(f + x r + y u) with
    x = (2 (j + 0.5)/W − 1) · tan(fov/2) · W/H and y = (1 − 2 (i + 0.5)/H) · tan(fov/2).

    **Fields:**

    - `position`: the eye, shape `(3,)`, ENU, scene units.
    - `look_at`: the point the optical axis goes through, shape `(3,)`, ENU.
    - `up`: the world direction that appears upwards in the image, shape `(3,)` (+z by default).
    - `fov_deg`: vertical field of view, degrees, in (0, 180) (static).
    - `width`, `height`: image size in pixels (static).
    """

    position: Float[np.ndarray, "3"]
    look_at: Float[np.ndarray, "3"]
    up: Float[np.ndarray, "3"]
    fov_deg: float = eqx.field(static=True)
    width: int = eqx.field(static=True)
    height: int = eqx.field(static=True)

    def __init__(
        self,
        position: Real[ArrayLike, "3"] | Sequence[float | int],
        look_at: Real[ArrayLike, "3"] | Sequence[float | int],
        *,
        up: Real[ArrayLike, "3"] | Sequence[float | int] = (0.0, 0.0, 1.0),
        fov_deg: float = 40.0,
        width: int = 256,
        height: int = 256,
    ):
        self.position = np.asarray(position, dtype=np.float64)
        self.look_at = np.asarray(look_at, dtype=np.float64)
        self.up = np.asarray(up, dtype=np.float64)
        self.fov_deg = float(fov_deg)
        self.width = width
        self.height = height

    def __check_init__(self):
        for name in ("position", "look_at", "up"):
            value = getattr(self, name)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"`{name}` must be a finite 3-vector, got {value.tolist()}")
        if not 0.0 < self.fov_deg < 180.0:
            raise ValueError(f"`fov_deg` must lie in (0, 180), got {self.fov_deg}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"`{name}` must be a positive integer, got {value!r}")
        forward = self.look_at - self.position
        if not np.linalg.norm(forward) > 0:
            raise ValueError("`look_at` must differ from `position`")
        cross = np.cross(forward / np.linalg.norm(forward), _unit(self.up, "up"))
        if not np.linalg.norm(cross) > 1e-9:
            raise ValueError(
                f"`up` {self.up.tolist()} must not be parallel to the viewing direction"
            )

    def resized(self, width: int, height: int) -> "Camera":
        """The same view at another image size (the vertical field of view is kept)."""
        return self.replace(width=width, height=height)

    def replace(
        self,
        *,
        position: Real[ArrayLike, "3"] | Sequence[float | int] | None = None,
        look_at: Real[ArrayLike, "3"] | Sequence[float | int] | None = None,
        up: Real[ArrayLike, "3"] | Sequence[float | int] | None = None,
        fov_deg: float | None = None,
        width: int | None = None,
        height: int | None = None,
    ) -> "Camera":
        """This camera with the given fields replaced (None keeps a field), checked again.

        **Raises:** `ValueError` as the constructor does (for example `look_at` = `position`).
        """
        return Camera(
            self.position if position is None else position,
            self.look_at if look_at is None else look_at,
            up=self.up if up is None else up,
            fov_deg=self.fov_deg if fov_deg is None else fov_deg,
            width=self.width if width is None else width,
            height=self.height if height is None else height,
        )

    def describe(self) -> dict:
        """The camera as JSON-ready plain values, keyed by field name: `position`, `look_at`
        and `up` as [x, y, z] (ENU: x East, y North, z Up; scene units, metres for the
        built-in scenes), `fov_deg` (vertical field of view, degrees), `width` and `height`
        (pixels). `Camera(**camera.describe())` rebuilds the camera."""
        return {
            "position": [float(v) for v in self.position],
            "look_at": [float(v) for v in self.look_at],
            "up": [float(v) for v in self.up],
            "fov_deg": self.fov_deg,
            "width": self.width,
            "height": self.height,
        }

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The camera's orthonormal (forward f, right r, up u) vectors, each `(3,)`, ENU."""
        f = _unit(self.look_at - self.position, "look_at - position")
        r = _unit(np.cross(f, _unit(self.up, "up")), "forward x up")
        return f, r, np.cross(r, f)

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Primary rays through the pixel centres.

        **Returns:** `(origins, directions)`, NumPy float64 arrays of shape `(H, W, 3)` each,
        ENU; the directions are unit vectors (see the class docstring for the mapping).
        """
        f, r, u = self.frame()
        t = np.tan(np.deg2rad(0.5 * self.fov_deg))
        aspect = self.width / self.height
        x = (2.0 * (np.arange(self.width) + 0.5) / self.width - 1.0) * t * aspect
        y = (1.0 - 2.0 * (np.arange(self.height) + 0.5) / self.height) * t
        d = f + x[None, :, None] * r + y[:, None, None] * u
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        origins = np.broadcast_to(self.position, d.shape).copy()
        return origins, d
