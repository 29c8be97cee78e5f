"""``QuadrupedSim``: N quadrupeds on one heightfield, stepped by newton's MuJoCo (mujoco_warp) solver."""

from __future__ import annotations

import contextlib

import mujoco_warp as mjw
import newton
import numpy as np
import torch
import warp as wp

from deltaloco.sim import kernels as K
from deltaloco.sim.robot import NUM_FEET, NUM_JOINTS, RobotSpec
from deltaloco.sim.scene import SceneIndex, build_scene
from deltaloco.warp_streams import warp_stream

OVERFLOW_LOGS = {
    "Sim/overflow_constraints": mjw.OverflowType.NEFC | mjw.OverflowType.NJMAX_NNZ,
    "Sim/overflow_contacts": mjw.OverflowType.BROADPHASE | mjw.OverflowType.NARROWPHASE,
    "Sim/overflow_hfield_pair": mjw.OverflowType.HFIELD,
    "Sim/solver_iteration_cap": mjw.OverflowType.ITERATIONS,
    "Sim/linesearch_cap": mjw.OverflowType.LS_ITERATIONS,
}
"""Training-log key -> mujoco_warp ``OverflowType`` bits: the per-step fraction of envs whose physics hit
it: constraint rows beyond ``njmax`` (dropped), contacts or broadphase pairs beyond the ``nconmax * N`` pool
(dropped), a geom-heightfield pair beyond MuJoCo's 50 contacts (kept at 50), the solver stopped by
``iterations`` or a line search by ``ls_iterations`` before converging."""


def _i32(a: np.ndarray, device) -> wp.array:
    return wp.array(np.ascontiguousarray(a, dtype=np.int32), dtype=wp.int32, device=device)


