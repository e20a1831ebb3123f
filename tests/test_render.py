"""Tests of vision_guidance_env.render: rgb frames of both envs, edge cases, video, window."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("matplotlib")

import vision_guidance_env  # noqa: E402,F401  (registers the env ids)
from policies import make_policy  # noqa: E402
from vision_guidance_env import camera, render  # noqa: E402
from vision_guidance_env.render import FRAME_SHAPE, image_covariance, render_frame  # noqa: E402

RENDEZVOUS = "VisionGuidance/Rendezvous-v0"
OBSTACLE = "VisionGuidance/ObstacleAvoidance-v0"


def _check_frame(frame: Any) -> None:
    assert isinstance(frame, np.ndarray)
    assert frame.shape == FRAME_SHAPE
    assert frame.dtype == np.uint8
    assert frame.std() > 5.0  # not a blank or constant image


def _frames_of_episode(env_id: str, n_frames: int = 4, **config: Any) -> dict[str, Any]:
    """Run one OSA episode; render after reset, at measurement changes, at the end.

    Renders at most ``n_frames`` frames plus the first frame after each change of the
    ``measured`` flags (e.g. a point leaving the field of view).
    """
    env = gym.make(env_id, render_mode="rgb_array", diagnostics=True, **config)
    policy = make_policy("osa", env)
    obs, info = env.reset(seed=0)
    frames = [env.render()]
    unmeasured_frames = 0
    last_measured = info["measured"]
    done, k = False, 0
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        done = terminated or truncated
        k += 1
        changed = not np.array_equal(info["measured"], last_measured)
        last_measured = info["measured"]
        if changed or done or (len(frames) < n_frames and k % 25 == 0):
            frames.append(env.render())
            unmeasured_frames += int(not np.all(info["measured"]))
    n_steps = k
    env.close()
    return {"frames": frames, "unmeasured_frames": unmeasured_frames, "steps": n_steps}


@pytest.mark.parametrize(
    ("env_id", "config", "loses_point"),
    [
        (RENDEZVOUS, {}, False),
        (RENDEZVOUS, {"camera": "gimbal", "fov_deg": 20.0}, True),
        (RENDEZVOUS, {"camera": "inertial", "fov_deg": 20.0}, True),  # target leaves the FOV
        (OBSTACLE, {}, True),  # passed obstacles are behind the camera
        (OBSTACLE, {"camera": "velocity", "fov_deg": 30.0}, True),
    ],
)
def test_rgb_frames_of_an_episode(env_id: str, config: dict[str, Any], loses_point: bool) -> None:
    out = _frames_of_episode(env_id, **config)
    frames = out["frames"]
    assert len(frames) >= 3
    for frame in frames:
        _check_frame(frame)
    # the picture changes as the vehicle moves
    assert np.any(frames[0] != frames[-1])
    if loses_point:
        assert out["unmeasured_frames"] > 0  # frames drawn with an unmeasured point


def test_render_frame_of_render_data_matches_env_render() -> None:
    env = gym.make(OBSTACLE, render_mode="rgb_array")
    env.reset(seed=1)
    env.step(np.zeros(2, dtype=np.float32))
    np.testing.assert_array_equal(env.render(), render_frame(env.unwrapped.render_data()))
    env.close()


def _synthetic_data() -> dict[str, Any]:
    """Render data with every awkward case: behind the camera, undetected, huge covariance."""
    points = np.array(
        [
            [50.0, 5.0, 5.0],  # in front, normal
            [-30.0, 0.0, 0.0],  # behind the camera
            [80.0, -10.0, 3.0],  # not yet detected
            [40.0, 0.0, 0.0],  # estimate almost on the image plane, enormous covariance
        ]
    )
    rel_est = np.array(
        [[45.0, 6.0, 4.0], [-25.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1e-9, 3.0, 3.0]], dtype=float
    )
    covs = np.stack([4.0 * np.eye(3), 9.0 * np.eye(3), np.eye(3), 1e12 * np.eye(3)])
    traj = np.array([[-5.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    return {
        "mission": "obstacle_avoidance",
        "time": 1.5,
        "trajectory": traj,
        "estimate_history": np.repeat((rel_est + traj[-1])[None], 2, axis=0),
        "points": points,
        "estimates": rel_est + traj[-1],
        "rel_estimates": rel_est,
        "covariances": covs,
        "detected": np.array([True, True, False, True]),
        "measured": np.array([True, False, False, False]),
        "image_points": np.array([[0.1, 0.1], [0.0, 0.0], [0.0, 0.0], [50.0, -50.0]]),
        "attitude": np.eye(3),
        "fov_deg": None,
        "velocity": np.array([10.0, 0.0, 0.0]),
        "waypoint": np.array([100.0, 0.0, 0.0]),
        "safety_radius": 10.0,
    }


@pytest.mark.parametrize("fov_deg", [None, 20.0])
def test_render_frame_survives_awkward_points(fov_deg: float | None) -> None:
    data = _synthetic_data()
    data["fov_deg"] = fov_deg
    _check_frame(render_frame(data))


def test_render_frame_first_frame_and_no_optional_parts() -> None:
    data = _synthetic_data()
    data.update(
        {
            "trajectory": np.zeros((1, 3)),
            "estimate_history": data["estimates"][None],
            "waypoint": None,
            "safety_radius": None,
            "mission": "rendezvous",
        }
    )
    _check_frame(render_frame(data))


def test_image_covariance_is_h_p_ht_and_none_behind() -> None:
    rng = np.random.default_rng(0)
    attitude = camera.attitude_from_boresight(np.array([1.0, 0.3, -0.2]))
    rel = np.array([40.0, 10.0, -5.0])
    a = rng.standard_normal((3, 3))
    P = a @ a.T + np.eye(3)
    H = camera.measurement_jacobian(attitude, rel)
    got = image_covariance(attitude, rel, P)
    assert got is not None
    np.testing.assert_allclose(got, H @ P @ H.T, rtol=1e-12)
    assert image_covariance(attitude, -rel, P) is None


def test_missing_matplotlib_gives_install_hint(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r"pip install 'vision-guidance\[plot\]'"):
        render_frame(_synthetic_data())


@pytest.mark.filterwarnings("ignore")
def test_human_window_shows_and_closes() -> None:
    import matplotlib

    matplotlib.use("Agg")  # headless: the window is an off-screen figure
    window = render.HumanWindow(pause=1e-4)
    frame = render_frame(_synthetic_data())
    window.show(frame)
    window.show(frame)
    window.close()
    window.close()  # closing twice is harmless


def test_record_video_writes_a_file(tmp_path: Path) -> None:
    pytest.importorskip(
        "moviepy", reason="gymnasium's RecordVideo needs moviepy (pip install moviepy)"
    )
    from gymnasium.wrappers import RecordVideo

    env = gym.make(RENDEZVOUS, render_mode="rgb_array", t_f=1.0)
    folder = tmp_path / "videos"
    env = RecordVideo(env, str(folder), episode_trigger=lambda _: True, disable_logger=True)
    policy = make_policy("eo", env)
    obs, _ = env.reset(seed=0)
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
        done = terminated or truncated
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos, f"no video in {sorted(p.name for p in folder.iterdir())}"
    assert all(v.stat().st_size > 0 for v in videos)
