"""A read-only, hashable JSON mapping, so that design metadata can be a static pytree field."""

import json
from collections.abc import Iterator, Mapping
from typing import Any


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return Metadata(value)
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, Metadata):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


class Metadata(Mapping[str, Any]):
    """An immutable mapping of JSON values (str keys; str, number, bool, None, lists, mappings).

    Equality and hashing go by content, so a ``ProbeDesign`` with metadata can be a static
    argument of ``jax.jit`` and two designs read from the same file compare equal.
    """

    __slots__ = ("_data", "_key")

    def __init__(self, data: Mapping[str, Any] | None = None):
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise ValueError(f"metadata must be a JSON object, got {type(data).__name__}")
        for key in data:
            if not isinstance(key, str):
                raise ValueError(f"metadata keys must be strings, got {key!r}")
        self._data = {k: _freeze(v) for k, v in data.items()}
        try:
            self._key = json.dumps(self.to_json(), sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise ValueError(f"metadata must hold only finite JSON values: {e}") from None

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Metadata):
            return self._key == other._key
        if isinstance(other, Mapping):
            return self == Metadata(other)
        return NotImplemented

    def __repr__(self) -> str:
        return f"Metadata({self._key})"

    def to_json(self) -> dict[str, Any]:
        """A plain, mutable ``dict`` copy."""
        return _thaw(self)
