"""Commands that optimize and compare designs: optimize, evaluate, and the main job, design."""

import argparse
import sys

from ._activity import Activity
from ._common import (
    UsageError,
    _configure_jax,
    _hours,
    _key,
    _one_line,
    _output_file,
    _output_folder,
    _print_json,
    _write_json,
    _zone,
)
from ._estimate import (
    ESTIMATOR_S,
    STARTUP_S,
    compare_seconds,
    duration,
    export_seconds,
    optimize_seconds,
    stage_seconds,
)
from ._geometry import _prior_sun_path
from ._options import (
    _camera_options,
    _design_anchor,
    _design_sizes,
    _loss,
    _parameters,
    _prior_from_args,
    _reconstruction,
    _with_flags,
)


def _prior_line(prior) -> str:
    """The prior as the command understood it: for a sun path the site, the days and the clock
    hours with their zone (`describe()`'s record, the same one the design file keeps)."""
    d = prior.describe()
    if d["kind"] == "sunpath":
        days = "..".join(d["date_range"]) if d["date_range"] else ", ".join(d["dates"])
        hours = "all daylight" if d["hours"] is None else f"{d['hours'][0]:g}-{d['hours'][1]:g} h"
        return (
            f"sun-path prior at {d['latitude']:g}° N {d['longitude']:g}° E, {days}, {hours} "
            f"({d['tz']}; {d['daylight_hours']:.1f} h of daylight in {d['path_samples']} samples)"
        )
    if d["kind"] == "hdri":
        yaw = "random yaw" if d["random_yaw"] else "orientation kept"
        clamped = f", small negatives clamped in {len(d['clamped'])}" if d["clamped"] else ""
        return (
            f"HDRI prior over {len(d['paths'])} maps ({yaw}, {d['convention']} layout, "
            f"{d['units']} units{clamped}; {d['note']})"
        )
    return f"{d['kind']} prior"


def _sizes(args: argparse.Namespace, prior, n_test: int | None) -> tuple[int, int, int, int]:
    """(n_train, n_val, n_test, steps) the optimizer will use: the flags given, else the
    library's."""
    from probeopt.optimize import DEFAULT_STEPS, DEFAULT_TEST, DEFAULT_VAL, default_n_train

    given = _design_sizes(args)
    n_train = given.get("n_train", default_n_train(prior))
    n_val = given.get("n_val", DEFAULT_VAL)
    steps = given.get("steps", DEFAULT_STEPS)
    return n_train, n_val, DEFAULT_TEST if n_test is None else n_test, steps


def _sizes_line(args: argparse.Namespace, prior, n_test: int | None) -> str:
    """The sample counts the optimizer will use: the flags given, else the library's."""
    n_train, n_val, n_test, steps = _sizes(args, prior, n_test)
    return (
        f"k = {args.k}: {n_train} training, {n_val} validation and {n_test} held-out "
        f"environments, {steps} steps per start"
    )


def _check_k(args: argparse.Namespace) -> None:
    if args.k < 4:
        raise UsageError(f"--k must be >= 4 (a probe needs at least 4 patches), got {args.k}")


