"""The paper's simulation figures (Watanabe, Johnson and Calise 2007, Figs. 2-7 and 9-15).

``make_figures(out_dir, seed)`` runs one episode of each mission (paper scenario) with the
estimated-optimal ("eo") and the one-step-ahead suboptimal ("osa") laws and writes PNGs with
both laws overlaid, labelled as in the paper ("OSA Suboptimal", "Estimated Optimal").
``run_episode(env, policy, seed)`` is the per-episode recording it uses, reusable elsewhere.

Usage: ``python -m train.figures OUT_DIR [--seed 0]``. Needs matplotlib
(``pip install 'vision-guidance[plot]'``); it draws with the object-oriented API on an Agg
canvas, so it never opens a window and leaves pyplot's state alone.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import vision_guidance_env  # noqa: F401  (registers the env ids)
from policies import make_policy
from train import rollout
from train.files import atomic_save
from train.parsing import run_folder_parts
from vision_guidance_env import (
    MovingTarget,
    ObstacleAvoidance,
    Rendezvous,
    Truth,
    VisionGuidanceEnv,
    mission_class,
)
from vision_guidance_env.render import sphere_wireframe

MISSIONS: dict[str, str] = {
    "rendezvous": "VisionGuidance/Rendezvous-v0",
    "obstacle": "VisionGuidance/ObstacleAvoidance-v0",
    "movingtarget": "VisionGuidance/MovingTarget-v0",
}
"""File prefix -> env id of the missions with paper figures."""

POLICIES = ("osa", "eo")
"""Laws compared in every figure, in drawing order."""

LABELS = {"osa": "OSA Suboptimal", "eo": "Estimated Optimal"}
"""The paper's legend of each law."""

_STYLE = {
    "osa": {"color": "tab:blue", "ls": "-", "lw": 1.5},
    "eo": {"color": "tab:red", "ls": "--", "lw": 1.5},
}
_OBSTACLE_COLORS = {"osa": ("tab:blue", "tab:cyan"), "eo": ("tab:red", "tab:orange")}
_AXES = ("x", "y", "z")
_DPI = 100

FIGURES = {
    "rendezvous": (
        "fig02_trajectory",
        "fig03_velocity",
        "fig04_acceleration",
        "fig05_estimation_error",
        "fig06_error_std",
        "fig07_costs",
    ),
    "obstacle": (
        "fig09_trajectory",
        "fig10_velocity",
        "fig11_acceleration",
        "fig12_obstacle_distance",
        "fig13_control_cost",
        "fig14_estimation_error",
        "fig15_error_std",
    ),
    "movingtarget": (  # not in the paper: the same quantities for the 6-state filter
        "trajectory",
        "velocity_estimation_error",
        "velocity_error_std",
        "costs",
    ),
}
"""Figure names (without the mission prefix and ``.png``) written for each mission."""

Run = dict[str, NDArray[Any]]


# --------------------------------------------------------------------------------------------
# recording
# --------------------------------------------------------------------------------------------
def _sample(truth: Truth, info: dict[str, Any]) -> dict[str, NDArray[Any]]:
    """One row of the recording: the env's true state and ``info`` at the current time."""
    detected = np.asarray(info["detected"], dtype=bool)
    sigma = np.sqrt(np.diagonal(truth.covariances, axis1=-2, axis2=-1))[:, :3].copy()  # [ft]
    sigma[~detected] = np.nan
    estimate = truth.inertial_estimates  # inertial estimates (N, 3) [ft]
    estimate[~detected] = np.nan
    row = {
        "time": np.asarray(float(info["time"])),
        "position": truth.position,
        "velocity": truth.velocity,
        "accel": np.array(info["accel"], dtype=float),
        "estimation_error": np.array(info["estimation_error"], dtype=float),
        "sigma": sigma,
        "estimate": estimate,
        "control_cost": np.asarray(float(info["control_cost"])),
        "detected": detected.copy(),
        "measured": np.asarray(info["measured"], dtype=bool).copy(),
        "point_path": np.array(truth.points, dtype=float),
    }
    if "obstacle_distance" in info:
        row["obstacle_distance"] = np.array(info["obstacle_distance"], dtype=float)
    if truth.point_velocities is not None:  # a 6-state filter: the velocity estimate too
        true_v = truth.point_velocities - truth.velocity  # V = V_t - V_v (N, 3) [ft/s]
        v_error = true_v - truth.estimates[:, 3:6]
        v_sigma = np.sqrt(np.diagonal(truth.covariances, axis1=-2, axis2=-1))[:, 3:6].copy()
        v_error[~detected] = np.nan
        v_sigma[~detected] = np.nan
        row["velocity_error"], row["velocity_sigma"] = v_error, v_sigma
    return row


