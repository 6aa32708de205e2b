"""Transport on disk: NPZ arrays, and glTF 2.0 (.glb) with the transport as vertex attributes."""

import json
import os
import struct
from pathlib import Path
from typing import Literal

import jax.numpy as jnp
import numpy as np

from .._atomic import write_bytes
from ._lookup import enu_to_gl
from ._transport import Transport

TRANSPORT_SCHEMA = "probeopt.transport/1"
#: The axes of a glTF file's POSITION and NORMAL (`save_transport_gltf`'s `up`), as recorded in
#: ``extras.probeopt.frame``.
GLTF_FRAMES = {
    "z": "ENU z-up: x East, y North, z Up (the mesh's own axes)",
    "y": "glTF y-up: x East, y Up, z South (probeopt.prt.enu_to_gl, heading 0)",
}


def atomic_write_bytes(path: "str | os.PathLike[str]", data: bytes) -> Path:
    """Write ``data`` to ``path`` (its folder created if needed) with the one atomic writer,
    `probeopt._atomic.write_bytes` (a temporary file renamed over it, mode 0o666 & ~umask)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes(path, data)
    return path


def _npz_bytes(**arrays) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def save_transport_npz(transport: Transport, path: "str | os.PathLike[str]", *, basis=None) -> Path:
    """Write ``transport`` to ``path`` (.npz, atomically): `points` (v, 3), `normals` (v, 3),
    `bounces` (b, v, m) float64, and `meta`, a JSON string with the schema
    ``probeopt.transport/1`` and, when given, ``basis.describe()``."""
    meta = {"schema": TRANSPORT_SCHEMA, "basis": None if basis is None else basis.describe()}
    data = _npz_bytes(
        points=np.asarray(transport.points, dtype=np.float64),
        normals=np.asarray(transport.normals, dtype=np.float64),
        bounces=np.asarray(transport.bounces, dtype=np.float64),
        meta=np.array(json.dumps(meta)),
    )
    return atomic_write_bytes(path, data)


def load_transport_npz(path: "str | os.PathLike[str]") -> Transport:
    """Read a `Transport` written by `save_transport_npz`."""
    with np.load(Path(path)) as f:
        meta = json.loads(str(f["meta"]))
        if meta.get("schema") != TRANSPORT_SCHEMA:
            raise ValueError(f"{str(path)!r} is not a {TRANSPORT_SCHEMA} file")
        return Transport(
            jnp.asarray(f["points"]), jnp.asarray(f["normals"]), jnp.asarray(f["bounces"])
        )


def packed_transport(transport: Transport, scene_albedo: float = 0.0) -> np.ndarray:
    """T_m(x) = Σ_j ρ_s^j t_{j,m}(x), zero-padded to a multiple of 4: (v, 4⌈m/4⌉) float32.
    Attribute ``_PROBE_T{q}`` holds T_{4q..4q+3}, so a shader computes L_o = ρ Σ_m T_m c_m."""
    b = np.asarray(transport.bounces, dtype=np.float64)
    weights = float(scene_albedo) ** np.arange(b.shape[0])
    total = np.tensordot(weights, b, axes=1)
    m = total.shape[1]
    out = np.zeros((total.shape[0], 4 * ((m + 3) // 4)), dtype=np.float32)
    out[:, :m] = total
    return out


def save_transport_gltf(
    mesh,
    transport: Transport,
    path: "str | os.PathLike[str]",
    *,
    scene_albedo: float = 0.0,
    basis=None,
    up: Literal["z", "y"] = "z",
) -> Path:
    """Write ``mesh`` as a binary glTF 2.0 file (.glb) with the transport as custom vertex
    attributes, so a viewer shades it with captured coefficients c (m,):

        L_o(x) = ρ Σ_m T_m(x) c_m,   T_m = Σ_j ρ_s^j t_{j,m}  (ρ_s = ``scene_albedo``).

    Packing: ``_PROBE_T0`` … ``_PROBE_T{q−1}``, q = ⌈m/4⌉, are VEC4 FLOAT accessors; component
    c of ``_PROBE_Tq`` is T_{4q+c} (zero past m); three.js's GLTFLoader names them
    ``_probe_t{q}``, as the GLSL snippet declares them. POSITION (the mesh's units), NORMAL and
    uint32 indices complete the primitive; ``meshes[0].extras.probeopt`` records m, q, ρ_s, the
    basis and the ``frame`` of POSITION and NORMAL (`GLTF_FRAMES`):

    - ``up="z"``: the mesh's ENU axes as stored (glTF's y-up is *not* applied: a y-up engine
      shows the mesh on its side);
    - ``up="y"``: glTF's own y-up axes, x East, y Up, z South (p' = R p with R =
      `probeopt.prt.enu_to_gl` at heading 0, the frame of the engines' SH in tables.json and
      the lighting file), so a y-up engine (three.js) shows it standing. The transport values
      do not change with the axes.

    **Raises:** `ValueError` when the transport is not per vertex of ``mesh``, or for another
    ``up``.
    """
    if up not in GLTF_FRAMES:
        raise ValueError(f"`up` must be one of {tuple(GLTF_FRAMES)}, got {up!r}")
    rotation = np.eye(3) if up == "z" else enu_to_gl(0.0)
    vertices = (np.asarray(mesh.vertices, dtype=np.float64) @ rotation.T).astype(np.float32)
    v = vertices.shape[0]
    if transport.points.shape[0] != v:
        raise ValueError(
            f"`transport` has {transport.points.shape[0]} points but `mesh` has {v} vertices: "
            "glTF attributes are per vertex"
        )
    packed = packed_transport(transport, scene_albedo)
    normals = (np.asarray(transport.normals, dtype=np.float64) @ rotation.T).astype(np.float32)
    indices = np.asarray(mesh.faces, dtype=np.uint32).ravel()
    blobs, views, accessors = [], [], []
    offset = 0

    def add(array: np.ndarray, kind: str, component: int, target: int, minmax: bool = False):
        nonlocal offset
        raw = np.ascontiguousarray(array).tobytes()
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(raw), "target": target})
        blobs.append(raw + b"\0" * (-len(raw) % 4))
        offset += len(blobs[-1])
        acc = {
            "bufferView": len(views) - 1,
            "componentType": component,
            "count": int(array.shape[0]) if kind != "SCALAR" else int(array.size),
            "type": kind,
        }
        if minmax:
            acc["min"] = array.min(axis=0).astype(float).tolist()
            acc["max"] = array.max(axis=0).astype(float).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    float_, uint = 5126, 5125
    attributes = {
        "POSITION": add(vertices, "VEC3", float_, 34962, minmax=True),
        "NORMAL": add(normals, "VEC3", float_, 34962),
    }
    q = packed.shape[1] // 4
    for i in range(q):
        attributes[f"_PROBE_T{i}"] = add(packed[:, 4 * i : 4 * i + 4], "VEC4", float_, 34962)
    index_accessor = add(indices, "SCALAR", uint, 34963)
    binary = b"".join(blobs)
    gltf = {
        "asset": {"version": "2.0", "generator": "probeopt.prt"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [{"attributes": attributes, "indices": index_accessor, "mode": 4}],
                "extras": {
                    "probeopt": {
                        "schema": TRANSPORT_SCHEMA,
                        "m": transport.size,
                        "attributes": q,
                        "scene_albedo": float(scene_albedo),
                        "frame": GLTF_FRAMES[up],
                        "up": up,
                        "packing": "component c of _PROBE_Tq is T_(4q+c); L_o = albedo * sum T c",
                        "basis": None if basis is None else basis.describe(),
                    }
                },
            }
        ],
        "buffers": [{"byteLength": len(binary)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    text = json.dumps(gltf, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text
    body += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    header = struct.pack("<4sII", b"glTF", 2, 12 + len(body))
    return atomic_write_bytes(path, header + body)
