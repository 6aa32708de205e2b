"""Commands on design files: preset, info, plot, export."""

import argparse
import sys

from ._activity import Activity
from ._common import (
    UsageError,
    _configure_jax,
    _hours,
    _output_file,
    _output_folder,
    _print_json,
    _zone,
)
from ._options import _parameters, _with_flags


def _cmd_preset(args: argparse.Namespace) -> int:
    from probeopt.design import outdoor_preset, preset, save_design

    _configure_jax()
    _output_file(args.output, force=args.force)
    place = {"--lat": args.lat, "--lon": args.lon, "--date": args.date}
    if args.name == "14d-outdoor":
        missing = [flag for flag, value in place.items() if value is None]
        if missing:
            raise UsageError(f"preset 14d-outdoor needs {', '.join(missing)} (the sun path's day)")
        hours = None if args.hours is None else _hours(args.hours)
        design = outdoor_preset(args.lat, args.lon, args.date, hours=hours, tz=_zone(args))
    else:
        given = [flag for flag, value in place.items() if value is not None]
        if given or args.hours is not None:
            raise UsageError(f"{', '.join(given or ['--hours'])} only applies to 14d-outdoor")
        design = preset(args.name)
    save_design(design, args.output)
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from probeopt.design import cell_summary, load_design

    _configure_jax()
    summary = cell_summary(load_design(args.design))
    if args.json:
        _print_json(summary)
        return 0
    out = [
        f"{summary['name']}: k = {summary['k']}, "
        f"total solid angle = {summary['total_solid_angle_sr']:.12f} sr",
        f"{'cell':>4}  {'az°':>7} {'el°':>6}  {'|P_i| sr':>9}  {'C_i sr':>9}  {'max∠n°':>7}",
    ]
    import numpy as np

    for i, cell in enumerate(summary["cells"]):
        x, y, z = cell["direction"]
        az = np.degrees(np.arctan2(x, y)) % 360.0
        el = np.degrees(np.arcsin(np.clip(z, -1.0, 1.0)))
        out.append(
            f"{i:>4}  {az:7.2f} {el:6.2f}  {cell['solid_angle_sr']:9.5f}  "
            f"{cell['cosine_integral_sr']:9.5f}  {cell['max_angle_to_normal_deg']:7.2f}"
        )
    sys.stdout.write("\n".join(out) + "\n")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.plot import partition_figure, save_figure

    _configure_jax()
    if args.output.suffix.lower() not in {".png", ".pdf", ".svg"}:
        raise UsageError(f"output {str(args.output)!r} must end in .png, .pdf or .svg")
    _output_file(args.output, force=args.force)
    design = load_design(args.design)
    save_figure(partition_figure(design, **_prior_sun_path(design)), args.output)
    return 0


def _prior_sun_path(design) -> dict:
    """`partition_figure`'s sun-path arguments for a design's sun-path prior (ENU directions,
    UTC times and the zone of its clock hours), or {}: the prior rebuilt from its record, so
    every way of naming the days (`dates`, `date_range`) draws the path it was optimized on."""
    prior = design.prior
    if prior is None or prior.get("kind") != "sunpath":
        return {}
    import numpy as np

    from probeopt.lighting.priors import prior_from_json

    rebuilt = prior_from_json(prior)
    times = np.asarray(rebuilt.times_ns).astype("datetime64[ns]")
    return {"sun_path": rebuilt.directions, "sun_times": times, "tz": rebuilt.tz}


def _export_summary(result) -> dict:
    response = result.response
    summary = {"files": sorted(result.files), "seconds": result.seconds}
    observability = result.export.tables["observability"]
    summary["observability"] = {
        "camera_elevation_deg": observability["camera_elevation_deg"],
        "unobservable": observability["unobservable"],
    }
    if response is not None:
        summary["response"] = response["summary"]
    geometry = result.export.tables.get("geometry")
    if geometry is not None:
        chosen = geometry["candidates"][geometry["chosen"]]
        summary["geometry"] = {
            "searched": geometry["searched"],
            "target_met": geometry["target_met"],
            "reason": None if geometry["reason"] is None else _with_flags(geometry["reason"]),
            **{key: chosen[key] for key in ("kernel_radius_mm", "patch_radius_mm", "patch_pixels")},
        }
    if "sizing_note" in result.export.tables:  # the shell radius was raised to fit
        summary["sizing_note"] = _with_flags(result.export.tables["sizing_note"])
    return summary


def _cmd_export(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.prt import export_with_tables

    _configure_jax()
    parameters = _parameters(args)
    design = load_design(args.design)
    _output_folder(args.output, force=args.force)
    with Activity(args) as activity:
        result = export_with_tables(
            design,
            args.output,
            parameters=parameters,
            force=args.force,
            calibration=args.calibration,
            progress=lambda message: activity.say(_with_flags(message)),
        )
    summary = {"output": str(args.output), "design": design.name, **_export_summary(result)}
    files = summary["files"]
    if args.json:
        _print_json(summary)
    else:
        from probeopt.design import observability_summary

        sys.stdout.write(f"wrote {design.name} probe to {args.output}/: {', '.join(files)}\n")
        sys.stdout.write(observability_summary(result.export.tables["observability"]) + "\n")
    return 0
