"""A preview image of the parts, ray cast with Embree (orthographic, exploded along z)."""

import math

import numpy as np

from ._rays import ray_intersector

_MATERIALS = ("kernel", "shell")
_COLOURS = np.array([[235.0, 235.0, 235.0], [70.0, 70.0, 75.0]])
_BACKGROUND = np.array([250.0, 244.0, 236.0])  # BGR, a warm white


def render_preview(
    parts: "list[tuple[str, object]]",
    shell_radius_mm: float,
    *,
    width: int = 640,
    seated: "list[tuple[str, object]]" = (),
) -> np.ndarray:
    """An exploded view: top shell lifted by 1.2 R, the kernel in place, the bottom shell (with
    its stem) lowered by 1.2 R, seen from the south-east and above. ``parts`` are
    (material, trimesh.Trimesh) in top-to-bottom order; ``seated`` parts (the base) move with
    the last one, where they are worn. Returns (H, W, 3) uint8 BGR."""
    import trimesh

    R = shell_radius_mm
    shifts = list(np.linspace(1.2 * R, -1.2 * R, len(parts)))
    parts = [*parts, *seated]
    shifts += [shifts[-1]] * len(seated)
    meshes, material = [], []
    for (name, mesh), dz in zip(parts, shifts, strict=True):
        moved = mesh.copy()
        moved.apply_translation([0.0, 0.0, dz])
        meshes.append(moved)
        material.append(np.full(len(mesh.faces), _MATERIALS.index(name)))
    scene = trimesh.util.concatenate(meshes)
    material = np.concatenate(material)
    view = np.array([1.0, -1.6, 0.9])
    view /= np.linalg.norm(view)
    right = np.cross([0.0, 0.0, 1.0], view)
    right /= np.linalg.norm(right)
    up = np.cross(view, right)
    corners = scene.bounds
    box = np.array([[x, y, z] for x in corners[:, 0] for y in corners[:, 1] for z in corners[:, 2]])
    u, v = box @ right, box @ up
    pad = 0.05 * (v.max() - v.min())
    height = int(width * (v.max() - v.min() + 2 * pad) / (u.max() - u.min() + 2 * pad))
    us = np.linspace(u.min() - pad, u.max() + pad, width)
    vs = np.linspace(v.max() + pad, v.min() - pad, height)
    uu, vv = np.meshgrid(us, vs)
    origins = uu.reshape(-1, 1) * right + vv.reshape(-1, 1) * up + 4 * R * 3 * view
    directions = np.broadcast_to(-view, origins.shape)
    tri = ray_intersector([scene]).intersects_first(origins, directions)
    image = np.broadcast_to(_BACKGROUND, (len(tri), 3)).copy()
    hit = tri >= 0
    normals = scene.face_normals[tri[hit]]
    light = np.array([0.3, -0.5, 0.8])
    light /= np.linalg.norm(light)
    shade = (
        0.35 + 0.65 * np.clip(normals @ light, 0.0, 1.0) * 0.7 + 0.3 * np.clip(normals @ view, 0, 1)
    )
    base = _COLOURS[material[tri[hit]]]
    image[hit] = np.clip(base * shade[:, None], 0, 255)
    return image.reshape(height, width, 3).astype(np.uint8)


