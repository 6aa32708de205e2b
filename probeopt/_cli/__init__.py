"""The ``probeopt`` command line: a thin face over the library.

Each command parses its arguments, calls the library and prints a result. Bad input exits with
code 2 and one line on stderr that names the value and what was expected; no traceback, and no
output file is left behind (every file is written atomically, after all checks pass).
"""

import argparse
import functools
import pathlib
import re
import sys
import threading
import warnings
from collections.abc import Callable, Sequence
from typing import NoReturn

from ._capture import _add_capture_options, _cmd_capture
from ._common import (
    EXIT_USAGE,
    UsageError,
    _finite,
    _integer,
    _latitude,
    _longitude,
    _number,
    _one_line,
    _path,
    _sh_list,
    _size,
)
from ._geometry import _cmd_export, _cmd_info, _cmd_plot, _cmd_preset
from ._interrupt import EXIT_INTERRUPTED, interrupted, watch_interrupts
from ._lighting import _cmd_prior_preview, _cmd_sky, _cmd_sun
from ._optimize import _cmd_design, _cmd_evaluate, _cmd_optimize
from ._options import (
    _add_prior_options,
    _fabrication_options,
    _optimize_options,
    _reconstruction_option,
    _with_flags,
)
from ._reconstruct import _add_reconstruct_options, _cmd_reconstruct
from ._render import _add_camera_options, _cmd_render, _reconstruction_names
from ._transport import _add_transport_options, _cmd_transport
from ._view import _add_view_options, _cmd_view


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # argparse's own errors, in the project's one style: one line "probeopt: ..." that names
        # the flag and what it expects (no usage block); `--help` is untouched.
        raise UsageError(_usage_line(self.prog, message))


def _usage_line(prog: str, message: str) -> str:
    """argparse's `message` (from the parser `prog`) as one line in the project's style."""
    command = prog.removeprefix("probeopt").strip()
    where = f" (see probeopt {command} --help)" if command else " (see probeopt --help)"
    m = re.fullmatch(r"argument (\S+): (.*)", message, flags=re.S)
    if m is None:
        m2 = re.fullmatch(r"the following arguments are required: (.*)", message, flags=re.S)
        if m2 is not None:
            return f"probeopt: {command or 'probeopt'} needs {m2.group(1)}{where}"
        m2 = re.fullmatch(r"unrecognized arguments: (.*)", message, flags=re.S)
        if m2 is not None:
            return f"probeopt: unknown argument {m2.group(1)}{where}"
        return f"probeopt: {command + ': ' if command else ''}{_one_line(message)}{where}"
    name, detail = m.groups()
    if name in {"command", "prior_command"}:
        name = "command"
    invalid = re.fullmatch(r"invalid (\w+) value: (.*)", detail, flags=re.S)
    choice = re.fullmatch(r"invalid choice: (.*) \(choose from (.*)\)", detail, flags=re.S)
    if invalid is not None:
        kind = {"int": "a whole number", "float": "a number"}.get(invalid.group(1), "a value")
        detail = f"expected {kind}, got {invalid.group(2)}"
    elif choice is not None:
        options = ", ".join(c.strip().strip("'") for c in choice.group(2).split(","))
        detail = f"expected one of {options}, got {choice.group(1)}"
    elif detail == "expected one argument":
        detail = "expects a value"
    return f"probeopt: {name}: {_one_line(detail)}{where}"


