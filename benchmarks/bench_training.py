"""SB3 PPO end-to-end training throughput: DummyVecEnv of single envs vs the batched VecEnv.

Usage: ``python benchmarks/bench_training.py [--timesteps 65536] [--repeats 2]
[--env VisionGuidance/Rendezvous-v0] [--agent plain]
[--record PATH]``

Each case trains PPO from scratch (MlpPolicy, VecNormalize, the agent's wrappers as
``train.ppo.make_vec_env`` builds them: the plain agent's shaping, the residual agent's EO; one
torch thread, no evaluation callback) for the same number of env steps and reports env-steps
per second of ``model.learn`` (best of ``--repeats``, interleaved), and the share of the
time spent stepping the env (the same env stack stepped alone with random actions). Prints
a markdown table. Timings depend on the machine and are never tested; the suite only runs
the script on a tiny budget.
"""

from __future__ import annotations

import argparse
import platform
import time
from dataclasses import dataclass

import numpy as np

from train.bench_tables import Recorder, Table


@dataclass(frozen=True)
class Case:
    """One training configuration: VecEnv kind, envs, and PPO's rollout and minibatch."""

    vec_env: str
    n_envs: int
    n_steps: int
    batch_size: int
    n_epochs: int
    width: int = 64  # hidden units of each of the 2 layers
    features: bool = False  # the observation features (policies.features)

    @property
    def label(self) -> str:
        extra = f", [{self.width}, {self.width}]" + (", features" if self.features else "")
        return (
            f"{self.vec_env} x {self.n_envs}, n_steps {self.n_steps}, batch {self.batch_size}, "
            f"{self.n_epochs} epochs{extra}"
        )


CASES = (
    Case("dummy", 8, 1024, 256, 10),  # the earlier training default
    Case("batched", 8, 1024, 256, 10),  # the same PPO settings on the batched env
    Case("batched", 64, 256, 4096, 5),
    Case("batched", 128, 128, 4096, 5),
    Case("batched", 256, 64, 4096, 5),
    Case("batched", 64, 256, 4096, 5, 256, True),  # the plain agent's training default
)


def _venv(env_id: str, agent: str, case: Case, seed: int):  # type: ignore[no-untyped-def]
    from stable_baselines3.common.vec_env import VecNormalize

    from train.ppo import make_vec_env

    shaping = agent == "plain"
    venv = make_vec_env(
        env_id, agent, case.n_envs, seed, "random", 0.25, shaping, case.vec_env, case.features
    )
    return VecNormalize(venv, clip_reward=1e5, gamma=1.0 if shaping else 0.999)


def train_rate(env_id: str, agent: str, case: Case, timesteps: int) -> float:
    """Env steps per second of ``PPO.learn`` for ``timesteps`` steps."""
    from stable_baselines3 import PPO

    venv = _venv(env_id, agent, case, 0)
    model = PPO(
        "MlpPolicy", venv, n_steps=case.n_steps, batch_size=case.batch_size,
        n_epochs=case.n_epochs, learning_rate=3e-4, gamma=1.0 if agent == "plain" else 0.999,
        policy_kwargs={"net_arch": [case.width, case.width]}, seed=0, device="cpu", verbose=0,
    )  # fmt: skip
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - t0
    venv.close()
    return model.num_timesteps / wall


def env_rate(env_id: str, agent: str, case: Case, timesteps: int) -> float:
    """Env steps per second of the same env stack alone (random actions)."""
    venv = _venv(env_id, agent, case, 0)
    venv.reset()
    rng = np.random.default_rng(0)
    shape = (case.n_envs, *venv.action_space.shape)
    actions = rng.uniform(-1, 1, (16, *shape)).astype(np.float32)
    steps = max(1, timesteps // case.n_envs)
    t0 = time.perf_counter()
    for k in range(steps):
        venv.step(actions[k % 16])
    wall = time.perf_counter() - t0
    venv.close()
    return steps * case.n_envs / wall


def main(argv: list[str] | None = None) -> None:
    import torch

    import vision_guidance_env  # noqa: F401

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=65536)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--env", default="VisionGuidance/Rendezvous-v0")
    parser.add_argument("--agent", default="plain", choices=["plain", "residual"])
    parser.add_argument("--record", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args(argv)
    recorder = Recorder("bench_training.py", argv)
    if args.timesteps < 1 or args.repeats < 1:
        parser.error("--timesteps and --repeats must be >= 1")
    torch.set_num_threads(1)
    rates: dict[Case, list[float]] = {c: [] for c in CASES}
    envs: dict[Case, list[float]] = {c: [] for c in CASES}
    for _ in range(args.repeats):  # interleaved: a slow spell of the machine hits every case
        for case in CASES:
            rates[case].append(train_rate(args.env, args.agent, case, args.timesteps))
            envs[case].append(env_rate(args.env, args.agent, case, args.timesteps))
    base = max(rates[CASES[0]])
    setup = (
        f"SB3 PPO training throughput, {args.env} ({args.agent} agent), {args.timesteps} env "
        f"steps per run, best of {args.repeats}; {platform.machine()}, "
        f"{platform.python_version()}, {torch.get_num_threads()} torch thread"
    )
    columns = ["VecEnv and PPO settings", "env-steps/s", "vs DummyVecEnv x 8",
               "env alone, steps/s", "env share of training"]  # fmt: skip
    rows = []
    for case in CASES:
        rate, env = max(rates[case]), max(envs[case])
        rows.append([case.label, f"{rate:,.0f}", f"{rate / base:.2f}x", f"{env:,.0f}",
                     f"{100 * rate / env:.0f} %"])  # fmt: skip
    table = Table("training", columns, rows)
    print(setup + "\n")
    print(table.markdown())
    if args.record:
        recorder.write(args.record, setup, [table])


if __name__ == "__main__":
    main()
