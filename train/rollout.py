"""The one episode loop of the evaluation harness and the figures."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np


@dataclass
class Episode:
    """What a finished episode leaves: its last ``info``, return, steps and decision time.

    Attributes:
        info: the last step's ``info`` (the end-of-episode metrics).
        total_reward: the return (= -J with the env's own reward).
        steps: number of steps.
        decision_s: time spent in ``policy.predict`` [s].
    """

    info: dict[str, Any]
    total_reward: float
    steps: int
    decision_s: float


def run(
    env: gym.Env,
    policy: Any,
    seed: int,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> Episode:
    """Run one episode of ``env`` from ``reset(seed=seed)`` with ``policy.predict`` (SB3's
    protocol: scripted laws and trained agents alike), calling ``on_step(info)`` after the
    reset and after every step (the figures record the state there). A bound that reads the
    truth (``policies.oracle``) is attached to ``env`` first."""
    if getattr(policy, "reads_truth", False):
        policy.attach(env)
    obs, info = env.reset(seed=seed)
    if on_step is not None:
        on_step(info)
    episode_start = np.ones((1,), dtype=bool)
    state = None
    decision = 0.0
    steps = 0
    total_reward = 0.0
    while True:
        t0 = time.perf_counter()
        action, state = policy.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        decision += time.perf_counter() - t0
        episode_start = np.zeros((1,), dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        total_reward += float(reward)
        steps += 1
        if on_step is not None:
            on_step(info)
        if terminated or truncated:
            return Episode(info, total_reward, steps, decision)
