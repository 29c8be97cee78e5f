"""Terrain probe: drop free spheres (e.g. of the foot radius) on a heightfield and see where they rest.

Checks that the solver's collision of the heightfield matches the height data (gaps stay holes,
stone tops carry a foot) with the same contact settings the simulator uses.
"""

from __future__ import annotations

import newton
import numpy as np
import warp as wp

from deltaloco.sim.scene import terrain_builder, terrain_height_at


def settle_spheres(
    *,
    heights: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
    xy: np.ndarray,
    radius: float,
    drop_height: float = 0.1,
    duration: float = 1.0,
    sim_dt: float = 0.0025,
    contact_gap: float = 0.01,
    friction: float = 1.0,
    device: str = "cpu",
    terrain_block: float | None = None,
) -> np.ndarray:
    """Drop one sphere per row of ``xy`` (M, 2) [m] from ``drop_height`` [m] above the local terrain.

    Every sphere is its own world (no sphere-sphere contact); ``terrain_block`` splits the terrain as the
    simulator does (``scene.terrain_builder``). Returns the (M, 3) sphere centres [m]
    after ``duration`` [s] of MuJoCo stepping with gravity.
    """
    heights = np.ascontiguousarray(heights, dtype=np.float32)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if not radius > 0.0:
        raise ValueError(f"radius must be > 0 [m], got {radius}")
    z0 = terrain_height_at(heights, resolution, origin, xy) + radius + drop_height
    builder, _ = terrain_builder(heights, resolution, origin, contact_gap, friction, terrain_block)
    ball = newton.ModelBuilder()
    body = ball.add_body(xform=wp.transform_identity())
    ball.add_shape_sphere(
        body=body, radius=radius, cfg=newton.ModelBuilder.ShapeConfig(mu=friction, gap=contact_gap)
    )
    xforms = [
        wp.transform(wp.vec3(float(x), float(y), float(z)), wp.quat_identity()) for (x, y), z in zip(xy, z0)
    ]
    builder.replicate(ball, len(xy), xforms=xforms)
    with wp.ScopedDevice(device):
        model = builder.finalize(device=device)
        solver = newton.solvers.SolverMuJoCo(
            model, solver="newton", integrator="implicitfast", cone="pyramidal"
        )
        state, control = model.state(), model.control()
        newton.eval_fk(model, state.joint_q, state.joint_qd, state)
        for _ in range(int(round(duration / sim_dt))):
            solver.step(state, state, control, None, sim_dt)
        return state.body_q.numpy()[:, :3].astype(np.float64)
