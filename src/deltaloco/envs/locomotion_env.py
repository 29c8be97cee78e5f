"""The rsl-rl VecEnv: N quadrupeds on the static training heightfield, 100 Hz policy, 4 x 400 Hz substeps.

One policy step (``step``): ``q_des = q_nom + action_scale * a``; 4 physics substeps, after each the
state is re-read and the reward terms accumulated; terminations; reward composition; curriculum update
and masked reset of the finished envs (moved to their next (type, stage) tile); both elevation maps and
the observations. Nothing in the step synchronises with the host (masks, ``torch.where``; the NaN check
runs only every ``nan_check_interval`` steps on cuda; tests/envs/test_env.py counts the syncing calls),
and every state tensor is updated in place. ``cuda_graph`` (after ``cuda_graph_warmup`` eager steps):
``"step"`` captures the whole training step (and, separately, the evaluation step) into one torch CUDA
graph, with the simulator's warp kernels issued on torch's capture stream; ``"physics"`` replays each
physics substep as the simulator's warp graph (torch part eager; a CUDA graph on cuda, warp's recorded
launch list on the CPU, bit-identical to eager stepping); ``"auto"`` is ``"step"`` on cuda and
``"physics"`` elsewhere. A failed ``step`` capture falls back, logged, to ``"physics"``. See
docs/environment.md.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Any

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from deltaloco.envs.commands import CommandSampler
from deltaloco.envs.env_state import EnvState, load_state, save_state
from deltaloco.envs.observations import ProprioNoise, check_finite, proprioception
from deltaloco.envs.rewards import RewardManager
from deltaloco.envs.terminations import TerminationManager
from deltaloco.maps import ElevationMapSampler, MapNoise, quat_rotate_inverse, sample_noisy_map
from deltaloco.obs_layout import NUM_JOINTS, PROPRIO_DIM, SUCCESS_DISTANCE
from deltaloco.warp_streams import warp_stream

logger = logging.getLogger(__name__)

_NO_PART = contextlib.nullcontext()
GRAPH_MODES = ("auto", "off", "physics", "step")


class LocomotionEnv(VecEnv):
    """Terrain-aware locomotion VecEnv (see the module docstring); build it with :func:`make_env`.

    Args:
        sim: a ``deltaloco.sim`` simulator of ``num_envs`` robots on ``terrain``'s heightfield.
        terrain: the ``TerrainMap`` (tile table, type names).
        height_query: torch ``HeightQuery`` of the same terrain on ``device``.
        curriculum: ``StageCurriculum`` over the terrain's type names.
        rewards, terminations, commands, map_sampler, map_noise, proprio_noise: the managers.
        fused_map: a ``deltaloco.maps.FusedMapSampler`` of ``map_sampler`` and ``map_noise`` (both maps in
            two warp passes); None samples them with the torch reference (same numbers to rounding).
        fused_state: the per-substep state update as one warp kernel (``deltaloco.envs.kernels``); False: the
            torch reference (same numbers to rounding).
        q_nom: ``(12,)`` nominal joint positions [rad]; action_scale: [rad per unit action].
        policy_dt: [s]; substeps: physics steps per policy step; episode_length_s: [s].
        joint_friction, foot_friction: ``[low, high]`` uniform randomisation ranges at reset.
        eval_commands: ranges used by :meth:`set_eval_mode`.
        cuda_graph: ``"auto"``, ``"off"``, ``"physics"`` or ``"step"`` (module docstring).
        cfg: the composed env config (kept for rsl-rl's logger).
    """

    def __init__(
        self,
        *,
        sim: Any,
        terrain: Any,
        height_query: Any,
        curriculum: Any,
        rewards: RewardManager,
        terminations: TerminationManager,
        commands: CommandSampler,
        map_sampler: ElevationMapSampler,
        map_noise: MapNoise,
        proprio_noise: ProprioNoise,
        q_nom: torch.Tensor,
        action_scale: float,
        action_clip: float,
        policy_dt: float,
        substeps: int,
        episode_length_s: float,
        joint_friction: tuple[float, float],
        foot_friction: tuple[float, float],
        eval_commands: dict,
        spawn_height: float,
        fused_map: Any = None,
        fused_state: bool = False,
        nan_check_interval: int = 100,
        debug: bool = False,
        cuda_graph: str = "auto",
        cuda_graph_warmup: int = 3,
        cfg: Any = None,
        device: str | torch.device = "cpu",
    ) -> None:
        if substeps < 1 or policy_dt <= 0 or episode_length_s <= 0:
            raise ValueError(
                f"need substeps >= 1, policy_dt > 0, episode_length_s > 0; got {substeps}, {policy_dt}, {episode_length_s}"
            )
        self.device = torch.device(device)
        cuda_graph = {False: "off", True: "step"}.get(cuda_graph, cuda_graph)  # type: ignore[call-overload]
        if cuda_graph not in GRAPH_MODES:
            raise ValueError(f"env.cuda_graph={cuda_graph!r}; valid: {', '.join(GRAPH_MODES)}")
        if cuda_graph == "step" and self.device.type != "cuda":
            raise ValueError(
                f"cuda_graph='step' needs a cuda device, got {self.device}; valid on it: 'auto', 'off', 'physics'"
            )
        if cuda_graph == "auto":
            cuda_graph = "step" if self.device.type == "cuda" else "physics"
        self.sim, self.terrain_map, self.terrain, self.curriculum = sim, terrain, height_query, curriculum
        self.rewards, self.terminations, self.command_sampler = rewards, terminations, commands
        self.map_sampler, self.map_noise, self.proprio_noise = map_sampler, map_noise, proprio_noise
        self.fused_map = fused_map
        self.fused_state = bool(fused_state)
        self._state_views: tuple | None = None
        self.cfg = cfg
        self.num_envs = int(commands.num_envs)
        self.num_actions = NUM_JOINTS
        self.policy_dt, self.substeps = float(policy_dt), int(substeps)
        self.physics_dt = self.policy_dt / self.substeps
        self.max_episode_length = int(round(episode_length_s / policy_dt))
        self.q_nom = q_nom.to(self.device)
        self.action_scale, self.action_clip = float(action_scale), float(action_clip)
        self.joint_friction_range = tuple(float(v) for v in joint_friction)
        self.foot_friction_range = tuple(float(v) for v in foot_friction)
        self.train_commands = {
            k: [float(commands.low[i]), float(commands.high[i])]
            for i, k in enumerate(("lin_vel_x", "lin_vel_y", "ang_vel_z"))
        }
        self.eval_commands = dict(eval_commands)
        self.spawn_height = float(spawn_height)
        self.nan_check_interval = (
            1 if (debug or self.device.type == "cpu") else max(1, int(nan_check_interval))
        )
        self.cuda_graph_mode: str = cuda_graph
        """How the step runs: ``"off"``, ``"physics"`` or ``"step"`` (``"auto"`` resolved; ``"physics"``
        after a failed ``step`` capture, see :attr:`graph_fallback`)."""
        self.cuda_graph_warmup = int(cuda_graph_warmup)
        self.graph_fallback: str | None = None
        """Why ``cuda_graph="step"`` fell back (the capture errors), None while it did not."""
        self.step_graph_solver_loop: str | None = None
        """``"conditional"`` (MuJoCo's solver loop as a CUDA conditional node) or ``"unrolled"`` (a fixed
        ``iterations`` loop, after the conditional capture failed) once a step graph exists."""
        self.step_timer: Any = None
        """A ``deltaloco.envs.step_profile`` timer/counter: every step then runs eagerly, part by part."""
        self._step_graphs: dict[bool, torch.cuda.CUDAGraph] = {}
        self._graph_pool: Any = None
        self._steps_taken = 0
        self._static_actions = torch.zeros(commands.num_envs, NUM_JOINTS, device=self.device)
        self.eval_distance = SUCCESS_DISTANCE

        n, d = self.num_envs, self.device
        tiles = terrain.tiles.as_torch(d)
        self.tile_spawn_xy, self.tile_spawn_yaw, self.tile_spawn_z = (
            tiles["spawn_xy"],
            tiles["spawn_yaw"],
            tiles["spawn_z"],
        )
        self.tile_lookup = torch.as_tensor(terrain.tile_lookup, device=d)
        # tiles per (type, stage) (0 where none), so each reset picks one of its (type, stage)'s tiles
        self.tile_count = (self.tile_lookup >= 0).sum(-1).clamp(min=1)
        # the rectangle a robot on each tile may walk on (the left_field termination) and the uniform
        # spawn-offset half-ranges (dx, dy [m], dyaw [rad]); terrain without any range spawns as before,
        # without a draw, so such envs see the random streams they always saw
        self.tile_field_lo, self.tile_field_hi = tiles["field_lo"], tiles["field_hi"]
        self.tile_spawn_range = tiles["spawn_range"]
        self._random_spawn = bool((terrain.tiles.spawn_range > 0).any())
        self.num_cells = map_sampler.num_cells
        self.map_offsets = map_sampler.offsets

        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=d)
        self.episode_start_buf = torch.zeros(n, dtype=torch.long, device=d)
        """``episode_length_buf`` at the start of the current episode ``(N,)`` (0 unless
        :meth:`randomize_episode_phase` shortened it); the curriculum judges ``length - start`` steps."""
        self.actions = torch.zeros(n, NUM_JOINTS, device=d)
        self.prev_actions = torch.zeros_like(self.actions)
        self.prev_prev_actions = torch.zeros_like(self.actions)
        self.q_des = self.q_nom.expand(n, NUM_JOINTS).clone()
        self.prev_q_des = self.q_des.clone()
        self.stance_time = torch.zeros(n, 4, device=d)
        self.touchdown = torch.zeros(n, 4, dtype=torch.bool, device=d)
        """Feet that touched down during the last policy step ``(N, 4)`` (for analysis)."""
        self.touchdown_pos_w = torch.zeros(n, 4, 3, device=d)
        """World position of each foot's latest touchdown ``(N, 4, 3)`` [m] (for analysis)."""
        robot = sim.robot
        names = list(robot.undesired_contact_bodies)
        # Base and thigh contacts end the episode; hip and shank contacts are only penalised.
        failing = [i for i, b in enumerate(names) if b == robot.base_body or "thigh" in b]
        if not failing:
            raise ValueError(f"no base/thigh body among undesired_contact_bodies {names}; failures need them")
        self.failure_body_index = torch.tensor(failing, dtype=torch.long, device=d)
        self.failure_contact = torch.zeros(n, len(failing), dtype=torch.bool, device=d)
        self.start_pos_w = torch.zeros(n, 3, device=d)
        self.forward_travel = torch.zeros(n, device=d)
        """Body-forward travel this episode ``(N,)`` [m]: integral of v_x in the heading frame."""
        self.last_forward_travel = torch.zeros(n, device=d)
        """``forward_travel`` of the last step before its resets ``(N,)`` [m] (what an ending episode reached)."""
        self.tile_index = torch.zeros(n, dtype=torch.long, device=d)
        self.reward_buf = torch.zeros(n, device=d)
        self.done_buf = torch.zeros(n, dtype=torch.bool, device=d)
        self.failed_buf = torch.zeros(n, dtype=torch.bool, device=d)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=d)
        self.success_buf = torch.zeros(n, dtype=torch.bool, device=d)
        self.joint_friction = torch.zeros(n, NUM_JOINTS, device=d)
        """Each env's joint Coulomb friction of this episode ``(N, 12)`` [N m] (drawn at reset)."""
        self.foot_friction = torch.zeros(n, device=d)
        """Each env's foot-terrain sliding friction coefficient of this episode ``(N,)`` (drawn at reset)."""
        self._fixed_tiles: torch.Tensor | None = None
        self._eval_tiles = torch.zeros(n, dtype=torch.long, device=d)
        self._eval_distance = torch.tensor(self.eval_distance, device=d)
        # made once: a tensor built from host data inside the step is a host-to-device copy, which a CUDA
        # graph capture refuses
        self._gravity_w = torch.tensor([0.0, 0.0, -1.0], device=d)
        # the simulator's read-outs are fixed views; the quantities derived from them are updated in place
        s = sim
        self.base_pos_w, self.base_quat_w, self.base_lin_vel_w = s.root_pos_w, s.root_quat_w, s.root_lin_vel_w
        self.joint_pos, self.joint_vel, self.joint_torque = s.joint_pos, s.joint_vel, s.joint_torque
        self.foot_pos_w, self.foot_vel_w = s.foot_pos_w, s.foot_vel_w
        self.foot_contact, self.undesired_contact = s.foot_contact, s.undesired_contact
        self.base_lin_vel_b = torch.zeros(n, 3, device=d)
        self.base_ang_vel_b = torch.zeros(n, 3, device=d)
        self.projected_gravity = torch.zeros(n, 3, device=d)
        width = PROPRIO_DIM + 3 * self.num_cells
        self._obs = TensorDict(
            {"policy": torch.zeros(n, width, device=d), "critic": torch.zeros(n, width, device=d)},
            batch_size=[n],
            device=d,
        )
        """The observation buffers, written in place by every step (``step`` returns clones)."""
        if fused_map is not None:
            self.map_heights_clean = fused_map.clean_heights
        else:
            self.map_heights_clean = torch.zeros(n, map_sampler.rows, map_sampler.cols, device=d)
        """``(N, H, W)`` [m] terrain heights under the clean map's cells."""
        self._refresh_state()
        self._reset_envs(torch.ones(n, dtype=torch.bool, device=d))
        self._compute_observations()

    # --- state ---------------------------------------------------------------------------------------

    def _part(self, name: str) -> contextlib.AbstractContextManager:
        """Marks a part of the step for :attr:`step_timer` (``deltaloco.envs.step_profile.STEP_PARTS``)."""
        return _NO_PART if self.step_timer is None else self.step_timer.part(name)

    def _refresh_state(self) -> None:
        """Recompute the base-frame quantities rewards/terminations use from the simulator's views."""
        q, s = self.base_quat_w, self.sim
        self.base_lin_vel_b.copy_(quat_rotate_inverse(q, s.root_lin_vel_w))
        self.base_ang_vel_b.copy_(quat_rotate_inverse(q, s.root_ang_vel_w))
        self.projected_gravity.copy_(quat_rotate_inverse(q, self._gravity_w.expand(self.num_envs, 3)))

    def _after_substep(self) -> None:
        with self._part("substep_state"):
            self._substep_state()
        with self._part("rewards"):
            self.rewards.accumulate(self)

    def _substep_state(self) -> None:
        """After a substep: base-frame state, touchdowns, stance timers, failure contacts, forward travel."""
        if not self.fused_state:
            self._substep_state_torch()
            return
        import warp as wp

        from deltaloco.envs.kernels import substep_state_kernel

        if self._state_views is None:  # warp views of fixed buffers, made once
            s = self.sim
            ins = (s.root_quat_w, s.root_lin_vel_w, s.root_ang_vel_w, self.foot_contact, self.foot_pos_w)
            ins += (self.undesired_contact, self.failure_body_index)
            outs = (self.stance_time, self.touchdown, self.touchdown_pos_w, self.failure_contact)
            outs += (self.forward_travel, self.base_lin_vel_b, self.base_ang_vel_b, self.projected_gravity)
            device = wp.get_device(str(self.device))
            self._state_views = (device, [wp.from_torch(t) for t in ins], [wp.from_torch(t) for t in outs])
        device, ins, outs = self._state_views
        stream = warp_stream(self.device)
        wp.launch(
            substep_state_kernel,
            dim=self.num_envs,
            inputs=[*ins, self.physics_dt],
            outputs=outs,
            device=device,
            stream=stream,
        )

    def _substep_state_torch(self) -> None:
        """The torch reference of the fused substep-state kernel (``deltaloco.envs.kernels``)."""
        was = self.stance_time > 0
        self._refresh_state()
        c = self.foot_contact
        td = c & ~was
        self.touchdown |= td
        self.touchdown_pos_w.copy_(torch.where(td[..., None], self.foot_pos_w, self.touchdown_pos_w))
        self.stance_time.copy_(
            torch.where(c, self.stance_time + self.physics_dt, torch.zeros_like(self.stance_time))
        )
        self.failure_contact |= self.undesired_contact[:, self.failure_body_index]
        yaw = self._yaw()
        heading = torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=-1)
        self.forward_travel += (self.base_lin_vel_w[:, :2] * heading).sum(-1) * self.physics_dt

    def _yaw(self) -> torch.Tensor:
        q = self.base_quat_w
        return torch.atan2(
            2.0 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]), 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
        )

    @property
    def commands(self) -> torch.Tensor:
        return self.command_sampler.commands

    # --- VecEnv --------------------------------------------------------------------------------------

    def get_observations(self) -> TensorDict:
        return self._obs.clone()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One policy step; returns clones so rsl-rl's storage never aliases the env's buffers."""
        with self._part("actions"):
            self._static_actions.copy_(actions)
        self._advance()
        self._steps_taken += 1
        if self._steps_taken % self.nan_check_interval == 0:
            with self._part("nan_check"):
                check_finite(self._obs, self.num_cells, self.reward_buf)
        with self._part("outputs"):
            log = dict(zip(self.rewards.log_names, self.rewards.log_values.clone().unbind(0)))
            log.update(zip(self.terminations.log_names, self.terminations.log_values.clone().unbind(0)))
            log.update(zip(self.sim.overflow_log_names, self.sim.overflow_log_values().unbind(0)))
            extras = {"time_outs": self.time_out_buf.clone(), "log": log}
            return self._obs.clone(), self.reward_buf.clone(), self.done_buf.clone(), extras

    def _advance(self) -> None:
        """Run :meth:`_step_impl` once: replayed from the step graph, or eagerly (physics maybe replayed)."""
        warm = self._steps_taken >= self.cuda_graph_warmup
        if self.cuda_graph_mode == "step" and warm and self.step_timer is None:
            key = self._fixed_tiles is not None  # the evaluation step is its own graph
            graph = self._step_graphs.get(key)
            if graph is None:
                graph = self._capture_step(key)
            if graph is not None:
                graph.replay()
                return
        if self.cuda_graph_mode == "physics" and warm and self.sim.graph is None:
            # The physics substep (the bulk of the time) is replayed as a warp graph; the torch part of the
            # step stays eager but sync-free.
            self.sim.capture()
        self._step_impl()

    def _capture_step(self, key: bool) -> torch.cuda.CUDAGraph | None:
        """Record :meth:`_step_impl` into one CUDA graph (the caller replays it for this step). torch captures
        on a side stream; the simulator's warp kernels are issued on that same stream, with warp told that it
        is being captured (``sim.external_capture``). MuJoCo's solver loop is first captured as a conditional
        node; if that capture fails, once more as a fixed loop; if that fails too the env falls back to
        ``"physics"`` and logs why (:attr:`graph_fallback`). Returns None after a fallback."""
        physics_graph, self.sim.graph = self.sim.graph, None  # the substeps' kernels go into the step graph
        try:
            return self._record_step_graph(key)
        finally:
            self.sim.graph = physics_graph  # for eager steps (warm-up) and the fallback

    def _record_step_graph(self, key: bool) -> torch.cuda.CUDAGraph | None:
        errors = []
        for conditional in (True, False):
            self.sim.set_conditional_solver_loop(conditional)
            graph = torch.cuda.CUDAGraph()
            if self._graph_pool is None:
                self._graph_pool = torch.cuda.graph_pool_handle()
            stream = torch.cuda.current_stream(self.device)
            try:
                torch.cuda.synchronize(self.device)
                with torch.cuda.graph(graph, pool=self._graph_pool), self.sim.external_capture():
                    self._step_impl()
                torch.cuda.synchronize(self.device)
            except Exception as err:  # noqa: BLE001 - any capture failure falls back, logged
                loop = "conditional" if conditional else "unrolled"
                errors.append(f"{loop} solver loop: {type(err).__name__}: {err}"[:400])
                self._recover_from_capture(stream)
                self._graph_pool = None  # a fresh pool for the next attempt
                continue
            self._step_graphs[key] = graph
            self.step_graph_solver_loop = "conditional" if conditional else "unrolled"
            if errors:
                logger.warning("env.cuda_graph=step: %s; captured with the unrolled solver loop", errors[0])
            return graph
        self.sim.set_conditional_solver_loop(True)
        self.graph_fallback = " | ".join(errors)
        logger.warning(
            "env.cuda_graph=step could not be captured, falling back to 'physics': %s", self.graph_fallback
        )
        self.cuda_graph_mode = "physics"
        return None

    def _recover_from_capture(self, stream: torch.cuda.Stream) -> None:
        """Leave torch as it was before a capture that failed part-way: the stream it ran on (torch does not
        restore it when ending the capture raises) and the CUDA generator, whose state stays marked as
        capturing (every later random op would fail with "Offset increment outside graph capture"); the
        generator keeps its seed and offset, so the random stream goes on where it was."""
        with contextlib.suppress(Exception):
            torch.cuda.synchronize(self.device)
        torch.cuda.set_stream(stream)
        index = self.device.index if self.device.index is not None else torch.cuda.current_device()
        gen = torch.cuda.default_generators[index]
        gen.graphsafe_set_state(gen.clone_state())

    def _step_impl(self) -> None:
        with self._part("actions"):
            a = self._static_actions.clamp(-self.action_clip, self.action_clip)
            self.prev_prev_actions.copy_(self.prev_actions)
            self.prev_actions.copy_(self.actions)
            self.actions.copy_(a)
            self.prev_q_des.copy_(self.q_des)
            self.q_des.copy_(self.q_nom + self.action_scale * a)
            self.touchdown.zero_()
            self.failure_contact.zero_()
            self.sim.clear_overflow()
        for _ in range(self.substeps):  # 4 physics steps, not a loop over envs
            with self._part("physics"):
                self.sim.substep(self.q_des)
            self._after_substep()
        with self._part("terminations"):
            self.episode_length_buf += 1
        with self._part("elevation_map"):
            self.map_noise.advance(self.policy_dt)
        with self._part("terminations"):
            failed, timed_out = self.terminations.compute(self)
            done = failed | timed_out
            self.failed_buf.copy_(failed)
            self.time_out_buf.copy_(timed_out)
            self.done_buf.copy_(done)
        with self._part("rewards"):
            self.reward_buf.copy_(self.rewards.compute(failed))
        with self._part("curriculum"):
            if self._fixed_tiles is None:
                episode_time = (self.episode_length_buf - self.episode_start_buf).float() * self.policy_dt
                success = self.curriculum.end_episodes(
                    done,
                    command=self.commands,
                    episode_time=episode_time,
                    displacement_xy=self.base_pos_w[:, :2] - self.start_pos_w[:, :2],
                    failed=failed,
                )
            else:
                success = ~failed & (self.forward_travel >= self._eval_distance)
            self.success_buf.copy_(success)
            self.last_forward_travel.copy_(self.forward_travel)
        with self._part("resets"):
            self._reset_envs(done)
        self._compute_observations()

    # --- resets --------------------------------------------------------------------------------------

    def _reset_envs(self, mask: torch.Tensor) -> None:
        """Reset the envs where ``mask (N,) bool``: new tile, spawn pose, commands, friction, noise state."""
        n, d = self.num_envs, self.device
        if self._fixed_tiles is None:
            stage = self.curriculum.stage
            ttype = self.curriculum.terrain_type
            cols = self.tile_lookup.shape[2]
            col = torch.randint(0, cols, (n,), device=d) % self.tile_count[ttype, stage]
            tile = self.tile_lookup[ttype, stage, col]
            tile = torch.where(tile >= 0, tile, self.tile_lookup[ttype, stage, 0])
        else:
            tile = self._eval_tiles
        self.tile_index.copy_(torch.where(mask, tile, self.tile_index))
        t = self.tile_index
        yaw, xy = self.tile_spawn_yaw[t], self.tile_spawn_xy[t]
        if self._random_spawn:  # fixed at build time: no host sync
            u = (2.0 * torch.rand(n, 3, device=d) - 1.0) * self.tile_spawn_range[t]
            xy, yaw = xy + u[:, :2], yaw + u[:, 2]
        pos = torch.cat([xy, (self.tile_spawn_z[t] + self.spawn_height)[:, None]], dim=-1)
        half = 0.5 * yaw
        zeros = torch.zeros_like(half)
        quat = torch.stack([zeros, zeros, torch.sin(half), torch.cos(half)], dim=-1)
        jpos = self.q_nom.expand(n, NUM_JOINTS)
        self.sim.reset(
            mask,
            root_pos=pos,
            root_quat=quat,
            root_vel=torch.zeros(n, 6, device=d),
            joint_pos=jpos,
            joint_vel=torch.zeros(n, NUM_JOINTS, device=d),
        )
        m1 = mask[:, None]
        lo, hi = self.joint_friction_range
        self.joint_friction.copy_(
            torch.where(m1, lo + (hi - lo) * torch.rand(n, NUM_JOINTS, device=d), self.joint_friction)
        )
        self.sim.set_joint_friction(mask, self.joint_friction)
        lo, hi = self.foot_friction_range
        self.foot_friction.copy_(
            torch.where(mask, lo + (hi - lo) * torch.rand(n, device=d), self.foot_friction)
        )
        self.sim.set_friction(mask, self.foot_friction)
        self.command_sampler.resample(mask)
        self.map_noise.reset(mask)
        for buf in (self.actions, self.prev_actions, self.prev_prev_actions, self.stance_time):
            buf.masked_fill_(m1, 0.0)
        self.q_des.copy_(torch.where(m1, self.q_nom.expand(n, NUM_JOINTS), self.q_des))
        self.prev_q_des.copy_(torch.where(m1, self.q_nom.expand(n, NUM_JOINTS), self.prev_q_des))
        self.episode_length_buf.masked_fill_(mask, 0)
        self.episode_start_buf.masked_fill_(mask, 0)
        self.forward_travel.masked_fill_(mask, 0.0)
        self.start_pos_w.copy_(torch.where(m1, pos, self.start_pos_w))
        self._refresh_state()

    def randomize_episode_phase(self) -> None:
        """Desynchronise the episodes in flight: every env's episode clock jumps to a uniform step in
        ``[0, max_episode_length)``, so time-outs (and curriculum updates) are spread over the next episode
        length instead of all coming at once. Each env's current episode is then judged by the curriculum
        on the steps it actually lasts (``episode_start_buf``). In place (CUDA-graph safe); used at the
        start of a run (``train.init_at_random_ep_len``) and on resume, which start every env together."""
        phase = torch.randint(0, int(self.max_episode_length), (self.num_envs,), device=self.device)
        self.episode_length_buf.copy_(phase)
        self.episode_start_buf.copy_(phase)

    def save_state(self) -> EnvState:
        """An in-memory copy of the training state (simulator, friction draws, every buffer, last observation)
        for :meth:`load_state`; see :mod:`deltaloco.envs.env_state`."""
        return save_state(self)

    def load_state(self, state: EnvState) -> None:
        """Restore a :meth:`save_state` copy in place (CUDA-graph safe); the env must be in training mode."""
        load_state(self, state)

    # --- observations --------------------------------------------------------------------------------

    def _compute_observations(self) -> TensorDict:
        """Write both observation groups into :attr:`_obs` (in place) and return it."""
        with self._part("elevation_map"):
            self._sample_maps()
        with self._part("observations"):
            self._write_proprioception()
        return self._obs

    def _sample_maps(self) -> None:
        """Both elevation maps into the map columns of the observation buffers (clean: critic, noisy: policy)."""
        policy, critic = self._obs["policy"], self._obs["critic"]
        if self.fused_map is not None:
            self.fused_map.sample(
                self.base_pos_w, self.base_quat_w, clean_out=critic, noisy_out=policy, col=PROPRIO_DIM
            )
            return
        height, n = self.terrain.height, self.num_envs
        clean, _, heights = self.map_sampler.sample(height, self.base_pos_w, self.base_quat_w)
        noisy = sample_noisy_map(self.map_sampler, self.map_noise, height, self.base_pos_w, self.base_quat_w)
        critic[:, PROPRIO_DIM:].copy_(clean.reshape(n, -1))
        policy[:, PROPRIO_DIM:].copy_(noisy.reshape(n, -1))
        self.map_heights_clean.copy_(heights)

    def _write_proprioception(self) -> None:
        """The 48 proprioceptive values: clean into the critic's columns, with the actor's noise into the policy's."""
        p = proprioception(
            projected_gravity=self.projected_gravity,
            base_ang_vel_b=self.base_ang_vel_b,
            base_lin_vel_b=self.base_lin_vel_b,
            joint_pos=self.joint_pos,
            q_nom=self.q_nom,
            joint_vel=self.joint_vel,
            prev_q_des=self.q_des,
            command=self.commands,
        )
        self._obs["policy"][:, :PROPRIO_DIM].copy_(self.proprio_noise(p))
        self._obs["critic"][:, :PROPRIO_DIM].copy_(p)

    # --- evaluation ----------------------------------------------------------------------------------

    def set_eval_mode(
        self, enabled: bool, *, tiles: torch.Tensor | None = None, distance: float = SUCCESS_DISTANCE
    ) -> None:
        """Evaluation: commands from ``eval_commands``, each env held on ``tiles (N,)`` (no curriculum);
        ``success_buf`` = no failure and ``forward_travel >= distance`` [m]. ``enabled=False`` restores
        training. Resets every env."""
        if enabled:
            if tiles is None or tiles.shape != (self.num_envs,):
                raise ValueError(f"eval mode needs tiles of shape ({self.num_envs},) with tile indices")
            self.command_sampler.set_ranges(**self.eval_commands)
            # copied into fixed buffers: the evaluation step's CUDA graph reads their addresses
            self._eval_tiles.copy_(tiles.to(self.device, torch.long))
            self._eval_distance.fill_(float(distance))
            self._fixed_tiles = self._eval_tiles
            self.eval_distance = float(distance)
        else:
            self.command_sampler.set_ranges(**self.train_commands)
            self._fixed_tiles = None
        self._reset_envs(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        self._compute_observations()


def evaluate_stage10(
    env: LocomotionEnv,
    policy: Any,
    *,
    stage: int = 10,
    distance: float = SUCCESS_DISTANCE,
    episodes_per_type: int | None = None,
) -> dict[str, float]:
    """The paper's stage-10 protocol: per training terrain type, the success rate of one episode per env.

    Env ``i`` is held on a ``stage`` tile of type ``i % K`` (the middle one of the type's tiles at that
    stage, ``count // 2``: with the ``stage_columns`` grid and 3 or more tiles per type, the robot's turn
    keeps it on its type's tiles) with the evaluation commands; an episode
    succeeds when it ends without a failure and with ``forward_travel >= distance`` [m] (4.0 s horizon).
    ``policy(obs: TensorDict) -> actions (N, 12)`` is called deterministically under inference mode.
    Every env runs exactly its first episode; with fewer envs than types (N < K, a CPU run) the types
    are covered in ``ceil(K / N)`` rounds (round ``r``: env ``i`` on type ``(i + r N) % K``), so every
    type gets a rate. The env is switched back to training mode (and reset) at the end.
    ``episodes_per_type`` caps the envs used per type (None: all, ``N // K`` or more).
    """
    k = len(env.terrain_map.type_names)
    n, d = env.num_envs, env.device
    lookup = env.tile_lookup
    if not 0 <= stage < lookup.shape[1] or bool((lookup[:, stage, 0] < 0).any()):
        raise ValueError(
            f"the terrain has no tile at stage {stage} for every type; valid stages: grid.stages"
        )
    middle = lookup[torch.arange(k, device=d), stage, env.tile_count[:, stage] // 2]
    idx = torch.arange(n, device=d)
    successes = torch.zeros(k, device=d)
    episodes = torch.zeros(k, device=d)
    try:
        for r in range(-(-k // n) if n < k else 1):  # rounds, not envs (1 unless N < K)
            g = idx + r * n  # global episode index: type g % K, its (g // K)-th episode on that type
            types = g % k
            env.set_eval_mode(True, tiles=middle[types], distance=distance)
            finished = torch.zeros(n, dtype=torch.bool, device=d)
            result = torch.zeros(n, dtype=torch.bool, device=d)
            obs = env.get_observations()
            with torch.inference_mode():
                for _ in range(env.max_episode_length):  # policy steps, not envs
                    obs, _, done, _ = env.step(policy(obs))
                    first = done & ~finished
                    result |= first & env.success_buf
                    finished |= done
            sel = g < max(k, n)  # the last round's wrapped-around envs would repeat a type
            if episodes_per_type is not None:
                sel &= (g // k) < int(episodes_per_type)
            successes.index_add_(0, types[sel], result[sel].float())
            episodes.index_add_(0, types[sel], torch.ones_like(types[sel], dtype=torch.float))
    finally:
        env.set_eval_mode(False)
    rates = (successes / episodes).tolist()  # NaN where a type had no episode (episodes_per_type=0)
    return dict(zip(env.terrain_map.type_names, rates))


class Stage10Evaluator:
    """``train.evaluator`` target (Hydra ``_partial_``): ``evaluator(policy=..., iteration=...)`` ->
    ``{terrain type: success rate}`` on the training env, using ``cfg.env.eval_stage`` and ``eval_distance``."""

    def __init__(self, *, cfg: Any, env: LocomotionEnv, device: str | None = None) -> None:
        self.env = env
        self.stage = int(cfg.env.eval_stage)
        self.distance = float(cfg.env.eval_distance)

    def __call__(self, *, policy: Any, iteration: int | None = None) -> dict[str, float]:
        # The evaluation takes the env over; training continues exactly where it stopped (the episodes in
        # flight, and the observation rsl-rl holds, stay valid).
        state = self.env.save_state()
        try:
            return evaluate_stage10(self.env, policy, stage=self.stage, distance=self.distance)
        finally:
            self.env.load_state(state)
