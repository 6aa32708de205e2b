"""`HDRIPrior`: the user's own HDR environment maps (files or folders of .hdr / .exr)."""

import hashlib
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Literal, get_args

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int, PRNGKeyArray

from ...sphere import SphereGrid, equirect_directions, equirect_solid_angles
from .._checks import Number, check_bool, check_int, check_number
from ..images import (
    LUMA,
    ClampedNegativesWarning,
    Convention,
    EnvMap,
    check_convention,
    load_envmap,
)
from ._augment import DEFAULT_AUGMENTATION, Augmentation
from ._common import (
    SAMPLE_CHUNK,
    check_count,
    check_grid,
    check_keys,
    sample_in_chunks,
    sample_keys,
    yaw_matrix,
)
from ._prior import AbstractPrior, EnvironmentBatch, Split, split_key

_SCANNED = (".hdr", ".exr")
_SUN_PIXELS = 16

#: What a map's pixel values are: "relative" (any scale: photographs and most downloaded maps)
#: or "absolute" (calibrated radiance in W/(m²·sr), so suns are in W/m²).
HDRIUnits = Literal["relative", "absolute"]
HDRI_UNITS: tuple[str, ...] = get_args(HDRIUnits)


def _read_map(path: str, convention: str) -> tuple[np.ndarray, tuple[int, float, float] | None]:
    """The map's radiance in probeopt's layout (`load_envmap`) and, when reading clamped small
    negatives, their (count, min, max); the reader's warnings are passed on."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        image = np.asarray(load_envmap(path, convention=convention).radiance)
    clamped = None
    for w in caught:
        if isinstance(w.message, ClampedNegativesWarning):
            clamped = (w.message.count, w.message.minimum, w.message.maximum)
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return image, clamped


def find_hdr_files(paths: str | os.PathLike | Sequence[str | os.PathLike]) -> tuple[str, ...]:
    """Resolve files and folders to a sorted tuple of absolute file paths.

    Folders contribute their `.hdr` and `.exr` files (suffix case-insensitive, not recursive);
    files are taken as given (any suffix `load_envmap` reads). Raises `ValueError` naming a
    missing path or a folder without HDR files."""
    items = [paths] if isinstance(paths, str | os.PathLike) else list(paths)
    if not items:
        raise ValueError("`paths` must name at least one .hdr/.exr file or folder, got []")
    found: set[str] = set()
    for item in items:
        path = Path(item).expanduser()
        if path.is_dir():
            hits = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in _SCANNED]
            if not hits:
                raise ValueError(f"folder {str(path)!r} holds no .hdr or .exr files")
            found.update(str(p.resolve()) for p in hits)
        elif path.is_file():
            found.add(str(path.resolve()))
        else:
            raise ValueError(f"{str(path)!r} is neither a file nor a folder")
    return tuple(sorted(found))


def _ranked(files: Sequence[str], among: Sequence[int]) -> list[int]:
    """`among` ordered by the SHA-256 of each file's name (then its path): a rank that depends
    on the name only, so adding files seldom moves old ones."""
    return sorted(
        among, key=lambda i: (hashlib.sha256(Path(files[i]).name.encode()).hexdigest(), files[i])
    )


def split_files(
    files: Sequence[str],
    test_fraction: Number = 0.25,
    *,
    test_files: int | Sequence[str] | None = None,
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(train, test) indices into `files`.

    With `test_files` None, the files ranked first by the SHA-256 of their name (then the
    path) are the test split: round(test_fraction · F) of them, at least 1 and at most F − 1
    when `test_fraction` > 0, none when it is 0 (train on every file). An int `test_files`
    holds out that many files of the same ranking (0 … F − 1); a list of names holds out
    those files (each a file's name, e.g. "park.exr", or its path). A single file with
    `test_fraction` > 0 and no `test_files` serves both splits.

    **Raises:** `ValueError` quoting `test_fraction` or `test_files` when they are out of
    range, name no file, or leave no training file.
    """
    n = len(files)
    everything = range(n)
    if test_files is None:
        fraction = check_number("test_fraction", test_fraction, 0.0, 1.0)
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"`test_fraction` must lie in [0, 1), got {test_fraction!r}")
        if fraction == 0.0:
            return tuple(everything), ()
        if n == 1:
            return (0,), (0,)
        count = min(n - 1, max(1, round(fraction * n)))
        test = set(_ranked(files, everything)[:count])
    elif isinstance(test_files, int) and not isinstance(test_files, bool):
        if not 0 <= test_files < n:
            raise ValueError(
                f"`test_files` must be a count in [0, {n - 1}] (at least one training file of "
                f"{n}), got {test_files!r}"
            )
        test = set(_ranked(files, everything)[:test_files])
    elif isinstance(test_files, Sequence) and not isinstance(test_files, str):
        test = set()
        for name in test_files:
            hits = [i for i, f in enumerate(files) if name in (f, Path(f).name)]
            if not isinstance(name, str) or not hits:
                known = ", ".join(Path(f).name for f in files)
                raise ValueError(f"`test_files`: no file named {name!r} among {known}")
            test.update(hits)
        if len(test) == n:
            raise ValueError(
                f"`test_files` holds out all {n} files; at least one must remain for training"
            )
    else:
        raise ValueError(
            f"`test_files` must be a count or a list of file names, got {test_files!r}"
        )
    return tuple(i for i in everything if i not in test), tuple(sorted(test))


