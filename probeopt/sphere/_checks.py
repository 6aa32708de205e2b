"""Trace-time validation of directions and sizes (static shapes and values only)."""

import operator

from jaxtyping import Array, Shaped


def check_directions(name: str, d: Shaped[Array, "..."]) -> None:
    """Raise a `ValueError` unless `d` is an array of 3-vectors, shape `(..., 3)`.

    A static (trace-time) check of the shape only: it does not test that the vectors are unit.

    **Arguments:**

    - `name`: the argument's name, quoted in the message.
    - `d`: the array to check, any shape.

    **Raises:** `ValueError` "`name` must have shape (..., 3), got (…)" otherwise.
    """
    if d.ndim < 1 or d.shape[-1] != 3:
        raise ValueError(f"`{name}` must have shape (..., 3), got {tuple(d.shape)}")


def check_positive_int(name: str, value: object) -> int:
    """Return ``value`` as an int, raising a ValueError unless it is an integer >= 1."""
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"`{name}` must be an integer >= 1, got {value!r}") from None
    if as_int < 1:
        raise ValueError(f"`{name}` must be an integer >= 1, got {value!r}")
    return as_int


def check_lmax(value: object) -> int:
    """Return ``lmax`` as an int, raising a ValueError unless it is an integer >= 0."""
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"`lmax` must be an integer >= 0, got {value!r}") from None
    if as_int < 0:
        raise ValueError(f"`lmax` must be an integer >= 0, got {value!r}")
    return as_int
