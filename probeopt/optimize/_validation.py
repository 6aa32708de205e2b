"""What a run's validation was: the sentence a `Solution` carries, and its record in JSON."""

import math

from ..lighting import AbstractPrior, HDRIPrior


def finite(x: float) -> float | None:
    """`x`, or None where it is not finite."""
    return x if math.isfinite(x) else None


def finite_tree(tree):
    """`tree` with every non-finite float replaced by None (JSON has no inf)."""
    if isinstance(tree, dict):
        return {k: finite_tree(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return [finite_tree(v) for v in tree]
    return finite(tree) if isinstance(tree, float) else tree


def validation_note(prior: AbstractPrior, folds: int) -> str:
    """How the winner was chosen and what the test metrics measure, in a sentence."""
    if isinstance(prior, HDRIPrior):
        n_train, n_test = len(prior.train_files), len(prior.test_files)
        held = (
            f"test metrics on {n_test} held-out files"
            if prior.has_test_files and prior.train_files != prior.test_files
            else "no held-out file (test metrics: none)"
            if not prior.has_test_files
            else "the single file serves as its own test (no held-out file)"
        )
        if folds:
            return (
                f"chosen by {folds}-fold validation over {n_train} training files (each "
                f"start and preset scored on files its optimisation did not see); {held}"
            )
        return f"chosen on new draws of the {n_train} training files; {held}"
    return "chosen on new draws of the prior's training stream; test metrics on its test stream"
