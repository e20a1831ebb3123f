"""The amortised multi-step planner: a small network that imitates ``msa``'s maneuver.

Ours, not the paper's. ``msa`` solves an optimisation at every decision (milliseconds);
``msa_net`` is EO plus a multilayer perceptron's estimate of the maneuver msa would add,
trained by behaviour cloning with DAgger on msa's decisions over the random distribution
(``vision-guidance imitate``, ``train/imitate.py``). Its input is the observation's features
(``policies.features.observation_features``: the estimate's direction and log range, log
variances and correlations, V_v, T, the measured flag and the boresight), standardised by the
training data's mean and std; its output the maneuver in units of a_max on each axis. It acts
on the observation only, like every law here.

The network is evaluated in numpy (two tanh layers and a linear output): no torch at run time.
One network per mission msa plans for, the rendezvous and the moving target (whose features
add the velocity estimate and the 6 x 6 covariance's log variances and correlations): the
weights ship in ``policies/data/msa_net_<mission>.npz`` (``SHIPPED_WEIGHTS``; the file
``imitate`` writes: ``w0, b0, w1, b1, w2, b2``, ``feature_mean``, ``feature_std``, ``env_id``,
``layout_size``, ``config``); a ``weights=PATH`` option loads another.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.features import feature_size, observation_features, observation_features_floats
from policies.multistep import check_plannable
from policies.scripted import ScriptedPolicy, estimated_optimal, register_policy
from vision_guidance_env.ops import FLOAT_OPS, Ops

Array = NDArray[np.float64]

SHIPPED_WEIGHTS = {
    name: Path(__file__).parent / "data" / f"msa_net_{name}.npz"
    for name in ("rendezvous", "moving_target")
}
"""The shipped networks by mission name, each trained on its mission's random distribution."""

DEFAULT_WEIGHTS = SHIPPED_WEIGHTS["rendezvous"]
"""The rendezvous' shipped network."""

WEIGHT_KEYS = ("w0", "b0", "w1", "b1", "w2", "b2", "feature_mean", "feature_std")

STATIC_KEYS = ("dt", "sigma", "camera", "fov_deg", "min_depth", "a_max", "sx", "sv", "t_f")
"""The configuration keys msa's maneuver depends on: a network file records the values it was
trained with (``config``, JSON) and is refused in an env whose values differ (the network
has learnt msa's maneuver for those, in units of that a_max)."""


def load_weights(path: Path | str, layout_size: int) -> tuple[dict[str, Array], dict[str, Any]]:
    """The arrays of a network file and its training config, checked: every key of
    ``WEIGHT_KEYS``, shapes that chain, finite values, the observation size ``layout_size`` it
    was trained for, and a config that gives ``STATIC_KEYS``.

    Raises:
        ValueError: naming the file and what is wrong with it.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except FileNotFoundError:
        raise ValueError(f"network weights {path} not found") from None
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"network weights {path} are not a readable .npz file ({exc})") from None
    missing = [k for k in (*WEIGHT_KEYS, "layout_size") if k not in arrays]
    if missing:
        raise ValueError(f"network weights {path} lack {missing}")
    if int(arrays["layout_size"]) != layout_size:
        raise ValueError(
            f"network weights {path} are for observations of size {int(arrays['layout_size'])}, "
            f"this env's have {layout_size}"
        )
    weights = check_weights(arrays, f"network weights {path}")
    if "config" not in arrays:
        raise ValueError(f"network weights {path} lack the training config (key 'config')")
    try:
        config = json.loads(str(arrays["config"]))
    except ValueError:
        raise ValueError(f"network weights {path}: 'config' is not JSON") from None
    if not isinstance(config, dict) or not set(STATIC_KEYS) <= set(config):
        raise ValueError(f"network weights {path}: 'config' must give {list(STATIC_KEYS)}")
    return weights, config


def check_weights(arrays: dict[str, Any], what: str = "network weights") -> dict[str, Array]:
    """The arrays of ``WEIGHT_KEYS`` as float64, checked: shapes that chain, finite values, a
    positive feature std; ``ValueError`` naming ``what`` otherwise."""
    missing = [k for k in WEIGHT_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"{what} lack {missing}")
    w = {k: np.asarray(arrays[k], dtype=np.float64) for k in WEIGHT_KEYS}
    path = what
    n_in = w["feature_mean"].shape
    chain = [
        w["feature_std"].shape == n_in,
        w["w0"].shape[0:1] == n_in,
        w["b0"].shape == w["w0"].shape[1:],
        w["w1"].shape[0:1] == w["b0"].shape,
        w["b1"].shape == w["w1"].shape[1:],
        w["w2"].shape[0:1] == w["b1"].shape,
        w["b2"].shape == w["w2"].shape[1:] == (3,),
    ]
    if not all(chain) or not all(np.all(np.isfinite(v)) for v in w.values()):
        raise ValueError(f"{path} have inconsistent shapes or non-finite values")
    if np.any(w["feature_std"] <= 0.0):
        raise ValueError(f"{path} have a non-positive feature std")
    return w


def network_maneuver(weights: dict[str, Array], features: Array) -> Array:
    """The network's maneuver [a_max units] of features ``(B, m)``: ``(B, 3)``."""
    x = (features - weights["feature_mean"]) / weights["feature_std"]
    x = np.tanh(x @ weights["w0"] + weights["b0"])
    x = np.tanh(x @ weights["w1"] + weights["b1"])
    return np.asarray(x @ weights["w2"] + weights["b2"])


