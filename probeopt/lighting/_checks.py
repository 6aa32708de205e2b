"""Scalar argument checks shared by every layer of `probeopt.lighting` (trace-time, on Python
values): they sit below the layers and import nothing from them."""

import math
from collections.abc import Sequence

#: A plain number in a signature (beartype does not treat int as a float).
Number = float | int


def check_range(
    name: str, value: object, lo: Number, hi: Number, *, allow_equal: bool = True
) -> tuple[float, float]:
    """A (min, max) pair of finite floats with lo <= min <= max <= hi."""
    if (
        isinstance(value, str)
        or not isinstance(value, Sequence)
        or len(value) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise ValueError(f"`{name}` must be a pair (min, max) of numbers, got {value!r}")
    a, b = float(value[0]), float(value[1])
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= b <= hi):
        raise ValueError(f"`{name}` must satisfy {lo} <= min <= max <= {hi}, got {value!r}")
    if not allow_equal and a == b:
        raise ValueError(f"`{name}` must have min < max, got {value!r}")
    return a, b


def check_number(name: str, value: object, lo: Number, hi: Number) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"`{name}` must be a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"`{name}` must lie in [{lo}, {hi}], got {value!r}")
    return v


def check_int(name: str, value: object, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ValueError(f"`{name}` must be an integer >= {lo}, got {value!r}")
    return int(value)


def check_bool(name: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"`{name}` must be True or False, got {value!r}")
    return value
