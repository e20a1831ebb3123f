"""Observation layout: one named-slice spec used by the envs to write and policies to read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

COV_INDEX = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
"""Order of the 6 covariance entries in an observation: P11, P22, P33, P12, P13, P23."""
_COV_ROWS = np.array([i for i, _ in COV_INDEX])
_COV_COLS = np.array([j for _, j in COV_INDEX])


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
    """Symmetric ``(..., 3, 3)`` covariance to its 6 entries ``(..., 6)`` in ``COV_INDEX`` order."""
    return P[..., _COV_ROWS, _COV_COLS]


def unpack_covariance(entries: NDArray) -> NDArray[np.float64]:
    """6 covariance entries ``(..., 6)`` back to a symmetric ``(..., 3, 3)`` float64 matrix."""
    e = np.asarray(entries, dtype=np.float64)
    P = np.empty(e.shape[:-1] + (3, 3))
    P[..., _COV_ROWS, _COV_COLS] = e
    P[..., _COV_COLS, _COV_ROWS] = e
    return P
