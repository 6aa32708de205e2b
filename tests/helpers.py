"""Shared test helpers: tolerances (in one place, each with its reason), tree comparison,
finite-difference checks, trace counting."""

import contextlib
import json
import struct

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

# Tolerances. Each entry says why it is what it is.
TOL = {
    # scipy's SphericalVoronoi areas vs ours: both closed forms in float64; the issue asks 1e-10.
    "solid_angle_vs_scipy": 1e-10,
    # Closed-form cosine integrals vs brute-force quadrature with ~4e6 Fibonacci points: the
    # quadrature's error at cell boundaries is O(N^-1/2 * perimeter) ~ 1e-4 sr in the worst cell.
    "cosine_vs_quadrature": 2e-3,
    # Central differences in float64 with h = 1e-6: truncation O(h^2) and rounding O(eps/h) ~ 1e-10;
    # relative tolerance leaves room for curvature of the closed forms.
    "grad_vs_fd_rtol": 1e-6,
    "grad_vs_fd_atol": 1e-8,
    # jit vs eager: XLA may fuse and reorder; a few ulps in float64.
    "jit_vs_eager": 1e-12,
}


def tree_allclose(x, y, *, rtol=1e-5, atol=1e-8) -> bool:
    """True when two pytrees have the same structure and allclose leaves."""
    return eqx.tree_equal(x, y, typematch=True, rtol=rtol, atol=atol) is True


def finite_difference_jvp(fn, x, v, *, h=1e-6):
    """Central-difference directional derivative of ``fn`` at ``x`` along ``v`` (float64)."""
    x = jnp.asarray(x, dtype=jnp.float64)
    v = jnp.asarray(v, dtype=jnp.float64)
    return (fn(x + h * v) - fn(x - h * v)) / (2 * h)


def check_grad_fd(fn, x, key, *, n_dirs=3, h=1e-6, rtol=None, atol=None):
    """Compare ``jax.jvp`` of scalar-or-array ``fn`` with central differences along random
    directions. Raises AssertionError with the worst discrepancy."""
    rtol = TOL["grad_vs_fd_rtol"] if rtol is None else rtol
    atol = TOL["grad_vs_fd_atol"] if atol is None else atol
    x = jnp.asarray(x, dtype=jnp.float64)
    for k in jax.random.split(key, n_dirs):
        v = jax.random.normal(k, x.shape, dtype=jnp.float64)
        _, ad = jax.jvp(fn, (x,), (v,))
        fd = finite_difference_jvp(fn, x, v, h=h)
        np.testing.assert_allclose(np.asarray(ad), np.asarray(fd), rtol=rtol, atol=atol)


def contains_origin(directions) -> bool:
    """True when the origin lies strictly inside the convex hull of ``directions``, i.e. the
    directions do not all lie in one closed hemisphere."""
    import scipy.spatial

    hull = scipy.spatial.ConvexHull(np.asarray(directions))
    return bool(np.all(hull.equations[:, -1] < -1e-9))


def random_directions(rng: np.random.Generator, k: int) -> np.ndarray:
    """``k`` uniformly random unit vectors (k, 3) that do not all lie in one hemisphere."""
    while True:
        v = rng.standard_normal((k, 3))
        v /= np.linalg.norm(v, axis=-1, keepdims=True)
        if k < 4 or contains_origin(v):
            return v


@contextlib.contextmanager
def count_traces():
    """Record every jaxpr JAX traces inside the block (one per new compiled program, including
    eager operations on new shapes): yields a list that gains one entry per trace, the traced
    function's name."""
    traces = []

    def listener(event, _, fun_name="", **kwargs):
        if "jaxpr_trace" in event:
            traces.append(fun_name)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield traces
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


# The engines' own shader formulas for irradiance from nine SH values, written out independently
# of probeopt.prt; each takes a GL-frame unit normal n = (x, y, z) (x East, y Up, z South).


#: The primitives that call back into Python from a compiled program.
_CALLBACKS = {"pure_callback", "io_callback", "debug_callback", "callback"}


def host_callbacks(fn, *args, **kwargs) -> list[str]:
    """The host-callback primitives in the program `jax.jit(fn)(*args, **kwargs)` would compile,
    found by walking its jaxpr and every sub-jaxpr (jit, cond, while, scan, custom rules). JAX
    keeps no program with one in its persistent compilation cache, so every process compiles
    it again (jax._src.compiler: "Not writing persistent cache entry ... host callbacks")."""
    found: list[str] = []

    def walk(jaxpr):
        for eqn in jaxpr.eqns:
            if eqn.primitive.name in _CALLBACKS:
                found.append(eqn.primitive.name)
            for value in eqn.params.values():
                for sub in value if isinstance(value, tuple | list) else (value,):
                    if isinstance(sub, jax.extend.core.ClosedJaxpr):
                        walk(sub.jaxpr)
                    elif isinstance(sub, jax.extend.core.Jaxpr):
                        walk(sub)

    walk(jax.make_jaxpr(fn)(*args, **kwargs).jaxpr)
    return found


def threejs_irradiance(sh, n):
    """three.js `shGetIrradianceAt` (lights_pars_begin.glsl): E(n) from LightProbe SH."""
    x, y, z = n
    r = sh[0] * 0.886227
    r = r + sh[1] * 2.0 * 0.511664 * y + sh[2] * 2.0 * 0.511664 * z + sh[3] * 2.0 * 0.511664 * x
    r = r + sh[4] * 2.0 * 0.429043 * x * y + sh[5] * 2.0 * 0.429043 * y * z
    r = r + sh[6] * (0.743125 * z * z - 0.247708) + sh[7] * 2.0 * 0.429043 * x * z
    return r + sh[8] * 0.429043 * (x * x - y * y)


def sh9_polynomial(f, n):
    """Filament `Irradiance_SphericalHarmonics` / ARCore environmental_hdr.frag: the nine
    pre-scaled values f (9, ...) against the polynomial basis at n (E/π)."""
    x, y, z = n
    return (
        f[0] + f[1] * y + f[2] * z + f[3] * x + f[4] * y * x + f[5] * y * z
        + f[6] * (3 * z * z - 1) + f[7] * z * x + f[8] * (x * x - y * y)
    )  # fmt: skip


#: The ARCore sample's pre-multipliers of its nine ambient SH values.
ARCORE_FACTORS = np.array(
    [0.282095, -0.325735, 0.325735, -0.325735, 0.273137, -0.273137, 0.078848, -0.273137, 0.136569]
)


def read_glb(path):
    """(the JSON document, accessor(i) → NumPy array) of a binary glTF file, checked."""
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    assert jtype == b"JSON"
    doc = json.loads(data[20 : 20 + jlen])
    blen, btype = struct.unpack_from("<I4s", data, 20 + jlen)
    assert btype == b"BIN\0"
    binary = data[28 + jlen : 28 + jlen + blen]

    def accessor(i):
        acc = doc["accessors"][i]
        view = doc["bufferViews"][acc["bufferView"]]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc["type"]]
        dtype = {5126: np.float32, 5125: np.uint32}[acc["componentType"]]
        raw = binary[view["byteOffset"] : view["byteOffset"] + view["byteLength"]]
        return np.frombuffer(raw, dtype=dtype).reshape(acc["count"], width)

    return doc, accessor
