"""Rough time estimates for the "understood:" lines of design, optimize and evaluate.

The costs are the command line's own timings on a 2-core CPU shared with other work
(`probeopt design --k 6 --steps 50 --n-train 32`, indoor: 192 rooms sampled in about 120 s,
compilation about 25 s, 50 steps of 3 starts in about 5 s, validation and scoring about 35 s,
the table's 256 held-out rooms about 115 s, the export about 15 s; the same with `--prior
sunpath --n-test 16`: 176 skies sampled in about 45 s, compilation about 40 s, validation
about 25 s, scoring about 30 s, the table about 90 s, the estimate and export about 60 s).
They are a guess for another machine, said as such; the progress bars' ETA comes from the step
times measured on this one.
"""

#: Seconds to sample one environment of each prior (an indoor room solves its radiosity).
SAMPLE_S = {"indoor": 0.6, "sunpath": 0.25, "hdri": 0.25}
#: Seconds to prepare the loss and compile the optimizer.
COMPILE_S = 35.0
#: Seconds of one optimizer step per training environment and start.
STEP_S = 0.1 / (32 * 3)
#: Seconds per validation environment to check and score every start.
VALIDATION_S = 0.2
#: Seconds to score the winner and to set up a comparison (compiling the metrics).
SCORE_S = 30.0
#: Seconds per held-out environment and compared method (beyond sampling it).
COMPARE_S = 0.02
#: Seconds to set up a comparison (sampling aside: its transport functions and metrics).
COMPARE_SETUP_S = 60.0
#: Seconds to export the printable probe with its tables (and fit a prior estimate).
EXPORT_S = 45.0
BASIS = "a rough guess from timings on a shared 2-core CPU, not measured on this machine"


def optimize_seconds(kind: str, n_train: int, n_val: int, n_test: int, steps: int) -> float:
    """The optimizer's run (`probeopt.optimize.design`): sampling, compiling, steps (about three
    starts), validation and the held-out scores."""
    sample = SAMPLE_S.get(kind, 0.25) * (n_train + n_val + n_test)
    steps_s = STEP_S * n_train * 3 * steps
    return sample + COMPILE_S + steps_s + VALIDATION_S * n_val + SCORE_S


def compare_seconds(kind: str, n: int, methods: int) -> float:
    """`probeopt.optimize.compare_designs` over `methods` rows on `n` held-out samples."""
    return COMPARE_SETUP_S + n * (SAMPLE_S.get(kind, 0.25) + COMPARE_S * methods)


def duration(seconds: float) -> str:
    """ "about N min" (or "about N s" under 1.5 min), with the basis of the guess."""
    text = f"about {seconds:.0f} s" if seconds < 90 else f"about {seconds / 60:.0f} min"
    return f"{text} ({BASIS})"
