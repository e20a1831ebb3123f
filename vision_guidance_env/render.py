"""Frames of the vision-guidance envs: a 3-D scene next to the camera's image plane.

``render_frame`` turns the snapshot of ``VisionGuidanceEnv.render_data()`` into an RGB image of
shape ``FRAME_SHAPE`` with matplotlib's object-oriented API on an Agg canvas (no pyplot, no
global state, safe in headless runs). ``HumanWindow`` shows such frames in a pyplot window for
``render_mode="human"``.

Left panel (inertial frame, ft): the vehicle trajectory so far, the true points (target or
obstacles) and their current EKF estimates with their estimate history, the safety spheres of
radius ``safety_radius`` (wireframe), the waypoint, and the camera boresight.

Right panel (image plane, f = 1, dimensionless): h = [Yc/Xc, Zc/Xc] of the last measured image
point of each point, of each estimate (h(L_c X_hat)) with its 3-sigma ellipse of the
image-plane covariance H P H^T, H = (1/Xc_hat) [-h, I] L_c (eq. 15), of the true point, and the
field-of-view circle of radius tan(fov_deg). Points behind the camera have no image point and
are left out of this panel.

matplotlib is imported only inside the functions: ``pip install 'vision-guidance[plot]'``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vision_guidance_env import camera

Array = NDArray[np.float64]

FRAME_SHAPE: tuple[int, int, int] = (480, 960, 3)
"""Shape ``(H, W, 3)`` of every frame [pixels], uint8 RGB."""

_DPI = 100
_MATPLOTLIB_MISSING = "rendering needs matplotlib: pip install 'vision-guidance[plot]'"
_SIGMA_ELLIPSE = 3.0  # ellipse of 3 standard deviations
_MIN_DEPTH = 1e-6  # [ft] an estimate closer to the image plane than this has no image point
_POINT_COLORS = ("tab:red", "tab:purple", "tab:brown", "tab:pink")
_TRAJECTORY_COLOR = "tab:blue"
_BORESIGHT_COLOR = "tab:green"


def require_matplotlib() -> Any:
    """Import matplotlib or raise an ImportError that says how to install it."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ImportError(_MATPLOTLIB_MISSING) from exc
    return matplotlib


def _point_color(i: int) -> str:
    return _POINT_COLORS[i % len(_POINT_COLORS)]


def _point_name(names: Any, i: int) -> str:
    """The mission's label of point ``i`` (``render_data()["point_names"]``)."""
    names = tuple(names or ())
    return str(names[i]) if i < len(names) else f"point {i + 1}"


