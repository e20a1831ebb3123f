"""A straightforward numpy implementation of one rendezvous step, for the benchmark only.

The same physics as ``VisionGuidance/Rendezvous-v0`` (paper scenario, inertial camera, no FOV
limit), written the textbook way with 3x3 numpy matrices: constant-acceleration propagation
(eq. 9), the pinhole measurement with range-dependent noise (eq. 6), and the EKF update with
an explicit Jacobian, ``np.linalg.inv`` and the Joseph form (eqs. 12-16). It is what the env's
float kernel is compared against; the package never imports it.
"""

from __future__ import annotations

import numpy as np


class NumpyRendezvous:
    """Minimal reset/step of the paper rendezvous, numpy matrices throughout."""

    def __init__(self, dt: float = 0.1, sigma: float = 1.0, a_max: float = 10.0) -> None:
        self.dt, self.sigma, self.a_max = dt, sigma, a_max
        self.L = np.eye(3)  # inertial camera, L_c = I

    def reset(self, seed: int = 0) -> np.ndarray:
        self.rng = np.random.default_rng(seed)
        self.target = np.array([100.0, 20.0, 20.0])  # [ft]
        self.pos = np.zeros(3)
        self.vel = np.array([10.0, 2.0, 0.0])  # [ft/s]
        self.est = self.target - self.pos - 20.0  # X_hat [ft]
        self.P = 400.0 * np.eye(3)  # [ft^2]
        self.t = 0.0
        return self._obs()

    def _obs(self) -> np.ndarray:
        iu = np.triu_indices(3)
        return np.concatenate(
            [self.est, self.P[iu], self.vel, [20.0 - self.t, 1.0], self.L[0]]
        ).astype(np.float32)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float]:
        a = self.a_max * np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        d = self.dt
        old_vel = self.vel.copy()
        self.pos = self.pos + self.vel * d + 0.5 * d * d * a  # (eq. 9)
        self.vel = self.vel + a * d
        self.t += d
        pred = self.est - old_vel * d - 0.5 * d * d * a  # (eq. 10)
        rel = self.target - self.pos
        cam = self.L @ rel
        z = cam[1:] / cam[0] + self.sigma / cam[0] * self.rng.standard_normal(2)  # (eq. 6)
        xc = self.L @ pred
        if cam[0] < 1.0 or xc[0] <= 0.0:  # the env's gating: min_depth 1 ft, depth_hat > 0
            self.est = pred
            return self._obs(), -0.5 * float(a @ a) * d
        h = xc[1:] / xc[0]
        H = np.hstack([-h[:, None], np.eye(2)]) @ self.L / xc[0]  # (eq. 15)
        R = (self.sigma / xc[0]) ** 2 * np.eye(2)  # (eq. 16)
        K = self.P @ H.T @ np.linalg.inv(H @ self.P @ H.T + R)  # (eq. 14)
        self.est = pred + K @ (z - h)  # (eq. 12)
        A = np.eye(3) - K @ H
        self.P = A @ self.P @ A.T + K @ R @ K.T  # (eq. 13, Joseph form)
        self.P = 0.5 * (self.P + self.P.T)
        reward = -0.5 * float(a @ a) * d
        return self._obs(), reward
