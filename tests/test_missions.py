"""The mission objects: each rule on floats equals it on arrays and a plain numpy form."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import vision_guidance_env
from policies import make_policy
from policies.problems import problem_of
from policies.scripted import estimated_optimal, mission_of
from tests import guidance_reference as reference
from vision_guidance_env import ObstacleAvoidance, Rendezvous, guidance
from vision_guidance_env.dynamics import CLOSEST_APPROACH_FRACTIONS, propagate_vehicle
from vision_guidance_env.envs import ObstacleAvoidanceEnv, ObstacleAvoidanceVectorEnv
from vision_guidance_env.layout import COV_INDEX, pack_covariance, unpack_covariance
from vision_guidance_env.ops import ARRAY_OPS, FLOAT_OPS

F, A = FLOAT_OPS, ARRAY_OPS
MISSIONS = [Rendezvous, ObstacleAvoidance]
N = 64


def random_state(mission: type, seed: int) -> dict:
    """A batch of N random states of ``mission``: vehicle, points, estimates, covariances."""
    rng = np.random.default_rng(seed)
    P = mission.n_points
    a = rng.normal(size=(N, P, 3, 3))
    cov = 50.0 * a @ np.swapaxes(a, -1, -2) + np.eye(3)
    return {
        "pos": rng.uniform(-50.0, 50.0, (N, 3)),
        "vel": rng.uniform(-12.0, 12.0, (N, 3)),
        "points": rng.uniform(-100.0, 100.0, (N, P, 3)),
        "est": rng.uniform(-100.0, 100.0, (N, P, 3)),
        "cov": pack_covariance(cov),  # (N, P, 6)
        "det": rng.random((N, P)) < 0.7,
        "meas": rng.random((N, P)) < 0.5,
        "waypoint": rng.uniform(0.0, 150.0, (N, 3)),
        "time": rng.uniform(0.0, 20.0, N),
        "boresight": rng.normal(size=(N, 3)),
        "accel": rng.uniform(-30.0, 30.0, (N, 3)),
        "d": rng.uniform(0.01, 0.2, N),
        "min_d2": rng.uniform(0.0, 400.0, (N, P)),
    }


def float_args(s: dict, n: int) -> dict:
    """Row ``n`` of the batch as the single env passes it: floats and per-point lists."""
    P = s["points"].shape[1]
    return {
        "pos": tuple(s["pos"][n].tolist()),
        "vel": tuple(s["vel"][n].tolist()),
        "points": [tuple(s["points"][n, i].tolist()) for i in range(P)],
        "est": [tuple(s["est"][n, i].tolist()) for i in range(P)],
        "cov": [tuple(s["cov"][n, i].tolist()) for i in range(P)],
        "det": [bool(v) for v in s["det"][n]],
        "meas": [bool(v) for v in s["meas"][n]],
        "waypoint": tuple(s["waypoint"][n].tolist()),
        "time": float(s["time"][n]),
        "boresight": tuple(s["boresight"][n].tolist()),
        "accel": tuple(s["accel"][n].tolist()),
        "d": float(s["d"][n]),
        "min_d2": s["min_d2"][n].tolist(),
    }


def array_args(s: dict) -> dict:
    """The batch as the batched env passes it: per-point component tuples of (N,) arrays."""
    P = s["points"].shape[1]
    return {
        "pos": tuple(s["pos"].T),
        "vel": tuple(s["vel"].T),
        "points": [tuple(s["points"][:, i].T) for i in range(P)],
        "est": [tuple(s["est"][:, i].T) for i in range(P)],
        "cov": [tuple(s["cov"][:, i].T) for i in range(P)],
        "det": [s["det"][:, i] for i in range(P)],
        "meas": [s["meas"][:, i] for i in range(P)],
        "waypoint": tuple(s["waypoint"].T),
        "time": s["time"],
        "boresight": tuple(s["boresight"].T),
        "accel": tuple(s["accel"].T),
        "d": s["d"],
        "min_d2": [s["min_d2"][:, i] for i in range(P)],
    }


def _row(value: object, n: int) -> object:
    """Row ``n`` of a batch's nested components (scalars stand for every row)."""
    if value is None:
        return None
    if isinstance(value, tuple):
        return tuple(_row(v, n) for v in value)
    return np.broadcast_to(np.asarray(value, dtype=float), (N,))[n]


