"""Observation layout: one named-slice spec used by the envs to write and policies to read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


def cov_index(n: int) -> tuple[tuple[int, int], ...]:
    """Order of the n (n + 1) / 2 entries of a symmetric n x n covariance, everywhere in the
    package (observation, filter kernels, laws): the diagonal, then the upper triangle row by
    row. For n = 3: P11, P22, P33, P12, P13, P23."""
    return tuple((i, i) for i in range(n)) + tuple(
        (i, j) for i in range(n) for j in range(i + 1, n)
    )


COV_INDEX = cov_index(3)
"""Order of the 6 entries of a 3 x 3 covariance: P11, P22, P33, P12, P13, P23."""
COV6_INDEX = cov_index(6)
"""Order of the 21 entries of a 6 x 6 covariance (position then velocity states): the
diagonal P11 ... P66, then P12, P13, ..., P16, P23, ..., P56."""


BOUND_POSITION = 1.0e5  # [ft]
BOUND_COVARIANCE = 1.0e9  # [ft^2]
BOUND_VELOCITY = 1.0e4  # [ft/s]
BOUND_TIME = 1.0e5  # [s]


@dataclass(frozen=True)
class Field:
    """One named block of the observation vector.

    Bounds are finite (observations are clipped to them) and far outside any value a working
    filter reaches.
    """

    name: str
    size: int
    unit: str
    description: str
    low: float = -BOUND_POSITION
    high: float = BOUND_POSITION


VELOCITY_FIELD = Field(
    "velocity", 3, "ft/s", "vehicle velocity V_v (inertial)", -BOUND_VELOCITY, BOUND_VELOCITY
)
BORESIGHT_FIELD = Field(
    "boresight", 3, "-", "unit camera optical axis at t (first row of L_c)", -1.0, 1.0
)


@dataclass
class ObservationLayout:
    """Ordered fields of a flat observation vector, with named slices."""

    fields: list[Field]
    slices: dict[str, slice] = field(init=False)
    size: int = field(init=False)

    def __post_init__(self) -> None:
        self.slices = {}
        start = 0
        for f in self.fields:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        return self.slices[name]

    def bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Lower and upper bounds of the observation Box, shape ``(size,)`` each."""
        low = np.concatenate([np.full(f.size, f.low) for f in self.fields]).astype(np.float32)
        high = np.concatenate([np.full(f.size, f.high) for f in self.fields]).astype(np.float32)
        return low, high

    def markdown(self) -> str:
        """The layout as a markdown table (rendered into env docstrings and the README)."""
        rows = ["| Index | Name | Unit | Description |", "|---|---|---|---|"]
        for f in self.fields:
            s = self.slices[f.name]
            idx = str(s.start) if f.size == 1 else f"{s.start}-{s.stop - 1}"
            rows.append(f"| {idx} | `{f.name}` | {f.unit} | {f.description} |")
        return "\n".join(rows)


def pack_covariance(P: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric ``(..., n, n)`` covariance to its entries ``(..., n (n + 1) / 2)`` in
    ``cov_index(n)`` order (6 entries for n = 3)."""
    rows, cols = zip(*cov_index(P.shape[-1]), strict=True)
    return P[..., list(rows), list(cols)]


def unpack_covariance(entries: NDArray) -> NDArray[np.float64]:
    """Covariance entries ``(..., n (n + 1) / 2)`` in ``cov_index(n)`` order back to a
    symmetric ``(..., n, n)`` float64 matrix (n = 3 for 6 entries, 6 for 21)."""
    e = np.asarray(entries, dtype=np.float64)
    n = int(round((np.sqrt(8 * e.shape[-1] + 1) - 1) / 2))
    if n * (n + 1) // 2 != e.shape[-1]:
        raise ValueError(f"{e.shape[-1]} entries are no symmetric matrix's n (n + 1) / 2")
    rows, cols = (list(v) for v in zip(*cov_index(n), strict=True))
    P = np.empty(e.shape[:-1] + (n, n))
    P[..., rows, cols] = e
    P[..., cols, rows] = e
    return P