def stem_side_view(
    shell_radius_mm: float,
    stem_direction: np.ndarray,
    foot: np.ndarray,
    stem_radius_mm: float,
    *,
    height: int,
) -> np.ndarray:
    """A side view (height, W, 3) uint8 BGR in the vertical plane of the stem: the shell, the
    stem to its foot on the board, the tilt from straight down and the foot's offset from the
    centre, with the reason in words (`stem_note`'s short form), to stand beside the preview."""
    import cv2

    from ._stem import stem_geometry

    R, a = shell_radius_mm, stem_radius_mm
    v = np.asarray(stem_direction, dtype=np.float64)
    f = np.asarray(foot, dtype=np.float64)
    g = stem_geometry(v, f)
    across = np.hypot(v[0], v[1])
    h = v[:2] / across if across > 1e-9 else np.array([1.0, 0.0])

    def plane(p):  # (horizontal along the lean, z)
        return np.array([p[0] * h[0] + p[1] * h[1], p[2]])

    top_text, bottom_text = 0.1 * height, 0.3 * height
    span_u = (min(-R, plane(f)[0] - a) - 0.15 * R, max(R, plane(f)[0] + a) + 0.35 * R)
    span_z = (f[2] - 0.12 * R, 1.1 * R)
    scale = min(
        (height - top_text - bottom_text) / (span_z[1] - span_z[0]),
        1.6 * height / (span_u[1] - span_u[0]),
    )
    width = int(scale * (span_u[1] - span_u[0]))
    image = np.broadcast_to(_BACKGROUND, (height, width, 3)).astype(np.uint8).copy()

    def px(p):
        return (
            round((p[0] - span_u[0]) * scale),
            round(top_text + (span_z[1] - p[1]) * scale),
        )

    shell = tuple(int(c) for c in _COLOURS[1])
    ink, accent = (40, 40, 40), (0, 110, 230)  # BGR: dark grey, orange
    centre, foot_2d = px((0.0, 0.0)), px(plane(f))
    board_y = foot_2d[1]
    # The stem: a band of width 2a from inside the ball to the foot, cut by the board plane.
    perp = np.array([-plane(v)[1], plane(v)[0]])
    perp /= np.linalg.norm(perp)
    start, end = 0.5 * R * plane(v), plane(f) + plane(v) * a * 2.0
    band = np.array([px(start + a * perp), px(end + a * perp), px(end - a * perp),
                     px(start - a * perp)], dtype=np.int32)  # fmt: skip
    cv2.fillPoly(image, [band], shell, cv2.LINE_AA)
    cv2.circle(image, centre, int(R * scale), shell, -1, cv2.LINE_AA)
    image[board_y:] = _BACKGROUND
    cv2.line(image, (0, board_y), (width - 1, board_y), ink, 2)
    font = cv2.FONT_HERSHEY_SIMPLEX
    size = 0.42 * height / 480
    thick = max(1, round(height / 480))
    step = int(22 * size / 0.42)
    cv2.putText(image, "marker board", (4, board_y - 6), font, size, ink, thick, cv2.LINE_AA)
    # Straight down from the centre, the tilt arc and the foot's offset along the board.
    for y in range(centre[1], board_y, 10):
        cv2.line(image, (centre[0], y), (centre[0], min(y + 5, board_y)), accent, thick)
    for t in np.arange(0.0, 1.0, 0.04):  # the stem's axis, dashed, from the centre to the foot
        cv2.line(image, px(t * plane(f)), px((t + 0.02) * plane(f)), accent, thick)
    radius = int(0.45 * R * scale)
    # cv2 angles run clockwise from +x in the image (y down): straight down is 90°.
    towards = math.degrees(math.atan2(-plane(v)[1], plane(v)[0]))
    first, last = sorted((90.0, towards))
    cv2.ellipse(image, centre, (radius, radius), 0.0, first, last, accent, thick, cv2.LINE_AA)
    middle = math.radians(0.5 * (first + last))
    label = (int(centre[0] + 1.15 * radius * math.cos(middle)) - 4,
             int(centre[1] + 1.15 * radius * math.sin(middle)) + int(1.2 * step))  # fmt: skip
    cv2.putText(image, f"{g['stem_tilt_deg']:.0f} deg", label, font, size, accent, thick,
                cv2.LINE_AA)  # fmt: skip
    arrow_y = board_y + step // 2
    cv2.arrowedLine(image, (centre[0], arrow_y), (foot_2d[0], arrow_y), accent, thick,
                    tipLength=0.08)  # fmt: skip
    cv2.line(image, (centre[0], board_y), (centre[0], arrow_y + 4), accent, thick)
    cv2.putText(image, f"foot {g['foot_offset_mm']:.0f} mm to the side of the centre",
                (4, arrow_y + int(1.2 * step)), font, size, accent, thick, cv2.LINE_AA)  # fmt: skip
    cv2.circle(image, foot_2d, max(3, thick + 2), accent, -1, cv2.LINE_AA)
    lines_top = ["side view in the stem's vertical plane"]
    lines_bottom = [
        f"the stem leans {g['stem_tilt_deg']:.0f} deg: it runs through",
        "the lowest corner where three cells meet",
        "(a Voronoi vertex), between their tunnels,",
        "so it hides no cell's central view.",
        "The board's centre goes under the foot.",
    ]
    for i, text in enumerate(lines_top):
        cv2.putText(image, text, (6, int(0.06 * height) + i * step), font, size, ink, thick,
                    cv2.LINE_AA)  # fmt: skip
    y0 = arrow_y + int(2.4 * step)
    for i, text in enumerate(lines_bottom):
        cv2.putText(image, text, (6, y0 + i * step), font, size, ink, thick, cv2.LINE_AA)
    return image
