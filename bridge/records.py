"""Kernel parameters by name: numba record dtypes generated from dataclasses.

A ``@njit`` kernel reads ``p.kp`` from a record as fast as ``p[K_P]`` from a float array
(a field access is a fixed offset), so a parameter is named once, as a dataclass field, and
no table of integer indices has to be kept in step with it. Both the plant and the
controller use it, which is why it lives here.
"""

import dataclasses
import functools
import typing
from collections.abc import Iterable, Mapping

import numpy as np

Record = typing.Any
"""One element of a structured array, read by field name inside ``@njit`` kernels
(``par.u_max``); numba ignores annotations. numpy types such an element as ``np.void``, which
has no named fields, so a kernel's record parameters are annotated ``Record``."""

_FIELD_TYPES = {float: np.float64, int: np.int64, bool: np.bool_, complex: np.complex128}


def record_dtype(cls: type, exclude: Iterable[str] = ()) -> np.dtype:
    """One record field per dataclass field of ``cls`` (float, int, bool or complex), in the
    dataclass's order; ``exclude`` names fields that are not kernel parameters.

    The same arguments give the same dtype object: numba finds a structured array's type
    through its dtype, and one equal to a known dtype but not the same object costs a
    field-by-field comparison at every call (microseconds, measured).
    """
    return _record_dtype(cls, frozenset(exclude))


@functools.cache
def _record_dtype(cls: type, skip: frozenset[str]) -> np.dtype:
    hints = typing.get_type_hints(cls)
    layout = []
    for item in dataclasses.fields(cls):
        if item.name in skip:
            continue
        kind = _FIELD_TYPES.get(hints[item.name])
        if kind is None:
            raise TypeError(f"{cls.__name__}.{item.name}: {hints[item.name]} has no record "
                            "type (exclude it)")
        layout.append((item.name, kind))
    return np.dtype(layout, align=True)


def make_records(dtype: np.dtype, rows: Iterable[Mapping[str, object]]) -> np.ndarray:
    """A structured array of ``dtype``, one element per mapping; every field must be given
    and no other (a misspelt name is an error, not a silent zero)."""
    rows = list(rows)
    out = np.zeros(len(rows), dtype=dtype)
    names = set(dtype.names or ())
    for k, values in enumerate(rows):
        missing, extra = names - set(values), set(values) - names
        if missing or extra:
            raise ValueError(f"record {dtype}: missing {sorted(missing)}, unknown {sorted(extra)}")
        for name, value in values.items():
            out[k][name] = value
    return out


def make_record(dtype: np.dtype, values: Mapping[str, object]) -> np.ndarray:
    """A length-1 array of ``dtype`` (a kernel takes ``array[0]`` or the array itself)."""
    return make_records(dtype, [values])


def record_bytes(records: np.ndarray) -> np.ndarray:
    """The bytes of a contiguous record array (shared, not copied), for a kernel that views
    them as the dtype again (``buf.view(DTYPE)[0]``): numba's dispatcher types a numeric
    array argument by a table lookup but a structured one through a dict keyed by a new
    tuple, about 150 ns a call and argument, as much as a short kernel's work."""
    return records.view(np.uint8)
