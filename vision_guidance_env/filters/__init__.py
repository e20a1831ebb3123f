"""The filters: the paper's EKF and the alternatives beside it (``filter`` config key), each a
model of the ``Filter`` protocol (``base``), registered once in ``FILTERS`` by its state size
(3: a stationary point's relative position X; 6: a moving point's [X; V]) and config name.

The paper's EKF (``"ekf"``, ``ekf.PositionFilter``) is Cartesian and linearised at the
estimate; with a large range error and little parallax it becomes overconfident (its average
NEES far above the chi-square band). Three alternatives for the 3-state missions
(``Rendezvous``, ``ObstacleAvoidance``), each written once in the kernels' float-or-array style
(floats for the single env, arrays of one shape for the batched env):

- ``"idp"``, ``idp.InverseDepthFilter``: the inverse-depth parametrisation of monocular SLAM
  (Civera, Davison and Montiel, IEEE T-RO 2008), anchored at the vehicle's position at the
  point's first measurement. The point is X = B + (u0 + alpha v1 + beta v2) / rho, with B the
  anchor relative to the vehicle [ft], (u0, v1, v2) an orthonormal frame, alpha, beta the
  point's bearing in that frame's tangent plane and rho the inverse depth along u0 [1/ft];
  the filter state is s = (alpha, beta, rho). rho X = rho B + u0 + alpha v1 + beta v2 is
  linear in s and the pinhole projection is scale-free, so the measurement is smooth down to
  rho = 0 (a point at infinity): with c = L_c (rho X) the depth-scaled measurement
  c0 (z - h) = M G (s - s_hat) + noise, M = Hbar L_c (eq. 15), G = [v1, v2, B], of variance
  sigma^2 rho^2 (eq. 16's R = sigma^2/Xc^2 I times c0^2, c0 = rho Xc). After each update the
  frame is turned onto the new bearing (``idp.recentre``: alpha = beta = 0, the same point and
  first-order covariance). Initialised at the first measurement from the image point and the
  prior (``InverseDepthFilter``'s docstring); until then it publishes the prior.
- ``"iekf"``, ``iekf.IteratedFilter``: the iterated EKF (Gauss-Newton on the measurement), the
  paper's Cartesian state and prediction, the update relinearised ``iekf.ITERATIONS`` times at
  the new estimate (an iterate behind the camera is not taken).
- ``"bank"``, ``bank.RangeBankFilter``: a range-parameterised bank of ``bank.BANK_SIZE``
  iterated EKFs (a Gaussian sum; Peach 1995), placed at the first measurement along the
  measured line of sight at geometrically spaced depths over the prior's, weighted by each
  one's likelihood of the image points; it publishes the mixture's mean and covariance.

The moving target's 6-state [X; V] filter has two alternatives: ``"iekf"``
(``iekf.IteratedPositionVelocityFilter``, the same iteration on the 6-state update) and
``"idp"`` (``idp.InverseDepthPositionVelocityFilter``: the anchored inverse depth of the
target's position at its first measurement and its velocity scaled by that inverse depth,
w = rho V_t, so that rho X stays linear in the state; ``_ud6.update6_full``).

The observation keeps its meaning with any filter: the Cartesian relative estimate X_hat and
its covariance. For ``"idp"`` they are the first-order transform of (s, P_s): X_hat = B +
(u0 + alpha v1 + beta v2) / rho, P = J P_s J^T, J = dX/ds = [v1 / rho, v2 / rho,
-(X_hat - B) / rho] (tested against a Monte Carlo of the filter's own Gaussian).

State layout (what the envs store per point, ``size`` observable entries first): ``"idp"``
x = (X_hat (3) [ft], alpha, beta, rho [1/ft], B (3) [ft], u0 (3), v1 (3), v2 (3), the
not-yet-measured flag), 19 entries; its covariance (P (6) [ft^2], P_s (6)), both in
``layout.COV_INDEX`` order, 12 entries.

``_ud6`` holds the 6-state U D U^T updates and the inverse-depth J P J^T unrolled, written by
``gen_ud6.py`` beside it (``python -m vision_guidance_env.filters.gen_ud6``).
"""

from __future__ import annotations

from vision_guidance_env.filters.bank import RangeBankFilter
from vision_guidance_env.filters.base import Filter
from vision_guidance_env.filters.ekf import PositionFilter, PositionVelocityFilter
from vision_guidance_env.filters.idp import InverseDepthFilter, InverseDepthPositionVelocityFilter
from vision_guidance_env.filters.iekf import IteratedFilter, IteratedPositionVelocityFilter
from vision_guidance_env.filters.published import CONDITION_BOUND, condition_floor

FILTERS: dict[int, dict[str, type[Filter]]] = {
    3: {
        "ekf": PositionFilter,
        "idp": InverseDepthFilter,
        "iekf": IteratedFilter,
        "bank": RangeBankFilter,
    },
    6: {
        "ekf": PositionVelocityFilter,
        "iekf": IteratedPositionVelocityFilter,
        "idp": InverseDepthPositionVelocityFilter,
    },
}
"""The registry: state size (3: a stationary point's X; 6: a moving point's [X; V]) ->
``filter`` config value -> its model (the config values in the order the errors and the
drawn configurations use)."""


def filter_names(size: int) -> tuple[str, ...]:
    """The ``filter`` values with a model of ``size`` states (3 or 6), in registry order."""
    return tuple(FILTERS.get(size, {}))


def filter_model(name: str, size: int) -> type[Filter]:
    """The model of ``filter=name`` for ``size`` states.

    Raises:
        ValueError: no such filter for that size, naming the valid ones.
    """
    models = FILTERS.get(size, {})
    if name not in models:
        raise ValueError(
            f"filter must be one of {list(models)} for a {size}-state filter, got {name!r}"
        )
    return models[name]


__all__ = [
    "CONDITION_BOUND",
    "FILTERS",
    "Filter",
    "InverseDepthFilter",
    "InverseDepthPositionVelocityFilter",
    "IteratedFilter",
    "IteratedPositionVelocityFilter",
    "PositionFilter",
    "PositionVelocityFilter",
    "RangeBankFilter",
    "condition_floor",
    "filter_model",
    "filter_names",
]
