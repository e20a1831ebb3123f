"""The fuzz script (``benchmarks/fuzz.py``): a short run finds nothing, and its checks fail
where they should."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fuzz  # noqa: E402


@pytest.mark.slow
def test_twenty_thousand_random_steps_find_nothing() -> None:
    """About 20,000 env-steps over random valid configs of every mission, single and batched:
    no exception, finite observations in their space, PD covariances in state and observation,
    the pivot floor never acting, return = -J."""
    tally = fuzz.fuzz(20_000, seed=12)
    assert tally.steps >= 20_000
    assert tally.configs >= 30 and tally.episodes >= 100
    assert sum(tally.counts.values()) == 0, tally.summary() + "\n" + "\n".join(tally.first)


def test_the_moving_target_case_the_fuzz_found() -> None:
    """The configuration where the 6-state filter's covariance form P - K H P became
    indefinite (small sigma and prior, a huge a_max): now positive definite throughout."""
    config = {
        "dt": 0.10726647612296723, "sigma": 0.00026363527295796446,
        "min_depth": 0.007398113644309176, "a_max": 262779.03475377714,
        "sx": 0.31030140262557887, "sv": 60.82127839608157, "p0_std": 0.19390392470105228,
        "t_f": 1.432032424199211, "v0_std": 2.0402527197391254, "process_noise": 0.0,
        "camera": "velocity", "fov_deg": None, "noise": True, "scenario": "random",
        "target_velocity": [-19.354123072398693, -27.898030829219394, 40.77027758860507],
        "diagnostics": False,
    }  # fmt: skip
    tally = fuzz.Tally()
    fuzz.run_single("VisionGuidance/MovingTarget-v0", config, 1308188170, 600, tally)
    assert tally.steps == 600
    assert sum(tally.counts.values()) == 0, tally.first


def test_the_checks_catch_what_they_check() -> None:
    env = gym.make("VisionGuidance/Rendezvous-v0")
    base = env.unwrapped
    check = fuzz.Checker("VisionGuidance/Rendezvous-v0", {}, base.layout, env.observation_space)
    obs, _ = env.reset(seed=0)
    tally = fuzz.Tally()
    check.observation(tally, obs, "ok")
    check.state(tally, base.truth(), "ok")
    assert sum(tally.counts.values()) == 0
    cov = base.layout.slices["covariance"]
    bad = obs.copy()
    bad[cov] = [1.0, 1.0, 1.0, 2.0, 0.0, 0.0]  # |P12| > sqrt(P11 P22): indefinite
    check.observation(tally, bad, "indefinite")
    bad[0] = np.nan
    check.observation(tally, bad, "nan")
    bad[0] = 2e5  # beyond the position bound
    check.observation(tally, bad, "outside")
    assert tally.counts["non-PD observed covariance"] == 2
    assert tally.counts["non-finite observation"] == 1
    assert tally.counts["observation outside its space"] == 1
    assert not fuzz._pivots_ok(np.diag([1.0, 1.0, 0.0]))
    assert fuzz._pivots_ok(np.diag([1.0, 1e-12, 1.0]))
    assert not fuzz._pivots_ok(np.diag([1.0, 1.0, 1.0, 0.0, 1.0, 1.0]))  # 6-state order
    # a non-PD state covariance
    from types import SimpleNamespace

    bad_state = SimpleNamespace(
        covariances=[np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])],
        detected=[True],
    )
    check.state(tally, bad_state, "indefinite state")
    assert tally.counts["non-PD state covariance"] == 1
    # an exception (a config outside the valid range)
    fuzz.run_single("VisionGuidance/Rendezvous-v0", {"dt": -1.0}, 0, 10, tally)
    fuzz.run_batched("VisionGuidance/Rendezvous-v0", {"dt": -1.0}, 0, 10, tally)
    assert tally.counts["exception"] == 2


def test_the_return_check_catches_a_reward_that_is_not_minus_the_cost(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from vision_guidance_env.envs.single import VisionGuidanceEnv

    step = VisionGuidanceEnv.step

    def off_by_one(self, action):  # type: ignore[no-untyped-def]
        obs, reward, terminated, truncated, info = step(self, action)
        return obs, reward + 1.0, terminated, truncated, info

    monkeypatch.setattr(VisionGuidanceEnv, "step", off_by_one)
    tally = fuzz.Tally()
    fuzz.run_single("VisionGuidance/Rendezvous-v0", {"t_f": 1.0}, 0, 30, tally)
    assert tally.counts["return != -J"] >= 1


@pytest.mark.parametrize(("env_id", "kwargs"), fuzz.HOSTILE)
def test_hostile_inputs_are_refused_alike_by_the_single_and_the_batched_env(
    env_id: str, kwargs: dict
) -> None:
    messages = []
    for make in (gym.make, fuzz.make_batched):
        with pytest.raises(ValueError, match=r"config '\w+' (must|= .* is too large)") as err:
            make(env_id, **kwargs)
        messages.append(str(err.value))
    assert messages[0] == messages[1]


def test_the_nees_condition_and_warning_checks_catch_what_they_check(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The NEES check against the extended-precision reference (a NEES 1e-9 off at condition
    1.2e9 passes, the adjugate's -1.59e5 does not), the condition bound of the alternative
    filters, and the warning count."""
    env_id = "VisionGuidance/ObstacleAvoidance-v0"
    config = {"sigma": 1e-4, "p0_std": 3.1591, "diagnostics": True}
    env = gym.make(env_id, **config)
    base = env.unwrapped
    check = fuzz.Checker(env_id, config, base.layout, env.observation_space)
    env.reset(seed=0)
    info = env.step(np.zeros(2, dtype=np.float32))[4]
    truth = base.truth()
    tally = fuzz.Tally()
    check.nees(tally, info["nees"], truth, "ok")
    assert tally.counts["NEES off"] == 0 and tally.worst_nees < 1e-15
    e = truth.points[1] - truth.position - truth.estimates[1]
    assert fuzz.nees_reference(e, truth.covariances[1]) == pytest.approx(58867.3855, rel=1e-9)
    check.nees(tally, [info["nees"][0], -1.59e5], truth, "adjugate")
    check.nees(tally, [info["nees"][0] * (1.0 + 1e-2), info["nees"][1]], truth, "1 % off")
    assert tally.counts["NEES off"] == 2
    # the condition bound: checked for the alternative filters only
    from types import SimpleNamespace

    flat = SimpleNamespace(covariances=[np.diag([1e-9, 1.0, 1e3])], detected=[True])
    fuzz.Checker(env_id, {"filter": "ekf"}, base.layout, None).state(tally, flat, "ekf")
    assert tally.counts["condition bound"] == 0
    fuzz.Checker(env_id, {"filter": "idp"}, base.layout, None).state(tally, flat, "idp")
    assert tally.counts["condition bound"] == 1
    # a warning raised inside a run is counted

    def warn(*args: object) -> None:
        import warnings

        warnings.warn("invalid value encountered in divide", RuntimeWarning, stacklevel=1)

    monkeypatch.setattr(fuzz, "run_single", warn)
    tally = fuzz.fuzz(1, seed=0, env_ids=[env_id])
    assert tally.counts["warning"] == 1


def test_every_filter_of_every_mission_is_drawn() -> None:
    rng = np.random.default_rng(0)
    for env_id in vision_guidance_env.ENV_IDS:
        names = vision_guidance_env.mission_class(env_id).filter_names()
        drawn = {fuzz.random_config(env_id, rng)["filter"] for _ in range(60)}
        assert drawn == set(names)
