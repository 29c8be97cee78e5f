"""Build ONE newton model: a static heightfield terrain (in blocks) shared by ``N`` replicated robots.

Every robot lives in its own newton world (robots never collide with each other); the terrain is a
set of global shapes (world ``-1``, one per heightfield block) that every world collides with. The index tables the simulator kernels
need (coordinate/DOF addresses, foot and body slots) are computed here once, on the host.
"""

from __future__ import annotations

from dataclasses import dataclass

import newton
import numpy as np
import warp as wp

from deltaloco.sim.robot import NUM_FEET, NUM_JOINTS, RobotSpec


@dataclass(frozen=True)
class SceneIndex:
    """Host-side index tables of a built scene (``N`` envs, ``B`` undesired-contact bodies per env).

    Attributes:
        joint_q_idx: (N, 12) int32, address of each actuated joint in ``State.joint_q``.
        joint_qd_idx: (N, 12) int32, address of each actuated joint in ``State.joint_qd``.
        root_q_idx: (N,) int32, address of the free joint's first coordinate in ``joint_q``.
        root_qd_idx: (N,) int32, address of the free joint's first DOF in ``joint_qd``.
        base_body: (N,) int32, body index of each env's base.
        foot_body: (N, 4) int32, body carrying each foot geom.
        foot_offset: (4, 3) float32, foot sphere centre in its body frame [m].
        undesired_body: (N, B) int32, body indices of the undesired-contact bodies.
        shape_slot: (shape_count,) int32: ``env*4 + foot`` for foot shapes, ``N*4 + env*B + b`` for the
            other shapes of undesired-contact bodies, ``-1`` for everything else.
        foot_shape: (N, 4) int32 shape index of each foot geom.
        terrain_shapes: K, the number of terrain heightfield shapes (shapes ``0 .. K-1``).
        undesired_names: the ``B`` body names.
    """

    joint_q_idx: np.ndarray
    joint_qd_idx: np.ndarray
    root_q_idx: np.ndarray
    root_qd_idx: np.ndarray
    base_body: np.ndarray
    foot_body: np.ndarray
    foot_offset: np.ndarray
    undesired_body: np.ndarray
    shape_slot: np.ndarray
    foot_shape: np.ndarray
    terrain_shapes: int
    undesired_names: tuple[str, ...]


def _short(label: str) -> str:
    return label.rsplit("/", 1)[-1]


def _find(labels: list[str], name: str, what: str) -> int:
    matches = [i for i, label in enumerate(labels) if _short(label) == name]
    if len(matches) != 1:
        valid = sorted({_short(label) for label in labels})
        raise ValueError(
            f"{what} {name!r} found {len(matches)} times in the robot asset; valid names: {valid}"
        )
    return matches[0]


def terrain_height_at(heights: np.ndarray, resolution: float, origin: tuple[float, float], xy: np.ndarray):
    """Bilinear terrain height [m] at world points ``xy`` (..., 2) [m] (clamped to the grid), numpy."""
    ny, nx = heights.shape
    gx = np.clip((xy[..., 0] - origin[0]) / resolution, 0.0, nx - 1.0)
    gy = np.clip((xy[..., 1] - origin[1]) / resolution, 0.0, ny - 1.0)
    x0 = np.minimum(np.floor(gx).astype(np.int64), nx - 2)
    y0 = np.minimum(np.floor(gy).astype(np.int64), ny - 2)
    fx, fy = gx - x0, gy - y0
    h00, h01 = heights[y0, x0], heights[y0, x0 + 1]
    h10, h11 = heights[y0 + 1, x0], heights[y0 + 1, x0 + 1]
    return (h00 * (1 - fx) + h01 * fx) * (1 - fy) + (h10 * (1 - fx) + h11 * fx) * fy


def terrain_blocks(
    shape: tuple[int, int], resolution: float, block: float | None
) -> list[tuple[int, int, int, int]]:
    """Split a ``(ny, nx)`` height grid into heightfield blocks of at most ``block`` [m] a side.

    Returns ``(r0, r1, c0, c1)`` inclusive sample ranges, row-major from ``heights[0, 0]``; neighbouring
    blocks share their boundary row/column of samples, so together they are the same surface as the whole
    grid. ``block=None``: one block, the whole grid.
    """
    ny, nx = shape
    if block is None:
        return [(0, ny - 1, 0, nx - 1)]
    if not block >= 2.0 * resolution:
        raise ValueError(f"terrain_block must be null or >= 2 cells ({2.0 * resolution} m), got {block}")
    cells = max(1, int(block / resolution + 1e-9))
    rows = [(r, min(r + cells, ny - 1)) for r in range(0, ny - 1, cells)]
    cols = [(c, min(c + cells, nx - 1)) for c in range(0, nx - 1, cells)]
    return [(r0, r1, c0, c1) for r0, r1 in rows for c0, c1 in cols]


