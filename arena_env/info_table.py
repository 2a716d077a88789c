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
        cols: dict[type, list[int]] = {float: [], int: [], bool: []}
        self._where: list[tuple[str, type, int]] = []
        for j, (key, kind) in enumerate(zip(schema.keys, schema.types, strict=True)):
            self._where.append((key, kind, len(cols[kind])))
            cols[kind].append(j)
        self._cols = {k: np.array(v, dtype=np.intp) for k, v in cols.items() if v}

    def merge(self, floats: np.ndarray, ints: np.ndarray) -> dict[str, Any]:
        """``_add_info``'s vector info when every env's row has this schema."""
        n = floats.shape[0]
        groups: dict[type, np.ndarray] = {}
        for kind, cols in self._cols.items():
            if kind is float:
                groups[kind] = floats.T[cols]
            elif kind is int:
                groups[kind] = ints.T[cols]
            else:
                groups[kind] = ints.T[cols] != 0
        masks = np.ones((len(self._where), n), dtype=np.bool_)
        out: dict[str, Any] = {}
        for j, (key, kind, row) in enumerate(self._where):
            out[key] = groups[kind][row]
            out[f"_{key}"] = masks[j]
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
