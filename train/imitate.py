"""Behaviour cloning with DAgger: the amortised planner ``msa_net`` from ``msa``'s decisions.

``vision-guidance imitate --out FILE.npz`` (the train extra: torch):

1. iteration 0 runs ``msa`` in the native batched env on ``--envs`` episodes of the random
   distribution (seeds ``TRAIN_SEED + seed * 10^6 + i * envs``) and records each observation
   with msa's maneuver, (a_msa - a_EO) / a_max on each axis;
2. fits the network (``policies.amortised``: two tanh layers of ``--hidden``, a linear output;
   Adam on the mean squared error of the standardised maneuver, ``--epochs`` over the data,
   the features standardised by the data's mean and std);
3. iterations 1.. run the best network so far (DAgger: the learner's own states), label
   every observation with msa's maneuver, add them to the data and refit;
4. after each fit scores the network on ``--validation`` episodes (seeds from
   ``VALIDATION_SEED``, apart from training and from the evaluation seeds 0-999) and keeps
   the one of lowest median J (the selection on the evaluation metric).

The file holds the weights (``policies.amortised.WEIGHT_KEYS``) and its ``.json`` sidecar the
run: settings, samples, each iteration's validation median J, wall time and machine.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from policies import make_policy
from policies.amortised import STATIC_KEYS, AmortisedPlanner, network_maneuver
from policies.features import observation_features
from train.evaluate import run_batch
from train.files import atomic_open, atomic_write_text

Array = NDArray[np.float64]

TRAIN_SEED = 100_000
"""First seed of the training episodes."""

VALIDATION_SEED = 900_000
"""First seed of the validation episodes."""


def collect(
    env_id: str, act: Callable[[Array], NDArray[Any]], labeller: Any, n_envs: int, seed: int,
    **config: Any,
) -> tuple[Array, Array]:  # fmt: skip
    """One episode in each of ``n_envs`` batched envs (seeds ``seed + i``) acting with
    ``act(obs) -> actions``; every observation ``(M, n)`` with the labeller's maneuver
    ``(M, 3)`` [a_max units] (its acceleration minus EO's, over a_max)."""
    vec = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **config)
    eo = make_policy("eo", vec)
    a_max = eo.mission.a_max
    obs, _ = vec.reset(seed=seed)
    done = np.zeros(n_envs, dtype=bool)
    rows, labels = [], []
    while not done.all():
        live = np.asarray(obs, dtype=np.float64)[~done]
        rows.append(live)
        labels.append((labeller.acceleration(live) - eo.acceleration(live)) / a_max)
        obs, _, terminated, truncated, _ = vec.step(act(obs))
        done |= terminated | truncated
    vec.close()
    return np.concatenate(rows), np.concatenate(labels)


