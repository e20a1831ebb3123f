"""Write one docs page per mission (docs/missions/<name>.md) from its env's docstring, its
observation layout and its configuration ranges, as Gymnasium's docs/_scripts/gen_mds.py does
for its envs: ``python docs/_scripts/gen_envs.py`` (``--check``: exit 1 naming each page that
differs from what it would write; tests/test_docs.py runs the check)."""

from __future__ import annotations

import argparse
import inspect
import re
import sys
from pathlib import Path

import vision_guidance_env as vg

DOCS = Path(__file__).resolve().parents[1]
PAGES = {  # env id -> page name
    "VisionGuidance/Rendezvous-v0": "rendezvous",
    "VisionGuidance/ObstacleAvoidance-v0": "obstacle-avoidance",
    "VisionGuidance/MovingTarget-v0": "moving-target",
}


def _markdown(doc: str) -> str:
    """An env docstring as markdown: ``code`` as `code`, its sections one level down."""
    text = inspect.cleandoc(doc)
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    # brackets outside code are text ([ft], [0, a_max]), not markdown links
    parts = text.split("`")
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace("[", "\\[").replace("]", "\\]")
    return re.sub(r"^## ", "### ", "`".join(parts), flags=re.M)


def _config_table(mission: type) -> str:
    defaults = mission.default_config()
    ranges = mission.config_ranges()
    lines = ["| key | default | valid range |", "|---|---|---|"]
    for key, value in defaults.items():
        valid = ranges.get(key)
        shown = (
            "a choice (see Arguments)"
            if valid is None
            else f"{valid}"
            + (f" {valid.unit}" if getattr(valid, "unit", "-") not in ("-", "") else "")
        )
        lines.append(f"| `{key}` | `{value!r}` | {shown} |")
    return "\n".join(lines)


def page(env_id: str) -> str:
    """The markdown page of ``env_id``."""
    import gymnasium as gym

    mission = vg.mission_class(env_id)
    env_class = gym.spec(env_id).entry_point
    module, name = str(env_class).split(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    env = gym.make(env_id)
    obs_space, act_space = env.observation_space, env.action_space
    env.close()
    head, _, rest = _markdown(cls.__doc__ or "").partition("\n")
    return "\n".join(
        [
            "<!-- written by docs/_scripts/gen_envs.py from the env's docstring: edit the "
            "docstring, not this page -->",
            f"# {env_id.split('/')[-1]}",
            "",
            head,
            "",
            "| property | value |",
            "|---|---|",
            f"| id | `{env_id}` |",
            f"| action space | `Box(-1, 1, {act_space.shape}, {act_space.dtype})` |",
            f"| observation space | `Box({obs_space.shape}, {obs_space.dtype})` |",
            f'| batched | `gymnasium.make_vec("{env_id}", num_envs=N, '
            'vectorization_mode="vector_entry_point")` |',
            f"| mission class | `{mission.__module__}.{mission.__name__}` |",
            "",
            rest.strip(),
            "",
            "### Observation layout",
            "",
            mission.layout.markdown(),
            "",
            "### Configuration and valid ranges",
            "",
            "Each key of `gym.make`'s config with its default and the range the env accepts "
            "(a value outside it is refused with a `ValueError` naming the key, the value and "
            "the range):",
            "",
            _config_table(mission),
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    stale = []
    for env_id, name in PAGES.items():
        path = DOCS / "missions" / f"{name}.md"
        text = page(env_id)
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(str(path))
        else:
            path.write_text(text)
            print(path)
    if stale:
        print("stale (run python docs/_scripts/gen_envs.py): " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
