"""How much of what the patches see of the page the printed base covers (issue 15).

The base (`probeopt.fabricate._mount`) lies on the page around the foot, so a patch ray that
meets the page inside the base's outline meets the base's top instead. Per patch i, the share
of the page's part of its response that lands there, under uniform light (Σ_j page_ij over
Σ_j M_b,ij), and what that does to the reading S_i when the base's albedo is ρ_base instead
of the page's ρ_b: ΔS_i / S_i = (ρ_base/ρ_b − 1) · share_i, largest over every patch and over
the patches a camera can photograph (tables.json `observability`). The rays are the simulated
response's (`simulate_response`: 8 points per patch, the Fibonacci grid of `--grid` nodes).
Writes ``base_on_page.md`` and ``base_on_page.json``.

    python experiments/base_on_page.py -o out/base_on_page [--grid 3000] [--design 6d 14d]
"""

import argparse
import json
import pathlib

import numpy as np

#: ρ of the base's filaments: matte white PLA (`KERNEL_ALBEDO`) and black PLA.
ALBEDOS = {"white": 0.8, "black": 0.05}


def base_share(name: str, grid: int) -> dict:
    from matplotlib.path import Path

    from probeopt.design import preset
    from probeopt.fabricate import build_probe, ray_intersector
    from probeopt.fabricate._checks import patch_sample_points
    from probeopt.fabricate._observability import printed_observability
    from probeopt.fabricate._page import Page, page_response
    from probeopt.fabricate._rays import fibonacci_directions

    probe = build_probe(preset(name))
    s, p, cells, meshes = probe.solids, probe.parameters, probe.cells, probe.meshes
    omega = fibonacci_directions(grid)
    weights = np.full(grid, 4 * np.pi / grid)
    every = ray_intersector([meshes[q] for q in ("kernel", "shell_top", "shell_bottom")])
    shell = ray_intersector([meshes["shell_top"], meshes["shell_bottom"]])
    page = Page.build(every, float(s.foot[2]), s.foot[:2], p.shell_radius_mm, omega, weights)
    outline = Path(s.mount.outline)
    shares = []
    for i in range(cells.k):
        n = cells.normals[i]
        front = np.flatnonzero(omega @ n > 0)
        points = patch_sample_points(s.patch_centres[i], s.patch_frames[i], p.patch_radius_mm, 8)
        o = np.repeat(points + 1e-3 * n, len(front), axis=0)
        d = np.tile(omega[front], (len(points), 1))
        free = ~shell.intersects_any(o, d)
        w = np.tile(weights[front] * (omega[front] @ n), len(points)) / len(points)
        o, d, w = o[free], d[free], w[free]
        up = d[:, 2] >= 0
        x, hit = page.hits(o, d)
        inside = hit & outline.contains_points(x[:, :2])
        total = w[up].sum() + page_response(page, o, d, w).sum()
        covered = page_response(page, o[inside], d[inside], w[inside]).sum()
        shares.append(float(covered / total))
    shares = np.array(shares)
    unseen = printed_observability(probe, preset(name).camera_elevation_deg)["unobservable"]
    seen = np.setdiff1d(np.arange(cells.k), unseen)
    return {
        "design": name,
        "share": shares.tolist(),
        "unobservable": unseen,
        "share_max": float(shares.max()),
        "worst_patch": int(shares.argmax()),
        "share_max_observable": float(shares[seen].max()) if len(seen) else 0.0,
        "reading_change_max": {
            colour: float((albedo / p.page_albedo - 1.0) * shares.max())
            for colour, albedo in ALBEDOS.items()
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", type=pathlib.Path, required=True)
    parser.add_argument("--grid", type=int, default=3000)
    parser.add_argument("--design", nargs="+", default=["6d", "14d"])
    args = parser.parse_args(argv)
    rows = [base_share(name, args.grid) for name in args.design]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "base_on_page.json").write_text(json.dumps(rows, indent=1), encoding="utf-8")
    lines = [
        "| design | largest share of a reading from the base's area (patch) | "
        "of an observable patch | reading change, white base | black base |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        change = r["reading_change_max"]
        lines.append(
            f"| {r['design']} | {100 * r['share_max']:.2f} % ({r['worst_patch']}) | "
            f"{100 * r['share_max_observable']:.2f} % | "
            f"{100 * change['white']:+.2f} % | {100 * change['black']:+.1f} % |"
        )
    (args.out / "base_on_page.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