def file_folds(files: Sequence[str], train: Sequence[int], n: int) -> tuple[tuple[int, ...], ...]:
    """`train` cut into `n` folds of files (2 <= n <= len(train)): ranked as in
    `split_files`, fold j takes ranks j, j + n, j + 2n, …, so fold sizes differ by one."""
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= len(train):
        raise ValueError(
            f"`folds` must be an integer in [2, {len(train)}] (the training files), got {n!r}"
        )
    ranked = _ranked(files, train)
    return tuple(tuple(sorted(ranked[j::n])) for j in range(n))


def regrid_equirect(image: np.ndarray, height: int) -> np.ndarray:
    """Box-filter an equirect image `(H, 2H, 3)` to `(height, 2·height, 3)`, exactly.

    Pixels are constant-radiance cells, so the integral over a target pixel [az0, az1] ×
    [el0, el1] is read off the cumulative integrals along azimuth and along sin(el) (pixel
    solid angle = Δaz · Δsin el), each piecewise linear: every target pixel gets the
    solid-angle weighted mean of the source area it covers, and ∫ L dω is kept to rounding.
    """
    src = np.asarray(image, dtype=np.float64)
    h, w = src.shape[:2]
    if h == height:
        return src

    def resample_axis(values: np.ndarray, edges: np.ndarray, targets: np.ndarray, axis: int):
        widths = np.diff(edges)
        shape = [1] * values.ndim
        shape[axis] = -1
        cum = np.cumsum(values * widths.reshape(shape), axis=axis)
        cum = np.concatenate([np.zeros_like(np.take(cum, [0], axis=axis)), cum], axis=axis)
        pos = np.interp(targets, edges, np.arange(edges.size))
        i = np.clip(np.floor(pos).astype(int), 0, edges.size - 2)
        f = (pos - i).reshape(shape)
        at = np.take(cum, i, axis=axis) * (1 - f) + np.take(cum, i + 1, axis=axis) * f
        return np.diff(at, axis=axis) / np.diff(targets).reshape(shape)

    # Azimuth edges increase along columns; sin(el) edges are negated so they increase too.
    az = lambda n: 2.0 * np.pi * np.arange(n + 1) / n
    mu = lambda n: -np.cos(np.pi * np.arange(n + 1) / n)
    out = resample_axis(src, az(w), az(2 * height), axis=1)
    return resample_axis(out, mu(h), mu(height), axis=0)