SAMPLE_KEYS = (
    "time",
    "position",
    "velocity",
    "accel",
    "estimation_error",
    "sigma",
    "estimate",
    "control_cost",
    "detected",
    "measured",
    "point_path",
)
"""Keys of ``run_episode`` holding one row per time t_0 .. t_K (``obstacle_distance`` too, in
the obstacle mission)."""


def run_episode(env: gym.Env, policy: Any, seed: int) -> Run:
    """Run one episode and record it.

    The policy sees only the observation: the action is ``policy.predict(obs)[0]`` (the SB3
    protocol, so a trained model works too; the loop is ``rollout.run``). The true state is
    read from ``env.unwrapped.truth()`` for the record only.

    Args:
        env: a vision-guidance env from ``gymnasium.make`` (wrappers allowed) made with
            ``diagnostics=True`` (the per-step info this records).
        policy: anything with SB3's ``predict(observation, deterministic=...)``.
        seed: seed of ``env.reset``.

    Returns:
        Arrays with one row per time t_0 = 0, t_1, ..., t_K = t_f (K steps), N tracked points:

        - ``time`` (K+1,) [s];
        - ``position`` X_v (K+1, 3) [ft], ``velocity`` V_v (K+1, 3) [ft/s];
        - ``accel`` (K+1, 3) [ft/s^2]: ``info["accel"]``, row k is the acceleration applied
          over [t_{k-1}, t_k] (row 0 is zero: nothing applied before t_0);
        - ``estimation_error`` X - X_hat (K+1, N, 3) [ft], ``sigma`` sqrt(diag P)
          (K+1, N, 3) [ft], ``estimate`` inertial X_hat + X_v (K+1, N, 3) [ft], all NaN while
          a point is undetected; ``detected``, ``measured`` (K+1, N) bool;
        - ``point_path`` the points' true positions (K+1, N, 3) [ft] (they move in the moving
          target mission);
        - ``control_cost`` cumulative J_c (K+1,);
        - ``obstacle_distance`` (K+1, N) [ft] (obstacle mission only);

        and per episode: ``terminal_cost`` J_t, ``safety_cost`` J_s, ``cost`` J = J_t + J_c +
        J_s, ``miss_distance`` [ft], ``return`` (sum of rewards, = -J), ``points`` (N, 3) true
        positions [ft], ``safety_radius`` [ft] (NaN for the rendezvous), ``waypoint`` (3,)
        [ft] (NaN for the rendezvous) and ``min_obstacle_distance`` (N,) [ft] (obstacle mission
        only), as numpy arrays (0-d for scalars).
    """
    base = env.unwrapped
    if not isinstance(base, VisionGuidanceEnv):
        raise TypeError(f"expected a vision-guidance env, got {type(base).__name__}")
    if not base.mission.diagnostics:
        raise ValueError(
            f"run_episode records per-step diagnostics: make the env with diagnostics=True "
            f"(got {base.spec.id if base.spec else type(base).__name__} without them)"
        )
    rows: list[dict[str, NDArray[Any]]] = []
    ep = rollout.run(env, policy, seed, lambda info: rows.append(_sample(base.truth(), info)))
    info, total_reward = ep.info, ep.total_reward
    run: Run = {key: np.stack([row[key] for row in rows]) for key in rows[0]}
    nan = float("nan")
    run["terminal_cost"] = np.asarray(float(info.get("terminal_cost", nan)))
    run["safety_cost"] = np.asarray(float(info.get("safety_cost", nan)))
    run["cost"] = np.asarray(float(info.get("cost", nan)))
    run["miss_distance"] = np.asarray(float(info.get("miss_distance", nan)))
    run["return"] = np.asarray(total_reward)
    truth = base.truth()
    run["points"] = truth.points
    radius = base.mission.safety_radius
    run["safety_radius"] = np.asarray(nan if radius is None else float(radius))
    waypoint = truth.waypoint
    run["waypoint"] = np.full(3, nan) if waypoint is None else waypoint
    if "min_obstacle_distance" in info:
        run["min_obstacle_distance"] = np.array(info["min_obstacle_distance"], dtype=float)
    return run