def _flat(value: object) -> np.ndarray:
    """Every number of nested tuples, in order (``None``: none)."""
    if value is None:
        return np.zeros(0)
    if isinstance(value, tuple):
        return np.concatenate([_flat(v) for v in value]) if value else np.zeros(0)
    return np.ravel(np.asarray(value, dtype=float))


def wp(m: object, args: dict) -> object:
    return args["waypoint"] if m.has_waypoint else None  # type: ignore[attr-defined]


def observe(m: object, g: dict, ops: object) -> list:
    T = m.time_to_go(g["time"], g["pos"], wp(m, g))  # type: ignore[attr-defined]
    return m.observe(  # type: ignore[attr-defined]
        g["est"], g["cov"], g["det"], g["meas"], g["pos"], g["vel"], wp(m, g), T,
        g["boresight"], ops,
    )  # fmt: skip


def numpy_observation(m: object, s: dict, n: int) -> np.ndarray:
    """The observation of row ``n`` assembled from its documented layout with numpy."""
    lay = m.layout  # type: ignore[attr-defined]
    o = np.zeros(lay.size)
    if isinstance(m, Rendezvous):
        T = m.t_f - s["time"][n]
        o[lay["estimate"]] = s["est"][n, 0]
        o[lay["covariance"]] = s["cov"][n, 0]
        o[lay["measured"]] = s["meas"][n, 0]
    else:
        assert isinstance(m, ObstacleAvoidance)
        T = (s["waypoint"][n, 0] - s["pos"][n, 0]) / m.u
        o[lay["waypoint"]] = s["waypoint"][n] - s["pos"][n]
        for i in range(m.n_points):
            det = s["det"][n, i]
            o[lay[f"obstacle{i}_detected"]] = det
            o[lay[f"obstacle{i}_measured"]] = s["meas"][n, i]
            o[lay[f"obstacle{i}_estimate"]] = s["est"][n, i] * det
            o[lay[f"obstacle{i}_covariance"]] = s["cov"][n, i] * det
    o[lay["velocity"]] = s["vel"][n]
    o[lay["time_to_go"]] = max(T, 0.0)
    o[lay["boresight"]] = s["boresight"][n]
    return o


