"""Rough time estimates for the "understood:" lines of design, optimize and evaluate.

The costs are the stage timings of the command line itself on the 2-core development machine,
measured 2026-12-24 from the stage lines' times (load about 2, a first run with an empty
compilation cache):

- the main job, `probeopt design -o probe-design` (indoor, k = 14): 3 min 07 s in all
  (`MAIN_JOB_S`); 1184 rooms sampled in 76 s, compiling and the starts' 200 steps 44 s,
  choosing the winner 7 s, scoring it 10 s, the table (256 held-out rooms, 4 methods) 26 s,
  export 18 s (10 s of it sampling the rooms its calibration is fitted on).

The sun-path and HDRI sampling costs and the geometry search's are older figures (2026-12-23,
load 7-9). On another machine, or under another load, they are a guess and say so; the
progress bars' ETAs come from the step times measured during the run itself.
"""

#: The main job's measured wall time, s (the README states it; the model reproduces it).
MAIN_JOB_S = 187.0
#: Seconds per environment sampled from each prior (an indoor room solves its radiosity).
SAMPLE_S = {"indoor": 0.04, "sunpath": 0.05, "hdri": 0.25}
#: Seconds to compile a prior's sampler for one batch shape (each split has its own).
SAMPLE_SETUP_S = {"indoor": 10.0, "sunpath": 3.0, "hdri": 5.0}
#: Seconds to prepare the loss and compile the optimizer.
COMPILE_S = 25.0
#: Seconds of one optimizer step of one start (the prepared loss makes it nearly independent
#: of the number of training environments).
STEP_S = 0.03
#: Starts the optimizer runs by default (the presets of that k and random ones).
STARTS = 3
#: Seconds to compile the validation, and per validation environment.
VALIDATION_SETUP_S, VALIDATION_S = 5.0, 0.02
#: Seconds to score the winner on the held-out environments (mostly compiling the metrics).
SCORE_S = 10.0
#: Seconds per compared method (preparing and compiling its scores), and per method and
#: held-out environment.
METHOD_S, COMPARE_S = 1.0, 0.0023
#: Seconds to fit a prior estimate once its training environments are sampled.
FIT_S = 5.0
#: Seconds to fit the exported design's prior estimate (`sun+prior`, `prior`).
ESTIMATOR_S = 20.0
#: Seconds to export the printable probe with its tables.
EXPORT_S = 18.0
#: Seconds export spends choosing the geometry by the simulated response, where it searches
#: (`probeopt.fabricate.choose_geometry`: cells small enough to leak more than
#: `SEARCH_LEAKAGE` through the automatic margin; 110d took 125 s more than 14d, 2026-12-24).
GEOMETRY_SEARCH_S = 125.0
#: Patches from which the automatic sizing's leakage passes `SEARCH_LEAKAGE` (14d leaks 10 %,
#: a k = 40 design more than 15 %, 110d 31 %).
GEOMETRY_SEARCH_K = 30
#: Seconds to start: imports and JAX's set-up.
STARTUP_S = 5.0
BASIS = "a rough guess from timings on a shared 2-core CPU, not measured on this machine"


def sample_seconds(kind: str, *sizes: int) -> float:
    """Sampling batches of `sizes` environments, each batch shape compiled once."""
    return sum(SAMPLE_SETUP_S.get(kind, 5.0) + SAMPLE_S.get(kind, 0.25) * n for n in sizes)


def optimize_seconds(kind: str, n_train: int, n_val: int, n_test: int, steps: int) -> float:
    """The optimizer's run (`probeopt.optimize.design`): sampling, compiling, steps (about
    three starts), validation and the held-out scores."""
    stages = stage_seconds(kind, n_train, n_val, n_test, steps)
    return STARTUP_S + sum(stages.values()) + STEP_S * STARTS * steps


def stage_seconds(kind: str, n_train: int, n_val: int, n_test: int, steps: int) -> dict[str, float]:
    """The optimizer's stages (`probeopt.optimize.design`'s progress events, by their first
    word) and their estimated seconds, `optimize_seconds`' terms: the steps have bars of their
    own, timed as they run."""
    return {
        "sampling": sample_seconds(kind, n_train, n_val, n_test),
        "preparing": COMPILE_S,
        "choosing": VALIDATION_SETUP_S + VALIDATION_S * n_val,
        "scoring": SCORE_S,
    }


def export_seconds(k: int) -> float:
    """Exporting a k-patch probe: the geometry search where small cells make export search."""
    return EXPORT_S + (GEOMETRY_SEARCH_S if k >= GEOMETRY_SEARCH_K else 0.0)


def compare_seconds(kind: str, n: int, methods: int, *, fit_n: int = 0) -> float:
    """`probeopt.optimize.compare_designs` over `methods` rows on `n` held-out samples; with
    `fit_n` > 0 a prior estimate is first fitted on that many training samples."""
    fit = sample_seconds(kind, fit_n) + FIT_S if fit_n else 0.0
    return sample_seconds(kind, n) + methods * (METHOD_S + COMPARE_S * n) + fit


def duration(seconds: float) -> str:
    """ "about N min" (or "about N s" under 1.5 min), with the basis of the guess."""
    text = f"about {seconds:.0f} s" if seconds < 90 else f"about {seconds / 60:.0f} min"
    return f"{text} ({BASIS})"