def _run_optimize(
    args: argparse.Namespace,
    prior,
    activity: Activity,
    *,
    n_test: int | None = None,
    after_s: float = 0.0,
):
    """Run the optimizer and return (solution, design); the design's provenance gains the
    command-line seed and loss, so the file says how to make it again. `n_test` held-out
    samples give the solution's test metrics (default: the library's); `after_s` is the
    estimated time of the command's work after the optimizer, for the estimate it says."""
    from probeopt.design import ProbeDesign
    from probeopt.optimize import DesignError, default_anchor, design

    _check_k(args)
    camera = _camera_options(args)
    reconstruction, phrase = _reconstruction(args, prior)
    from probeopt.design import CAMERA_ELEVATION_DEG

    lo, hi = camera.get("camera_elevation_deg", CAMERA_ELEVATION_DEG)
    cameras = f"cameras {lo:g}° to {hi:g}° above the board" + (
        ", every patch observable" if camera["observable"] else ""
    )
    # The pull toward each start, said when there is one (the flag's, else the library's).
    anchor = _design_anchor(args).get("anchor", default_anchor(prior))
    if anchor:
        cameras += f"; each start anchored to itself, λ = {anchor:g}"
    kind = prior.describe()["kind"]
    seconds = optimize_seconds(kind, *_sizes(args, prior, n_test)) + after_s
    activity.estimates = stage_seconds(kind, *_sizes(args, prior, n_test))
    activity.note(
        f"understood: {_prior_line(prior)}; {phrase}; {_sizes_line(args, prior, n_test)}; "
        f"{cameras}; estimated time {duration(seconds)}"
    )
    try:
        solution = design(
            prior,
            args.k,
            key=_key(args.seed),
            loss=_loss(args, reconstruction),
            **({} if n_test is None else {"n_test": n_test}),
            progress=activity.steps,
            **_design_sizes(args),
            **_design_anchor(args),
            **camera,
        )
    except DesignError as e:
        # A failed run (e.g. no start met the fabrication constraints): one line, exit code 2.
        raise UsageError(f"probeopt: error: {_one_line(e)}") from None
    made = solution.design
    # The library records the sizes it used (steps, n_train, n_val); the file adds the flags.
    provenance = {**made.provenance.to_json(), "seed": args.seed, "loss_name": args.loss}
    result = ProbeDesign(
        made.directions,
        made.normals,
        name=made.name,
        prior=made.prior,
        provenance=provenance,
        camera_elevation_deg=made.camera_elevation_deg,
    )
    return solution, result


def _cmd_optimize(args: argparse.Namespace) -> int:
    from probeopt.design import save_design

    _configure_jax()
    _output_file(args.output, force=args.force)
    prior = _prior_from_args(args)
    with Activity(args) as activity:
        solution, made = _run_optimize(args, prior, activity)
    save_design(made, args.output)
    summary = {
        "output": str(args.output),
        "k": made.k,
        "outcome": solution.message,
        "validation": solution.validation,
        "cv_loss": solution.cv_loss,
        "train": solution.train_metrics,
        "test": solution.test_metrics,
    }
    if args.json:
        _print_json(summary)
    else:
        sys.stdout.write(f"wrote {args.output}: k = {made.k}; {_errors_line(prior, solution)}\n")
    return 0


def _errors_line(prior, solution) -> str:
    """Train against held-out error, by file for an HDRI prior, and how the winner was chosen."""
    from probeopt.lighting import HDRIPrior

    by_file = isinstance(prior, HDRIPrior)
    fmt = lambda m: (
        f"shading {100 * m['shading']:.2f} %, shadow {100 * m['shadow']:.2f} %, radiance "
        f"{100 * m['radiance']:.2f} %"
    )
    train = f"{'training-file' if by_file else 'training'} errors: {fmt(solution.train_metrics)}"
    if solution.test_metrics is None:
        held = "no held-out file (every map trains), so no held-out error"
    else:
        held = f"{'held-out-file' if by_file else 'held-out'} errors: {fmt(solution.test_metrics)}"
    cv = "" if solution.cv_loss is None else f"; cross-validated loss {solution.cv_loss:.4f}"
    return f"{train}; {held}{cv} ({solution.validation})"


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.lighting.priors import prior_from_json
    from probeopt.optimize import compare_designs, table_markdown

    _configure_jax()
    designs, files = {}, {}
    for path in args.designs:
        design = load_design(path)
        name = design.name if design.name not in designs else f"{design.name} ({path})"
        designs[name], files[name] = design, path
    if args.prior is not None:
        prior = _prior_from_args(args)
        source = "given by --prior"
    else:
        recorded = [(name, d.prior.to_json()) for name, d in designs.items() if d.prior is not None]
        if not recorded:
            raise UsageError("give --prior: none of the designs records the prior it was made for")
        name, first = recorded[0]
        source = f"recorded in {str(files[name])!r}"
        others = [str(files[n]) for n, record in recorded[1:] if record != first]
        if others:
            source += f" ({', '.join(others)} record(s) another; --prior chooses)"
        prior = prior_from_json(first)
    reconstruction, phrase = _reconstruction(args, prior)
    from probeopt.optimize import N_HELD_OUT, SH_BASELINES

    n = N_HELD_OUT if args.n is None else args.n
    methods = len(designs) + len(SH_BASELINES if args.sh is None else args.sh)
    seconds = STARTUP_S + compare_seconds(
        prior.describe()["kind"], n, methods, fit_n=_fit_n(prior, reconstruction)
    )
    given = {"n": args.n, "sh_lmax": args.sh}
    if args.reconstruction is not None:
        given["reconstruction"] = reconstruction
    # The first design is the one the others and SH are compared with, environment by
    # environment (as in the main job's table).
    paired = next(iter(designs))
    with Activity(args) as activity:
        activity.note(
            f"understood: {_prior_line(prior)}, {source}; {phrase}; {len(designs)} "
            f"design(s) and {methods - len(designs)} SH baseline(s) on {n} held-out samples; "
            f"estimated time {duration(seconds)}"
        )
        activity.say(
            f"sampling {n} held-out environments and scoring {methods} methods",
            expected_s=seconds - STARTUP_S,
        )
        rows = compare_designs(
            designs,
            prior,
            key=_key(args.seed),
            paired=paired,
            pair_sh=True,
            **{k: v for k, v in given.items() if v is not None},
        )
    if args.json:
        _print_json({"prior": prior.describe(), "prior_source": source, "rows": rows})
    else:
        head = f"{n} held-out samples of the {_prior_line(prior)}, {source}; {phrase}."
        sys.stdout.write(f"{head}\n\n{table_markdown(rows)}\n")
    return 0