@pytest.mark.parametrize("cls", MISSIONS)
@pytest.mark.parametrize("seed", range(3))
def test_observation_writer_floats_arrays_and_numpy_agree(cls: type, seed: int) -> None:
    m = cls()
    s = random_state(cls, seed)
    batch = observe(m, array_args(s), A)
    assert len(batch) == m.layout.size
    columns = np.stack([np.broadcast_to(np.asarray(v, dtype=float), (N,)) for v in batch], 1)
    for n in range(N):
        one = np.array(observe(m, float_args(s, n), F), dtype=float)
        np.testing.assert_array_equal(one, columns[n])
        np.testing.assert_allclose(one, numpy_observation(m, s, n), rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("cls", MISSIONS)
def test_terminal_cost_and_time_to_go_against_numpy(cls: type) -> None:
    m = cls(sx=37.0, sv=3.0)
    s = random_state(cls, 4)
    ga = array_args(s)
    j_t, miss = m.terminal_cost(ga["pos"], ga["vel"], ga["points"], wp(m, ga), A)
    T = m.time_to_go(ga["time"], ga["pos"], wp(m, ga))
    for n in range(N):
        g = float_args(s, n)
        j1, miss1 = m.terminal_cost(g["pos"], g["vel"], g["points"], wp(m, g), F)
        assert j1 == j_t[n] and miss1 == miss[n]
        assert m.time_to_go(g["time"], g["pos"], wp(m, g)) == T[n]
    if cls is Rendezvous:
        rel = s["points"][:, 0] - s["pos"]
        ref = 0.5 * (37.0 * np.sum(rel**2, 1) + 3.0 * np.sum(s["vel"] ** 2, 1))  # (eq. 7, 33)
        ref_T = m.t_f - s["time"]
    else:
        dx = s["pos"] - s["waypoint"]
        dv = s["vel"] - np.array([m.u, 0.0, 0.0])
        mask = np.array([0.0, 1.0, 1.0])
        ref = 0.5 * (37.0 * (dx**2 @ mask) + 3.0 * (dv**2 @ mask))  # (eq. 42)
        rel = dx
        ref_T = (s["waypoint"][:, 0] - s["pos"][:, 0]) / m.u  # (eq. 41)
    np.testing.assert_allclose(j_t, ref, rtol=1e-13)
    np.testing.assert_allclose(miss, np.linalg.norm(rel, axis=1), rtol=1e-13)
    np.testing.assert_allclose(T, ref_T, rtol=1e-13)


def test_obstacle_safety_cost_closest_approach_and_end_info_against_numpy() -> None:
    m = ObstacleAvoidance(d_min=40.0, safety_weight=7.0)
    s = random_state(ObstacleAvoidance, 5)
    ga = array_args(s)
    end_pos, _ = propagate_vehicle(s["pos"], s["vel"], s["accel"], s["d"][:, None])
    cost, best = m.safety_cost(
        ga["pos"], ga["vel"], ga["accel"], ga["d"], tuple(end_pos.T), ga["points"],
        ga["min_d2"], A,
    )  # fmt: skip
    dist = np.linalg.norm(s["points"] - end_pos[:, None, :], axis=-1)
    ref = 0.5 * 7.0 * np.sum(np.maximum(40.0 - dist, 0.0) ** 2, axis=1) * s["d"]
    np.testing.assert_allclose(cost, ref, rtol=1e-12)
    samples = [
        propagate_vehicle(s["pos"], s["vel"], s["accel"], f * s["d"][:, None])[0]
        for f in CLOSEST_APPROACH_FRACTIONS
    ]
    d2 = np.min([np.sum((s["points"] - p[:, None]) ** 2, -1) for p in samples], axis=0)
    np.testing.assert_allclose(np.stack(best, 1), np.minimum(s["min_d2"], d2), rtol=1e-12)
    for n in range(N):
        g = float_args(s, n)
        c1, b1 = m.safety_cost(
            g["pos"], g["vel"], g["accel"], g["d"], tuple(end_pos[n]), g["points"],
            g["min_d2"], F,
        )  # fmt: skip
        assert c1 == pytest.approx(cost[n], rel=1e-13, abs=1e-300)
        np.testing.assert_allclose(b1, [b[n] for b in best], rtol=1e-13)
    info = m.end_info(s["min_d2"])
    np.testing.assert_array_equal(info["min_obstacle_distance"], np.sqrt(s["min_d2"]))
    np.testing.assert_array_equal(info["safety_violation"], np.any(s["min_d2"] < 1600.0, 1))
    assert m.end_info(s["min_d2"][0])["safety_violation"] == bool(np.any(s["min_d2"][0] < 1600))


@pytest.mark.parametrize("cls", MISSIONS)
def test_gimbal_target_against_numpy(cls: type) -> None:
    m = cls()
    s = random_state(cls, 6)
    ga = array_args(s)
    target, ok = m.gimbal_target(ga["est"], ga["det"], ga["est"], A)
    target = np.stack(np.broadcast_arrays(*target), 1)
    if cls is Rendezvous:  # the target
        ref_k, ref_ok = np.zeros(N, dtype=int), s["det"][:, 0]
    else:  # the nearest detected estimate ahead, the first on ties
        ahead = s["det"] & (s["est"][..., 0] > 0.0)
        ref_k = np.argmin(np.where(ahead, np.linalg.norm(s["est"], axis=-1), np.inf), axis=1)
        ref_ok = ahead[np.arange(N), ref_k]
    np.testing.assert_array_equal(np.broadcast_to(ok, (N,)), ref_ok)
    np.testing.assert_array_equal(target[ref_ok], s["est"][np.arange(N), ref_k][ref_ok])
    for n in range(N):
        g = float_args(s, n)
        t1, ok1 = m.gimbal_target(g["est"], g["det"], g["est"], F)
        assert bool(ok1) == bool(ref_ok[n])
        if ok1:
            assert t1 == tuple(s["est"][n, ref_k[n]])


@pytest.mark.parametrize("env_id", list(vision_guidance_env.ENV_IDS))
@pytest.mark.parametrize("camera", ["inertial", "gimbal"])
def test_terminal_problem_floats_equal_arrays_and_eo_equals_the_matrix_law(
    env_id: str, camera: str
) -> None:
    """On observations of real episodes: the problem a batch poses equals, row by row, the
    one a single observation poses, and EO on it equals the LQ law (eq. 34, 43)."""
    vec = gym.make_vec(
        env_id, num_envs=N, vectorization_mode="vector_entry_point", scenario="random",
        camera=camera,
    )  # fmt: skip
    m = vec.unwrapped.mission
    pol = make_policy("osa", vec.unwrapped)
    obs, _ = vec.reset(seed=2)
    for _ in range(30):
        obs, *_ = vec.step(pol.predict(obs)[0])
    cols = list(np.ascontiguousarray(obs.T, dtype=np.float64))
    batch = problem_of(m).terminal_problem(cols, A)
    eo_batch = estimated_optimal(batch)
    for n in range(N):
        one = problem_of(m).terminal_problem(obs[n].tolist(), F)
        for name, value in one._asdict().items():
            np.testing.assert_array_equal(
                _flat(value), _flat(_row(getattr(batch, name), n)), err_msg=name
            )
        a_one = estimated_optimal(one)
        np.testing.assert_array_equal(a_one, [np.broadcast_to(a, (N,))[n] for a in eo_batch])
        if isinstance(m, ObstacleAvoidance):
            vf = np.array([m.u, 0.0, 0.0])  # V_f (eq. 43)
        elif "velocity_estimate" in m.layout.slices:  # the target's estimated velocity
            lay = m.layout
            vf = obs[n, lay["velocity_estimate"]].astype(float) + obs[n, lay["velocity"]]
        else:
            vf = np.zeros(3)  # a stationary target
        ref = reference.lq_accel(
            np.array(one.rel), np.array(one.velocity) * m.axis_mask, vf * m.axis_mask, one.T,
            one.sx, one.sv,
        )  # fmt: skip
        np.testing.assert_allclose(a_one, ref * m.axis_mask, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("cls", MISSIONS)
def test_cost_to_go_is_the_lq_cost_to_go_of_the_observation(cls: type) -> None:
    env_id = {Rendezvous: "VisionGuidance/Rendezvous-v0"}.get(
        cls, "VisionGuidance/ObstacleAvoidance-v0"
    )
    env = gym.make(env_id)
    m = env.unwrapped.mission
    obs, _ = env.reset(seed=0)
    lay = m.layout
    vel = obs[lay["velocity"]].astype(float)
    T = float(obs[lay["time_to_go"].start])
    if cls is Rendezvous:
        ref = guidance.lq_cost_to_go(obs[lay["estimate"]].astype(float), -vel, T, m.sx, m.sv)
    else:
        ref = guidance.lq_cost_to_go(
            obs[lay["waypoint"]].astype(float), np.array([m.u, 0, 0]) - vel, T, m.sx, m.sv,
            (0.0, 1.0, 1.0),
        )  # fmt: skip
    assert float(problem_of(m).cost_to_go(obs)) == pytest.approx(float(ref), rel=1e-12)
    assert problem_of(m).cost_to_go(np.stack([obs, obs])).shape == (2,)


@pytest.mark.parametrize("env_id", list(vision_guidance_env.ENV_IDS))
def test_truth_of_the_single_env_equals_the_batched_envs_and_is_a_copy(env_id: str) -> None:
    single = gym.make(env_id, scenario="random", camera="gimbal").unwrapped
    vec = gym.make_vec(
        env_id, num_envs=1, vectorization_mode="vector_entry_point", scenario="random",
        camera="gimbal",
    ).unwrapped  # fmt: skip
    with pytest.raises(RuntimeError, match="reset"):
        single.truth()
    with pytest.raises(RuntimeError, match="reset"):
        vec.truth(0)
    pol = make_policy("osa", single)
    obs, _ = single.reset(seed=3)
    vobs, _ = vec.reset(seed=3)
    for _ in range(60):
        a, b = single.truth(), vec.truth(0)
        for name in ("time", "position", "velocity", "points", "detected", "measured"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        for name in ("estimates", "covariances", "attitude", "image_points"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-9)
        if a.waypoint is not None:
            np.testing.assert_array_equal(a.waypoint, b.waypoint)
        np.testing.assert_allclose(a.covariances, np.swapaxes(a.covariances, -1, -2))
        obs, *_ = single.step(pol.predict(obs)[0])
        vobs, *_ = vec.step(pol.predict(vobs)[0])
    with pytest.raises(IndexError, match=r"env index must be in \[0, 1\)"):
        vec.truth(1)
    t = single.truth()
    t.position[:] = 1e6  # a copy: the env is unchanged
    assert not np.array_equal(single.truth().position, t.position)
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.time = 0.0  # type: ignore[misc]


def test_covariance_entries_order_is_the_observation_table_order() -> None:
    assert COV_INDEX == ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    P = np.array([[1.0, 4.0, 5.0], [4.0, 2.0, 6.0], [5.0, 6.0, 3.0]])
    np.testing.assert_array_equal(pack_covariance(P), [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(unpack_covariance(pack_covariance(P)), P)
    env = gym.make("VisionGuidance/Rendezvous-v0")
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(3, dtype=np.float32))
    lay = env.unwrapped.layout
    np.testing.assert_allclose(
        unpack_covariance(obs[lay["covariance"]]), env.unwrapped.truth().covariances[0],
        rtol=1e-6,
    )  # fmt: skip


def test_policies_take_the_mission_from_an_env_a_batched_env_or_the_mission() -> None:
    env = gym.make("VisionGuidance/ObstacleAvoidance-v0", dt=0.05)
    vec = gym.make_vec(
        "VisionGuidance/ObstacleAvoidance-v0", 2, vectorization_mode="vector_entry_point",
        dt=0.05,
    )  # fmt: skip
    mission = ObstacleAvoidance(dt=0.05)
    obs, _ = env.reset(seed=1)
    for _ in range(25):
        obs, *_ = env.step(make_policy("osa", env).predict(obs)[0])
    actions = [make_policy("osa", src).predict(obs)[0] for src in (env, vec, mission)]
    np.testing.assert_array_equal(actions[0], actions[1])
    np.testing.assert_array_equal(actions[0], actions[2])
    assert mission_of(env) is env.unwrapped.mission
    with pytest.raises(TypeError, match="expected a vision-guidance env"):
        mission_of(gym.make("CartPole-v1"))


def test_a_mission_subclass_changes_one_rule_in_the_single_and_the_batched_env() -> None:
    """A new mission variant is one subclass: here the obstacles come 10 ft lower; both envs
    and the laws follow it, and agree noise-free."""

    class Lower(ObstacleAvoidance):
        def draw_scenario(self, rng: np.random.Generator):  # type: ignore[no-untyped-def]
            sc = super().draw_scenario(rng)
            return dataclasses.replace(sc, points=sc.points - np.array([0.0, 0.0, 10.0]))

    class LowerEnv(ObstacleAvoidanceEnv):
        mission_class = Lower

    class LowerVectorEnv(ObstacleAvoidanceVectorEnv):
        mission_class = Lower

    env, vec = LowerEnv(noise=False), LowerVectorEnv(2, noise=False)
    pol = make_policy("osa", env)
    obs, _ = env.reset(seed=0)
    vobs, _ = vec.reset(seed=0)
    np.testing.assert_allclose(env.truth().points[:, 2], [-4.0, 5.0])
    done = False
    while not done:
        obs, _, done, _, info = env.step(pol.predict(obs)[0])
        vobs, _, vdone, _, vinfo = vec.step(pol.predict(vobs)[0])
        np.testing.assert_allclose(vobs, np.broadcast_to(obs, vobs.shape), atol=1e-9)
    assert np.all(vdone)
    np.testing.assert_allclose(vinfo["cost"], info["cost"], rtol=1e-9)


class _Lower(ObstacleAvoidance):
    """A variant mission for the registration test: the obstacles 10 ft lower."""

    def draw_scenario(self, rng: np.random.Generator):  # type: ignore[no-untyped-def]
        sc = super().draw_scenario(rng)
        return dataclasses.replace(sc, points=sc.points - np.array([0.0, 0.0, 10.0]))


class _LowerEnv(ObstacleAvoidanceEnv):
    mission_class = _Lower


class _LowerVectorEnv(ObstacleAvoidanceVectorEnv):
    mission_class = _Lower


def test_a_registered_variant_runs_through_the_evaluation_harness() -> None:
    """Registering a mission's two envs is all the harness needs: the same episodes in the
    batched and the single env (noise-free), the laws from the mission object."""
    from train.evaluate import evaluate

    env_id = "VisionGuidanceTest/LowerObstacles-v0"
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=_LowerEnv, vector_entry_point=_LowerVectorEnv)
    kwargs = {"noise": False}
    batched = evaluate(env_id, ["eo", "osa"], 3, seed=0, env_kwargs=kwargs)
    single = evaluate(env_id, ["eo", "osa"], 3, seed=0, env_kwargs=kwargs, vectorized=False)
    for b, s in zip(batched, single, strict=True):
        np.testing.assert_allclose(b.column("cost"), s.column("cost"), rtol=1e-9)
        assert np.all(np.isfinite(b.column("min_obstacle_distance")))