def sphere_wireframe(center: Array, radius: float, n: int = 13) -> tuple[Array, Array, Array]:
    """Grid of a sphere for ``Axes3D.plot_wireframe``.

    Args:
        center: sphere centre, shape ``(3,)`` [ft].
        radius: sphere radius [ft].
        n: grid lines per direction.

    Returns:
        ``(x, y, z)``, each of shape ``(n, n)`` [ft].
    """
    u = np.linspace(0.0, 2.0 * np.pi, n)
    v = np.linspace(0.0, np.pi, n)
    x = center[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = center[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = center[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    return x, y, z


def image_covariance(attitude: Array, rel_estimate: Array, covariance: Array) -> Array | None:
    """Image-plane covariance H P H^T of a point, H = (1/Xc_hat) [-h, I] L_c (eq. 15).

    Args:
        attitude: L_c, shape ``(3, 3)``.
        rel_estimate: estimated relative position X_hat, shape ``(3,)`` [ft].
        covariance: its EKF covariance P, shape ``(3, 3)`` [ft^2].

    Returns:
        The ``(2, 2)`` covariance [image units^2], or ``None`` when the estimate is not in
        front of the camera (Xc_hat <= 0) or the result is not finite.
    """
    depth = float(camera.to_camera(attitude, rel_estimate)[0])
    if not np.isfinite(depth) or depth <= _MIN_DEPTH:
        return None
    H = camera.measurement_jacobian(attitude, rel_estimate)
    cov = H @ covariance @ H.T
    if not np.all(np.isfinite(cov)):
        return None
    return 0.5 * (cov + cov.T)


def _ellipse_geometry(cov: Array, n_sigma: float) -> tuple[float, float, float]:
    """``(width, height, angle_deg)`` of the n-sigma ellipse of a 2x2 covariance."""
    eigval, eigvec = np.linalg.eigh(cov)
    eigval = np.maximum(eigval, 0.0)
    width, height = 2.0 * n_sigma * np.sqrt(eigval[::-1])  # major axis first
    major = eigvec[:, 1]
    angle = float(np.degrees(np.arctan2(major[1], major[0])))
    return float(width), float(height), angle


def _scene_box(data: dict[str, Any]) -> tuple[Array, Array]:
    """Limits ``(lo, hi)`` [ft] of the 3-D panel from the truth and the trajectory."""
    parts = [np.zeros((1, 3)), np.asarray(data["trajectory"], float).reshape(-1, 3)]
    points = np.asarray(data["points"], float).reshape(-1, 3)
    parts.append(points)
    radius = data.get("safety_radius")
    if radius is not None and len(points):
        parts += [points - radius, points + radius]
    if data.get("waypoint") is not None:
        parts.append(np.asarray(data["waypoint"], float).reshape(1, 3))
    allp = np.concatenate(parts)
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = max(float(np.max(hi - lo)), 1.0)
    pad = np.maximum(0.05 * (hi - lo), 0.03 * span)
    return lo - pad, hi + pad


def _draw_scene(ax: Any, data: dict[str, Any]) -> None:
    """Left panel: 3-D scene in the inertial frame."""
    from matplotlib.lines import Line2D

    names = data.get("point_names", ())
    traj = np.asarray(data["trajectory"], float).reshape(-1, 3)
    points = np.asarray(data["points"], float).reshape(-1, 3)
    estimates = np.asarray(data["estimates"], float).reshape(-1, 3)
    history = np.asarray(data.get("estimate_history", np.zeros((0, len(points), 3))), float)
    detected = np.asarray(data["detected"], bool).reshape(-1)
    n = len(points)
    lo, hi = _scene_box(data)
    # estimates may be far off: show them clamped to a box 10 % larger than the scene
    span = hi - lo
    clamp_lo, clamp_hi = lo - 0.1 * span, hi + 0.1 * span
    ax.set_xlim(clamp_lo[0], clamp_hi[0])
    ax.set_ylim(clamp_lo[1], clamp_hi[1])
    ax.set_zlim(clamp_lo[2], clamp_hi[2])
    box = clamp_hi - clamp_lo
    aspect = tuple(np.maximum(box, 0.4 * float(np.max(box))))  # near equal scales
    ax.set_box_aspect(aspect, zoom=1.0)

    ax.plot(traj[:, 0], traj[:, 1], traj[:, 2], color=_TRAJECTORY_COLOR, lw=1.5, label="vehicle")
    pos = traj[-1]
    ax.scatter(*pos, color=_TRAJECTORY_COLOR, s=25, marker="o", depthshade=False)

    radius = data.get("safety_radius")
    for i in range(n):
        color = _point_color(i)
        name = _point_name(names, i)
        ax.scatter(*points[i], color=color, marker="*", s=90, depthshade=False, label=name)
        if radius is not None:
            x, y, z = sphere_wireframe(points[i], float(radius))
            ax.plot_wireframe(x, y, z, color=color, lw=0.4, alpha=0.35)
        if not detected[i]:
            continue
        if history.ndim == 3 and history.shape[0] == len(traj) and history.shape[1] == n:
            # rows before the first sighting hold X_v + 0: leave them out
            known = np.linalg.norm(history[:, i] - traj, axis=-1) > 0.0
            trail = np.clip(history[known, i], clamp_lo, clamp_hi)
            if len(trail) > 1:
                ax.plot(trail[:, 0], trail[:, 1], trail[:, 2], color=color, lw=0.8, ls=":")
        est = np.clip(estimates[i], clamp_lo, clamp_hi)
        if np.all(np.isfinite(est)):
            ax.scatter(
                *est, edgecolors=color, facecolors="none", marker="o", s=30, depthshade=False
            )
            ax.plot(*np.stack([pos, est]).T, color=color, lw=0.5, ls="--", alpha=0.6)

    if data.get("waypoint") is not None:
        wp = np.asarray(data["waypoint"], float)
        ax.scatter(*wp, color="black", marker="D", s=35, depthshade=False, label="waypoint")

    attitude = np.asarray(data["attitude"], float)
    boresight = attitude[0]
    if np.all(np.isfinite(boresight)) and np.linalg.norm(boresight) > 0.0:
        length = 0.2 * float(np.max(span))
        tip = pos + length * boresight / np.linalg.norm(boresight)
        ax.plot(*np.stack([pos, tip]).T, color=_BORESIGHT_COLOR, lw=2.0, label="boresight")

    ax.set_xlabel("X [ft]", fontsize=8, labelpad=-2)
    ax.set_ylabel("Y [ft]", fontsize=8, labelpad=-2)
    ax.set_zlabel("Z [ft]", fontsize=8, labelpad=-2)
    ax.tick_params(labelsize=7, pad=0)
    handles, _ = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], marker="o", color="gray", mfc="none", ls="none", label="EKF estimate"),
        Line2D([], [], color="gray", ls=":", label="estimate history"),
    ]
    if radius is not None:
        handles.append(Line2D([], [], color="gray", lw=0.5, label=f"safety sphere {radius:g} ft"))
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.7)


