"""A step's info as a row of numbers in shared memory, and the vector info made from the rows.

``FastStepAsyncVectorEnv`` moves each env's info from its worker to the main
process. Pickling it, unpickling it and merging the dicts with gymnasium's
``VectorEnv._add_info`` (two fresh arrays a key, filled one env at a time) cost the
main process 20-30 us a step with two workers, about as much as a control tick.
An info of the arena's envs is four plain numbers (``tick``, ``t``, ``trial``,
``d_star``), so instead:

- the worker writes an info whose values are all ``int``, ``float`` or ``bool``
  (at most ``INFO_VALUES`` of them, string keys) as one row of float64 / int64
  slots, and its keys and types (the ``Schema``) only when they change;
- when every env's row has the same schema, the main process makes each key's
  array with one copy of the table's columns a type, and all the masks with one
  allocation: the same keys in the same order, the same dtypes (``int`` gives
  int64, ``float`` float64, ``bool`` bool, as ``np.zeros(n, dtype=type(value))``)
  and values as ``_add_info`` gives;
- any other case (an env whose info has another key, as ``outcome`` at the end of a
  trial; a nested ``final_info``; a key starting with ``_``) goes through
  ``_add_info`` itself, env by env.
"""

from __future__ import annotations

import pickle
from typing import Any, NamedTuple

import numpy as np

INFO_VALUES = 32  # an env's row of info values
_KINDS: dict[type, Any] = {int: np.int64, float: np.float64, bool: np.bool_}


class Schema(NamedTuple):
    keys: tuple[str, ...]
    types: tuple[type, ...]

    @property
    def columnar(self) -> bool:
        """Whether ``merge`` gives ``_add_info``'s result (a key ``_x`` would meet a mask)."""
        return not any(k.startswith("_") for k in self.keys)

    def decode(self, floats: np.ndarray, ints: np.ndarray) -> dict[str, Any]:
        """The info dict of one env's row."""
        out: dict[str, Any] = {}
        for j, (key, kind) in enumerate(zip(self.keys, self.types, strict=True)):
            out[key] = float(floats[j]) if kind is float else kind(int(ints[j]))
        return out


def schema_of(info: dict[str, Any]) -> Schema | None:
    """The info's schema if its row can carry it, else None."""
    types = tuple(map(type, info.values()))
    if len(types) > INFO_VALUES or any(t not in _KINDS for t in types):
        return None
    keys = tuple(info)
    if not all(type(k) is str for k in keys):
        return None
    return Schema(keys, types)


class RowWriter:
    """The worker's side: writes infos into its row, and says when the schema changed."""

    def __init__(self, floats: np.ndarray, ints: np.ndarray) -> None:
        self._floats, self._ints = floats.data, ints.data
        self._keys: tuple[str, ...] | None = None
        self._types: tuple[type, ...] | None = None
        self.new_schema: Schema | None = None  # after ``write``: the schema to send, if new

    def forget(self) -> None:
        """Send the schema with the next row again."""
        self._keys = self._types = None

    def write(self, info: dict[str, Any]) -> bool:
        """Write ``info`` into the row; False if the row cannot carry it (then pickle it)."""
        types = tuple(map(type, info.values()))
        keys = tuple(info)
        same = types == self._types and keys == self._keys
        schema = None
        if not same:
            schema = schema_of(info)
            if schema is None:
                return False
        floats, ints = self._floats, self._ints
        try:
            for j, (value, kind) in enumerate(zip(info.values(), types, strict=True)):
                if kind is float:
                    floats[j] = value
                else:
                    ints[j] = value
        except (ValueError, OverflowError, TypeError):  # an int beyond int64
            self.forget()
            return False
        self.new_schema = schema
        if schema is not None:
            self._keys, self._types = keys, types
        return True


def dump_schema(schema: Schema) -> bytes:
    return pickle.dumps(tuple(schema), protocol=pickle.HIGHEST_PROTOCOL)


class Plan:
    """The main process's side for one schema: which columns make which key's array."""

    def __init__(self, schema: Schema) -> None:
        self.schema = schema
        self.columnar = schema.columnar
        self._width = len(schema.keys)
        self._kinds = set(schema.types)
        self._masks = np.ones((self._width, 1), dtype=np.bool_)
        pairs = enumerate(zip(schema.keys, schema.types, strict=True))
        self._items = [(j, key, f"_{key}", kind) for j, (key, kind) in pairs]

    def merge(self, floats: np.ndarray, ints: np.ndarray) -> dict[str, Any]:
        """``_add_info``'s vector info when every env's row has this schema.

        A copy of the used columns a type (each key's array is a row of one of them),
        the masks a row of one array of ``True``s: a handful of numpy calls a step
        whatever the number of keys.
        """
        w, kinds = self._width, self._kinds
        by_kind: dict[type, np.ndarray] = {}
        if float in kinds:
            by_kind[float] = floats.T[:w].copy()
        if int in kinds:
            by_kind[int] = ints.T[:w].copy()
        if bool in kinds:
            by_kind[bool] = ints.T[:w] != 0
        n = floats.shape[0]
        if self._masks.shape[1] != n:
            self._masks = np.ones((w, n), dtype=np.bool_)
        masks = self._masks.copy()
        out: dict[str, Any] = {}
        for j, key, mask_key, kind in self._items:
            out[key] = by_kind[kind][j]
            out[mask_key] = masks[j]
        return out


class Plans:
    """One ``Plan`` a schema, so that envs of the same schema share the same object."""

    def __init__(self) -> None:
        self._plans: dict[Schema, Plan] = {}

    def get(self, blob: bytes | memoryview) -> Plan:
        keys, types = pickle.loads(blob)
        schema = Schema(tuple(keys), tuple(types))
        plan = self._plans.get(schema)
        if plan is None:
            plan = self._plans[schema] = Plan(schema)
        return plan
