"""The image-noise stream of one env (eq. 6), shared by the single and the batched env.

Each step a visible point's image point gets two standard normals nu from the env's generator
(scaled by sigma / Xc, eqs. 5-6). Drawing them one step at a time costs a numpy call per step,
so the stream draws a block: as many steps as surely remain in the episode (at least one, at
most ``BLOCK``), in the order per-step draws would give. An episode that ends before its block
is used up (a reset mid-episode, a time limit) gives back the draws of the steps it never
took, so the generator then stands where per-step draws would have left it and the next
episode's scenario is the same either way.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.missions.base import TIME_EPS

BLOCK = 256
"""Most steps of image noise drawn at once."""


class NoiseStream:
    """One env's image noise, drawn in blocks from its generator ``rng``.

    Args:
        rng: the env's generator (``reset(seed=...)`` makes it); the stream draws from it in
            turn with the env's other draws (scenario, first-sight errors).
        n_points: points per step (two normals each).
        dt: the mission's step [s] (sizes the blocks from the time to go).
    """

    __slots__ = ("rng", "n_points", "dt", "steps", "_state")

    def __init__(self, rng: np.random.Generator, n_points: int, dt: float) -> None:
        self.rng = rng
        self.n_points = n_points
        self.dt = dt
        self.steps = 0  # steps in the block drawn last (0: none outstanding)
        self._state: dict[str, Any] = {}  # the generator's state before that block

    def block(self, T: float) -> NDArray[np.float64]:
        """The next block, shape ``(steps, n_points, 2)``: one row per step for as many steps
        as surely remain at time to go ``T`` [s], at least 1 and at most ``BLOCK``."""
        steps = min(max(1, int((T - TIME_EPS) / self.dt)), BLOCK)
        self._state = dict(self.rng.bit_generator.state)
        self.steps = steps
        return self.rng.standard_normal((steps, self.n_points, 2))

    def give_back(self, used: int) -> None:
        """End the episode having used ``used`` steps of the last block: the draws of the
        rest are given back (the generator set to where ``used`` per-step draws leave it)."""
        if used < self.steps:
            self.rng.bit_generator.state = self._state
            self.rng.standard_normal(2 * self.n_points * used)
        self.steps = 0