@functools.cache
def _build_parser() -> _Parser:
    """The command line's parser, built once per process (parsing leaves it unchanged; building
    it takes ~40 ms, which the tests' hundreds of in-process calls would pay each time)."""
    from probeopt import __version__

    parser = _Parser(
        prog="probeopt",
        description="Design, optimize and export 3D-printable shading probes.",
    )
    parser.add_argument("--version", action="version", version=f"probeopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(
        name: str, handler: Callable[[argparse.Namespace], int] | None, help: str
    ) -> _Parser:
        p = sub.add_parser(name, help=help, description=help)
        p.set_defaults(handler=handler)
        return p

    from probeopt.design import PRESET_NAMES

    p = command("preset", _cmd_preset, "Write one of the paper's preset designs to a file.")
    p.add_argument("name", choices=PRESET_NAMES, help="the preset")
    p.add_argument("-o", "--output", type=_path, required=True, help="design file to write")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--lat", type=_latitude, help="14d-outdoor: latitude, degrees north")
    p.add_argument("--lon", type=_longitude, help="14d-outdoor: longitude, degrees east")
    p.add_argument("--date", help="14d-outdoor: the day, YYYY-MM-DD")
    p.add_argument(
        "--hours", help="14d-outdoor: clock hours H0-H1 in --tz (default: the whole daylight)"
    )
    p.add_argument("--tz", help="IANA time zone of --hours (needed with --hours)")

    p = command("sun", _cmd_sun, "Solar position by the NREL SPA (degrees; azimuth from North).")
    p.add_argument("--lat", type=_latitude, required=True, help="latitude, degrees north")
    p.add_argument("--lon", type=_longitude, required=True, help="longitude, degrees east")
    p.add_argument("--elevation", type=_finite, default=0.0, help="site elevation, m")
    p.add_argument("--pressure", type=_number(above=0), default=1013.25, help="pressure, hPa")
    p.add_argument("--temperature", type=_finite, default=12.0, help="temperature, °C")
    p.add_argument(
        "--delta-t", type=_finite, default=None, help="ΔT = TT − UT1, s (default: model)"
    )
    p.add_argument("--delta-ut1", type=_finite, default=0.0, help="ΔUT1 = UT1 − UTC, s")
    p.add_argument("--time", action="append", help="an instant, ISO-8601 with Z or offset")
    p.add_argument("--date", help="every --step minutes over this UTC day, YYYY-MM-DD")
    p.add_argument(
        "--step", type=_number(above=0), default=None, help="minutes between --date samples"
    )
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("info", _cmd_info, "Print the partition geometry of a design file.")
    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("plot", _cmd_plot, "Plot a design's partition: an equirect map and a 3D view.")
    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("-o", "--output", type=_path, required=True, help="image to write (.png)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")

    p = command(
        "design",
        _cmd_design,
        "The main job: make a probe design for a lighting prior and export it to a folder.",
    )
    p.add_argument(
        "-o", "--output", type=_path, default=pathlib.Path("probe-design"), help="output folder"
    )
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    _add_prior_options(p, default="indoor")
    _optimize_options(p, default_k=14)
    p.add_argument(
        "--n-test",
        type=_integer(2, " (a paired comparison)"),
        help="held-out samples for the table (default: the library's, 256)",
    )
    _fabrication_options(p)

    p = command("optimize", _cmd_optimize, "Optimize a design's partition for a lighting prior.")
    _add_prior_options(p)
    _optimize_options(p, default_k=None)
    p.add_argument("-o", "--output", type=_path, required=True, help="design file to write")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = command(
        "evaluate",
        _cmd_evaluate,
        "Compare designs and SH on held-out prior samples (radiance, shading, shadow errors).",
    )
    p.add_argument("designs", type=_path, nargs="+", help="probeopt.design/1 JSON files")
    _add_prior_options(p, required=False)
    p.add_argument("--sh", type=_sh_list, help="SH baselines by count (default: the library's, 25)")
    p.add_argument(
        "-n",
        type=_integer(2),
        help="held-out samples (default: the library's, 256)",
    )
    p.add_argument("--seed", type=_integer(0), default=0, help="PRNG seed of the held-out samples")
    _reconstruction_option(p)
    p.add_argument("--json", action="store_true", help="machine-readable output")

    p = command("sky", _cmd_sky, "Write a clear-sky environment map (Preetham sky, SPA sun).")
    p.add_argument("--lat", type=_latitude, required=True, help="latitude, degrees north")
    p.add_argument("--lon", type=_longitude, required=True, help="longitude, degrees east")
    p.add_argument("--time", required=True, help="the instant, ISO-8601 with Z or an offset")
    p.add_argument("--turbidity", type=_finite, default=3.0, help="Preetham turbidity (1.7-10)")
    p.add_argument(
        "--ground-albedo",
        type=_number(at_least=0, at_most=1),
        default=0.2,
        help="ground albedo (0-1)",
    )
    p.add_argument(
        "--height", type=_integer(2), default=256, help="map height in pixels (width 2x)"
    )
    p.add_argument("-o", "--output", type=_path, required=True, help="map to write (.exr/.hdr)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")

    p = command("prior", None, "Lighting priors.")
    prior_sub = p.add_subparsers(dest="prior_command", required=True, parser_class=_Parser)
    q = prior_sub.add_parser(
        "preview", help="a gallery of samples", description="Write a gallery of prior samples."
    )
    q.set_defaults(handler=_cmd_prior_preview)
    _add_prior_options(q)
    q.add_argument("-n", type=_integer(1), default=16, help="number of samples (default 16)")
    q.add_argument("--seed", type=_integer(0), default=0, help="PRNG seed")
    q.add_argument("--height", type=_integer(2), default=64, help="height of each sample image")
    q.add_argument("-o", "--output", type=_path, required=True, help="gallery image (.png)")
    q.add_argument("--force", action="store_true", help="overwrite an existing output file")
    q.add_argument("--quiet", action="store_true", help="no progress on stderr")

    p = command(
        "render",
        _cmd_render,
        "Render a scene with Monte Carlo ground truth and PRT from designs and SH-25.",
    )
    p.add_argument("designs", type=_path, nargs="+", help="probeopt.design/1 JSON files")
    p.add_argument("--scene", default="poles", help="poles, blob, or a mesh file")
    p.add_argument("--env", type=_path, help="an environment map (.exr/.hdr/.npy)")
    _add_prior_options(p, required=False)
    p.add_argument("--sample", type=_integer(0), default=0, help="which held-out prior sample")
    p.add_argument("--spp", type=_integer(1), default=64, help="Monte Carlo samples per pixel")
    p.add_argument(
        "--rays", type=_integer(1), default=512, help="visibility rays per pixel for PRT transport"
    )
    p.add_argument("--size", type=_size, default=(256, 256), help="image size WxH")
    p.add_argument("--seed", type=_integer(0), default=0, help="PRNG seed")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable metrics")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--reconstruction",
        type=_reconstruction_names,
        action="append",
        metavar="NAME[,NAME]",
        help="how each design's readings become lighting: piecewise (the default), sun (the sun "
        "as a directional light with hard shadows), prior or sun+prior (estimates trained on "
        "--prior); comma-separated or repeated, one render per design and name",
    )
    _add_camera_options(p)

    p = command(
        "export",
        _cmd_export,
        "Export a design as a printable probe: STL/3MF parts, tables, marker board, response.",
    )
    p.add_argument("design", type=_path, help="a probeopt.design/1 JSON file")
    p.add_argument("-o", "--output", type=_path, required=True, help="output folder")
    p.add_argument("--force", action="store_true", help="overwrite a non-empty output folder")
    p.add_argument("--json", action="store_true", help="machine-readable summary")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    _fabrication_options(p)

    p = command(
        "capture",
        _cmd_capture,
        "Measure lighting coefficients from photos or videos of the printed probe.",
    )
    _add_capture_options(p)

    p = command(
        "reconstruct",
        _cmd_reconstruct,
        "Reconstruct the lighting from a probe's readings: sky map, sun, engine lighting.",
    )
    _add_reconstruct_options(p)

    p = command(
        "transport",
        _cmd_transport,
        "Precompute PRT transport of a mesh for a design (and SH): NPZ, glTF, texel maps.",
    )
    _add_transport_options(p)

    p = command(
        "view",
        _cmd_view,
        "Write a web page (three.js) that shows the probe lighting a mesh through PRT, beside "
        "three.js's SH-9 and the reference renderer; --serve serves it on localhost.",
    )
    _add_view_options(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``probeopt`` script. Returns the exit code.

    Run as the script (`argv` None), Ctrl-C ends the process with code 130 and one line, at
    once even inside a long computation (`_interrupt`); called with `argv`, it returns 130.
    """
    script = argv is None
    done = threading.Event()
    if script:
        watch_interrupts(done)
    try:
        args = _build_parser().parse_args(argv)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = args.handler(args)
        for w in caught:
            sys.stderr.write(f"probeopt: warning: {_with_flags(_one_line(w.message))}\n")
        return code
    except UsageError as e:
        # Every message is one line that starts with "probeopt:" (the parser's own errors are
        # rewritten by `_Parser.error`; the handlers' name the flag or file).
        message = _one_line(e)
        sys.stderr.write(
            f"{message if message.startswith('probeopt:') else 'probeopt: ' + message}\n"
        )
        return EXIT_USAGE
    except (ValueError, OSError) as e:
        sys.stderr.write(f"probeopt: error: {_with_flags(_one_line(e))}\n")
        return EXIT_USAGE
    except KeyboardInterrupt:
        if script:
            interrupted()  # does not return: no interpreter shutdown under running XLA threads
        sys.stderr.write("probeopt: interrupted\n")
        return EXIT_INTERRUPTED
    finally:
        done.set()
