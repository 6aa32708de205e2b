"""`prior_from_json`: rebuild a prior from the JSON its `describe()` wrote (a design's `prior`)."""

from collections.abc import Mapping

from ._hdri import HDRIPrior
from ._indoor import IndoorPrior
from ._prior import AbstractPrior
from ._sunpath import SunPathPrior

_KINDS = {"indoor": IndoorPrior, "sunpath": SunPathPrior, "hdri": HDRIPrior}


def prior_from_json(obj: Mapping) -> AbstractPrior:
    """The prior that `obj` describes: the inverse of `AbstractPrior.describe()`.

    **Arguments:**

    - `obj`: a mapping with `kind` "indoor", "sunpath" or "hdri" and that prior's
      constructor arguments (informational keys written by `describe()` are accepted).

    **Returns:** an `IndoorPrior`, `SunPathPrior` or `HDRIPrior`; sampling it with the same key
    gives the same environments as the prior that was described.

    **Raises:** `ValueError` for a missing or unknown `kind` or unknown keys.
    """
    if not isinstance(obj, Mapping):
        raise ValueError(f"a prior must be a JSON object, got {type(obj).__name__}")
    kind = obj.get("kind")
    if kind not in _KINDS:
        raise ValueError(f"prior `kind` must be one of {sorted(_KINDS)}, got {kind!r}")
    return _KINDS[kind].from_json(dict(obj))
