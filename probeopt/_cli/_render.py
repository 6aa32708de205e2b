"""The render command."""

import argparse
import sys

from ._common import UsageError, _enable_float64, _key, _print_json
from ._options import _prior_from_args


def _cmd_render(args: argparse.Namespace) -> int:
    import jax

    from probeopt._atomic import atomic_folder
    from probeopt.design import load_design
    from probeopt.lighting import load_envmap
    from probeopt.render import render_comparison

    _enable_float64()
    if args.env is not None and args.prior is not None:
        raise UsageError("give --env FILE or --prior ..., not both")
    if args.env is None and args.prior is None:
        raise UsageError("give --env FILE (an .exr/.hdr map) or --prior ... --sample N")
    designs = {}
    for path in args.designs:
        design = load_design(path)
        name = design.name if design.name not in designs else f"{design.name} ({path.stem})"
        designs[name] = design
    key = _key(args.seed)
    grid = None
    if args.env is not None:
        environment = load_envmap(args.env)
    else:
        from probeopt.sphere import fibonacci_grid

        prior = _prior_from_args(args)
        grid = fibonacci_grid(2**14)
        batch = prior.sample(jax.random.fold_in(key, args.sample), 1, grid, split="test")
        environment = batch
    result = render_comparison(
        designs,
        args.scene,
        environment,
        spp=args.spp,
        size=args.size,
        key=key,
        grid=grid,
        n_directions=args.rays,
        progress=None if args.quiet else True,
    )
    with atomic_folder(args.output, force=args.force) as staging:
        result.write(staging)
    if args.json:
        _print_json({"output": str(args.output), "metrics": result.metrics})
    else:
        sys.stdout.write(result.markdown() + "\n")
    return 0