# --------------------------------------------------------------------------------------------
# drawing helpers
# --------------------------------------------------------------------------------------------
def _new_figure(figsize: tuple[float, float]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=_DPI))
    return path


def _accel_steps(run: Run) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Times and accelerations for a ``steps-post`` plot: the value on [t_k, t_{k+1})."""
    accel = run["accel"][1:]
    return run["time"], np.concatenate([accel, accel[-1:]])


def _stacked(
    runs: dict[str, Run],
    path: Path,
    title: str,
    ylabels: Sequence[str],
    series: Callable[[Run], tuple[NDArray[np.float64], NDArray[np.float64]]],
    steps: bool = False,
    log: bool = False,
) -> Path:
    """One panel per component, both laws overlaid (Figs. 3-6, 10, 11); ``log``: a log y
    axis (the standard deviations, which fall by decades)."""
    fig = _new_figure((6.4, 1.9 * len(ylabels) + 0.8))
    axes = fig.subplots(len(ylabels), 1, sharex=True, squeeze=False)[:, 0]
    for name in POLICIES:
        t, values = series(runs[name])
        for j, ax in enumerate(axes):
            ax.plot(
                t,
                values[:, j],
                label=LABELS[name],
                drawstyle="steps-post" if steps else "default",
                **_STYLE[name],
            )
    for ax, ylabel in zip(axes, ylabels, strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if log:
            ax.set_yscale("log")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _per_obstacle(
    runs: dict[str, Run],
    path: Path,
    title: str,
    ylabels: Sequence[str],
    key: str,
    log: bool = False,
) -> Path:
    """Figs. 14, 15: one panel per axis, each law and obstacle overlaid; ``log``: a log y
    axis."""
    fig = _new_figure((6.4, 6.5))
    axes = fig.subplots(3, 1, sharex=True, squeeze=False)[:, 0]
    for name in POLICIES:
        run = runs[name]
        for i in range(run[key].shape[1]):
            color = _OBSTACLE_COLORS[name][i % 2]
            for j, ax in enumerate(axes):
                ax.plot(
                    run["time"],
                    run[key][:, i, j],
                    color=color,
                    ls=_STYLE[name]["ls"],
                    lw=1.3,
                    label=f"{LABELS[name]}: Obstacle{i + 1}",
                )
    for ax, ylabel in zip(axes, ylabels, strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if log:
            ax.set_yscale("log")
    axes[0].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _trajectory(runs: dict[str, Run], path: Path, title: str, obstacle: bool) -> Path:
    """Figs. 2, 9: 3-D trajectories with the target, or the waypoint and the obstacles."""
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    fig = _new_figure((7.0, 5.6))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    for name in POLICIES:
        pos = runs[name]["position"]
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], label=LABELS[name], **_STYLE[name])
    ref = runs[POLICIES[0]]
    points = ref["points"]
    if not obstacle:
        path_t = ref["point_path"][:, 0]  # (K+1, 3) [ft]
        if np.ptp(path_t, axis=0).max() > 0.0:  # a moving target: its path, start to t_f
            ax.plot(*path_t.T, color="k", ls=":", lw=1.5, label="Target path")
            ax.scatter(*path_t[0], color="k", marker="o", s=30, depthshade=False,
                       label="Target at t = 0")  # fmt: skip
            ax.scatter(*path_t[-1], color="k", marker="*", s=120, depthshade=False,
                       label="Target at $t_f$")  # fmt: skip
        else:
            ax.scatter(*points[0], color="k", marker="*", s=120, depthshade=False, label="Target")
    else:
        wp = ref["waypoint"]
        ax.scatter(*wp, color="k", marker="D", s=50, depthshade=False, label="Waypoint")
        ax.scatter(
            points[:, 0],
            points[:, 1],
            points[:, 2],
            color="k",
            marker="o",
            s=40,
            depthshade=False,
            label="Obstacle Position",
        )
        radius = float(ref["safety_radius"])
        for i, point in enumerate(points):
            x, y, z = sphere_wireframe(point, radius, n=17)
            ax.plot_wireframe(
                x,
                y,
                z,
                color="gray",
                lw=0.4,
                alpha=0.5,
                label="Obstacle Safety Boundary" if i == 0 else None,
            )
            ax.text(point[0], point[1], point[2] + radius + 2.0, f"Obstacle{i + 1}", fontsize=8)
        for name in POLICIES:  # where a path comes nearer an obstacle than d_min
            pos = runs[name]["position"]
            dist = runs[name]["obstacle_distance"].min(axis=1)  # the env's, per row [ft]
            inside = dist < radius
            if inside.any():
                ax.scatter(
                    *pos[inside].T, color=_STYLE[name]["color"], marker="x", s=18,
                    depthshade=False,
                    label=f"{LABELS[name]}: inside $d_{{min}}$ (closest {dist.min():.3g} ft)",
                )  # fmt: skip
        box = np.concatenate([runs[n]["position"] for n in POLICIES] + [points - radius])
        box = np.concatenate([box, points + radius, wp[None, :]])
        lo, hi = box.min(axis=0), box.max(axis=0)
        ax.set_box_aspect(tuple(np.maximum(hi - lo, 0.3 * float(np.max(hi - lo)))))
    from matplotlib.ticker import MaxNLocator

    # few ticks on the short axes (their labels overlapped at the default density), the
    # legend below the axes instead of over the scene
    for axis, bins in ((ax.xaxis, 6), (ax.yaxis, 4), (ax.zaxis, 4)):
        axis.set_major_locator(MaxNLocator(nbins=bins))
    ax.set_xlabel("X [ft]", labelpad=8)
    ax.set_ylabel("Y [ft]", labelpad=8)
    ax.set_zlabel("Z [ft]", labelpad=6)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    ax.set_title(title)
    fig.subplots_adjust(left=0.0, right=0.95, top=0.93, bottom=0.12)
    return _save(fig, path)


def _control_cost(runs: dict[str, Run], path: Path, title: str, obstacle: bool) -> Path:
    """Figs. 7, 13: the control cost J_c(t) of each law, and a table of each law's episode
    costs (J_c, J_t, J_s on the obstacle mission, J) under the axes. A log axis when the
    laws' final J_c differ by more than ``LOG_RATIO`` (the moving target's EO and OSA)."""
    from train.demo import significant

    fig = _new_figure((6.4, 5.4))
    ax = fig.add_axes((0.13, 0.32, 0.82, 0.6))
    finals = [float(runs[n]["control_cost"][-1]) for n in POLICIES]
    log = min(finals) > 0.0 and max(finals) / min(finals) > LOG_RATIO
    for name in POLICIES:
        t, jc = runs[name]["time"], runs[name]["control_cost"]
        if log:  # J_c(0) = 0 has no place on a log axis
            t, jc = t[jc > 0.0], jc[jc > 0.0]
        ax.plot(t, jc, label=LABELS[name], **_STYLE[name])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("$J_c$: Control Cost" + (" (log scale)" if log else ""))
    ax.grid(True, which="both", alpha=0.3)
    if log:
        ax.set_yscale("log")
    else:
        ax.set_ylim(bottom=0.0)
    ax.legend(loc="best", fontsize=8)
    columns = ["$J_c$", "$J_t$", *(["$J_s$"] if obstacle else []), "$J$"]
    keys = ["final_control_cost", "terminal_cost", *(["safety_cost"] if obstacle else []), "cost"]
    cells = []
    for name, final in zip(POLICIES, finals, strict=True):
        values = {k: float(runs[name][k]) for k in keys[1:]}
        cells.append([LABELS[name], *(significant(v, 4) for v in (final, *values.values()))])
    widths = [0.34] + [0.66 / len(columns)] * len(columns)
    table = ax.table(
        cellText=cells, colLabels=["", *columns], colWidths=widths, cellLoc="center",
        bbox=(0.0, -0.5, 1.0, 0.3),
    )  # fmt: skip
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    ax.set_title(title)
    return _save(fig, path)


LOG_RATIO = 30.0
"""Ratio of the laws' final control costs above which Figs. 7, 13 and the moving target's
cost figure use a log axis."""


def _obstacle_distance(runs: dict[str, Run], path: Path, title: str) -> Path:
    """Fig. 12: distance to each obstacle, with the minimum separation line."""
    fig = _new_figure((6.4, 4.8))
    ax = fig.add_subplot(1, 1, 1)
    for name in POLICIES:
        run = runs[name]
        for i in range(run["obstacle_distance"].shape[1]):
            ax.plot(
                run["time"],
                run["obstacle_distance"][:, i],
                color=_OBSTACLE_COLORS[name][i % 2],
                ls=_STYLE[name]["ls"],
                lw=1.4,
                label=f"{LABELS[name]}: Obstacle{i + 1}",
            )
    d_min = float(runs[POLICIES[0]]["safety_radius"])
    ax.axhline(d_min, color="k", lw=1.0, ls="-.")
    t_end = max(float(runs[n]["time"][-1]) for n in POLICIES)
    ax.text(t_end, d_min - 1.0, f"Minimum Distance ({d_min:g} ft)", ha="right", va="top")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Distance to Obstacles [ft]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


# --------------------------------------------------------------------------------------------
# figures of each mission
# --------------------------------------------------------------------------------------------
def _rendezvous_figures(runs: dict[str, Run], out: Path) -> list[Path]:
    p = "rendezvous_"
    return [
        _trajectory(runs, out / f"{p}fig02_trajectory.png", "Vehicle Trajectory and Target", False),
        _stacked(
            runs,
            out / f"{p}fig03_velocity.png",
            "Vehicle Velocity",
            [f"$V_{a}$ [ft/s]" for a in _AXES],
            lambda r: (r["time"], r["velocity"]),
        ),
        _stacked(
            runs,
            out / f"{p}fig04_acceleration.png",
            "Vehicle Acceleration",
            [f"$a_{a}$ [ft/s$^2$]" for a in _AXES],
            _accel_steps,
            steps=True,
        ),
        _stacked(
            runs,
            out / f"{p}fig05_estimation_error.png",
            "Position Estimation Error",
            [f"$e_{a}$ [ft]" for a in _AXES],
            lambda r: (r["time"], r["estimation_error"][:, 0]),
        ),
        _stacked(
            runs,
            out / f"{p}fig06_error_std.png",
            "Error Standard Deviation",
            [f"$\\sigma_{a}$ [ft]" for a in _AXES],
            lambda r: (r["time"], r["sigma"][:, 0]),
            log=True,
        ),
        _control_cost(
            runs,
            out / f"{p}fig07_costs.png",
            "Control Cost $J_c(t)$ and the Episode's Costs",
            False,
        ),
    ]


def _obstacle_figures(runs: dict[str, Run], out: Path) -> list[Path]:
    p = "obstacle_"
    axes = list(ObstacleAvoidance.controlled_axes)
    return [
        _trajectory(
            runs, out / f"{p}fig09_trajectory.png", "Vehicle Trajectory and Obstacles", True
        ),
        _stacked(
            runs,
            out / f"{p}fig10_velocity.png",
            "Vehicle Velocity",
            [f"$V_{a}$ [ft/s]" for a in _AXES],
            lambda r: (r["time"], r["velocity"]),
        ),
        _stacked(
            runs,
            out / f"{p}fig11_acceleration.png",
            "Vehicle Acceleration",
            [f"$a_{_AXES[j]}$ [ft/s$^2$]" for j in axes],
            lambda r: (r["time"], _accel_steps(r)[1][:, axes]),
            steps=True,
        ),
        _obstacle_distance(
            runs, out / f"{p}fig12_obstacle_distance.png", "Distance from Obstacles"
        ),
        _control_cost(runs, out / f"{p}fig13_control_cost.png", "Control Cost", True),
        _per_obstacle(
            runs,
            out / f"{p}fig14_estimation_error.png",
            "Position Estimation Error",
            [f"$e_{a}$ [ft]" for a in _AXES],
            "estimation_error",
        ),
        _per_obstacle(
            runs,
            out / f"{p}fig15_error_std.png",
            "Error Standard Deviation",
            [f"$\\sigma_{a}$ [ft]" for a in _AXES],
            "sigma",
            log=True,
        ),
    ]


def _moving_target_figures(runs: dict[str, Run], out: Path) -> list[Path]:
    p = "movingtarget_"
    return [
        _trajectory(runs, out / f"{p}trajectory.png", "Vehicle Trajectory and Target", False),
        _stacked(
            runs,
            out / f"{p}velocity_estimation_error.png",
            "Relative Velocity Estimation Error",
            [f"$e_{{V{a}}}$ [ft/s]" for a in _AXES],
            lambda r: (r["time"], r["velocity_error"][:, 0]),
        ),
        _stacked(
            runs,
            out / f"{p}velocity_error_std.png",
            "Velocity Error Standard Deviation",
            [f"$\\sigma_{{V{a}}}$ [ft/s]" for a in _AXES],
            lambda r: (r["time"], r["velocity_sigma"][:, 0]),
            log=True,
        ),
        _control_cost(
            runs,
            out / f"{p}costs.png",
            "Control Cost $J_c(t)$ and the Episode's Costs",
            False,
        ),
    ]


FIGURE_SETS: dict[type, Callable[[dict[str, Run], Path], list[Path]]] = {
    Rendezvous: _rendezvous_figures,
    ObstacleAvoidance: _obstacle_figures,
    MovingTarget: _moving_target_figures,
}
"""Mission class -> the function drawing its paper figures."""


def _split_kwargs(env_kwargs: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The env config keys each mission accepts; a key neither accepts raises ValueError."""
    known = {m: set(mission_class(env_id).default_config()) for m, env_id in MISSIONS.items()}
    unknown = sorted(set(env_kwargs) - set().union(*known.values()))
    if unknown:
        raise ValueError(
            f"unknown env config key(s) {unknown}; allowed: {sorted(set().union(*known.values()))}"
        )
    return {m: {k: v for k, v in env_kwargs.items() if k in keys} for m, keys in known.items()}


