"""Commands that optimize and compare designs: optimize, evaluate, and the main job, design."""

import argparse
import sys

from ._common import (
    UsageError,
    _configure_jax,
    _hours,
    _key,
    _one_line,
    _output_folder,
    _print_json,
    _progress,
    _write_json,
    _zone,
)
from ._geometry import _prior_sun_path
from ._options import (
    _design_sizes,
    _loss,
    _parameters,
    _prior_from_args,
    _reconstruction,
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
        return f"HDRI prior over {len(d['paths'])} maps ({yaw}, {d['convention']} layout)"
    return f"{d['kind']} prior"


def _sizes_line(args: argparse.Namespace, prior, n_test: int | None) -> str:
    """The sample counts the optimizer will use: the flags given, else the library's."""
    from probeopt.optimize import DEFAULT_STEPS, DEFAULT_TEST, DEFAULT_VAL, default_n_train

    given = _design_sizes(args)
    n_train = given.get("n_train", default_n_train(prior))
    n_val = given.get("n_val", DEFAULT_VAL)
    steps = given.get("steps", DEFAULT_STEPS)
    n_test = DEFAULT_TEST if n_test is None else n_test
    return (
        f"k = {args.k}: {n_train} training, {n_val} validation and {n_test} held-out "
        f"environments, {steps} steps per start"
    )


def _check_k(args: argparse.Namespace) -> None:
    if args.k < 4:
        raise UsageError(f"--k must be >= 4 (a probe needs at least 4 patches), got {args.k}")


def _run_optimize(args: argparse.Namespace, prior, *, n_test: int | None = None):
    """Run the optimizer and return (solution, design); the design's provenance gains the
    command-line seed and loss, so the file says how to make it again. `n_test` held-out
    samples give the solution's test metrics (default: the library's)."""
    from probeopt.design import ProbeDesign
    from probeopt.optimize import DesignError, design

    _check_k(args)
    reconstruction, phrase = _reconstruction(args, prior)
    say = _progress(args) or (lambda message: None)
    say(f"understood: {_prior_line(prior)}; {phrase}; {_sizes_line(args, prior, n_test)}")
    try:
        solution = design(
            prior,
            args.k,
            key=_key(args.seed),
            loss=_loss(args, reconstruction),
            **({} if n_test is None else {"n_test": n_test}),
            progress=not (args.quiet or args.json),
            **_design_sizes(args),
        )
    except DesignError as e:
        # A failed run (e.g. no start met the fabrication constraints): one line, exit code 2.
        raise UsageError(f"probeopt: error: {_one_line(e)}") from None
    made = solution.design
    # The library records the sizes it used (steps, n_train, n_val); the file adds the flags.
    provenance = {**made.provenance.to_json(), "seed": args.seed, "loss_name": args.loss}
    result = ProbeDesign(
        made.directions, made.normals, name=made.name, prior=made.prior, provenance=provenance
    )
    return solution, result


def _cmd_optimize(args: argparse.Namespace) -> int:
    from probeopt.design import save_design

    _configure_jax()
    prior = _prior_from_args(args)
    solution, made = _run_optimize(args, prior)
    save_design(made, args.output)
    summary = {
        "output": str(args.output),
        "k": made.k,
        "outcome": solution.message,
        "train": solution.train_metrics,
        "test": solution.test_metrics,
    }
    if args.json:
        _print_json(summary)
    else:
        t = solution.test_metrics
        sys.stdout.write(
            f"wrote {args.output}: k = {made.k}; held-out errors: shading "
            f"{100 * t['shading']:.2f} %, shadow {100 * t['shadow']:.2f} %, radiance "
            f"{100 * t['radiance']:.2f} %\n"
        )
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from probeopt.design import load_design
    from probeopt.lighting.priors import prior_from_json
    from probeopt.optimize import compare_designs, table_markdown

    _configure_jax()
    designs = {}
    for path in args.designs:
        design = load_design(path)
        designs[design.name if design.name not in designs else f"{design.name} ({path})"] = design
    if args.prior is not None:
        prior = _prior_from_args(args)
        source = "--prior"
    else:
        recorded = [(name, d.prior) for name, d in designs.items() if d.prior is not None]
        if not recorded:
            raise UsageError("give --prior: none of the designs records the prior it was made for")
        source = f"the prior recorded in {recorded[0][0]!r}"
        prior = prior_from_json(recorded[0][1].to_json())
    reconstruction, phrase = _reconstruction(args, prior)
    say = _progress(args) or (lambda message: None)
    say(f"understood: {_prior_line(prior)}, from {source}; {phrase}")
    given = {"n": args.n, "sh_lmax": args.sh}
    if args.reconstruction is not None:
        given["reconstruction"] = reconstruction
    # The first design is the one the others are compared with, environment by environment.
    paired = next(iter(designs)) if len(designs) > 1 else None
    rows = compare_designs(
        designs,
        prior,
        key=_key(args.seed),
        paired=paired,
        **{k: v for k, v in given.items() if v is not None},
    )
    if args.json:
        _print_json({"prior": prior.describe(), "rows": rows})
    else:
        sys.stdout.write(table_markdown(rows) + "\n")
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
    from probeopt._atomic import atomic_folder, write_text
    from probeopt.design import save_design
    from probeopt.optimize import N_HELD_OUT, compare_designs, table_markdown
    from probeopt.plot import partition_figure, plot_loss_history, save_figure

    _configure_jax()
    parameters = _parameters(args)
    prior = _prior_from_args(args)
    say = _progress(args) or (lambda message: None)
    # Refuse a non-empty folder before minutes of work; atomic_folder checks again at the end.
    _output_folder(args.output, force=args.force)
    _check_k(args)
    reconstruction, _ = _reconstruction(args, prior)
    n_test = N_HELD_OUT if args.n_test is None else args.n_test
    if n_test < 2:
        raise UsageError(f"--n-test must be >= 2 (a paired comparison), got {n_test}")
    say(f"optimizing a k = {args.k} design for the {prior.describe()['kind']} prior")
    # The table's own held-out draw is the evaluation: keep the optimizer's small.
    solution, design = _run_optimize(args, prior, n_test=min(n_test, 32))
    say("evaluating against the presets and SH-25 on held-out samples")
    presets, notes = _comparison_presets(args, args.k)
    methods = {"optimized": design, **presets}
    given = {} if args.reconstruction is None else {"reconstruction": reconstruction}
    rows = compare_designs(
        methods, prior, key=_key(args.seed + 1), n=n_test, paired="optimized", **given
    )
    estimator = None
    if reconstruction.prior is not None:
        from probeopt.model import train_estimator
        from probeopt.optimize import ESTIMATOR_TRAIN, estimator_grid

        say(f"fitting the {reconstruction.name} estimate to the design")
        estimator = train_estimator(
            design, prior, reconstruction, estimator_grid(), key=_key(args.seed + 2),
            n=ESTIMATOR_TRAIN,
        )  # fmt: skip
    info = {"reconstruction": reconstruction.describe(), "prior": prior.describe()}
    with atomic_folder(args.output, force=args.force) as staging:
        save_design(design, staging / "design.json")
        _write_json(staging / "evaluation.json", {"prior": prior.describe(), "rows": rows})
        save_figure(
            partition_figure(design, sun_path=_prior_sun_path(design)), staging / "partition.png"
        )
        save_figure(plot_loss_history(solution.history).figure, staging / "loss_history.png")
        say("exporting the printable probe")
        from probeopt.prt import export_with_tables

        result = export_with_tables(
            design,
            staging / "export",
            parameters=parameters,
            force=False,
            progress=say,
            estimator=estimator,
            estimator_info=info,
        )
        exported = sorted(result.files)
        report = [table_markdown(rows), "", *notes, _printed_note(result.response)]
        write_text(staging / "evaluation.md", "\n".join(report) + "\n")
    files = [
        "design.json",
        "evaluation.json",
        "evaluation.md",
        "partition.png",
        "loss_history.png",
        *(f"export/{f}" for f in exported),
    ]
    if args.json:
        _print_json({"output": str(args.output), "outcome": solution.message, "rows": rows,
                     "files": files})  # fmt: skip
    else:
        sys.stdout.write("\n".join([table_markdown(rows), *notes]) + "\n")
        sys.stdout.write(f"wrote the optimized design and its printable probe to {args.output}/\n")
    return 0
