"""Elementwise operations on Python floats (one env) or on numpy arrays (a batch): the kernels,
the mission rules and the laws are written once against ``Ops`` and run on either, bit for bit
alike where the operation is correctly rounded (``FLOAT_OPS``, ``ARRAY_OPS``)."""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Real = float | NDArray[np.float64]
"""A float (one env) or an array of a batch: the values the float-or-array kernels take."""


class Ops(Protocol):
    """The elementwise operations a float-or-array kernel uses (``FLOAT_OPS``, ``ARRAY_OPS``);
    each takes and returns floats, or arrays of one shape (booleans for the conditions)."""

    def sqrt(self, x: Any, /) -> Any: ...

    def log(self, x: Any, /) -> Any: ...

    def exp(self, x: Any, /) -> Any: ...

    def any(self, x: Any, /) -> Any:
        """Whether any entry is true."""
        ...

    def all(self, x: Any, /) -> Any:
        """Whether every entry is true."""
        ...

    def minimum(self, a: Any, b: Any, /) -> Any:
        """The smaller (a NaN kept, as numpy's)."""
        ...

    def maximum(self, a: Any, b: Any, /) -> Any:
        """The larger (a NaN kept)."""
        ...

    def clip(self, v: Any, lo: Any, hi: Any, /) -> Any: ...

    def where(self, c: Any, a: Any, b: Any, /) -> Any:
        """``a`` where ``c`` else ``b``."""
        ...

    def select(self, c: Any, a: tuple, b: tuple, /) -> tuple:
        """``a`` where ``c`` else ``b``, for tuples of components."""
        ...


class FloatOps:
    """sqrt / log / exp / any / all / min / max / clip / where / select on Python floats (no
    numpy call).

    Like numpy's, ``minimum``, ``maximum`` and ``clip`` keep a NaN (Python's min/max do not).
    """

    sqrt = staticmethod(math.sqrt)
    log = staticmethod(math.log)
    exp = staticmethod(math.exp)
    any = staticmethod(bool)  # whether any entry is true: a bool is its own
    all = staticmethod(bool)

    @staticmethod
    def minimum(a: float, b: float) -> float:
        return a if a <= b or a != a else b

    @staticmethod
    def maximum(a: float, b: float) -> float:
        return a if a >= b or a != a else b

    @staticmethod
    def clip(v: float, lo: float, hi: float) -> float:
        return lo if v < lo else hi if v > hi else v

    @staticmethod
    def where(c: bool, a: float, b: float) -> float:
        return a if c else b

    @staticmethod
    def select(c: bool, a: tuple, b: tuple) -> tuple:
        """``a`` where ``c`` else ``b``, for tuples of components."""
        return a if c else b


class ArrayOps:
    """The same operations on numpy arrays of a batch (elementwise)."""

    sqrt = staticmethod(np.sqrt)
    log = staticmethod(np.log)
    exp = staticmethod(np.exp)
    any = staticmethod(np.any)
    all = staticmethod(np.all)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    clip = staticmethod(np.clip)
    where = staticmethod(np.where)

    @staticmethod
    def select(c: NDArray[np.bool_], a: tuple, b: tuple) -> tuple:
        return tuple(np.where(c, x, y) for x, y in zip(a, b, strict=True))


FLOAT_OPS: Ops = FloatOps()
ARRAY_OPS: Ops = ArrayOps()


def ops_of(value: Any) -> Ops:
    """``FLOAT_OPS`` for a Python float (the single env), ``ARRAY_OPS`` for an array."""
    return FLOAT_OPS if isinstance(value, float) else ARRAY_OPS