def make_figures(out_dir: str | Path, seed: int = 0, **env_kwargs: Any) -> list[Path]:
    """Run both missions with both laws and write the paper's figures as PNGs.

    Args:
        out_dir: folder for the PNGs (created if missing).
        seed: seed of every episode (one episode per mission and law).
        **env_kwargs: env config passed to ``gymnasium.make``; each mission gets the keys its
            ``default_config()`` has (``scenario`` defaults to ``"paper"``).

    Returns:
        Paths of the 13 written files: ``rendezvous_fig02_trajectory.png`` ...
        ``rendezvous_fig07_costs.png`` and ``obstacle_fig09_trajectory.png`` ...
        ``obstacle_fig15_error_std.png`` (names in ``FIGURES``).

    Raises:
        ImportError: matplotlib is not installed.
        ValueError: a key of ``env_kwargs`` is no env config key.
    """
    from vision_guidance_env.render import require_matplotlib

    require_matplotlib()
    kwargs = _split_kwargs(env_kwargs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for prefix, env_id in MISSIONS.items():
        config = {"scenario": "paper", **kwargs[prefix], "diagnostics": True}
        runs: dict[str, Run] = {}
        for name in POLICIES:
            env = gym.make(env_id, **config)
            try:
                runs[name] = run_episode(env, make_policy(name, env), seed)
            finally:
                env.close()
        written += FIGURE_SETS[mission_class(env_id)](runs, out)
    return written


def learning_curve(run_dirs: Sequence[str | Path], path: str | Path, title: str) -> Path:
    """Evaluation median J against environment steps for training runs of one mission.

    Reads each run's ``evaluations.csv`` (written by ``train.ppo.train``). Runs of the same
    agent and different seeds (``ppo-<agent>_seed<S>``) are drawn as one line, the median
    over seeds at each evaluation, in a band from the lowest to the highest seed; EO and OSA,
    scored on the same evaluation seeds, are horizontal lines.

    Args:
        run_dirs: run folders of one mission (e.g. the plain and the residual agent, each
            with one or more seeds).
        path: PNG to write.
        title: figure title.
    """
    import csv

    from train.ppo import EVAL_SEED
    from vision_guidance_env.render import require_matplotlib

    require_matplotlib()
    fig = _new_figure((6.4, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    baselines: dict[str, float] = {}
    curves: dict[str, list[tuple[list[int], list[float]]]] = {}
    seen: list[Path] = []
    for run in map(Path, run_dirs):
        rows = list(csv.DictReader((run / "evaluations.csv").open()))
        steps = [int(float(r["timesteps"])) for r in rows]
        cost = [float(r["median_cost"]) for r in rows]
        key = "ppo-" + run_folder_parts(run.name)[0]  # one agent of one folder: one curve
        if any(
            r.parent != run.parent and "ppo-" + run_folder_parts(r.name)[0] == key for r in seen
        ):
            key = f"{key} ({run.parent.name})"
        seen.append(run)
        curves.setdefault(key, []).append((steps, cost))
        baselines = {
            "Estimated Optimal": float(rows[0]["eo_median_cost"]),
            "OSA Suboptimal": float(rows[0]["osa_median_cost"]),
        }
        episodes = _eval_episodes(run)
    for agent, runs in curves.items():
        n = min(len(steps) for steps, _ in runs)  # evaluations every seed reached
        steps = runs[0][0][:n]
        costs = np.array([cost[:n] for _, cost in runs])  # (seeds, evaluations)
        label = "PPO " + agent.removeprefix("ppo-")
        if len(runs) > 1:
            label += f" (median of {len(runs)} seeds, band: min-max)"
            ax.fill_between(steps, costs.min(axis=0), costs.max(axis=0), alpha=0.25)
        ax.plot(steps, np.median(costs, axis=0), marker="o", ms=3, label=label)
    # EO and OSA can score within a few % of each other (18.7 and 19.0 on the random
    # rendezvous): each its own colour and style, its value in the legend
    for (label, value), style, color in zip(
        baselines.items(), ("--", ":"), ("k", "0.45"), strict=False
    ):
        ax.axhline(value, ls=style, color=color, lw=1.8, label=f"{label} ({value:.3g})")
    if baselines:  # their values at the right end: two lines a few % apart look like one
        eo, osa = baselines["Estimated Optimal"], baselines["OSA Suboptimal"]
        ax.annotate(
            f"EO {eo:.3g}, OSA {osa:.3g}", xy=(1.0, max(eo, osa)),
            xycoords=("axes fraction", "data"), xytext=(-4, 4), textcoords="offset points",
            ha="right", va="bottom", fontsize=8,
        )  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlabel("environment steps")
    seeds = (
        f"seeds {EVAL_SEED}-{EVAL_SEED + episodes - 1}" if episodes else f"seeds from {EVAL_SEED}"
    )
    ax.set_ylabel(f"median J of the selection episodes ({seeds})", fontsize=9)
    ax.set_title(
        f"{title}\n(the checkpoint-selection seeds, not the demo's or the tables')",
        fontsize=10,
    )
    ax.grid(True, which="both", alpha=0.3)
    # the legend under the axes, not over the curves
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return _save(fig, out)


def _eval_episodes(run: Path) -> int:
    """The number of checkpoint-selection episodes of a run (its config's ``eval_episodes``;
    0 when the config does not say)."""
    import json

    try:
        return int(json.loads((run / "config.json").read_text())["hyperparams"]["eval_episodes"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m train.figures OUT_DIR [--seed N]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", help="folder for the PNGs")
    parser.add_argument("--seed", type=int, default=0, help="seed of every episode")
    args = parser.parse_args(argv)
    for path in make_figures(args.out_dir, seed=args.seed):
        print(path)


if __name__ == "__main__":
    main()