class QuadrupedSim:
    """One newton model holding ``num_envs`` robots (one world each) on a shared static heightfield.

    All read-outs are torch views (``wp.to_torch``, zero-copy) of warp buffers that every
    :meth:`substep` and :meth:`reset` update in place; their leading dimension is ``N = num_envs``:

    - ``root_pos_w`` (N, 3) [m] base-origin position, ``root_quat_w`` (N, 4) base orientation (x, y, z, w),
    - ``root_lin_vel_w`` (N, 3) [m/s] world-frame velocity of the base ORIGIN (newton's free joint
      stores the COM velocity; it is shifted here), ``root_ang_vel_w`` (N, 3) [rad/s] world frame,
    - ``joint_pos`` / ``joint_vel`` (N, 12) [rad, rad/s], ``joint_torque`` (N, 12) [N m] last applied,
    - ``foot_pos_w`` / ``foot_vel_w`` (N, 4, 3) [m, m/s] foot-sphere centres,
    - ``foot_force_w`` (N, 4, 3) [N] terrain force on each foot, ``foot_contact`` (N, 4) bool,
    - ``body_contact_force`` (N, B) [N] force norm on the undesired-contact bodies (foot geoms excluded),
      ``undesired_contact`` (N, B) bool, B = len(robot.undesired_contact_bodies).

    Contact read-outs are the forces of the constraint solve of the latest substep (contacts found
    at its start); a contact flag is ``|force| > contact_force_threshold``.

    Args:
        robot: robot description.
        heights: (ny, nx) terrain heights [m], row = y index, column = x index.
        resolution: terrain cell size [m]; origin: world (x, y) of ``heights[0, 0]`` [m].
        num_envs: number of robots N.
        device: warp/torch device, ``"cpu"`` or ``"cuda[:k]"``.
        sim_dt: physics step [s] (400 Hz in the paper).
        contact_gap: contact detection gap of every shape [m]; small (0.01 m) so that the
            heightfield collision stays exact at holes and edges.
        terrain_friction: initial sliding friction of the terrain (see :meth:`set_friction`).
        spawn_xy: (N, 2) initial base xy [m]; ``None`` puts every robot at the terrain centre.
        contact_force_threshold: force norm [N] above which a contact counts.
        iterations, ls_iterations: MuJoCo constraint-solver and line-search iteration caps.
        nconmax: contact slots per world: mujoco_warp pools ``nconmax * N`` slots for the contacts (and the
            broadphase's candidate pairs) of all worlds, so one world may use more; ``None``: newton's
            estimate from the model (128). At least MuJoCo's contact count of the built state (110 with
            the feet on a 2 cm heightfield; newton raises a smaller value to it). Contacts beyond the pool
            are dropped (reported, see :attr:`overflow`).
        njmax: constraint rows per world (12 joint-friction rows, 4 per pyramidal contact, joint limits);
            rows beyond it are dropped for that world (reported). ``None``: newton's estimate (1024). Many
            solver kernels launch ``N * njmax`` threads, so a cap far above the rows in use costs time.
        warn_linesearch: keep mujoco_warp's printf when a world's line search hits ``ls_iterations``
            (off by default: early in training, with near-random actions, it fires every few steps and
            buries the progress lines of a GPU log; the step itself is unchanged either way).
        warn_iterations: keep mujoco_warp's printf when a world's solve hits ``iterations`` (off by default
            for the same reason: a training log at 4096 envs got ~2 of them per iteration; the step is
            unchanged, and the rate is logged either way as ``Sim/solver_iteration_cap``).
        terrain_block: side [m] of the heightfield blocks the terrain is split into (``env.solver.terrain_block``;
            see ``scene.terrain_builder``: far from one big heightfield's centre, mujoco_warp's contacts
            blow up); None: one heightfield, as in runs made before the option.
    """

    def __init__(
        self,
        *,
        robot: RobotSpec,
        heights: np.ndarray,
        resolution: float,
        origin: tuple[float, float],
        num_envs: int,
        device: str = "cpu",
        sim_dt: float = 0.0025,
        contact_gap: float = 0.01,
        terrain_friction: float = 0.8,
        spawn_xy: np.ndarray | None = None,
        contact_force_threshold: float = 1.0,
        iterations: int = 20,
        ls_iterations: int = 10,
        nconmax: int | None = None,
        njmax: int | None = None,
        warn_linesearch: bool = False,
        warn_iterations: bool = False,
        terrain_block: float | None = None,
    ):
        if not sim_dt > 0.0:
            raise ValueError(f"sim_dt must be > 0 [s], got {sim_dt}")
        if not contact_force_threshold >= 0.0:
            raise ValueError(f"contact_force_threshold must be >= 0 [N], got {contact_force_threshold}")
        for name, value in (("iterations", iterations), ("ls_iterations", ls_iterations)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int (valid values: 1, 2, ...), got {value!r}")
        for name, value in (("nconmax", nconmax), ("njmax", njmax)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
                raise ValueError(f"{name} must be null (newton's estimate) or a positive int, got {value!r}")
        self.robot = robot
        self.num_envs = int(num_envs)
        self.sim_dt = float(sim_dt)
        self.device = wp.get_device(device)
        self.torch_device = torch.device(str(self.device) if self.device.is_cuda else "cpu")
        self.contact_force_threshold = float(contact_force_threshold)

        with wp.ScopedDevice(self.device):
            self.model, self.index = build_scene(
                robot=robot,
                heights=heights,
                resolution=resolution,
                origin=origin,
                num_envs=self.num_envs,
                spawn_xy=spawn_xy,
                device=str(self.device),
                contact_gap=contact_gap,
                terrain_friction=terrain_friction,
                terrain_block=terrain_block,
            )
            self.solver = newton.solvers.SolverMuJoCo(
                self.model,
                solver="newton",
                integrator="implicitfast",
                cone="pyramidal",
                iterations=iterations,
                ls_iterations=ls_iterations,
                nconmax=nconmax,
                njmax=njmax,
            )
            # mujoco_warp caps a geom-heightfield pair at mjMAXCONPAIR (50) contacts, as MuJoCo does,
            # and printf's a warning per pair that overflows; with 2 cm cells only a base, thigh or shank
            # lying on the ground overflows (a failure or undesired-contact state), and thousands of
            # worlds flood the log. The cap itself stays; only its print is turned off.
            mjw_opt = self.solver.mjw_model.opt
            quiet = int(mjw.OverflowType.HFIELD)
            if not warn_linesearch:
                quiet |= int(mjw.OverflowType.LS_ITERATIONS)
            if not warn_iterations:
                quiet |= int(mjw.OverflowType.ITERATIONS)
            mjw_opt.warn_overflow = int(mjw_opt.warn_overflow) & ~quiet
            self.state = self.model.state()
            self.control = self.model.control()
            newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state)
            self.contacts = newton.Contacts(self.solver.get_max_contact_count(), 0, device=self.device)
            self.observables = self.solver.observables(
                contacts=self.contacts, kinds={self.solver.ObservableKind.CONTACT_F}
            )
            self._alloc(self.index)
            self._read_state()
        self._initial = self.snapshot()
        self.graph = None
        self._capture_stream: wp.Stream | None = None

    # ------------------------------------------------------------------ setup
    def _alloc(self, ix: SceneIndex) -> None:
        n, dev = self.num_envs, self.device
        self._q_idx, self._qd_idx = _i32(ix.joint_q_idx, dev), _i32(ix.joint_qd_idx, dev)
        self._root_q_idx, self._root_qd_idx = _i32(ix.root_q_idx, dev), _i32(ix.root_qd_idx, dev)
        self._base_body, self._foot_body = _i32(ix.base_body, dev), _i32(ix.foot_body, dev)
        self._foot_offset = wp.array(ix.foot_offset, dtype=wp.vec3, device=dev)
        self._shape_slot = _i32(ix.shape_slot, dev)
        self.num_contact_bodies = ix.undesired_body.shape[1]
        dof_to_joint = np.full(self.model.joint_dof_count, -1, dtype=np.int32)
        dof_to_joint[ix.joint_qd_idx.ravel()] = np.tile(np.arange(NUM_JOINTS, dtype=np.int32), n)
        self._dof_to_joint = _i32(dof_to_joint, dev)

        def buf(shape, dtype=float):
            return wp.zeros(shape, dtype=dtype, device=dev)

        self._q_des = buf((n, NUM_JOINTS))
        self._tau = buf((n, NUM_JOINTS))
        self._root_pose, self._root_vel = buf((n, 7)), buf((n, 6))
        self._jpos, self._jvel = buf((n, NUM_JOINTS)), buf((n, NUM_JOINTS))
        self._foot_pos, self._foot_vel = buf((n, NUM_FEET), wp.vec3), buf((n, NUM_FEET), wp.vec3)
        self._slot_force = buf(n * (NUM_FEET + self.num_contact_bodies), wp.vec3)
        self._foot_force, self._foot_contact = buf((n, NUM_FEET), wp.vec3), buf((n, NUM_FEET), wp.bool)
        self._body_force = buf((n, self.num_contact_bodies))
        self._body_contact = buf((n, self.num_contact_bodies), wp.bool)
        self._overflow = buf(n, wp.int32)
        # mask buffers the masked writers read; (N + 1) for SolverMuJoCo.reset's global-world entry
        self._world_mask = buf(n + 1, wp.bool)
        self._mu = buf(n)
        self._joint_friction = buf((n, NUM_JOINTS))
        self._stage = {
            "root_pos": buf((n, 3)),
            "root_quat": buf((n, 4)),
            "root_vel": buf((n, 6)),
            "joint_pos": buf((n, NUM_JOINTS)),
            "joint_vel": buf((n, NUM_JOINTS)),
        }

        t = wp.to_torch
        self.q_des = t(self._q_des)
        self.joint_torque = t(self._tau)
        root_pose, root_vel = t(self._root_pose), t(self._root_vel)
        self.root_pos_w, self.root_quat_w = root_pose[:, :3], root_pose[:, 3:]
        self.root_lin_vel_w, self.root_ang_vel_w = root_vel[:, :3], root_vel[:, 3:]
        self.joint_pos, self.joint_vel = t(self._jpos), t(self._jvel)
        self.foot_pos_w, self.foot_vel_w = t(self._foot_pos), t(self._foot_vel)
        self.foot_force_w, self.foot_contact = t(self._foot_force), t(self._foot_contact)
        self.body_contact_force, self.undesired_contact = t(self._body_force), t(self._body_contact)
        self.overflow = t(self._overflow)
        """(N,) int32: mujoco_warp's ``OverflowType`` bits of every substep since :meth:`clear_overflow`."""
        self._overflow_bits = torch.tensor(
            [int(b) for b in OVERFLOW_LOGS.values()], dtype=torch.int32, device=self.torch_device
        )
        self._mask_t = t(self._world_mask)
        self._stage_t = {k: t(v) for k, v in self._stage.items()}
        self.q_nom = torch.tensor(self.robot.q_nom, dtype=torch.float32, device=self.torch_device)

    # --------------------------------------------------------------- stepping
    def _read_state(self) -> None:
        n, m, s = self.num_envs, self.model, self.state
        wp.launch(
            K.read_root_joints_kernel,
            dim=(n, NUM_JOINTS),
            inputs=[
                s.body_q,
                s.body_qd,
                m.body_com,
                self._base_body,
                s.joint_q,
                s.joint_qd,
                self._q_idx,
                self._qd_idx,
            ],
            outputs=[self._root_pose, self._root_vel, self._jpos, self._jvel],
            device=self.device,
        )
        wp.launch(
            K.read_feet_kernel,
            dim=(n, NUM_FEET),
            inputs=[s.body_q, s.body_qd, m.body_com, self._foot_body, self._foot_offset],
            outputs=[self._foot_pos, self._foot_vel],
            device=self.device,
        )

    def _read_contacts(self) -> None:
        self._slot_force.zero_()
        wp.launch(
            K.accumulate_contacts_kernel,
            dim=self.contacts.rigid_contact_max,
            inputs=[
                self.contacts.rigid_contact_count,
                self.contacts.rigid_contact_shape0,
                self.contacts.rigid_contact_shape1,
                self.observables.contact_f,
                self._shape_slot,
            ],
            outputs=[self._slot_force],
            device=self.device,
        )
        wp.launch(
            K.contact_flags_kernel,
            dim=self._slot_force.shape[0],
            inputs=[self._slot_force, self.num_envs * NUM_FEET, self.contact_force_threshold],
            outputs=[
                self._foot_force.flatten(),
                self._foot_contact.flatten(),
                self._body_force.flatten(),
                self._body_contact.flatten(),
            ],
            device=self.device,
        )

    def _simulate(self) -> None:
        wp.launch(
            K.pd_torque_kernel,
            dim=(self.num_envs, NUM_JOINTS),
            inputs=[
                self.state.joint_q,
                self.state.joint_qd,
                self._q_idx,
                self._qd_idx,
                self._q_des,
                self.robot.kp,
                self.robot.kd,
                self.robot.torque_limit,
            ],
            outputs=[self.control.joint_f, self._tau],
            device=self.device,
        )
        # MuJoCo pushes state_in into its own data first and writes state_out last, so stepping in
        # place keeps every view stable without a ping-pong copy.
        self.solver.step(
            self.state, self.state, self.control, self.contacts, self.sim_dt, observables=self.observables
        )
        wp.launch(
            K.accumulate_overflow_kernel,
            dim=self.num_envs,
            inputs=[self.solver.mjw_data.overflow],
            outputs=[self._overflow],
            device=self.device,
        )
        self._read_state()
        self._read_contacts()

    def substep(self, q_des: torch.Tensor) -> None:
        """Advance one physics step of ``sim_dt`` under the PD law.

        Args:
            q_des: (N, 12) desired joint positions [rad]; torque
                ``tau = clip(kp (q_des - q) - kd qd, +-torque_limit)`` is computed from the state at
                the start of the step and held constant over it.
        """
        self.q_des.copy_(q_des)
        with self._streams():
            if self.graph is not None:
                wp.capture_launch(self.graph)
            else:
                self._simulate()

    def capture(self) -> bool:
        """Record one substep as a warp graph and replay it in :meth:`substep`.

        On CUDA this is a CUDA graph; on the CPU warp records a replayable launch list, which is
        bit-identical to eager stepping and ~10x faster (tests/sim check both). The warm-up step
        needed to load every kernel is undone: the state is restored afterwards (``reset`` of all
        envs), so capturing does not advance the simulation. Returns True.
        """
        keep = self.snapshot()
        with self._streams():
            self._simulate()
            with wp.ScopedCapture(device=self.device) as cap:
                self._simulate()
        self.graph = cap.graph
        self.reset(torch.ones(self.num_envs, dtype=torch.bool, device=self.torch_device), **keep)
        return True

    # ------------------------------------------------------------ overflow
    overflow_log_names = tuple(OVERFLOW_LOGS)

    def clear_overflow(self) -> None:
        """Start a new :attr:`overflow` accumulation (the env does at every policy step). No host sync."""
        self.overflow.zero_()

    def overflow_log_values(self) -> torch.Tensor:
        """``(len(OVERFLOW_LOGS),)``: the fraction of envs with each ``OVERFLOW_LOGS`` entry in :attr:`overflow`."""
        return ((self.overflow[:, None] & self._overflow_bits) != 0).float().mean(0)

    def set_conditional_solver_loop(self, enabled: bool) -> None:
        """Run MuJoCo's solver iterations as a conditional loop (``wp.capture_while``: in a CUDA graph a
        conditional node that stops once every world has converged; the default) or as a fixed loop of
        ``iterations`` (worlds that converged skip the work). Same numbers either way (tests/sim); only what
        a captured graph contains differs, and a fixed loop needs no conditional-node support."""
        self.solver.mjw_model.opt.graph_conditional = bool(enabled)

    @contextlib.contextmanager
    def external_capture(self):
        """Run the simulator's warp work inside a CUDA graph that torch is capturing.

        Use inside ``torch.cuda.graph(...)``: warp is told that the current torch stream is being
        captured (``wp.capture_begin(external=True)``, so that it defers frees instead of calling the
        capture-breaking ``cudaFree``) and issues its kernels on that stream itself rather than forking
        its own stream into the capture. No-op on the CPU.
        """
        if not self.device.is_cuda:
            yield
            return
        stream = warp_stream(self.torch_device)
        wp.capture_begin(device=self.device, stream=stream, external=True, capture_mode=wp.CaptureMode.GLOBAL)
        self._capture_stream = stream
        try:
            yield
        finally:
            self._capture_stream = None
            wp.capture_end(device=self.device, stream=stream)

    @contextlib.contextmanager
    def _streams(self):
        """Order warp's stream after torch's and vice versa (device-side events, no host sync)."""
        if not self.device.is_cuda:
            yield
            return
        if self._capture_stream is not None:  # inside external_capture: torch's capturing stream
            with wp.ScopedStream(self._capture_stream, sync_enter=False, sync_exit=False):
                yield
            return
        torch_stream, own = warp_stream(self.torch_device), self.device.stream
        own.wait_stream(torch_stream)
        yield
        torch_stream.wait_stream(own)

    # ----------------------------------------------------------------- resets
    def _set_mask(self, mask: torch.Tensor) -> None:
        if mask.shape != (self.num_envs,) or mask.dtype != torch.bool:
            raise ValueError(
                f"mask must be a bool tensor of shape ({self.num_envs},), got {mask.dtype} {mask.shape}"
            )
        self._mask_t[: self.num_envs].copy_(mask)

    def reset(
        self,
        mask: torch.Tensor,
        *,
        root_pos: torch.Tensor,
        root_quat: torch.Tensor,
        root_vel: torch.Tensor,
        joint_pos: torch.Tensor,
        joint_vel: torch.Tensor,
    ) -> None:
        """Overwrite the state of the envs where ``mask`` is True; the others are untouched. No host sync.

        Args:
            mask: (N,) bool.
            root_pos: (N, 3) base-origin position [m]; root_quat: (N, 4) (x, y, z, w), normalised here.
            root_vel: (N, 6) world-frame base-origin linear velocity [m/s] and angular velocity [rad/s].
            joint_pos, joint_vel: (N, 12) [rad], [rad/s].

        Rows of the unmasked envs are ignored (pass anything of the right shape). Also clears MuJoCo's
        warm start, the last torques and the contact read-outs of the reset envs.
        """
        self._set_mask(mask)
        for key, value in (
            ("root_pos", root_pos),
            ("root_quat", root_quat),
            ("root_vel", root_vel),
            ("joint_pos", joint_pos),
            ("joint_vel", joint_vel),
        ):
            dst = self._stage_t[key]
            if tuple(value.shape) != tuple(dst.shape):
                raise ValueError(f"{key} must have shape {tuple(dst.shape)}, got {tuple(value.shape)}")
            dst.copy_(value)
        st, s, m = self._stage, self.state, self.model
        with self._streams():
            wp.launch(
                K.masked_reset_kernel,
                dim=(self.num_envs, NUM_JOINTS),
                inputs=[
                    self._world_mask,
                    st["root_pos"],
                    st["root_quat"],
                    st["root_vel"],
                    st["joint_pos"],
                    st["joint_vel"],
                    self._base_body,
                    m.body_com,
                    self._root_q_idx,
                    self._root_qd_idx,
                    self._q_idx,
                    self._qd_idx,
                ],
                outputs=[s.joint_q, s.joint_qd, self.control.joint_f, self._tau],
                device=self.device,
            )
            # one articulation per world, so the world mask is the articulation mask
            newton.eval_fk(m, s.joint_q, s.joint_qd, s, mask=self._world_mask[: self.num_envs])
            self.solver.reset(s, world_mask=self._world_mask, flags=0)
            self._read_state()
            wp.launch(
                K.clear_masked_contacts_kernel,
                dim=(self.num_envs, max(NUM_FEET, self.num_contact_bodies)),
                inputs=[self._world_mask],
                outputs=[self._foot_force, self._foot_contact, self._body_force, self._body_contact],
                device=self.device,
            )

    def snapshot(self) -> dict[str, torch.Tensor]:
        """Clones of the current root/joint state, in :meth:`reset`'s argument format."""
        return {
            "root_pos": self.root_pos_w.clone(),
            "root_quat": self.root_quat_w.clone(),
            "root_vel": torch.cat([self.root_lin_vel_w, self.root_ang_vel_w], dim=-1),
            "joint_pos": self.joint_pos.clone(),
            "joint_vel": self.joint_vel.clone(),
        }

    @property
    def initial_state(self) -> dict[str, torch.Tensor]:
        """The state right after construction (spawn pose, ``q_nom``, at rest), :meth:`reset` format."""
        return {k: v.clone() for k, v in self._initial.items()}

    # --------------------------------------------------------- randomisation
    def set_friction(self, mask: torch.Tensor, mu: torch.Tensor) -> None:
        """Set the sliding friction of the feet AND of the terrain seen by each masked env to ``mu`` (N,).

        MuJoCo combines two geoms' friction by their maximum, so both are set: foot-terrain contacts
        then use exactly ``mu``; other robot geoms use ``max(robot.friction, mu)``. No host sync.
        """
        self._set_mask(mask)
        wp.to_torch(self._mu).copy_(mu)
        mjw = self.solver.mjw_model
        with self._streams():
            wp.launch(
                K.set_geom_friction_kernel,
                dim=tuple(self.solver.mjc_geom_to_newton_shape.shape),
                inputs=[
                    self._world_mask,
                    self._mu,
                    self.solver.mjc_geom_to_newton_shape,
                    self._shape_slot,
                    self.num_envs * NUM_FEET,
                    self.index.terrain_shapes,
                ],
                outputs=[mjw.geom_friction],
                device=self.device,
            )

    def set_joint_friction(self, mask: torch.Tensor, friction: torch.Tensor) -> None:
        """Set the Coulomb friction (MuJoCo ``frictionloss``) [N m] of the 12 joints of masked envs.

        Args:
            mask: (N,) bool; friction: (N, 12) [N m], deltaloco joint order. No host sync.
        """
        self._set_mask(mask)
        wp.to_torch(self._joint_friction).copy_(friction)
        mjw = self.solver.mjw_model
        with self._streams():
            wp.launch(
                K.set_dof_frictionloss_kernel,
                dim=tuple(self.solver.mjc_dof_to_newton_dof.shape),
                inputs=[
                    self._world_mask,
                    self._joint_friction,
                    self.solver.mjc_dof_to_newton_dof,
                    self._dof_to_joint,
                ],
                outputs=[mjw.dof_frictionloss],
                device=self.device,
            )

    # ------------------------------------------------------------ read-outs
    def geom_friction(self) -> torch.Tensor:
        """(N, G) sliding friction of every MuJoCo geom per world (for inspection/tests)."""
        return wp.to_torch(self.solver.mjw_model.geom_friction)[..., 0]

    def dof_frictionloss(self) -> torch.Tensor:
        """(N, 12) MuJoCo ``frictionloss`` [N m] of the actuated joints (for inspection/tests)."""
        fl = wp.to_torch(self.solver.mjw_model.dof_frictionloss)
        # MuJoCo DOF order within a world equals newton's (asserted in tests); drop the 6 free DOFs
        per_world = self.model.joint_dof_count // self.num_envs
        cols = torch.as_tensor(self.index.joint_qd_idx[0] % per_world, device=fl.device)
        return fl[:, cols]
