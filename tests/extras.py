"""Which optional extras this test run has, and the markers of tests that need them.

The core tests (the envs, the filter, the laws, the missions, the CLI's scripted paths) need
only the package and the dev tools; ``make test-pythons`` runs them on every supported Python
with a core install. Tests of training and trained agents need the ``train`` extra (SB3,
torch, PyYAML) and figure tests the ``plot`` extra (matplotlib); they are skipped, with the
reason, where the extra is missing, and run everywhere ``make test`` installs them.
"""

from __future__ import annotations

from importlib.util import find_spec

import pytest

HAVE_TRAIN = all(find_spec(m) is not None for m in ("stable_baselines3", "torch", "yaml"))
"""Whether the ``train`` extra is installed."""

HAVE_PLOT = find_spec("matplotlib") is not None
"""Whether the ``plot`` extra is installed."""

HAVE_RAY = find_spec("ray") is not None and find_spec("ray").origin is not None  # not /tmp/ray
"""Whether Ray is installed (the ``ray`` extra; ``rllib`` has it too)."""

HAVE_RLLIB = HAVE_RAY and HAVE_TRAIN and find_spec("ray.rllib") is not None
"""Whether the ``rllib`` extra is installed (Ray's RLlib with torch)."""

HAVE_ZOO = HAVE_TRAIN and find_spec("rl_zoo3") is not None
"""Whether the ``zoo`` extra is installed (rl-baselines3-zoo)."""

needs_train = pytest.mark.skipif(not HAVE_TRAIN, reason='needs the train extra: ".[train]"')
needs_plot = pytest.mark.skipif(not HAVE_PLOT, reason='needs the plot extra: ".[plot]"')
needs_ray = pytest.mark.skipif(not HAVE_RAY, reason='needs the ray extra: ".[ray]" (make test-ray)')
needs_rllib = pytest.mark.skipif(
    not HAVE_RLLIB, reason='needs the rllib extra: ".[rllib]" (make test-ray)'
)
needs_zoo = pytest.mark.skipif(not HAVE_ZOO, reason='needs the zoo extra: ".[zoo]" (make test-ray)')

TRAIN_MODULES = ("test_sb3_vec.py", "test_train.py", "test_shipped_agents.py", "test_ablation.py")
"""Test modules wholly about training or trained agents (not collected without the extra)."""
