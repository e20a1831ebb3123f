"""The filter protocol: what a mission's filter model gives the envs and the policies.

A filter model holds no per-point state: the envs store each point's state ``x`` and covariance
``p`` (tuples of floats in the single env, of ``(B,)`` arrays in the batched env) and call the
model's kernels on them, so one model serves both envs bit for bit. The split follows the usual
predictor / updater one: ``predict`` moves ``(x, p)`` over a step, ``update`` folds in an image
point; ``position_cov`` and ``observed_cov`` are what the observation publishes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from vision_guidance_env.ops import Real


class Filter(Protocol):
    """A filter model of one point (``vision_guidance_env.filters.FILTERS``).

    Shapes: a state is ``state_size`` entries, the published estimate its first ``size``
    (X_hat [ft]; then V_hat [ft/s] for the 6-state [X; V]); a covariance is ``cov_size``
    stored entries, the published one the first 6 (``layout.COV_INDEX``, [ft^2]) or 21
    (``layout.COV6_INDEX``, [ft^2, ft^2/s, ft^2/s^2]). Each entry is a float or an array of
    the batch's shape.
    """

    name: str
    """The ``filter`` config value."""
    size: int
    """Entries of the estimate the observation publishes (3: X_hat; 6: [X_hat; V_hat])."""
    state_size: int
    """Entries of the stored state (``size`` first)."""
    cov_size: int
    """Entries of the stored covariance (the published ones first)."""
    unseen_cov: tuple[float, ...]
    """The covariance published for a point not yet seen (keeps the kernels finite)."""
    q: float
    """The white acceleration density of the point [ft^2/s^3] in ``predict`` (0: none)."""

    def initial(self, position: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """``(x, p)`` at first sight of a point at ``position`` [ft] (the prior), the vehicle
        at ``vehicle_velocity`` [ft/s], with the prior's std ``p0_std`` [ft]."""
        ...

    def placeholder(self, axis: Sequence, vehicle_velocity: Sequence, p0_std: float) -> tuple:
        """A state the update may run on where its result is discarded (a batch's rows not
        updated), at the point ``axis`` [ft] (a unit vector: every projection finite)."""
        ...

    def predict(
        self, x: Sequence, p: Sequence, vehicle_velocity: Sequence, accel: Sequence, d: Real
    ) -> tuple:
        """``(x^-, p^-)`` after a step of ``d`` [s] with V_v(t_k) [ft/s] and a_v [ft/s^2]."""
        ...

    def update(self, x: Sequence, p: Sequence, z: Sequence, att: Sequence, sigma: float) -> tuple:
        """``(x, p)`` after the image point ``z`` (2 entries) seen with the camera attitude
        ``att`` (9 entries, L_c row-major) and the image noise ``sigma``."""
        ...

    def position_cov(self, p: Sequence) -> Sequence:
        """The 6 entries (``COV_INDEX``) of the position block of ``p`` [ft^2]."""
        ...

    def observed_cov(self, p: Sequence) -> tuple:
        """The covariance's published entries as the observation holds them."""
        ...