def _printed_note(response: dict | None) -> str:
    """What the table above does not show: it scores the ideal basis, while the printed probe's
    patches also see light from outside their cells (its simulated response)."""
    if response is None:
        return "The errors above are of the ideal basis; no printed response was simulated."
    s = response["summary"]
    return (
        "The errors above are of the ideal basis (each patch sees exactly its cell). The "
        "printed probe (export/response.json, rays cast through the exported shell) reads "
        f"{100 * s['leakage_mean']:.1f} % of each patch's light from outside its cell on "
        f"average and {100 * s['leakage_max']:.1f} % at most, and sees up to "
        f"{s['margin_deg_max']:.1f}° beyond its cell's edge; the calibration matrix in "
        "export/tables.json (`conversion`) corrects for most of it (docs/capture.md)."
    )


def _comparison_presets(prior_args: argparse.Namespace, k: int) -> tuple[dict, list[str]]:
    """The presets the main job compares its optimized design with, and a note on each that
    is built for the site: the paper's 14d-outdoor is made for one day and clock window, so
    it takes the prior's first day and its --hours, and the note says so."""
    from probeopt.design import outdoor_preset, preset

    names = {14: ["14d", "14d-indoor"], 6: ["6d"], 110: ["110d"]}.get(k, [])
    out = {name: preset(name) for name in names}
    notes = []
    if k == 14 and prior_args.prior == "sunpath":
        day = prior_args.date[0] if prior_args.date else prior_args.dates.partition("..")[0]
        hours = None if prior_args.hours is None else _hours(prior_args.hours)
        zone = _zone(prior_args)
        out["14d-outdoor"] = outdoor_preset(
            prior_args.lat, prior_args.lon, day, hours=hours, tz=zone
        )
        window = "the whole daylight" if hours is None else f"{hours[0]:g}-{hours[1]:g} h {zone}"
        notes.append(f"`14d-outdoor`: the paper's sun-path design for {day}, {window}.")
    out.setdefault("14d", preset("14d"))
    return out, notes


def _cmd_design(args: argparse.Namespace) -> int:
    from probeopt.optimize import N_HELD_OUT

    _configure_jax()
    parameters = _parameters(args)
    prior = _prior_from_args(args)
    # Refuse a non-empty folder before minutes of work; atomic_folder checks again at the end.
    _output_folder(args.output, force=args.force)
    _check_k(args)
    reconstruction, _ = _reconstruction(args, prior)
    from probeopt.lighting import HDRIPrior

    if isinstance(prior, HDRIPrior) and not prior.has_test_files:
        raise UsageError(
            "--test-fraction 0 / --test-files 0 leave no held-out map for the evaluation table "
            "of probeopt design; hold out maps, or use probeopt optimize"
        )
    n_test = N_HELD_OUT if args.n_test is None else args.n_test
    if n_test < 2:
        raise UsageError(f"--n-test must be >= 2 (a paired comparison), got {n_test}")
    presets, notes = _comparison_presets(args, args.k)
    after_s = _after_optimize_seconds(prior, reconstruction, n_test, len(presets) + 2, args.k)
    with Activity(args) as activity:
        solution, rows, seen, files = _design_job(
            args, prior, activity, parameters, reconstruction, n_test, presets, notes, after_s
        )
    if args.json:
        _print_json({"output": str(args.output), "outcome": solution.message, "rows": rows,
                     "files": files})  # fmt: skip
    else:
        from probeopt.optimize import table_markdown

        sys.stdout.write("\n".join([table_markdown(rows), *notes, seen]) + "\n")
        sys.stdout.write(f"wrote the optimized design and its printable probe to {args.output}/\n")
    return 0