def extract_sun(
    image: np.ndarray,
    *,
    threshold: Number = 0.1,
    max_solid_angle_sr: Number = 1e-3,
    min_contrast: Number = 100.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Find a sun in an equirect image and split it off as an analytic sun.

    The sun is the set of pixels with luminance Y >= `threshold` · Y_max within a few
    sun radii of the brightest pixel, kept only if it is compact (solid angle <=
    max(`max_solid_angle_sr`, 16 pixels of the peak's row), since a coarse map blurs the
    0.53° disk over a few pixels) and bright (Y_max >= `min_contrast` × the mean
    luminance over the sphere). Around its centroid c, every pixel within the core's radius
    plus 1.5 pixels gives up its excess over the mean radiance L_b of a ring just outside:
    ΔL = max(L − L_b, 0). The sun is E_sun = Σ ΔΩ ΔL (W/m² per channel) in the direction of
    the luminance-weighted centroid of ΔL, and the image keeps L − ΔL, so the image integral
    plus E_sun equals the original integral.

    **Returns:** `(image without the sun (H, W, 3), direction (3,) ENU, E_sun (3,))`, or None
    when the image has no such sun.
    """
    img = np.asarray(image, dtype=np.float64)
    h = img.shape[0]
    omega = np.asarray(equirect_solid_angles(h))
    dirs = np.asarray(equirect_directions(h))
    lum = img @ np.asarray(LUMA)
    peak_at = np.unravel_index(int(np.argmax(lum)), lum.shape)
    peak = lum[peak_at]
    mean = float(np.sum(omega * lum) / (4.0 * np.pi))
    if not peak > 0 or peak < min_contrast * mean:
        return None
    pixel = np.pi / h
    # On coarse maps a sun is blurred over a few pixels: allow _SUN_PIXELS of the peak's row.
    limit = max(max_solid_angle_sr, _SUN_PIXELS * omega[peak_at[0], 0])
    search = 2.0 * np.sqrt(limit / np.pi) + 2.0 * pixel
    angle = np.arccos(np.clip(dirs @ dirs[peak_at], -1.0, 1.0))
    core = (lum >= threshold * peak) & (angle <= search)
    if omega[core].sum() > limit:
        return None
    centre = np.sum((omega * lum)[core][:, None] * dirs[core], axis=0)
    centre /= np.linalg.norm(centre)
    angle = np.arccos(np.clip(dirs @ centre, -1.0, 1.0))
    radius = angle[core].max() + 1.5 * pixel
    region = angle <= radius
    ring = (angle > radius) & (angle <= radius + 3.0 * pixel)
    background = np.sum(omega[ring][:, None] * img[ring], axis=0) / omega[ring].sum()
    excess = np.where(region[..., None], np.maximum(img - background, 0.0), 0.0)
    irradiance = np.tensordot(omega, excess, axes=2)
    weight = omega * (excess @ np.asarray(LUMA))
    direction = np.sum(weight[..., None] * dirs, axis=(0, 1))
    return img - excess, direction / np.linalg.norm(direction), irradiance


# `HDRIPrior.__init__` has an `extract_sun` flag that shadows the function's name.
_extract_sun = extract_sun


class HDRIPrior(AbstractPrior):
    """Environments from the user's HDR maps, split into train and test by file.

    Each sample picks a file of its split uniformly and, with `random_yaw`, a yaw δ uniform
    over the map's columns (δ = 360° k / W, k uniform in 0…W − 1 at `resolution`: an exact
    column roll, so no interpolation blur); the map turned by δ (azimuth + δ) is resampled onto
    the grid by `EnvMap.resample` (each pixel to its nearest node, integral kept exactly).
    Training samples (split "train") are also augmented by `augmentation` (a small tilt, an
    exposure and a white balance; `Augmentation`), so that a design does not fit the files'
    exact horizons and colours; test samples are the files as they are, turned by the yaw only.

    The split is by file (`split_files`): `test_files` (a count, or names) or `test_fraction`
    of them are held out, ranked by the SHA-256 of their names; `test_fraction=0` trains on
    every file, and then there is no held-out file (`has_test_files` is False and sampling the
    "test" split raises). `folds(n)` cuts the training files into n folds for validation by
    file (`HDRIFold`), which `probeopt.optimize.design` uses to choose its winner.

    Maps are read once here (`load_envmap` with `convention`), optionally stripped of a sun
    (`extract_sun`, on the full-resolution map), then box-filtered to `resolution` rows
    (`regrid_equirect`). Grids much finer than the working maps (more than about
    resolution² / 4 nodes) leave nodes without pixels, which then take a bilinear lookup.
    Radiance is in the files' units: `units` "relative" (the default: any scale) unless they
    are declared "absolute" (W/(m²·sr)). Small negatives that lossy files carry are read as 0
    (`probeopt.lighting.images.NEGATIVE_TOLERANCE`), with a warning, and `describe()` lists
    them under "clamped".
    """

    paths: tuple[str, ...] = eqx.field(static=True)
    train_files: tuple[int, ...] = eqx.field(static=True)
    test_files: tuple[int, ...] = eqx.field(static=True)
    random_yaw: bool = eqx.field(static=True)
    augmentation: Augmentation
    convention: str = eqx.field(static=True)
    test_fraction: float = eqx.field(static=True)
    extract_sun: bool = eqx.field(static=True)
    sun_threshold: float = eqx.field(static=True)
    sun_max_solid_angle_sr: float = eqx.field(static=True)
    sun_min_contrast: float = eqx.field(static=True)
    resolution: int = eqx.field(static=True)
    units: str = eqx.field(static=True)
    clamped: tuple[tuple[int, int, float, float], ...] = eqx.field(static=True)
    maps: Float[Array, "f h w 3"]
    sun_directions: Float[Array, "f 3"]
    sun_irradiances: Float[Array, "f 3"]

    def __init__(
        self,
        paths: str | os.PathLike | Sequence[str | os.PathLike],
        *,
        random_yaw: bool = True,
        augmentation: Augmentation | None = DEFAULT_AUGMENTATION,
        convention: Convention = "probeopt",
        test_fraction: Number = 0.25,
        test_files: int | Sequence[str] | None = None,
        extract_sun: bool = True,
        sun_threshold: Number = 0.1,
        sun_max_solid_angle_sr: Number = 1e-3,
        sun_min_contrast: Number = 100.0,
        resolution: int = 128,
        units: HDRIUnits = "relative",
    ):
        """**Arguments:**

        - `paths`: a file or folder, or a list of them (folders: their .hdr/.exr files).
        - `random_yaw`: turn each sample about Up by a random multiple of 360°/(2·resolution).
        - `augmentation`: how training samples are varied (`Augmentation()`: tilts up to 3°,
          exposure σ 0.3, white balance σ 0.05); None for none.
        - `convention`: the maps' lat-long layout (see `probeopt.lighting.images.to_probeopt`).
        - `test_fraction`: share of the files held out for the test split, in [0, 1); 0
          trains on every file.
        - `test_files`: instead of `test_fraction`, the number of files held out (0 … F − 1)
          or the held-out files' names (see `split_files`).
        - `extract_sun`: split a compact bright sun off each map as an analytic sun.
        - `sun_threshold`, `sun_max_solid_angle_sr`, `sun_min_contrast`: see `extract_sun`.
        - `resolution`: rows of the working maps (even, >= 8).
        - `units`: "relative" (the maps' scale is arbitrary) or "absolute" (calibrated
          radiance, W/(m²·sr)); recorded in `describe()` and shown by the sample pictures.

        **Raises:** `ValueError` naming a missing path, an empty folder or a bad split, and
        `HDRFileError` (a `ValueError`) naming a file that cannot be read.
        """
        self.paths = find_hdr_files(paths)
        self.test_fraction = check_number("test_fraction", test_fraction, 0.0, 1.0)
        self.train_files, self.test_files = split_files(
            self.paths, test_fraction, test_files=test_files
        )
        self.random_yaw = check_bool("random_yaw", random_yaw)
        if augmentation is None:
            augmentation = Augmentation.none()
        if not isinstance(augmentation, Augmentation):
            raise ValueError(
                f"`augmentation` must be an Augmentation or None, got {augmentation!r}"
            )
        self.augmentation = augmentation
        self.convention = check_convention(convention)
        self.extract_sun = check_bool("extract_sun", extract_sun)
        self.sun_threshold = check_number("sun_threshold", sun_threshold, 1e-6, 1.0)
        self.sun_max_solid_angle_sr = check_number(
            "sun_max_solid_angle_sr", sun_max_solid_angle_sr, 0.0, 0.5
        )
        self.sun_min_contrast = check_number("sun_min_contrast", sun_min_contrast, 1.0, 1e12)
        self.resolution = check_int("resolution", resolution, 8)
        if self.resolution % 2:
            raise ValueError(f"`resolution` must be even, got {resolution!r}")
        if units not in HDRI_UNITS:
            raise ValueError(f"`units` must be one of {HDRI_UNITS}, got {units!r}")
        self.units = units
        maps, suns, clamped = [], [], []
        for i, path in enumerate(self.paths):
            image, clamp = _read_map(path, self.convention)
            if clamp is not None:
                clamped.append((i, *clamp))
            found = None
            if self.extract_sun:
                found = _extract_sun(
                    image,
                    threshold=self.sun_threshold,
                    max_solid_angle_sr=self.sun_max_solid_angle_sr,
                    min_contrast=self.sun_min_contrast,
                )
            if found is None:
                suns.append((np.array([0.0, 0.0, 1.0]), np.zeros(3)))
            else:
                image, direction, irradiance = found
                suns.append((direction, irradiance))
            maps.append(np.maximum(regrid_equirect(image, self.resolution), 0.0))
        self.clamped = tuple(clamped)
        self.maps = jnp.asarray(np.stack(maps), dtype=jnp.float32)
        self.sun_directions = jnp.asarray(np.stack([s[0] for s in suns]))
        self.sun_irradiances = jnp.asarray(np.stack([s[1] for s in suns]))

    @property
    def has_test_files(self) -> bool:
        """Whether any file is held out (False with `test_fraction=0` or `test_files=0`)."""
        return bool(self.test_files)

    def files(self, split: Split = "train") -> tuple[str, ...]:
        """The files of `split`."""
        split_key(jax.random.key(0), split)  # validates `split`
        return tuple(
            self.paths[i] for i in (self.train_files if split == "train" else self.test_files)
        )

    def folds(self, n: int) -> tuple["HDRIFold", ...]:
        """The training files cut into `n` folds (`file_folds`, 2 <= n <= training files):
        fold j trains on the other folds' files and validates on its own."""
        parts = file_folds(self.paths, self.train_files, n)
        return tuple(
            HDRIFold(self, tuple(i for i in self.train_files if i not in part), part, index=j)
            for j, part in enumerate(parts)
        )

    def sample(
        self, key: PRNGKeyArray, n: int, grid: SphereGrid, *, split: Split = "train"
    ) -> EnvironmentBatch:
        """Draw `n` environments of `split`'s files onto `grid` (radiance `(n, m, 3)` in the
        files' units; the extracted sun, if any, as direction and normal irradiance); training
        samples are augmented. Raises `ValueError` for the "test" split without test files."""
        return _draw(self, self.train_files, self.test_files, key, n, grid, split)

    def describe(self) -> dict:
        """The prior as JSON: `kind` "hdri", the resolved files, options (with `units`) and the
        split, the extracted suns, and `clamped`: per file whose small negatives were read as 0,
        their `count`, `min` and the map's `max` (in the file's layout and units)."""
        shared = self.train_files == self.test_files
        suns = [
            {"file": self.paths[i], "direction": d.tolist(), "irradiance": e.tolist()}
            for i, (d, e) in enumerate(
                zip(np.asarray(self.sun_directions), np.asarray(self.sun_irradiances), strict=True)
            )
            if e.any()
        ]
        if shared:
            note = "a single file: the train and test splits share it"
        elif not self.test_files:
            note = f"all {len(self.train_files)} files train; no file is held out"
        else:
            note = f"{len(self.train_files)} train and {len(self.test_files)} test files"
        return {
            "kind": "hdri",
            "paths": list(self.paths),
            "random_yaw": self.random_yaw,
            "augmentation": self.augmentation.describe(),
            "convention": self.convention,
            "test_fraction": self.test_fraction,
            "extract_sun": self.extract_sun,
            "sun_threshold": self.sun_threshold,
            "sun_max_solid_angle_sr": self.sun_max_solid_angle_sr,
            "sun_min_contrast": self.sun_min_contrast,
            "resolution": self.resolution,
            "units": self.units,
            "train_files": list(self.files("train")),
            "test_files": list(self.files("test")),
            "suns": suns,
            "clamped": [
                {"file": self.paths[i], "count": n, "min": lo, "max": hi}
                for i, n, lo, hi in self.clamped
            ],
            "note": note,
        }

    @classmethod
    def from_json(cls, obj: dict) -> "HDRIPrior":
        """Rebuild the prior from `describe()`'s output (the files are read again; the
        recorded test files are held out again)."""
        args = {
            "random_yaw",
            "convention",
            "test_fraction",
            "extract_sun",
            "sun_threshold",
            "sun_max_solid_angle_sr",
            "sun_min_contrast",
            "resolution",
            "units",
        }
        known = args | {"paths", "augmentation", "train_files", "test_files", "suns", "clamped"}
        check_keys("hdri", obj, known | {"note"})
        if "paths" not in obj:
            raise ValueError("an 'hdri' prior needs 'paths'")
        given = {k: obj[k] for k in args if k in obj}
        if "augmentation" in obj:
            given["augmentation"] = Augmentation(**obj["augmentation"])
        test = obj.get("test_files")
        if test is not None and set(test) != set(obj.get("train_files") or ()):
            given["test_files"] = list(test)
        return cls(obj["paths"], **given)


class HDRIFold(AbstractPrior):
    """One fold of an `HDRIPrior`'s training files: split "train" draws (augmented) from
    `train_files`, split "test" from the fold's own `validation_files`, as the prior does.
    Made by `HDRIPrior.folds`; `describe()` is the prior's with the fold's files."""

    prior: HDRIPrior
    train_files: tuple[int, ...] = eqx.field(static=True)
    validation_files: tuple[int, ...] = eqx.field(static=True)
    index: int = eqx.field(static=True)

    def __init__(
        self,
        prior: HDRIPrior,
        train_files: tuple[int, ...],
        validation_files: tuple[int, ...],
        *,
        index: int = 0,
    ):
        if not train_files or not validation_files or set(train_files) & set(validation_files):
            raise ValueError(
                "an HDRIFold needs disjoint, non-empty training and validation files, got "
                f"{train_files} and {validation_files}"
            )
        self.prior = prior
        self.train_files = tuple(train_files)
        self.validation_files = tuple(validation_files)
        self.index = int(index)

    def sample(
        self, key: PRNGKeyArray, n: int, grid: SphereGrid, *, split: Split = "train"
    ) -> EnvironmentBatch:
        """`n` environments of the fold's training files ("train", augmented) or of its
        validation files ("test")."""
        return _draw(self.prior, self.train_files, self.validation_files, key, n, grid, split)

    def describe(self) -> dict:
        """The prior's description with the fold's files."""
        paths = self.prior.paths
        return {
            **self.prior.describe(),
            "fold": self.index,
            "fold_train_files": [paths[i] for i in self.train_files],
            "fold_validation_files": [paths[i] for i in self.validation_files],
        }


def _draw(prior, train, test, key, n, grid, split) -> EnvironmentBatch:
    key = split_key(key, split)
    files = train if split == "train" else test
    if not files:
        raise ValueError(
            "the HDRI prior holds out no file (test_fraction=0 or test_files=0): it has no "
            "'test' split to sample"
        )
    augmentation = prior.augmentation if split == "train" else Augmentation.none()
    files, grid = jnp.asarray(files), check_grid(grid)
    return sample_in_chunks(
        lambda start: _sample(
            prior.maps,
            prior.sun_directions,
            prior.sun_irradiances,
            files,
            prior.random_yaw,
            augmentation,
            key,
            start,
            grid,
        ),
        check_count(n),
    )


# Only arrays, the yaw flag and the augmentation reach the compiled sampler: priors over the
# same number of maps share one compilation whatever their files, splits and batch sizes
# (`SAMPLE_CHUNK` environments from a traced `start` per call).
@eqx.filter_jit
def _sample(
    maps: Float[Array, "f h w 3"],
    sun_directions: Float[Array, "f 3"],
    sun_irradiances: Float[Array, "f 3"],
    files: Int[Array, " s"],
    random_yaw: bool,
    augmentation: Augmentation,
    key: PRNGKeyArray,
    start: Int[Array, ""],
    grid: SphereGrid,
) -> EnvironmentBatch:
    keys = sample_keys(key, SAMPLE_CHUNK, start)
    width = maps.shape[2]

    def pick(k):
        i = files[jax.random.randint(jax.random.fold_in(k, 0), (), 0, files.shape[0])]
        shift = jnp.zeros((), int)
        if random_yaw:
            shift = jax.random.randint(jax.random.fold_in(k, 1), (), 0, width)
        rotation, gain = augmentation.draw(jax.random.fold_in(k, 2))
        return i, shift, rotation, gain

    index, shift, rotation, gain = jax.vmap(pick)(keys)

    def one(i, s, r):
        # Rolling by k columns adds 360° k / W to every azimuth (EnvMap.rotate_yaw), exactly;
        # a tilt resamples the pixels bilinearly, so it runs only when asked for.
        env = EnvMap(jnp.roll(maps[i], s, axis=1))
        # `r` is a rotation by construction (`Augmentation.draw`): no run-time check.
        return (env.rotate(r, checked=False) if augmentation.tilts else env).resample(grid)

    # vmap keeps the pixel-to-node assignment of `resample` unbatched: computed once.
    radiance = jax.vmap(one)(index, shift, rotation)
    radiance = radiance * gain[:, None, :].astype(radiance.dtype)
    delta = shift.astype(sun_directions.dtype) * (2.0 * jnp.pi / width)
    direction = jax.vmap(lambda i, d, r: r @ (yaw_matrix(d) @ sun_directions[i]))(
        index, delta, rotation.astype(sun_directions.dtype)
    )
    return EnvironmentBatch(
        radiance, direction, sun_irradiances[index] * gain.astype(sun_irradiances.dtype)
    )
