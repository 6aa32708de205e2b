"""How a design run ended."""

import equinox as eqx


class Outcome(eqx.Enumeration):
    """The outcome of `probeopt.optimize.design`. `Outcome[solution.outcome]` is its message.

    `successful`, `max_steps_reached` and `preset_kept` return a usable design; the others are
    failures, which `throw=True` raises as `DesignError`.
    """

    successful = "the design run finished its schedule and the design meets every constraint"
    max_steps_reached = (
        "the solver used all `steps` before meeting its own tolerance; the design meets every "
        "constraint but may improve with more `steps`"
    )
    nonfinite = "the loss or the design became non-finite (NaN or inf) in every start"
    invalid_partition = (
        "the optimised directions do not form a valid partition (coincident directions, or all "
        "in one hemisphere) in every start"
    )
    preset_kept = (
        "no optimised start beat the best preset start on the validation environments, so that "
        "preset is returned unchanged"
    )
    constraint_violated = (
        "no start met the fabrication constraints (minimum cell solid angle, maximum angle "
        "between a cell and its normal); the best infeasible design is returned"
    )


#: Outcomes that return a usable design.
USABLE = ("successful", "max_steps_reached", "preset_kept")


class DesignError(RuntimeError):
    """A design run failed (see `Outcome`)."""