def terrain_builder(
    heights: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    contact_gap: float,
    friction: float,
    block: float | None = None,
) -> tuple[newton.ModelBuilder, int]:
    """A builder holding only the static terrain (global shapes) placed so that ``heights[0, 0]`` is at
    ``origin``: one heightfield per :func:`terrain_blocks` block, shapes ``0 .. K-1``; returns the builder
    and ``K``.

    Why blocks: mujoco_warp computes a geom-heightfield contact in the heightfield's frame, whose origin
    is the heightfield's centre, in float32. On one 51 m x 43 m training grid, robots 5 m or more from
    that centre hit solver blow-ups under exploratory actions that robots near the centre never hit
    (docs/environment.md "Terrain blocks"); 6 m blocks keep every robot within a few metres of its
    block's centre.
    """
    builder = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
    builder.rigid_gap = contact_gap
    cfg = newton.ModelBuilder.ShapeConfig(mu=friction, gap=contact_gap)
    blocks = terrain_blocks(heights.shape, resolution, block)
    for k, (r0, r1, c0, c1) in enumerate(blocks):
        part = np.ascontiguousarray(heights[r0 : r1 + 1, c0 : c1 + 1])
        hx, hy = 0.5 * (c1 - c0) * resolution, 0.5 * (r1 - r0) * resolution
        lo, hi = float(part.min()), float(part.max())
        # explicit bounds: newton normalises the data to [0, 1] and rescales with them (a flat block
        # gets a 1 mm range, every sample at its bottom)
        field = newton.Heightfield(
            data=part,
            nrow=part.shape[0],
            ncol=part.shape[1],
            hx=hx,
            hy=hy,
            min_z=lo,
            max_z=max(hi, lo + 1e-3),
        )
        centre = wp.vec3(origin[0] + c0 * resolution + hx, origin[1] + r0 * resolution + hy, 0.0)
        shape = builder.add_shape_heightfield(
            heightfield=field, xform=wp.transform(centre, wp.quat_identity()), cfg=cfg
        )
        if shape != k:
            raise RuntimeError(f"terrain shape {k} got index {shape}: the terrain must be shapes 0..K-1")
    return builder, len(blocks)


def _robot_builder(robot: RobotSpec, contact_gap: float) -> tuple[newton.ModelBuilder, dict]:
    """Import the asset once (the template every world replicates) and fix its joint/shape settings."""
    rb = newton.ModelBuilder()
    newton.solvers.SolverMuJoCo.register_custom_attributes(rb)
    rb.rigid_gap = contact_gap
    rb.default_shape_cfg.mu = robot.friction
    path = str(robot.asset_path)
    common = {"floating": True, "enable_self_collisions": False}
    if path.endswith(".urdf"):
        rb.add_urdf(path, collapse_fixed_joints=True, **common)
    else:
        rb.add_mjcf(path, override_root_xform=True, xform=wp.transform_identity(), **common)

    if rb.joint_count != NUM_JOINTS + 1 or rb.joint_type[0] != newton.JointType.FREE:
        raise ValueError(
            f"robot asset {path} must hold one free-floating base and {NUM_JOINTS} revolute joints; "
            f"found joints {[_short(j) for j in rb.joint_label]}"
        )
    joints = [_find(rb.joint_label, name, "joint") for name in robot.joint_names]
    q_idx = [rb.joint_q_start[j] for j in joints]
    qd_idx = [rb.joint_qd_start[j] for j in joints]
    for j, qi, di, q0 in zip(joints, q_idx, qd_idx, robot.q_nom):
        if rb.joint_type[j] != newton.JointType.REVOLUTE:
            raise ValueError(f"joint {_short(rb.joint_label[j])!r} must be revolute")
        rb.joint_q[qi] = q0
        # torques are computed explicitly by deltaloco.sim (paper PD law), so no solver-side drive
        rb.joint_target_ke[di] = 0.0
        rb.joint_target_kd[di] = 0.0
        rb.joint_target_mode[di] = int(newton.JointTargetMode.NONE)
        rb.joint_armature[di] = robot.armature
        rb.joint_friction[di] = robot.joint_friction
        rb.joint_effort_limit[di] = robot.torque_limit
    for s in range(rb.shape_count):
        rb.shape_gap[s] = contact_gap
        rb.shape_material_mu[s] = robot.friction

    base = _find(rb.body_label, robot.base_body, "base body")
    if rb.joint_child[0] != base:
        raise ValueError(f"base_body {robot.base_body!r} is not the free joint's child body")
    feet = [_find(rb.shape_label, g, "foot geom") for g in robot.foot_geoms]
    undesired = [_find(rb.body_label, b, "undesired-contact body") for b in robot.undesired_contact_bodies]
    local = {
        "q_idx": np.asarray(q_idx),
        "qd_idx": np.asarray(qd_idx),
        "base": base,
        "feet": feet,
        "foot_body": np.asarray([rb.shape_body[s] for s in feet]),
        "foot_offset": np.asarray([list(rb.shape_transform[s].p) for s in feet], dtype=np.float32),
        "undesired": undesired,
        "shape_body": np.asarray(rb.shape_body),
        "coords": rb.joint_coord_count,
        "dofs": rb.joint_dof_count,
        "bodies": rb.body_count,
        "shapes": rb.shape_count,
    }
    return rb, local