def _draw_image_plane(ax: Any, data: dict[str, Any]) -> None:
    """Right panel: the camera's image plane h = [Yc/Xc, Zc/Xc]."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Ellipse

    names = data.get("point_names", ())
    attitude = np.asarray(data["attitude"], float)
    points = np.asarray(data["points"], float).reshape(-1, 3)
    rel_est = np.asarray(data["rel_estimates"], float).reshape(-1, 3)
    covs = np.asarray(data["covariances"], float).reshape(-1, 3, 3)
    detected = np.asarray(data["detected"], bool).reshape(-1)
    measured = np.asarray(data["measured"], bool).reshape(-1)
    image = np.asarray(data["image_points"], float).reshape(-1, 2)
    fov = data.get("fov_deg")
    n = len(points)
    position = np.asarray(data["trajectory"], float).reshape(-1, 3)[-1]

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        true_cam = camera.to_camera(attitude, points - position)
        est_cam = camera.to_camera(attitude, rel_est)
        true_h = np.where(true_cam[:, :1] > _MIN_DEPTH, camera.project(true_cam), np.nan)
        est_h = np.where(est_cam[:, :1] > _MIN_DEPTH, camera.project(est_cam), np.nan)
    est_h[~detected] = np.nan
    meas_h = np.where(measured[:, None], image, np.nan)

    if fov is not None:
        r_fov = float(np.tan(np.radians(float(fov))))
        half = 1.25 * r_fov
        ax.add_patch(Circle((0.0, 0.0), r_fov, fill=False, color="gray", lw=1.2, ls="--"))
    else:
        shown = np.concatenate([true_h, est_h, meas_h])
        shown = np.abs(shown[np.all(np.isfinite(shown), axis=1)])
        extent = float(np.max(shown)) if len(shown) else 0.0
        half = float(np.clip(1.2 * extent, 0.5, 2.0))
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="lightgray", lw=0.6, zorder=0)
    ax.axvline(0.0, color="lightgray", lw=0.6, zorder=0)

    notes: list[str] = []
    for i in range(n):
        color = _point_color(i)
        name = _point_name(names, i)
        if np.all(np.isfinite(true_h[i])):
            ax.plot(*true_h[i], marker="*", ms=9, color=color, mfc="none", ls="none")
        elif true_cam[i, 0] <= _MIN_DEPTH:
            notes.append(f"{name}: behind camera")
        if np.all(np.isfinite(meas_h[i])):
            ax.plot(*meas_h[i], marker="x", ms=8, mew=1.6, color=color, ls="none")
        if not detected[i]:
            notes.append(f"{name}: not detected")
            continue
        if not np.all(np.isfinite(est_h[i])):
            notes.append(f"{name}: estimate behind camera")
            continue
        ax.plot(*est_h[i], marker="o", ms=6, color=color, ls="none")
        cov = image_covariance(attitude, rel_est[i], covs[i])
        if cov is None:
            continue
        width, height, angle = _ellipse_geometry(cov, _SIGMA_ELLIPSE)
        if np.isfinite(width) and width < 100.0 * half:  # larger ones cover the whole view
            ax.add_patch(
                Ellipse(
                    tuple(est_h[i]),
                    width,
                    height,
                    angle=angle,
                    fill=False,
                    color=color,
                    lw=1.0,
                )
            )
        else:
            notes.append(f"{name}: 3-sigma ellipse off scale")

    handles = [
        Line2D([], [], marker="x", color="k", ls="none", label="last measurement z"),
        Line2D([], [], marker="o", color="k", ls="none", label="estimate h(L_c X_hat)"),
        Line2D([], [], marker="*", color="k", mfc="none", ls="none", label="true point"),
        Line2D([], [], color="k", lw=1.0, label="3-sigma H P H^T"),
    ]
    if fov is not None:
        handles.append(Line2D([], [], color="gray", ls="--", label=f"FOV {float(fov):g} deg"))
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.11),
        ncol=3,
        fontsize=7,
        frameon=False,
    )
    if notes:
        ax.text(
            0.02,
            0.02,
            "\n".join(notes),
            transform=ax.transAxes,
            fontsize=7,
            va="bottom",
            ha="left",
            color="dimgray",
        )
    ax.set_xlabel("y = Yc/Xc", fontsize=8)
    ax.set_ylabel("z = Zc/Xc", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title("camera image plane (f = 1)", fontsize=8)


def _to_frame_shape(rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Crop or pad (white) an RGB image to exactly ``FRAME_SHAPE``."""
    h, w, _ = FRAME_SHAPE
    out = np.full(FRAME_SHAPE, 255, dtype=np.uint8)
    hh, ww = min(h, rgb.shape[0]), min(w, rgb.shape[1])
    out[:hh, :ww] = rgb[:hh, :ww, :3]
    return out