def _fit_n(prior, reconstruction) -> int:
    """Training samples a comparison fits its prior estimate on (0: no estimate)."""
    from probeopt.optimize import default_n_train

    return 0 if reconstruction.prior is None else default_n_train(prior)


def _after_optimize_seconds(prior, reconstruction, n_test: int, methods: int, k: int) -> float:
    """The main job's estimated time after the optimizer: the table, the estimate, export."""
    kind = prior.describe()["kind"]
    table = compare_seconds(kind, n_test, methods, fit_n=_fit_n(prior, reconstruction))
    estimate = ESTIMATOR_S if reconstruction.prior is not None else 0.0
    return table + estimate + export_seconds(k)


def _design_job(args, prior, activity, parameters, reconstruction, n_test, presets, notes, after_s):
    """The main job's work, with its stages shown by `activity`."""
    from probeopt._atomic import atomic_folder, write_text
    from probeopt.design import observability_summary, save_design
    from probeopt.optimize import compare_designs, table_markdown
    from probeopt.plot import partition_figure, plot_loss_history, save_figure

    say = activity.say
    say(f"optimizing a k = {args.k} design for the {prior.describe()['kind']} prior")
    # The table's own held-out draw is the evaluation: keep the optimizer's small.
    solution, design = _run_optimize(args, prior, activity, n_test=min(n_test, 32), after_s=after_s)
    methods = {"optimized": design, **presets}
    kind, fit_n = prior.describe()["kind"], _fit_n(prior, reconstruction)
    say(
        f"evaluating against the presets and SH-25 on {n_test} held-out samples",
        expected_s=compare_seconds(kind, n_test, len(methods) + 1, fit_n=fit_n),
    )
    given = {} if args.reconstruction is None else {"reconstruction": reconstruction}
    rows = compare_designs(
        methods,
        prior,
        key=_key(args.seed + 1),
        n=n_test,
        paired="optimized",
        pair_sh=True,
        **given,
    )
    estimator = None
    if reconstruction.prior is not None:
        from probeopt.model import train_estimator
        from probeopt.optimize import ESTIMATOR_TRAIN, estimator_grid

        say(f"fitting the {reconstruction.name} estimate to the design", expected_s=ESTIMATOR_S)
        estimator = train_estimator(
            design, prior, reconstruction, estimator_grid(), key=_key(args.seed + 2),
            n=ESTIMATOR_TRAIN,
        )  # fmt: skip
    info = {"reconstruction": reconstruction.describe(), "prior": prior.describe()}
    with atomic_folder(args.output, force=args.force) as staging:
        save_design(design, staging / "design.json")
        _write_json(staging / "evaluation.json", {"prior": prior.describe(), "rows": rows})
        save_figure(partition_figure(design, **_prior_sun_path(design)), staging / "partition.png")
        history = plot_loss_history(
            solution.history,
            name=design.name,
            start=design.provenance.get("start"),
            starts=solution.starts,
        )
        save_figure(history.figure, staging / "loss_history.png")
        say("exporting the printable probe", expected_s=export_seconds(design.k))
        from probeopt.prt import export_with_tables

        result = export_with_tables(
            design,
            staging / "export",
            parameters=parameters,
            force=False,
            calibration=args.calibration,
            progress=lambda message: say(_with_flags(message)),
            estimator=estimator,
            estimator_info=info,
        )
        exported = sorted(result.files)
        seen = observability_summary(result.export.tables["observability"])
        report = [table_markdown(rows), "", *notes, _printed_note(result.response), "", seen]
        write_text(staging / "evaluation.md", "\n".join(report) + "\n")
    files = [
        "design.json",
        "evaluation.json",
        "evaluation.md",
        "partition.png",
        "loss_history.png",
        *(f"export/{f}" for f in exported),
    ]
    return solution, rows, seen, files
