"""rl-baselines3-zoo run folders read as trained agents.

A zoo run (``python -m rl_zoo3.train --algo ppo --env VisionGuidance/Rendezvous-v0 ...``) is a
folder ``logs/ppo/<Env>_<N>/`` with the final model ``<Env>.zip``, zoo's ``best_model.zip``
when it evaluated, and ``<Env>/`` holding ``config.yml`` (the hyperparameters, with the
``env_wrapper`` and ``normalize`` entries), ``args.yml`` (the command's arguments: the env id)
and ``vecnormalize.pkl``; ``<Env>`` is the env id with ``/`` replaced by ``-``. Our
``train.zoo.MedianCostCallback`` adds ``median_best_model.zip`` and
``median_best_vecnormalize.pkl`` (the checkpoint of the best evaluation median J).

``read_zoo_run`` turns such a folder into the run config ``policies.trained.TrainedAgent``
uses (env id, agent kind, features, normalisation, residual scale) and the files to load,
from the wrappers the run was trained with: ``policies.residual.ResidualEOWrapper`` (the
residual agent, its ``scale`` and base ``law``), ``policies.features.ObservationFeatures``
(the features) and ``train.wrappers.CostToGoShaping`` (training only). The YAML files are read
with PyYAML's safe loader, taught only the ``OrderedDict`` tag zoo writes (no arbitrary
object is built).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

RESIDUAL_WRAPPER = "policies.residual.ResidualEOWrapper"
FEATURES_WRAPPER = "policies.features.ObservationFeatures"
SHAPING_WRAPPER = "train.wrappers.CostToGoShaping"
KNOWN_WRAPPERS = (RESIDUAL_WRAPPER, FEATURES_WRAPPER, SHAPING_WRAPPER)
"""The env wrappers a zoo run of these envs may name (``env_wrapper``), innermost first."""

MEDIAN_BEST_MODEL = "median_best_model.zip"
MEDIAN_BEST_STATS = "median_best_vecnormalize.pkl"


class ZooFolderError(ValueError):
    """A zoo run folder that cannot be read as an agent (one line naming the file)."""


@dataclass(frozen=True)
class ZooRun:
    """A zoo run as an agent: ``config`` in ``TrainedAgent``'s form (``env_id``, ``agent``,
    ``hyperparams`` with ``features``, ``normalize``, ``residual_scale``), the model file of
    the checkpoint asked for, and the VecNormalize statistics beside it (or ``None``)."""

    config: dict[str, Any]
    model: Path
    stats: Path | None


def _yaml_load(path: Path) -> Any:
    import yaml

    class Loader(yaml.SafeLoader):
        """Safe YAML plus zoo's ``!!python/object/apply:collections.OrderedDict`` (a list of
        [key, value] pairs, read as a dict)."""

    def ordered(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
        assert isinstance(node, yaml.SequenceNode)
        (pairs,) = loader.construct_sequence(node, deep=True)
        return {k: v for k, v in pairs}

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    try:
        return yaml.load(path.read_text(), Loader=Loader)  # noqa: S506 - a SafeLoader subclass
    except (OSError, UnicodeDecodeError, yaml.YAMLError, ValueError, AssertionError) as exc:
        raise ZooFolderError(f"{path}: not a readable zoo YAML file ({exc})") from None


def params_folder(run_dir: str | Path) -> Path | None:
    """The ``<Env>/`` folder of a zoo run (the one holding ``args.yml`` and ``config.yml``),
    or ``None`` if ``run_dir`` is not a zoo run."""
    found = [
        p for p in sorted(Path(run_dir).glob("*/args.yml")) if (p.parent / "config.yml").is_file()
    ]
    return found[0].parent if found else None


def is_zoo_run(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` is a zoo run folder (and not one of ``vision-guidance train``)."""
    return not (Path(run_dir) / "config.json").is_file() and params_folder(run_dir) is not None


def _wrappers(entry: Any, path: Path) -> list[tuple[str, dict[str, Any]]]:
    """``env_wrapper`` as (class path, kwargs) pairs, in zoo's order (innermost first)."""
    items = [] if entry is None else entry if isinstance(entry, list) else [entry]
    out: list[tuple[str, dict[str, Any]]] = []
    for item in items:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            ((name, kwargs),) = item.items()
            out.append((str(name), dict(kwargs or {})))
        else:
            raise ZooFolderError(f"{path}: env_wrapper entry {item!r} is not a class path")
    return out


def read_zoo_run(run_dir: str | Path, checkpoint: str = "best") -> ZooRun:
    """The agent of a zoo run folder. ``checkpoint="best"``: ``median_best_model.zip`` (our
    callback's) if there, else zoo's ``best_model.zip``, else the final ``<Env>.zip``;
    ``"final"``: ``<Env>.zip``.

    Raises:
        ZooFolderError: not a zoo run, an env that is not this package's, a wrapper this
            package does not know, or a missing model file.
    """
    from policies.residual import RESIDUAL_AGENTS

    run_dir = Path(run_dir)
    params = params_folder(run_dir)
    if params is None:
        raise ZooFolderError(f"{run_dir}: not a zoo run (no <Env>/args.yml and config.yml)")
    args = _yaml_load(params / "args.yml")
    hyper = _yaml_load(params / "config.yml")
    if not isinstance(args, dict) or not isinstance(hyper, dict):
        raise ZooFolderError(f"{params}: args.yml and config.yml must be mappings")
    import vision_guidance_env

    env_id = str(args.get("env", ""))
    if env_id not in vision_guidance_env.ENV_IDS:
        raise ZooFolderError(
            f"{params / 'args.yml'}: env {env_id!r} is not one of "
            f"{list(vision_guidance_env.ENV_IDS)}"
        )
    agent, features, scale = "plain", False, 0.25
    for name, kwargs in _wrappers(hyper.get("env_wrapper"), params / "config.yml"):
        if name not in KNOWN_WRAPPERS:
            raise ZooFolderError(
                f"{params / 'config.yml'}: env_wrapper {name!r} is not one of "
                f"{list(KNOWN_WRAPPERS)}"
            )
        if name == RESIDUAL_WRAPPER:
            law = kwargs.get("law", "eo")
            if law not in RESIDUAL_AGENTS:
                raise ZooFolderError(
                    f"{params / 'config.yml'}: residual law {law!r} is not one of "
                    f"{list(RESIDUAL_AGENTS)}"
                )
            agent, scale = RESIDUAL_AGENTS[law], kwargs.get("scale", 0.25)
        features = features or name == FEATURES_WRAPPER
    normalize = bool(hyper.get("normalize", False))
    config = {
        "env_id": env_id,
        "algo": str(args.get("algo", "ppo")),
        "agent": agent,
        "seed": args.get("seed"),
        "hyperparams": {"features": features, "normalize": normalize, "residual_scale": scale},
        "zoo": True,
    }
    final = run_dir / f"{params.name}.zip"
    if checkpoint == "best" and (run_dir / MEDIAN_BEST_MODEL).is_file():
        return ZooRun(config, run_dir / MEDIAN_BEST_MODEL, run_dir / MEDIAN_BEST_STATS)
    model = run_dir / "best_model.zip" if checkpoint == "best" else final
    if not model.is_file():
        model = final
    if not model.is_file():
        raise ZooFolderError(f"{run_dir}: no model ({final.name} missing)")
    stats = params / "vecnormalize.pkl"
    return ZooRun(config, model, stats if normalize else None)
