"""Point-mass kinematics of the vehicle and its relative state to a stationary point.

All functions are pure. The array functions broadcast over any leading batch axes: a position
has shape ``(..., 3)`` [ft], a velocity ``(..., 3)`` [ft/s], an acceleration ``(..., 3)``
[ft/s^2]; the ``*_components`` functions take the three components of each vector (floats,
or arrays of one shape) and compute the same expressions in the same order.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env.ops import Ops, Real

Array = NDArray[np.float64]


def propagate_vehicle(
    position: Array, velocity: Array, accel: Array, dt: float
) -> tuple[Array, Array]:
    """Exact discretisation of X_v' = V_v, V_v' = a_v with a held constant over ``dt``.

    (eq. 1, 9): X_v(k+1) = X_v + V_v d + a d^2/2, V_v(k+1) = V_v + a d.

    Args:
        position: vehicle position X_v, shape ``(..., 3)`` [ft].
        velocity: vehicle velocity V_v, shape ``(..., 3)`` [ft/s].
        accel: vehicle acceleration a_v, shape ``(..., 3)`` [ft/s^2].
        dt: step d [s].

    Returns:
        ``(position, velocity)`` at t + dt, same shapes.
    """
    new_position = position + velocity * dt + (0.5 * dt * dt) * accel  # (eq. 9) [ft]
    new_velocity = velocity + accel * dt  # (eq. 9) [ft/s]
    return new_position, new_velocity


def propagate_relative_position(
    rel_position: Array, vehicle_velocity: Array, accel: Array, dt: float
) -> Array:
    """Relative position X = X_t - X_v of a stationary point after one step (eq. 3, 9).

    With V = -V_v: X(k+1) = X + V d - a d^2/2 (the relative position falls as the vehicle
    accelerates towards it).

    Args:
        rel_position: X, shape ``(..., 3)`` [ft].
        vehicle_velocity: V_v, shape ``(..., 3)`` [ft/s].
        accel: a_v, shape ``(..., 3)`` [ft/s^2].
        dt: step d [s].

    Returns:
        X at t + dt, shape ``(..., 3)`` [ft].
    """
    return rel_position - vehicle_velocity * dt - (0.5 * dt * dt) * accel  # (eq. 9, 10) [ft]


def transition_matrices(dt: float) -> tuple[Array, Array]:
    """Discrete transition of the 6-state relative system x = [X; V] (eq. 9).

    Returns:
        ``(Phi, G_k)``: Phi = [[I, d I], [0, I]] of shape ``(6, 6)`` and
        G_k = -[d^2/2 I; d I] of shape ``(6, 3)``.
    """
    eye = np.eye(3)
    phi = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])  # (eq. 9)
    g_k = -np.vstack([0.5 * dt * dt * eye, dt * eye])  # (eq. 9)
    return phi, g_k


def propagate_vehicle_components(
    position: Sequence, velocity: Sequence, accel: Sequence, dt: Real
) -> tuple[list, list]:
    """``propagate_vehicle`` on the three components of each vector (eq. 1, 9).

    The components may be Python floats (the single env: no numpy call) or arrays of one
    common shape (the component-major batched env).

    Args:
        position: (X, Y, Z) of X_v [ft].
        velocity: (X, Y, Z) of V_v [ft/s].
        accel: (X, Y, Z) of a_v [ft/s^2].
        dt: step d [s].

    Returns:
        ``([X, Y, Z], [VX, VY, VZ])`` at t + dt.
    """
    x, y, z = position
    vx, vy, vz = velocity
    ax, ay, az = accel
    h = 0.5 * dt * dt
    return (
        [x + vx * dt + h * ax, y + vy * dt + h * ay, z + vz * dt + h * az],  # (eq. 9) [ft]
        [vx + ax * dt, vy + ay * dt, vz + az * dt],  # (eq. 9) [ft/s]
    )


def propagate_relative_components(
    rel_position: Sequence, vehicle_velocity: Sequence, accel: Sequence, dt: Real
) -> list:
    """``propagate_relative_position`` on the three components of each vector (eq. 3, 9).

    Components are floats or arrays of one common shape, as in
    ``propagate_vehicle_components``. Returns [X, Y, Z] of X at t + dt [ft].
    """
    x, y, z = rel_position
    vx, vy, vz = vehicle_velocity
    ax, ay, az = accel
    h = 0.5 * dt * dt
    return [x - vx * dt - h * ax, y - vy * dt - h * ay, z - vz * dt - h * az]  # (eq. 9, 10)


CLOSEST_APPROACH_FRACTIONS = tuple(k / 8.0 for k in range(9))
"""Fractions of a step at which the closest approach to an obstacle is sampled (8 sub-steps)."""


def closest_approach_components(
    start: Sequence, velocity: Sequence, accel: Sequence, dt: Real, points: Sequence,
    best: Sequence, ops: Ops,
) -> list:  # fmt: skip
    """Squared closest approach to each point along one step's exact path (eq. 9), sampled at
    ``CLOSEST_APPROACH_FRACTIONS`` of the step, folded into the running minima ``best``.

    Components are floats (one env) or arrays of one shape (a batch), as in
    ``propagate_vehicle_components``.

    Args:
        start, velocity, accel: X_v [ft], V_v [ft/s], a_v [ft/s^2] at the start of the step.
        dt: step d [s] (a float, or an array for a batch).
        points: per point, its (x, y, z) [ft].
        best: per point, the squared closest approach so far [ft^2].
        ops: elementwise operations for the components (``ops.FLOAT_OPS`` or
            ``ops.ARRAY_OPS``).

    Returns:
        The updated squared minima, a list with one entry per point [ft^2].
    """
    best = list(best)
    for frac in CLOSEST_APPROACH_FRACTIONS:
        (px, py, pz), _ = propagate_vehicle_components(start, velocity, accel, frac * dt)
        for i, (qx, qy, qz) in enumerate(points):
            dx, dy, dz = qx - px, qy - py, qz - pz
            best[i] = ops.minimum(best[i], dx * dx + dy * dy + dz * dz)
    return best
