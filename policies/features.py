"""Observation features for learned policies: the same information, on scales a network likes.

The raw observation spans orders of magnitude (a range of 10-1000 ft, variances of 1e-4 to
1e4 ft^2), which ``VecNormalize``'s mean and variance cannot flatten. ``observation_features``
rewrites each point's blocks, leaving every other field as it is:

- a position estimate X_hat (fields ``estimate``, ``obstacle<i>_estimate``) [ft] becomes its
  unit direction X_hat / |X_hat| (3) and log10 |X_hat| (1, |X_hat| in ft, floored at 1e-3);
- a covariance (fields ``*covariance``, the layout's ``cov_index`` order: variances first) [ft^2,
  ft^2/s, ...] becomes log10 of each variance (floored at 1e-12) and the correlation
  coefficients P_ij / sqrt(P_ii P_jj) in [-1, 1] of the off-diagonal entries.

A point not yet seen (its ``<point>_detected`` flag 0; the obstacles) has no estimate (the
observation holds zeros), which these scales would read as the nearest, most certain point:
its features are fixed placeholders instead, direction 0, log10 range ``UNSEEN_LOG`` (100
ft), log10 variances ``UNSEEN_LOG`` (100 ft^2) and correlations 0; the flag tells them apart.

It is a pure function of one observation ``(n,)`` or a batch ``(B, n)`` (no state, no truth), so
a policy that uses it still acts on the observation only. ``ObservationFeatures`` is the
gymnasium wrapper (training with ``features: true`` in ``ppo.yml``); ``train.wrappers``'
``VecObservationFeatures`` the SB3 VecEnv form; a trained agent applies the same function
before its normalisation (``policies.trained.TrainedAgent``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from vision_guidance_env.layout import ObservationLayout, cov_index

RANGE_FLOOR = 1e-3  # [ft] smallest range whose log is taken
VARIANCE_FLOOR = 1e-12  # smallest variance whose log is taken
FEATURE_BOUND = 1e6  # bound of the feature Box (features of a working filter are far inside)
UNSEEN_LOG = 2.0  # log10 range [ft] and log10 variances [ft^2] written for an unseen point


def _is_position(name: str) -> bool:
    return name == "estimate" or (name.startswith("obstacle") and name.endswith("_estimate"))


def _point(name: str) -> str:
    """The point a field belongs to: ``obstacle0_estimate`` -> ``obstacle0`` (else "")."""
    return name.split("_")[0] if name.startswith("obstacle") else ""


def feature_size(layout: ObservationLayout) -> int:
    """Length of the feature vector of an observation of ``layout``: one more per position."""
    return layout.size + sum(1 for f in layout.fields if _is_position(f.name))


_FeatureStep = tuple[str, int, int, int | None, int, tuple[tuple[int, int, int], ...]]
_FEATURE_PLANS: dict[int, tuple[ObservationLayout, list[_FeatureStep]]] = {}


def _feature_plan(layout: ObservationLayout) -> list[_FeatureStep]:
    """The features' walk over ``layout`` (``observation_features`` and its float form), worked
    out once per layout: each field's kind (``"position"``, ``"covariance"`` or ``"raw"``), its
    start and stop, the index of its point's detected flag (``None``: always seen), the
    covariance's k and its off-diagonal entries (m, i, j). Layouts are treated as immutable
    (none is changed after its env is built): the plan is kept per layout object."""
    cached = _FEATURE_PLANS.get(id(layout))
    if cached is not None and cached[0] is layout:
        return cached[1]
    plan: list[_FeatureStep] = []
    for f in layout.fields:
        sl = layout.slices[f.name]
        flag = f"{_point(f.name)}_detected"
        seen_at = layout.slices[flag].start if flag in layout.slices else None
        k = 0
        off: tuple[tuple[int, int, int], ...] = ()
        if _is_position(f.name):
            kind = "position"
        elif f.name.endswith("covariance"):
            kind = "covariance"
            k = int(round((math.sqrt(8 * f.size + 1) - 1) / 2))  # f.size = k (k + 1) / 2
            off = tuple((m, i, j) for m, (i, j) in enumerate(cov_index(k)) if m >= k)
        else:
            kind = "raw"
        plan.append((kind, sl.start, sl.stop, seen_at, k, off))
    if len(_FEATURE_PLANS) > 64:
        _FEATURE_PLANS.clear()
    _FEATURE_PLANS[id(layout)] = (layout, plan)
    return plan


def observation_features(obs: NDArray[np.floating], layout: ObservationLayout) -> NDArray:
    """The features of observations ``(n,)`` or ``(B, n)`` of ``layout``: ``(m,)`` or
    ``(B, m)`` float32, ``m = feature_size(layout)``; see the module docstring."""
    x = np.asarray(obs, dtype=np.float64)
    single = x.ndim == 1
    batch = x[None, :] if single else x
    if batch.ndim != 2 or batch.shape[1] != layout.size:
        raise ValueError(
            f"observation must have shape ({layout.size},) or (B, {layout.size}), got {x.shape}"
        )
    if not np.all(np.isfinite(batch)):
        raise ValueError("observation must be finite to compute its features")
    parts: list[NDArray[np.float64]] = []
    for kind, start, stop, seen_at, k, off in _feature_plan(layout):
        block = batch[:, start:stop]
        seen = None if seen_at is None else batch[:, seen_at : seen_at + 1] > 0.5  # (B, 1)
        if kind == "position":
            r = np.sqrt(np.sum(block * block, axis=1, keepdims=True))  # |X_hat| [ft]
            r_floor = np.maximum(r, RANGE_FLOOR)
            unit, log_r = block / r_floor, np.log10(r_floor)
            if seen is not None:
                unit, log_r = np.where(seen, unit, 0.0), np.where(seen, log_r, UNSEEN_LOG)
            parts += [unit, log_r]
        elif kind == "covariance":
            var = np.maximum(block[:, :k], VARIANCE_FLOOR)
            std = np.sqrt(var)
            log_var = np.log10(var)
            corr = [block[:, m] / (std[:, i] * std[:, j]) for m, i, j in off]
            if seen is not None:
                log_var = np.where(seen, log_var, UNSEEN_LOG)
            parts.append(log_var)
            if corr:
                c = np.clip(np.stack(corr, axis=1), -1.0, 1.0)
                parts.append(c if seen is None else np.where(seen, c, 0.0))
        else:
            parts.append(block)
    out = np.clip(np.concatenate(parts, axis=1), -FEATURE_BOUND, FEATURE_BOUND)
    feats = out.astype(np.float32)
    return feats[0] if single else feats


def observation_features_floats(o: Sequence[float], layout: ObservationLayout) -> list[float]:
    """``observation_features`` of one observation given as Python floats (its entries), in
    Python floats: the same numbers before the float32 cast (tested), without the numpy calls
    that cost a single decision about 30 us (the walk over the layout worked out once,
    ``_feature_plan``)."""
    out: list[float] = []
    log10, sqrt = math.log10, math.sqrt
    for kind, start, stop, seen_at, k, off in _feature_plan(layout):
        block = o[start:stop]
        seen = seen_at is None or o[seen_at] > 0.5
        if kind == "position":
            r = max(sqrt(sum(v * v for v in block)), RANGE_FLOOR)  # |X_hat| [ft]
            out += (
                [v / r for v in block] + [log10(r)] if seen else [0.0] * len(block) + [UNSEEN_LOG]
            )
        elif kind == "covariance":
            if not seen:
                out += [UNSEEN_LOG] * k + [0.0] * (stop - start - k)
                continue
            var = [max(v, VARIANCE_FLOOR) for v in block[:k]]
            std = [sqrt(v) for v in var]
            out += [log10(v) for v in var]
            for m, i, j in off:
                c = block[m] / (std[i] * std[j])
                out.append(-1.0 if c < -1.0 else 1.0 if c > 1.0 else c)
        else:
            out.extend(block)  # not +=: an ndarray block would add, not append
    bound = FEATURE_BOUND
    return [-bound if v < -bound else bound if v > bound else v for v in out]


def feature_space(layout: ObservationLayout) -> spaces.Box:
    """The Box of the features of ``layout``'s observations."""
    m = feature_size(layout)
    return spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, shape=(m,), dtype=np.float32)


class ObservationFeatures(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Observations -> ``observation_features`` (see the module docstring).

    Args:
        env: a vision-guidance env (wrappers allowed).
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        from policies.scripted import mission_of

        self.layout = mission_of(env).layout
        self.observation_space = feature_space(self.layout)

    def observation(self, observation: Any) -> NDArray[np.float32]:
        """The features of one observation."""
        return observation_features(observation, self.layout)