def build_scene(
    *,
    robot: RobotSpec,
    heights: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    num_envs: int,
    spawn_xy: np.ndarray | None,
    device: str,
    contact_gap: float,
    terrain_friction: float,
    spawn_clearance: float = 0.005,
    terrain_block: float | None = None,
) -> tuple[newton.Model, SceneIndex]:
    """Finalize the newton model and its index tables.

    Args:
        heights: (ny, nx) terrain heights [m], row = y index, column = x index.
        resolution: cell size [m]; origin: world (x, y) of ``heights[0, 0]`` [m].
        spawn_xy: (N, 2) initial base positions [m] or ``None`` for the terrain centre.
        contact_gap: contact detection gap of every shape [m].
        terrain_friction: sliding friction of the heightfield.
        spawn_clearance: extra height above the terrain at the spawn point [m].
        terrain_block: side of the terrain's heightfield blocks [m] (:func:`terrain_builder`); None: one.
    """
    heights = np.ascontiguousarray(heights, dtype=np.float32)
    if heights.ndim != 2 or min(heights.shape) < 2 or not np.all(np.isfinite(heights)):
        raise ValueError(
            f"heights must be a finite (ny, nx) array with ny, nx >= 2, got shape {heights.shape}"
        )
    if not resolution > 0.0:
        raise ValueError(f"resolution must be > 0 [m], got {resolution}")
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if not contact_gap >= 0.0:
        raise ValueError(f"contact_gap must be >= 0 [m], got {contact_gap}")
    ny, nx = heights.shape
    hx, hy = 0.5 * (nx - 1) * resolution, 0.5 * (ny - 1) * resolution
    centre = (origin[0] + hx, origin[1] + hy)
    if spawn_xy is None:
        spawn_xy = np.tile(np.asarray(centre, dtype=np.float64), (num_envs, 1))
    spawn_xy = np.asarray(spawn_xy, dtype=np.float64)
    if spawn_xy.shape != (num_envs, 2):
        raise ValueError(f"spawn_xy must have shape ({num_envs}, 2), got {spawn_xy.shape}")
    spawn_z = (
        terrain_height_at(heights, resolution, origin, spawn_xy) + robot.spawn_base_height + spawn_clearance
    )

    rb, loc = _robot_builder(robot, contact_gap)

    builder, terrain_shapes = terrain_builder(
        heights, resolution, origin, contact_gap, terrain_friction, terrain_block
    )
    xforms = [
        wp.transform(wp.vec3(float(x), float(y), float(z)), wp.quat_identity())
        for (x, y), z in zip(spawn_xy, spawn_z)
    ]
    builder.replicate(rb, num_envs, xforms=xforms)
    model = builder.finalize(device=device)

    # Per-world entities are laid out world-major after the global ones; read the starts from the
    # model instead of assuming it, and check the stride.
    body_start = model.body_world_start.numpy()[:num_envs]
    shape_start = model.shape_world_start.numpy()[:num_envs]
    q_start = model.joint_q_start.numpy()
    qd_start = model.joint_qd_start.numpy()
    joint_start = model.joint_world_start.numpy()[:num_envs]
    if not (np.all(np.diff(body_start) == loc["bodies"]) and np.all(np.diff(shape_start) == loc["shapes"])):
        raise RuntimeError("unexpected newton world layout (bodies/shapes not contiguous per world)")
    coord0 = q_start[joint_start][:, None]
    dof0 = qd_start[joint_start][:, None]
    n_und = len(loc["undesired"])

    slot = np.full(model.shape_count, -1, dtype=np.int32)
    foot_shape = shape_start[:, None] + np.asarray(loc["feet"])[None, :]
    slot[foot_shape.ravel()] = np.arange(num_envs * NUM_FEET, dtype=np.int32)
    is_foot = np.zeros(loc["shapes"], dtype=bool)
    is_foot[loc["feet"]] = True
    for b, body in enumerate(loc["undesired"]):
        own = np.flatnonzero((loc["shape_body"] == body) & ~is_foot)
        rows = (shape_start[:, None] + own[None, :]).ravel()
        slot[rows] = (
            (num_envs * NUM_FEET + np.arange(num_envs)[:, None] * n_und + b).repeat(len(own), axis=1).ravel()
        )

    index = SceneIndex(
        joint_q_idx=(coord0 + loc["q_idx"][None, :]).astype(np.int32),
        joint_qd_idx=(dof0 + loc["qd_idx"][None, :]).astype(np.int32),
        root_q_idx=coord0[:, 0].astype(np.int32),
        root_qd_idx=dof0[:, 0].astype(np.int32),
        base_body=(body_start + loc["base"]).astype(np.int32),
        foot_body=(body_start[:, None] + loc["foot_body"][None, :]).astype(np.int32),
        foot_offset=loc["foot_offset"],
        undesired_body=(body_start[:, None] + np.asarray(loc["undesired"])[None, :]).astype(np.int32),
        shape_slot=slot,
        foot_shape=foot_shape.astype(np.int32),
        terrain_shapes=int(terrain_shapes),
        undesired_names=tuple(robot.undesired_contact_bodies),
    )
    return model, index
