"""Headless frame renderer (matplotlib Agg): per env a top view and a side view of the robot on the terrain.

Top view: the terrain around the robot, coloured by height with hill shading (non-steppable cells dark),
the elevation map's footprint, the base box, the legs (hip-thigh-calf-foot, from
:class:`~deltaloco.render.kinematics.LegKinematics`), the feet (filled when in contact), the base's recent
trail and, optionally, the encoder's final-layer sampling points sized by their attention weight (DELTA)
or the mean attention per map cell (AME). Side view: the terrain profile along the robot's heading
through the base and the robot projected onto that vertical plane. All artists are created once and
updated per frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from deltaloco.render.kinematics import LegKinematics, quat_to_matrix

_LEG_COLOURS = ("tab:blue", "tab:cyan", "tab:orange", "tab:red")  # FL, FR, RL, RR


@dataclass
class FrameState:
    """What one frame shows, for ``n`` envs (numpy, world frame, SI units).

    Attributes:
        time: simulated time [s]; base_pos ``(n, 3)``; base_quat ``(n, 4)`` (x, y, z, w);
        joint_pos ``(n, 12)`` [rad]; foot_contact ``(n, 4)`` bool; command ``(n, 3)`` [m/s, m/s, rad/s];
        lin_vel_b ``(n, 3)`` [m/s]; resets ``(n,)`` episodes restarted so far.
        points ``(n, P, 2)`` [m, heading frame] and weights ``(n, P)``: sampling points to overlay, or None.
    """

    time: float
    base_pos: np.ndarray
    base_quat: np.ndarray
    joint_pos: np.ndarray
    foot_contact: np.ndarray
    command: np.ndarray
    lin_vel_b: np.ndarray
    resets: np.ndarray
    points: np.ndarray | None = None
    weights: np.ndarray | None = None


def shaded_terrain(heights: np.ndarray, steppable: np.ndarray, resolution: float) -> np.ndarray:
    """``(ny, nx, 3) uint8`` colour image of a heightfield: height colour map times a hill shade."""
    from matplotlib import colormaps

    h = heights.astype(np.float64)
    ok = steppable & np.isfinite(h)
    lo, hi = np.percentile(h[ok], [1, 99]) if ok.any() else (0.0, 1.0)
    norm = np.clip((h - lo) / max(hi - lo, 1e-3), 0, 1)
    rgb = colormaps["terrain"](0.25 + 0.6 * norm)[..., :3]
    gy, gx = np.gradient(h, resolution)
    # Light from the north-west, 45 degrees up: shade = n . l for the surface normal n.
    nrm = np.stack([-gx, -gy, np.ones_like(h)], -1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    light = np.array([-1.0, 1.0, np.sqrt(2.0)]) / 2.0
    shade = np.clip(nrm @ light, 0.0, 1.0)
    rgb = rgb * (0.45 + 0.55 * shade[..., None])
    rgb[~steppable] *= 0.25
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def sample_heights(
    heights: np.ndarray, origin: Sequence[float], resolution: float, xy: np.ndarray
) -> np.ndarray:
    """Bilinear height at world ``xy (..., 2)`` [m] (clamped at the border); rows = y, columns = x."""
    ny, nx = heights.shape
    fx = np.clip((xy[..., 0] - origin[0]) / resolution, 0, nx - 1)
    fy = np.clip((xy[..., 1] - origin[1]) / resolution, 0, ny - 1)
    x0, y0 = np.minimum(fx.astype(int), nx - 2), np.minimum(fy.astype(int), ny - 2)
    tx, ty = fx - x0, fy - y0
    h = heights
    return (
        h[y0, x0] * (1 - tx) * (1 - ty)
        + h[y0, x0 + 1] * tx * (1 - ty)
        + h[y0 + 1, x0] * (1 - tx) * ty
        + h[y0 + 1, x0 + 1] * tx * ty
    )


class SceneRenderer:
    """Render :class:`FrameState` s to ``(H, W, 3) uint8`` images, one row of two panels per env.

    Args:
        heights, steppable: ``(ny, nx)`` terrain arrays; resolution [m]; origin world xy of ``[0, 0]``.
        kinematics: the robot's :class:`LegKinematics`.
        num_envs: rows to draw; labels: one title per env (e.g. "stairs stage 10").
        map_extent: ``(length_x, length_y)`` [m] of the elevation map (footprint drawn).
        base_size: ``(length, width, height)`` of the base box [m].
        window: ``(back, front, half_width)`` [m] of the top view around the base.
        width: image width [px]; each env row is ``0.42 * width`` high.
    """

    def __init__(
        self,
        *,
        heights: np.ndarray,
        steppable: np.ndarray,
        resolution: float,
        origin: Sequence[float],
        kinematics: LegKinematics,
        num_envs: int,
        labels: Sequence[str],
        map_extent: tuple[float, float] = (2.0, 1.2),
        base_size: tuple[float, float, float] = (0.6, 0.24, 0.14),
        window: tuple[float, float, float] = (1.5, 2.5, 1.5),
        width: int = 960,
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if num_envs < 1 or len(labels) != num_envs:
            raise ValueError(f"need num_envs >= 1 and one label per env, got {num_envs} and {len(labels)}")
        self.heights, self.steppable = heights, steppable
        self.resolution, self.origin = float(resolution), (float(origin[0]), float(origin[1]))
        self.image = shaded_terrain(heights, steppable, resolution)
        self.kin, self.n, self.labels = kinematics, int(num_envs), list(labels)
        self.map_extent, self.base_size, self.window = map_extent, base_size, window
        row_h = 0.42 * width
        self.size = (int(width), int(round(row_h * self.n)))
        self.fig = Figure(figsize=(width / 100, row_h * self.n / 100), dpi=100)
        FigureCanvasAgg(self.fig)  # an off-screen canvas: no display or GUI backend involved
        self.fig.subplots_adjust(
            left=0.05, right=0.99, bottom=0.09 / self.n, top=1 - 0.08 / self.n, wspace=0.15
        )
        axes = self.fig.subplots(self.n, 2, squeeze=False, gridspec_kw={"width_ratios": [1.0, 1.3]})
        self.trails: list[list[np.ndarray]] = [[] for _ in range(self.n)]
        self.rows = [self._make_row(axes[i, 0], axes[i, 1]) for i in range(self.n)]

    def _make_row(self, top, side) -> dict:
        back, front, half = self.window
        img = top.imshow(self.image[:2, :2], origin="lower", interpolation="bilinear", zorder=0)
        top.set_xlim(-back, front)
        top.set_ylim(-half, half)
        top.set_aspect("equal")
        top.tick_params(labelsize=7)
        row = {"top": top, "side": side, "img": img}
        row["trail"] = top.plot([], [], color="white", lw=1.0, alpha=0.7, zorder=2)[0]
        row["map"] = top.plot([], [], color="yellow", lw=0.8, ls="--", zorder=2)[0]
        row["base_top"] = top.fill([0], [0], facecolor="0.2", edgecolor="k", alpha=0.85, zorder=3)[0]
        row["legs_top"] = [top.plot([], [], color=c, lw=2.0, zorder=4)[0] for c in _LEG_COLOURS]
        row["feet_top"] = top.scatter(np.zeros(4), np.zeros(4), s=28, zorder=5, edgecolors="k")
        row["points"] = top.scatter([], [], s=[], c="magenta", alpha=0.6, edgecolors="none", zorder=6)
        row["text"] = top.set_title("", fontsize=8, loc="left")
        row["terrain_side"] = side.fill_between([0, 1], [0, 0], [0, 0], color="0.55", zorder=1)
        row["profile"] = side.plot([], [], color="k", lw=1.0, zorder=2)[0]
        row["base_side"] = side.fill([0], [0], facecolor="0.2", edgecolor="k", alpha=0.85, zorder=3)[0]
        row["legs_side"] = [side.plot([], [], color=c, lw=2.0, zorder=4)[0] for c in _LEG_COLOURS]
        row["feet_side"] = side.scatter(np.zeros(4), np.zeros(4), s=28, zorder=5, edgecolors="k")
        side.set_aspect("equal")
        side.set_xlim(-back, front)
        side.tick_params(labelsize=7)
        side.set_xlabel("along heading [m]", fontsize=7)
        row["side_text"] = side.set_title("", fontsize=8, loc="left")
        return row

    def render(self, state: FrameState) -> np.ndarray:
        """The frame ``(H, W, 3) uint8`` of ``state``."""
        legs = self.kin.points(state.base_pos, state.base_quat, state.joint_pos)  # (n, 4, 4, 3)
        rot = quat_to_matrix(state.base_quat)  # (n, 3, 3)
        for i, row in enumerate(self.rows):  # a few envs; each row is a handful of artist updates
            self._draw_row(row, i, state, legs[i], rot[i])
        self.fig.canvas.draw()
        buf = np.asarray(self.fig.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def _draw_row(self, row: dict, i: int, s: FrameState, legs: np.ndarray, rot: np.ndarray) -> None:
        back, front, half = self.window
        base = s.base_pos[i]
        yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
        heading = np.array([np.cos(yaw), np.sin(yaw)])
        left = np.array([-heading[1], heading[0]])

        # Top view in world coordinates, axes limits follow the base (world x/y kept as axes).
        top = row["top"]
        reach = max(back, front, half) + 0.5
        x0, y0 = self.origin
        res = self.resolution
        ny, nx = self.heights.shape
        j0, j1 = (
            int(np.clip((base[0] - reach - x0) / res, 0, nx - 2)),
            int(np.clip((base[0] + reach - x0) / res + 2, 1, nx)),
        )
        i0, i1 = (
            int(np.clip((base[1] - reach - y0) / res, 0, ny - 2)),
            int(np.clip((base[1] + reach - y0) / res + 2, 1, ny)),
        )
        row["img"].set_data(self.image[i0:i1, j0:j1])
        row["img"].set_extent(
            (x0 + (j0 - 0.5) * res, x0 + (j1 - 0.5) * res, y0 + (i0 - 0.5) * res, y0 + (i1 - 0.5) * res)
        )
        top.set_xlim(base[0] - back, base[0] + front)
        top.set_ylim(base[1] - half, base[1] + half)

        trail = self.trails[i]
        if trail and np.linalg.norm(trail[-1] - base[:2]) > 1.0:
            trail.clear()  # the env was reset (teleported): start a new trail
        trail.append(base[:2].copy())
        del trail[:-200]
        t = np.array(trail)
        row["trail"].set_data(t[:, 0], t[:, 1])

        lx, ly = self.map_extent
        corners = np.array([[-lx, -ly], [lx, -ly], [lx, ly], [-lx, ly], [-lx, -ly]]) / 2
        fp = base[:2] + corners[:, :1] * heading + corners[:, 1:] * left
        row["map"].set_data(fp[:, 0], fp[:, 1])
        bl, bw, bh = self.base_size
        box = np.array([[bl, bw, 0], [bl, -bw, 0], [-bl, -bw, 0], [-bl, bw, 0]]) / 2
        row["base_top"].set_xy((base + box @ rot.T)[:, :2])
        contact = s.foot_contact[i]
        for k, line in enumerate(row["legs_top"]):
            line.set_data(legs[k, :, 0], legs[k, :, 1])
        row["feet_top"].set_offsets(legs[:, 3, :2])
        row["feet_top"].set_facecolors([c if contact[k] else "white" for k, c in enumerate(_LEG_COLOURS)])
        if s.points is not None and s.weights is not None:
            pts = base[:2] + s.points[i][:, :1] * heading + s.points[i][:, 1:] * left
            # Marker area relative to uniform attention (weight * P = 1): the "average" point has size 10.
            w = s.weights[i] * s.weights.shape[1] / max(float(s.weights[i].sum()), 1e-9)
            row["points"].set_offsets(pts)
            row["points"].set_sizes(np.clip(10.0 * w, 2.0, 120.0))
        cmd, vel = s.command[i], s.lin_vel_b[i]
        row["text"].set_text(
            f"{self.labels[i]}   t = {s.time:5.2f} s   resets {int(s.resets[i])}\n"
            f"command v=({cmd[0]:.2f}, {cmd[1]:.2f}) m/s w={cmd[2]:.2f} rad/s   v_x={vel[0]:.2f} m/s"
        )

        # Side view: the vertical plane through the base along the heading; u = along, z = up.
        side = row["side"]
        u = np.linspace(-back, front, 400)
        z = sample_heights(self.heights, self.origin, res, base[:2] + u[:, None] * heading)
        row["terrain_side"].remove()
        floor = min(float(z.min()), base[2] - 1.2) - 0.2
        row["terrain_side"] = side.fill_between(u, floor, z, color="0.6", zorder=1)
        row["profile"].set_data(u, z)

        def plane(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return (p[..., :2] - base[:2]) @ heading, p[..., 2]

        side_box = np.array([[bl, 0, bh], [bl, 0, -bh], [-bl, 0, -bh], [-bl, 0, bh]]) / 2
        bu, bz = plane(base + side_box @ rot.T)
        row["base_side"].set_xy(np.stack([bu, bz], -1))
        for k, line in enumerate(row["legs_side"]):
            line.set_data(*plane(legs[k]))
        fu, fz = plane(legs[:, 3])
        row["feet_side"].set_offsets(np.stack([fu, fz], -1))
        row["feet_side"].set_facecolors([c if contact[k] else "white" for k, c in enumerate(_LEG_COLOURS)])
        side.set_ylim(base[2] - 0.9, base[2] + 0.45)
        row["side_text"].set_text(
            f"side view   base height above ground {base[2] - float(np.interp(0.0, u, z)):.2f} m"
        )