class AmortisedPlanner(ScriptedPolicy):
    """EO plus the network's estimate of msa's maneuver (module docstring).

    Args:
        env: a vision-guidance env, batched env or mission (the rendezvous or the moving
            target).
        weights: a network file (``None``: the mission's in ``SHIPPED_WEIGHTS``), or the
            arrays themselves (a dict of ``WEIGHT_KEYS``, for training).
    """

    name = "msa_net"
    osa = True
    extra_options = ("weights",)

    def __init__(
        self, env: Any, weights: Path | str | dict[str, Any] | None = None, **kwargs: Any
    ) -> None:
        super().__init__(env, **kwargs)
        m = self.mission
        check_plannable(self.name, m)  # it imitates msa: the missions msa plans for
        if isinstance(weights, dict):  # in-memory weights (training): for this env
            self.weights_path: Path | None = None
            self.weights = check_weights(weights)
        else:
            if weights is None and m.name not in SHIPPED_WEIGHTS:
                raise ValueError(
                    f"no shipped msa_net network for the {m.name} mission (shipped: "
                    f"{list(SHIPPED_WEIGHTS)}); pass weights=PATH (vision-guidance imitate "
                    "writes one)"
                )
            self.weights_path = Path(SHIPPED_WEIGHTS[m.name] if weights is None else weights)
            self.weights, trained = load_weights(self.weights_path, self.layout.size)
            for key in STATIC_KEYS:
                if trained[key] != m.config[key]:
                    raise ValueError(
                        f"network weights {self.weights_path} were trained with {key}="
                        f"{trained[key]!r}; this env has {key}={m.config[key]!r} (msa_net "
                        f"needs the training values of {list(STATIC_KEYS)})"
                    )
        if self.weights["feature_mean"].shape != (feature_size(self.layout),):
            raise ValueError(
                f"network weights take {self.weights['feature_mean'].shape[0]} features, this "
                f"env's observations give {feature_size(self.layout)}"
            )

    def law(self, o: Any, ops: Ops) -> tuple:
        """EO plus the network's maneuver [ft/s^2] (x, y, z) of one observation's entries
        (floats: the features in Python floats, ``observation_features_floats``) or a batch's
        columns (arrays)."""
        p = self._problem(o, ops, self.margin)
        a_eo = estimated_optimal(p)
        scale = self._a_max * self.mission.axis_mask  # a_max units -> [ft/s^2]
        if ops is FLOAT_OPS:
            feats = np.asarray(observation_features_floats(o, self.layout), dtype=np.float32)
            delta = network_maneuver(self.weights, feats.astype(np.float64)) * scale
            return tuple(a + float(dl) for a, dl in zip(a_eo, delta, strict=True))
        batch = np.asarray(o, dtype=np.float64).T  # columns -> rows (B, n)
        delta = network_maneuver(self.weights, observation_features(batch, self.layout)) * scale
        return tuple(a + delta[:, i] for i, a in enumerate(a_eo))


register_policy("msa_net", AmortisedPlanner)

__all__ = [
    "DEFAULT_WEIGHTS",
    "SHIPPED_WEIGHTS",
    "AmortisedPlanner",
    "check_weights",
    "load_weights",
    "network_maneuver",
]
