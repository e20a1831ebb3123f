"""Tests of vision_guidance_env.dynamics: the exact discretisation of eq. 9."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.profiles import examples
from vision_guidance_env.dynamics import (
    propagate_relative_components,
    propagate_relative_position,
    propagate_vehicle,
    propagate_vehicle_components,
    transition_matrices,
)

vec3 = arrays(np.float64, 3, elements=st.floats(-200.0, 200.0, allow_nan=False))
steps = st.floats(0.0, 2.0, allow_nan=False)


def test_transition_matrices_values() -> None:
    phi, g_k = transition_matrices(0.3)
    eye = np.eye(3)
    assert phi.shape == (6, 6)
    assert g_k.shape == (6, 3)
    np.testing.assert_array_equal(phi[:3, :3], eye)
    np.testing.assert_allclose(phi[:3, 3:], 0.3 * eye, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(phi[3:, :3], np.zeros((3, 3)))
    np.testing.assert_array_equal(phi[3:, 3:], eye)
    np.testing.assert_allclose(g_k[:3], -0.045 * eye, rtol=1e-14, atol=0)
    np.testing.assert_allclose(g_k[3:], -0.3 * eye, rtol=1e-14, atol=0)


def test_transition_is_a_semigroup() -> None:
    """Phi(d1) Phi(d2) = Phi(d1 + d2) and the forced parts compose like a held control."""
    phi1, g1 = transition_matrices(0.2)
    phi2, g2 = transition_matrices(0.5)
    phi12, g12 = transition_matrices(0.7)
    np.testing.assert_allclose(phi2 @ phi1, phi12, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(phi2 @ g1 + g2, g12, rtol=1e-14, atol=1e-15)


@settings(max_examples=examples(100))
@given(target=vec3, position=vec3, velocity=vec3, accel=vec3, dt=steps)
def test_propagation_equals_six_state_transition(
    target: np.ndarray, position: np.ndarray, velocity: np.ndarray, accel: np.ndarray, dt: float
) -> None:
    """[X; V] with X = X_t - X_v, V = -V_v follows x(k+1) = Phi x + G_k a (eq. 9)."""
    phi, g_k = transition_matrices(dt)
    x = np.concatenate([target - position, -velocity])
    x_next = phi @ x + g_k @ accel

    new_pos, new_vel = propagate_vehicle(position, velocity, accel, dt)
    rel = propagate_relative_position(target - position, velocity, accel, dt)

    scale = 1.0 + np.abs(x).max() + np.abs(accel).max()
    np.testing.assert_allclose(rel, x_next[:3], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(target - new_pos, x_next[:3], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(-new_vel, x_next[3:], rtol=0, atol=1e-12 * scale)


def _euler_constant_accel(
    position: np.ndarray, velocity: np.ndarray, accel: np.ndarray, dt: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """Fine-step explicit Euler of X' = V, V' = a (a held), deliberately not the closed form."""
    h = dt / n
    x = position.copy()
    v = velocity.copy()
    for _ in range(n):
        x = x + h * v
        v = v + h * accel
    return x, v


@pytest.mark.parametrize("dt", [0.05, 0.1, 1.0, 3.0])
def test_propagation_agrees_with_fine_step_integration(dt: float) -> None:
    rng = np.random.default_rng(12)
    position = rng.uniform(-100.0, 100.0, 3)
    velocity = rng.uniform(-20.0, 20.0, 3)
    accel = rng.uniform(-10.0, 10.0, 3)
    n = 20000
    x_num, v_num = _euler_constant_accel(position, velocity, accel, dt, n)
    new_pos, new_vel = propagate_vehicle(position, velocity, accel, dt)

    # explicit Euler under-counts the a t^2/2 term by exactly a dt^2 / (2 n)
    euler_bias = accel * dt * dt / (2 * n)
    np.testing.assert_allclose(new_pos - euler_bias, x_num, rtol=0, atol=1e-9 * (1 + dt**2))
    np.testing.assert_allclose(new_vel, v_num, rtol=0, atol=1e-9 * (1 + dt))
    # the closed form is not the zero-acceleration or a first-order update
    assert np.abs(new_pos - (position + velocity * dt)).max() > 1e-3 * dt**2

    target = rng.uniform(-100.0, 100.0, 3)
    rel = propagate_relative_position(target - position, velocity, accel, dt)
    np.testing.assert_allclose(rel + euler_bias, target - x_num, rtol=0, atol=1e-9 * (1 + dt**2))


def test_euler_reference_converges_to_closed_form() -> None:
    """Sanity of the reference integrator: the error falls like 1/n towards the closed form."""
    position = np.array([1.0, -2.0, 3.0])
    velocity = np.array([10.0, 2.0, 0.0])
    accel = np.array([3.0, -4.0, 5.0])
    exact, _ = propagate_vehicle(position, velocity, accel, 2.0)
    errors = [
        np.abs(_euler_constant_accel(position, velocity, accel, 2.0, n)[0] - exact).max()
        for n in (100, 1000)
    ]
    assert errors[1] < errors[0] / 9.0
    assert errors[1] < 1e-1


def test_zero_step_is_identity() -> None:
    position = np.array([1.0, 2.0, 3.0])
    velocity = np.array([-4.0, 5.0, 6.0])
    accel = np.array([7.0, 8.0, -9.0])
    new_pos, new_vel = propagate_vehicle(position, velocity, accel, 0.0)
    np.testing.assert_array_equal(new_pos, position)
    np.testing.assert_array_equal(new_vel, velocity)
    np.testing.assert_array_equal(
        propagate_relative_position(position, velocity, accel, 0.0), position
    )


def test_batch_axes_broadcast() -> None:
    rng = np.random.default_rng(3)
    position = rng.normal(size=(4, 5, 3))
    velocity = rng.normal(size=(5, 3))
    accel = rng.normal(size=(3,))
    dt = 0.25
    new_pos, new_vel = propagate_vehicle(position, velocity, accel, dt)
    rel = propagate_relative_position(position, velocity, accel, dt)
    assert new_pos.shape == (4, 5, 3)
    assert new_vel.shape == (5, 3)
    assert rel.shape == (4, 5, 3)
    for i in range(4):
        for j in range(5):
            p1, v1 = propagate_vehicle(position[i, j], velocity[j], accel, dt)
            np.testing.assert_allclose(new_pos[i, j], p1, rtol=1e-15, atol=1e-15)
            np.testing.assert_allclose(new_vel[j], v1, rtol=1e-15, atol=1e-15)
            r1 = propagate_relative_position(position[i, j], velocity[j], accel, dt)
            np.testing.assert_allclose(rel[i, j], r1, rtol=1e-15, atol=1e-15)


def test_component_propagation_is_the_array_propagation_bit_for_bit() -> None:
    """The float/array component forms compute eq. 9 in the same order as the array forms:
    the single env (floats) and the batched env (arrays) must agree exactly."""
    rng = np.random.default_rng(8)
    pos, vel, acc = (rng.normal(0.0, 30.0, (500, 3)) for _ in range(3))
    dt = 0.137
    p_arr, v_arr = propagate_vehicle(pos, vel, acc, dt)
    r_arr = propagate_relative_position(pos, vel, acc, dt)
    for i in range(len(pos)):
        p, v = propagate_vehicle_components(pos[i].tolist(), vel[i].tolist(), acc[i].tolist(), dt)
        assert p == p_arr[i].tolist() and v == v_arr[i].tolist()
        r = propagate_relative_components(pos[i].tolist(), vel[i].tolist(), acc[i].tolist(), dt)
        assert r == r_arr[i].tolist()