def render_frame(data: dict[str, Any]) -> NDArray[np.uint8]:
    """Draw one frame of an env snapshot.

    Args:
        data: the dict of ``VisionGuidanceEnv.render_data()``: ``title`` (str), ``point_names``
            (N,) labels, ``time`` [s],
            ``trajectory`` (K, 3) [ft], ``estimate_history`` (K, N, 3) [ft], ``points``
            (N, 3) [ft], ``estimates`` (N, 3) [ft], ``rel_estimates`` (N, 3) [ft],
            ``covariances`` (N, 3, 3) [ft^2], ``detected`` (N,), ``measured`` (N,),
            ``image_points`` (N, 2), ``attitude`` L_c (3, 3), ``fov_deg`` [deg] or None,
            ``velocity`` (3,) [ft/s], ``waypoint`` (3,) [ft] or None, ``safety_radius`` [ft]
            or None.

    Returns:
        RGB image, uint8, shape exactly ``FRAME_SHAPE`` = (H, W, 3).

    Raises:
        ImportError: matplotlib is not installed.
    """
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)

    h, w, _ = FRAME_SHAPE
    fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)
    ax3d = fig.add_axes((0.0, 0.0, 0.56, 0.93), projection="3d")
    ax_img = fig.add_axes((0.62, 0.22, 0.35, 0.68))
    _draw_scene(ax3d, data)
    _draw_image_plane(ax_img, data)
    speed = float(np.linalg.norm(np.asarray(data.get("velocity", np.zeros(3)), float)))
    fig.suptitle(
        f"{data.get('title', '')}    t = {float(data['time']):.2f} s    |V_v| = {speed:.1f} ft/s",
        fontsize=10,
        y=0.985,
    )
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    return _to_frame_shape(rgba)


class HumanWindow:
    """A pyplot window that shows frames as they come (``render_mode="human"``).

    Args:
        title: window title.
        pause: seconds ``plt.pause`` runs the GUI event loop after each frame [s].
    """

    def __init__(self, title: str = "vision-guidance", pause: float = 1e-3) -> None:
        self.title = title
        self.pause = pause
        self._fig: Any = None
        self._image: Any = None

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Show ``frame`` (uint8 RGB, shape ``(H, W, 3)``) without blocking."""
        require_matplotlib()
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            h, w = frame.shape[:2]
            self._fig = plt.figure(self.title, figsize=(w / _DPI, h / _DPI), dpi=_DPI)
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
            plt.show(block=False)
        else:
            self._image.set_data(frame)
        plt.pause(self.pause)

    def close(self) -> None:
        """Close the window (no-op if it was never opened)."""
        if self._fig is None:
            return
        import matplotlib.pyplot as plt

        plt.close(self._fig)
        self._fig = None
        self._image = None
