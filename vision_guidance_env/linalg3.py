"""3 x 3 matrices entry by entry, on floats or arrays (``ops``): the symmetric matrix of its 6
entries (``layout.COV_INDEX`` order), its inverse by the adjugate, a product."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from vision_guidance_env.ops import Ops


def sym3(e: Sequence) -> list[list[Any]]:
    """3 x 3 symmetric matrix (nested lists) from its 6 entries in ``COV_INDEX`` order."""
    a, d, f, b, c, g = e
    return [[a, b, c], [b, d, g], [c, g, f]]


def sym3_inverse(p: Sequence, ops: Ops) -> tuple[tuple, Any]:
    """``(P^-1, det P)`` of a symmetric 3 x 3 matrix given as its 6 entries (``COV_INDEX``),
    floats or arrays, by the adjugate (no LAPACK call). Where det P is not positive (a zero
    covariance of an obstacle not seen yet, a row whose result is discarded) the adjugate
    itself and 1."""
    a, d, f, b, c, e = p
    i00, i01, i02 = d * f - e * e, c * e - b * f, b * e - c * d
    i11, i12, i22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * i00 + b * i01 + c * i02
    det = ops.where(det > 0.0, det, 1.0)
    return (i00 / det, i11 / det, i22 / det, i01 / det, i02 / det, i12 / det), det


def mul3(a: Sequence, b: Sequence) -> list[list[Any]]:
    """The 3 x 3 product of nested lists (entries floats or arrays)."""
    return [[a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3)]
            for i in range(3)]  # fmt: skip