def fit(
    features: Array, targets: Array, hidden: int, epochs: int, seed: int, lr: float = 1e-3,
    batch_size: int = 1024,
) -> dict[str, Array]:  # fmt: skip
    """The network fitted to ``targets`` ``(M, 3)`` from ``features`` ``(M, m)``: its weights
    as ``policies.amortised`` reads them (the output standardisation folded into the last
    layer)."""
    import torch

    torch.set_num_threads(1)  # the network is tiny: one thread is fastest
    torch.manual_seed(seed)
    f_mean, f_std = features.mean(0), np.maximum(features.std(0), 1e-6)
    t_std = np.maximum(targets.std(0), 1e-9)
    x = torch.as_tensor((features - f_mean) / f_std, dtype=torch.float32)
    y = torch.as_tensor(targets / t_std, dtype=torch.float32)
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], hidden), torch.nn.Tanh(),
        torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
        torch.nn.Linear(hidden, 3),
    )  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=gen)
        for start in range(0, len(x), batch_size):
            idx = order[start : start + batch_size]
            loss = torch.mean((net(x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
    layers = [m for m in net if isinstance(m, torch.nn.Linear)]
    w = [layer.weight.detach().double().numpy().T for layer in layers]
    b = [layer.bias.detach().double().numpy() for layer in layers]
    return {
        "w0": w[0], "b0": b[0], "w1": w[1], "b1": b[1],
        "w2": w[2] * t_std, "b2": b[2] * t_std,
        "feature_mean": f_mean, "feature_std": f_std,
    }  # fmt: skip


def save_weights(
    path: Path, weights: dict[str, Array], env_id: str, layout_size: int, config: dict[str, Any]
) -> None:
    """The network file, whole or not at all: the weights, the env id, the observation size
    and the training config's ``STATIC_KEYS`` (JSON)."""
    static = {k: config[k] for k in STATIC_KEYS}
    with atomic_open(path, "wb") as fh:
        arrays: dict[str, Any] = {
            "env_id": np.array(env_id), "layout_size": np.array(layout_size),
            "config": np.array(json.dumps(static)),
        }  # fmt: skip
        np.savez(fh, **arrays, **weights)  # type: ignore[arg-type]


def imitate(
    env_id: str, out: Path, iterations: int = 4, n_envs: int = 256, hidden: int = 64,
    epochs: int = 40, validation: int = 200, seed: int = 0,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:  # fmt: skip
    """The DAgger run of the module docstring; writes ``out`` and ``out.json``; returns the
    sidecar's content."""
    from train.ppo import require_train_extra

    require_train_extra()
    t0 = time.perf_counter()
    config: dict[str, Any] = {"scenario": "random"}
    probe = gym.make(env_id, **config)
    msa = make_policy("msa", probe)
    layout = msa.layout
    base = TRAIN_SEED + seed * 1_000_000
    history: list[dict[str, float]] = []
    best: tuple[float, dict[str, Array]] | None = None
    obs_all: list[Array] = []
    lab_all: list[Array] = []
    val_vec = gym.make_vec(
        env_id, num_envs=validation, vectorization_mode="vector_entry_point", **config
    )
    for it in range(iterations + 1):
        start = base + it * n_envs
        actor: Any = (
            msa if best is None else AmortisedPlanner(probe, weights=best[1])
        )  # DAgger: the learner
        obs, lab = collect(env_id, _actions_of(actor), msa, n_envs, start, **config)
        obs_all.append(obs)
        lab_all.append(lab)
        data = np.concatenate(obs_all)
        features = observation_features(data, layout).astype(np.float64)
        weights = fit(features, np.concatenate(lab_all), hidden, epochs, seed + it)
        costs = [
            ep["cost"]
            for ep in run_batch(val_vec, AmortisedPlanner(probe, weights=weights), VALIDATION_SEED)
        ]
        median = float(np.median(costs))
        history.append({"iteration": it, "samples": len(data), "validation_median_J": median})
        log(f"iteration {it}: {len(data)} samples, validation median J {median:.3f}")
        if best is None or median < best[0]:
            best = (median, weights)
    assert best is not None
    msa_costs = [ep["cost"] for ep in run_batch(val_vec, msa, VALIDATION_SEED)]
    save_weights(out, best[1], env_id, layout.size, msa.mission.config)
    meta = {
        "env_id": env_id, "config": config, "iterations": iterations, "envs": n_envs,
        "hidden": hidden, "epochs": epochs, "validation_episodes": validation,
        "seed": seed, "train_seeds_from": base, "validation_seeds_from": VALIDATION_SEED,
        "history": history, "selected_validation_median_J": best[0],
        "msa_validation_median_J": float(np.median(msa_costs)),
        "wall_s": time.perf_counter() - t0,
        "machine": f"{platform.machine()}, Python {platform.python_version()}",
    }  # fmt: skip
    atomic_write_text(out.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")
    return meta


def _actions_of(policy: Any) -> Callable[[Array], NDArray[Any]]:
    """``obs -> actions`` of a policy's ``predict``."""
    return lambda obs: policy.predict(obs)[0]


__all__ = ["collect", "fit", "imitate", "network_maneuver", "save_weights"]
