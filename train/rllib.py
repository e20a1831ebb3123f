"""RLlib: the env ids registered for Ray's workers, and a short PPO training example.

RLlib builds its envs in worker processes, where a plain ``gym.make("VisionGuidance/...")``
fails (``NamespaceNotFound``: nothing imported the package there). Either register the ids
with Ray's own registry, which ships the env creator to every worker::

    from train.rllib import register_envs
    from ray.rllib.algorithms.ppo import PPOConfig

    register_envs()  # every VisionGuidance/... id, env_config -> the config keys
    config = PPOConfig().environment("VisionGuidance/Rendezvous-v0",
                                     env_config={"scenario": "random", "dt": 0.1})

or use the module-prefixed id ``"vision_guidance_env:VisionGuidance/Rendezvous-v0"``, which
makes gymnasium import the package (and so register the ids) in the worker. ``env_config`` is
the env's config (the keys of the README's configuration table, validated as in ``gym.make``:
an unknown key or a value out of range is a ``ValueError`` naming it). Needs the ``rllib``
extra (``pip install "vision-guidance[rllib]"``, Ray's RLlib with torch).

``python -m train.rllib --iterations 5`` trains RLlib's PPO on the rendezvous (random
scenario) for a few iterations and prints the mean episode return (-J) of each.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from collections.abc import Iterable, Mapping
from typing import Any

import gymnasium as gym

import vision_guidance_env

RLLIB_EXTRA = 'RLlib needs the rllib extra: pip install "vision-guidance[rllib]"'


def make_env(env_id: str, env_config: Mapping[str, Any] | None = None) -> gym.Env:
    """The env ``env_id`` with the config ``env_config`` (RLlib's ``EnvContext``, a dict, or
    ``None``: the defaults).

    The id is made with its module prefix (``vision_guidance_env:``), so that gymnasium
    imports the package, and registers the ids, in whatever process runs this creator.

    Raises:
        ValueError: an unknown config key or a value out of its valid range (naming both).
    """
    return gym.make(f"vision_guidance_env:{env_id}", **dict(env_config or {}))


def register_envs(env_ids: Iterable[str] = vision_guidance_env.ENV_IDS) -> list[str]:
    """Register each id with Ray's env registry (``ray.tune.registry.register_env``), its
    creator ``make_env``; returns the ids registered. Call it in the driver before building
    the algorithm.

    Raises:
        ImportError: Ray is not installed (naming the extra).
        ValueError: an id that is not one of this package's.
    """
    try:
        from ray.tune.registry import register_env
    except ImportError:
        raise ImportError(RLLIB_EXTRA) from None
    ids = list(env_ids)
    for env_id in ids:
        if env_id not in vision_guidance_env.ENV_IDS:
            raise ValueError(
                f"unknown env id {env_id!r}; choose from {list(vision_guidance_env.ENV_IDS)}"
            )
        register_env(env_id, functools.partial(make_env, env_id))
    return ids


def ppo_config(
    env_id: str,
    env_config: Mapping[str, Any] | None = None,
    seed: int = 0,
    num_env_runners: int = 1,
    train_batch_size: int = 4000,
) -> Any:
    """RLlib's ``PPOConfig`` for ``env_id`` (registered here), torch, one env per runner,
    ``train_batch_size`` env steps an iteration (``minibatch_size`` 500, 5 epochs), seeded
    (``debugging(seed=...)``). ``num_env_runners=0`` samples in the driver."""
    from ray.rllib.algorithms.ppo import PPOConfig

    register_envs([env_id])
    return (
        PPOConfig()
        .environment(env_id, env_config=dict(env_config or {}))
        .framework("torch")
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1)
        .training(
            train_batch_size_per_learner=train_batch_size,
            minibatch_size=min(500, train_batch_size),
            num_epochs=5,
            lr=3e-4,
            gamma=0.999,
        )
        .debugging(seed=seed)
    )


def train(
    env_id: str,
    iterations: int,
    env_config: Mapping[str, Any] | None = None,
    seed: int = 0,
    num_env_runners: int = 1,
    train_batch_size: int = 4000,
    num_cpus: int | None = None,
    log: Any = print,
) -> list[dict[str, float]]:
    """Train RLlib's PPO ``iterations`` iterations; one record per iteration (its mean
    episode return, -J, the env steps sampled so far and the wall time [s])."""
    import ray
    import torch

    torch.set_num_threads(1)  # the network is small: one thread (as the SB3 training)
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        algo = ppo_config(env_id, env_config, seed, num_env_runners, train_batch_size).build_algo()
        records = []
        t0 = time.perf_counter()
        for i in range(iterations):
            result = algo.train()
            runners = result.get("env_runners", {})
            record = {
                "iteration": float(i + 1),
                "episode_return_mean": float(runners.get("episode_return_mean", float("nan"))),
                "env_steps": float(result.get("num_env_steps_sampled_lifetime", float("nan"))),
                "wall_s": time.perf_counter() - t0,
            }
            records.append(record)
            log(
                f"iteration {i + 1}: mean episode return {record['episode_return_mean']:.4g} "
                f"(-J), {record['env_steps']:.0f} env steps, {record['wall_s']:.1f} s"
            )
        algo.stop()
        return records
    finally:
        if started:
            ray.shutdown()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m train.rllib", description="RLlib PPO on a vision-guidance env"
    )
    parser.add_argument("--env", default="VisionGuidance/Rendezvous-v0")
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--env-config", nargs="*", default=["scenario=random"], metavar="K=V")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--num-env-runners", type=int, default=1)
    parser.add_argument("--train-batch-size", type=int, default=4000)
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray")
    args = parser.parse_args(argv)
    from train.parsing import parse_assignments

    try:
        if args.iterations < 1 or args.train_batch_size < 1 or args.num_env_runners < 0:
            raise ValueError(
                f"--iterations and --train-batch-size must be at least 1 and --num-env-runners "
                f"at least 0, got {args.iterations}, {args.train_batch_size}, "
                f"{args.num_env_runners}"
            )
        if args.env not in vision_guidance_env.ENV_IDS:
            raise ValueError(
                f"unknown env id {args.env!r}; choose from {list(vision_guidance_env.ENV_IDS)}"
            )
        env_config = parse_assignments(args.env_config, "--env-config entry")
        make_env(args.env, env_config).close()  # a bad id or config fails before Ray starts
    except (ValueError, TypeError, gym.error.Error) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from train.sweep import have_module

    if not all(have_module(m) for m in ("ray", "ray.rllib", "torch")):
        print(f"error: {RLLIB_EXTRA}", file=sys.stderr)
        return 2
    train(
        args.env, args.iterations, env_config, args.seed, args.num_env_runners,
        args.train_batch_size, args.num_cpus,
    )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
