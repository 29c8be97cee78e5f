"""The VecEnv on the CPU with a tiny terrain (2 envs, stages 1 and 10, 5 cm cells)."""

import pytest
import torch
from env_helpers import small_env

from deltaloco.config import compose
from deltaloco.envs import NonFiniteObservationError, make_env

EPISODE_STEPS = 20


@pytest.fixture(scope="module")
def env():
    return small_env(2, f"env.episode_length_s={EPISODE_STEPS * 0.01}")


def test_observation_sizes_and_groups(env):
    obs = env.get_observations()
    assert set(obs.keys()) == {"policy", "critic"}
    assert obs["policy"].shape == (2, 48 + 26 * 16 * 3) == obs["critic"].shape
    assert not torch.equal(obs["policy"], obs["critic"])  # actor noise on, critic clean


def test_random_actions_time_out_and_reset(env):
    saw_timeout = False
    for k in range(EPISODE_STEPS + 5):
        obs, rew, done, extras = env.step(torch.randn(2, 12))
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()
        assert rew.shape == (2,) and done.dtype == torch.bool
        assert all(key.startswith(("Reward/", "Termination/", "Sim/")) for key in extras["log"])
        if k + 1 == EPISODE_STEPS:
            # nobody failed in 0.2 s of small random actions: every episode times out together
            assert done.all() and torch.equal(extras["time_outs"], done)
            saw_timeout = True
            # reset restores the spawn state of each env's tile (a point drawn within its spawn range)
            t = env.tile_index
            assert torch.allclose(env.base_pos_w[:, :2], env.start_pos_w[:, :2], atol=1e-4)
            assert (
                (env.start_pos_w[:, :2] - env.tile_spawn_xy[t]).abs() <= env.tile_spawn_range[t, :2]
            ).all()
            assert torch.allclose(env.joint_pos, env.q_nom.expand(2, 12), atol=1e-5)
            assert torch.equal(env.episode_length_buf, torch.zeros(2, dtype=torch.long))
            assert torch.equal(env.actions, torch.zeros(2, 12))
    assert saw_timeout


def test_failure_is_not_a_time_out(env):
    # Drop env 0 upside down onto the ground: base contact -> failure, never bootstrapped.
    snap = env.sim.snapshot()
    snap["root_pos"][0, 2] = env.terrain.height(snap["root_pos"][:1, :2])[0] + 0.15
    snap["root_quat"][0] = torch.tensor([1.0, 0.0, 0.0, 0.0])
    env.sim.reset(torch.tensor([True, False]), **snap)
    failed = False
    for _ in range(10):
        _, rew, done, extras = env.step(torch.zeros(2, 12))
        if bool(done[0]):
            failed = True
            assert not bool(extras["time_outs"][0]) and float(rew[0]) < -40.0
            break
    assert failed


def test_flung_body_ends_the_episode_before_its_state_is_observed(env):
    # A solver blow-up, staged: env 0's base moving at 50 m/s. The guard ends the episode as a failure in
    # that step, and the observation returned (what the policy and the normaliser see) is the reset one.
    env.step(torch.zeros(2, 12))
    snap = env.sim.snapshot()
    snap["root_vel"][0] = torch.tensor([50.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    env.sim.reset(torch.tensor([True, False]), **snap)
    obs, _, done, extras = env.step(torch.zeros(2, 12))
    k = env.terminations.names.index("implausible_state")
    assert env.terminations.flags[k].tolist() == [True, False]
    assert bool(done[0]) and not bool(extras["time_outs"][0])
    lin_vel_b = obs["critic"][0, 6:9]  # the clean proprioception: projected gravity, angular, linear velocity
    assert float(lin_vel_b.norm()) < 1.0


def test_nan_observation_raises_named_error(env):
    env.sim.joint_vel[1, 3] = float("nan")
    env._refresh_state()
    env._obs = env._compute_observations()
    with pytest.raises(NonFiniteObservationError, match="env 1, term 'joint_vel'"):
        from deltaloco.envs import check_finite

        check_finite(env._obs, env.num_cells)


def test_nan_reward_raises_named_error_in_the_same_single_sync(env):
    from deltaloco.envs import check_finite
    from deltaloco.envs.sync_guard import count_host_syncs

    obs, rewards = env._obs.apply(torch.zeros_like), torch.zeros(env.num_envs)  # finite
    with count_host_syncs() as syncs:
        check_finite(obs, env.num_cells, rewards)
    assert dict(syncs) == {"Tensor.__bool__": 1}
    rewards[1] = float("inf")
    with pytest.raises(NonFiniteObservationError, match=r"reward is not finite \(NaN/inf\) in env 1; 1 env"):
        check_finite(obs, env.num_cells, rewards)


def _state_tensors(env):
    """Every tensor the env, its managers and its curriculum keep between steps, by dotted name."""
    owners = {
        "env": env,
        "curriculum": env.curriculum,
        "sampler": env.curriculum.sampler,
        "rewards": env.rewards,
        "terminations": env.terminations,
        "commands": env.command_sampler,
        "map_noise": env.map_noise,
    }
    return {
        f"{o}.{k}": v
        for o, obj in owners.items()
        if obj is not None
        for k, v in vars(obj).items()
        if isinstance(v, torch.Tensor)
    } | {f"env._obs.{g}": v for g, v in env._obs.items()}


def test_step_updates_state_in_place(env):
    # The whole-step CUDA graph (env.cuda_graph=step) replays fixed addresses: every state tensor must
    # be updated in place through steps, episode ends and resets, or replays would read stale state.
    before = {k: v.data_ptr() for k, v in _state_tensors(env).items()}
    for _ in range(EPISODE_STEPS + 3):  # crosses a time-out, a curriculum update and a reset
        env.step(torch.randn(2, 12))
    after = {k: v.data_ptr() for k, v in _state_tensors(env).items()}
    assert after == before, sorted(k for k in before if after.get(k) != before[k])


def test_stage10_evaluation_covers_every_type_with_fewer_envs_than_types(env):
    # 2 envs, 8 terrain types -> 4 rounds; every type's stage-10 tile is visited and gets a rate.
    from deltaloco.envs import evaluate_stage10

    k = len(env.terrain_map.type_names)
    stage = env.tile_lookup.shape[1] - 1
    tiles_seen = set()

    def still(obs):
        tiles_seen.update(env.tile_index.tolist())
        return torch.zeros(env.num_envs, 12)

    rates = evaluate_stage10(env, still, stage=stage, distance=3.2)
    assert list(rates) == list(env.terrain_map.type_names) and k > env.num_envs
    # standing still for 0.2 s never travels 3.2 m: a success rate of exactly 0 on every type, no NaN
    assert all(v == 0.0 for v in rates.values())
    middle = env.tile_lookup[torch.arange(k), stage, env.tile_count[:, stage] // 2]  # each type's middle tile
    assert tiles_seen >= set(middle.tolist())
    assert env._fixed_tiles is None  # back in training mode
    capped = evaluate_stage10(env, still, stage=stage, distance=0.0, episodes_per_type=0)
    assert all(v != v for v in capped.values())  # no episode counted: NaN, not a made-up rate


def test_randomized_episode_phase_is_judged_on_the_steps_it_lasts(env, monkeypatch):
    # After randomize_episode_phase every env times out after max - phase steps, and the curriculum
    # gets that elapsed time, not the full horizon (so its success rule stays fair for the cut episode).
    env._reset_envs(torch.ones(2, dtype=torch.bool))
    torch.manual_seed(3)
    env.randomize_episode_phase()
    phase = env.episode_length_buf.clone()
    assert torch.equal(env.episode_start_buf, phase)
    assert bool(((phase >= 0) & (phase < env.max_episode_length)).all())
    seen = []
    original = env.curriculum.end_episodes

    def spy(done, *, episode_time, **kwargs):
        seen.append((done.clone(), episode_time.clone()))
        return original(done, episode_time=episode_time, **kwargs)

    monkeypatch.setattr(env.curriculum, "end_episodes", spy)
    ends = {}
    for k in range(EPISODE_STEPS):
        _, _, done, extras = env.step(torch.zeros(2, 12))
        for i in done.nonzero().flatten().tolist():
            ends.setdefault(i, (k + 1, bool(extras["time_outs"][i]), float(seen[-1][1][i])))
    for i, (steps, timed_out, judged_s) in ends.items():
        if timed_out:
            assert steps == EPISODE_STEPS - int(phase[i])
            assert judged_s == pytest.approx(steps * env.policy_dt)
    assert any(timed_out for _, timed_out, _ in ends.values())
    # a reset episode starts its own clock at 0 again
    assert torch.equal(env.episode_start_buf, torch.zeros(2, dtype=torch.long))


def _rollout(env, actions, seed):
    torch.manual_seed(seed)
    out = []
    for a in actions:
        obs, rew, done, extras = env.step(a)
        out.append((obs["policy"], obs["critic"], rew, done, extras["time_outs"]))
    return out


def test_training_evaluator_restores_the_training_state_exactly(env):
    # The stage-10 evaluation resets every env onto other tiles with other commands and friction draws;
    # afterwards training must continue bit for bit as if it had not run (episodes in flight, rsl-rl's obs).
    from omegaconf import OmegaConf

    from deltaloco.envs.locomotion_env import Stage10Evaluator

    torch.manual_seed(2)
    for _ in range(EPISODE_STEPS // 2):
        env.step(torch.randn(2, 12))
    torch.manual_seed(4)
    env.randomize_episode_phase()
    env.step(torch.randn(2, 12))
    state = env.save_state()
    env.load_state(
        state
    )  # both branches below start with MuJoCo's warm start cleared, as a restore leaves it
    before = {k: v.clone() for k, v in _state_tensors(env).items()}
    ptrs = {k: v.data_ptr() for k, v in _state_tensors(env).items()}
    obs_before, friction_before = env.get_observations(), env.sim.dof_frictionloss().clone()
    actions = [torch.randn(2, 12) for _ in range(EPISODE_STEPS)]  # crosses time-outs and resets
    expected = _rollout(env, actions, seed=7)

    env.load_state(state)
    stage = env.tile_lookup.shape[1] - 1
    cfg = OmegaConf.create({"env": {"eval_stage": stage, "eval_distance": 3.2}})
    seen_tiles = set()

    def still(obs):
        seen_tiles.update(env.tile_index.tolist())
        return torch.zeros(env.num_envs, 12)

    rates = Stage10Evaluator(cfg=cfg, env=env)(policy=still)
    assert set(rates) == set(env.terrain_map.type_names) and env._fixed_tiles is None
    middle = env.tile_lookup[torch.arange(len(rates)), stage, env.tile_count[:, stage] // 2]
    assert seen_tiles >= set(middle.tolist())  # it really moved the envs
    after = _state_tensors(env)
    assert {k: v.data_ptr() for k, v in after.items()} == ptrs  # restored in place (CUDA-graph safe)
    assert [k for k in before if not torch.equal(before[k], after[k])] == []
    assert torch.equal(env.sim.dof_frictionloss(), friction_before)
    for group in ("policy", "critic"):
        assert torch.equal(env.get_observations()[group], obs_before[group])
    got = _rollout(env, actions, seed=7)
    for k, (e, g) in enumerate(zip(expected, got)):
        for name, a, b in zip(("policy obs", "critic obs", "reward", "done", "time_out"), e, g):
            assert torch.equal(a, b), f"step {k}: {name} differs after the evaluation"
    assert any(bool(e[3].any()) for e in expected)  # the compared steps include episode ends


def test_state_cannot_be_loaded_or_saved_in_evaluation_mode(env):
    state = env.save_state()
    env.set_eval_mode(True, tiles=env.tile_lookup[:2, -1, 0])
    try:
        with pytest.raises(RuntimeError, match="evaluation mode"):
            env.load_state(state)
        with pytest.raises(RuntimeError, match="evaluation mode"):
            env.save_state()
    finally:
        env.set_eval_mode(False)
    env.load_state(state)
    assert torch.equal(env.episode_length_buf, state.tensors[("", "episode_length_buf")])


def test_physics_graph_is_bit_identical_to_eager_stepping_on_the_cpu(env):
    # env.cuda_graph=physics (the CPU default) replays warp's recorded launch list of one substep instead
    # of running newton's and mujoco_warp's host code: the same numbers, through contacts, falls, resets.
    assert env.cuda_graph_mode == "physics"
    for _ in range(env.cuda_graph_warmup + 1):
        env.step(torch.zeros(2, 12))
    graph = env.sim.graph
    assert graph is not None  # captured after the warm-up
    state = env.save_state()
    torch.manual_seed(5)
    actions = [3.0 * torch.randn(2, 12) for _ in range(2 * EPISODE_STEPS)]
    env.load_state(state)
    replayed = _rollout(env, actions, seed=9)
    env.sim.graph = None  # eager substeps
    try:
        env.load_state(state)
        eager = _rollout(env, actions, seed=9)
    finally:
        env.sim.graph = graph
    assert sum(int(r[3].sum()) for r in eager) >= 2  # episode ends (and resets) inside the comparison
    for k, (e, g) in enumerate(zip(eager, replayed)):
        for name, a, b in zip(("policy obs", "critic obs", "reward", "done", "time_out"), e, g):
            assert torch.equal(a, b), f"step {k}: {name} differs between the replayed and the eager substep"


def test_whole_step_graph_needs_cuda():
    cfg = compose(["env.cuda_graph=step"])
    with pytest.raises(ValueError, match="'step' needs a cuda device.*'auto', 'off', 'physics'"):
        make_env(cfg, "cpu", num_envs=1)
    with pytest.raises(ValueError, match="env.cuda_graph='graph'; valid: auto, off, physics, step"):
        make_env(compose(["env.cuda_graph=graph"]), "cpu", num_envs=1)


def test_the_step_builds_no_tensor_from_host_data(env, monkeypatch):
    # torch.tensor / torch.as_tensor of Python data on cuda is a host-to-device copy, which a CUDA graph
    # capture (env.cuda_graph=step) refuses ("Cannot copy between CPU and CUDA tensors during CUDA graph
    # capture", H100, ced68d0): the step, episode ends and resets included, must not call them.
    calls = []

    def refuse(name, original):
        def fn(data, *args, **kwargs):
            if isinstance(data, (list, tuple, int, float, bool)):  # host data (warp's own wrapping is not)
                calls.append(name)
                raise AssertionError(f"torch.{name}({data!r}) inside the step")
            return original(data, *args, **kwargs)

        return fn

    env.step(torch.zeros(2, 12))
    monkeypatch.setattr(torch, "tensor", refuse("tensor", torch.tensor))
    monkeypatch.setattr(torch, "as_tensor", refuse("as_tensor", torch.as_tensor))
    for _ in range(EPISODE_STEPS + 2):  # crosses a time-out, the curriculum update and a reset
        env._static_actions.copy_(torch.randn(2, 12))
        env._step_impl()
    assert calls == []


def test_the_step_makes_no_host_sync(env):
    # A host sync inside the step stalls an eager GPU step and breaks the whole-step CUDA graph: counted on
    # the CPU by wrapping every call that syncs on cuda (.item, bool(tensor), nonzero, x[mask], .numpy, ...).
    from deltaloco.envs.sync_guard import count_host_syncs

    with count_host_syncs() as probe:  # the guard itself sees a Python branch and a mask index
        x = torch.arange(3.0)
        _ = bool(x.sum() > 0), x[x > 0]
        # host data onto a device (a blocking copy: on cuda it waits for the stream); not without a device,
        # nor a tensor already on one
        _ = torch.tensor(3, device=x.device), torch.as_tensor([1.0], device=x.device), torch.tensor(3)
        _ = torch.as_tensor(x, device=x.device)
    assert probe == {
        "Tensor.__bool__": 1,
        "Tensor[bool mask]": 1,
        "torch.tensor(device=)": 1,
        "torch.as_tensor(host data, device=)": 1,
    }
    env.step(torch.zeros(2, 12))
    interval, env.nan_check_interval = env.nan_check_interval, 10**9
    try:
        with count_host_syncs() as syncs:
            for _ in range(EPISODE_STEPS + 3):  # crosses time-outs, the curriculum update and resets
                env.step(torch.randn(2, 12))
        assert not syncs, dict(syncs)
        env.nan_check_interval = 1
        with count_host_syncs() as syncs:
            env.step(torch.randn(2, 12))
        assert dict(syncs) == {"Tensor.__bool__": 1}  # the NaN check: one sync for both groups
    finally:
        env.nan_check_interval = interval


def test_step_parts_are_timed_and_counted(env):
    from deltaloco.envs.step_profile import STEP_PARTS, StepCounter, StepTimer

    env.step_timer = StepTimer("cpu")
    try:
        for _ in range(3):
            env.step(torch.randn(2, 12))
        timer = env.step_timer
        assert set(timer.seconds) == set(STEP_PARTS) and all(v > 0 for v in timer.seconds.values())
        assert timer.calls["physics"] == 3 * env.substeps and timer.calls["nan_check"] == 3
        with StepCounter() as counter:
            env.step_timer = counter
            env.step(torch.randn(2, 12))
        # the physics graph replays: one warp launch per substep
        assert counter.warp_launches["physics"] == env.substeps
        assert counter.torch_ops["rewards"] > 0 and counter.torch_ops["physics"] > 0
    finally:
        env.step_timer = None


def test_fused_map_matches_the_torch_reference_in_the_env(env):
    fused = env.fused_map
    assert fused is not None  # the default
    torch.manual_seed(8)
    obs_fused = {k: v.clone() for k, v in env._compute_observations().items()}
    env.fused_map = None
    try:
        torch.manual_seed(8)
        obs_ref = env._compute_observations()
        for group in ("policy", "critic"):
            torch.testing.assert_close(obs_fused[group], obs_ref[group], atol=2e-6, rtol=0)
    finally:
        env.fused_map = fused


def test_failed_step_capture_falls_back_to_the_physics_graph(env, monkeypatch, caplog):
    # cuda_graph=step needs CUDA; the fallback logic is exercised on the CPU with a capture that fails:
    # both solver loops are tried, then the env logs why and runs on with the physics graph.
    attempts = []

    class FailingCapture:
        def __init__(self, graph, pool=None):
            attempts.append(env.sim.solver.mjw_model.opt.graph_conditional)

        def __enter__(self):
            raise RuntimeError("operation not permitted when stream is capturing")

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(torch.cuda, "graph", FailingCapture)
    monkeypatch.setattr(torch.cuda, "CUDAGraph", lambda: object())
    monkeypatch.setattr(torch.cuda, "graph_pool_handle", lambda: None)
    monkeypatch.setattr(torch.cuda, "synchronize", lambda device=None: None)
    # after each failed attempt torch's stream and CUDA generator are put back (a failed capture leaves the
    # generator marked as capturing: every later random op would fail)
    restored = []

    class Generator:
        def clone_state(self):
            return "fresh state"

        def graphsafe_set_state(self, state):
            restored.append(("generator", state))

    monkeypatch.setattr(torch.cuda, "current_stream", lambda device=None: "stream before")
    monkeypatch.setattr(torch.cuda, "set_stream", lambda stream: restored.append(("stream", stream)))
    monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)
    monkeypatch.setattr(torch.cuda, "default_generators", (Generator(),), raising=False)
    graph, mode = env.sim.graph, env.cuda_graph_mode
    env.sim.graph, env.cuda_graph_mode = None, "step"
    env._steps_taken = max(env._steps_taken, env.cuda_graph_warmup)  # past the eager warm-up steps
    try:
        with caplog.at_level("WARNING", logger="deltaloco.envs.locomotion_env"):
            env.step(torch.zeros(2, 12))
        assert attempts == [True, False]
        assert restored == [("stream", "stream before"), ("generator", "fresh state")] * 2
        assert env.cuda_graph_mode == "physics" and env.sim.graph is not None
        assert env.sim.solver.mjw_model.opt.graph_conditional is True
        assert "falling back to 'physics'" in caplog.text and "stream is capturing" in env.graph_fallback
    finally:
        env.sim.graph, env.cuda_graph_mode, env.graph_fallback = graph, mode, None


def test_overflow_of_the_physics_is_logged(env):
    _, _, _, extras = env.step(torch.zeros(2, 12))
    from deltaloco.sim.simulator import OVERFLOW_LOGS

    assert set(OVERFLOW_LOGS) <= set(extras["log"])
    assert float(extras["log"]["Sim/overflow_constraints"]) == 0.0  # standing robots fit njmax


def test_fused_substep_state_matches_the_torch_reference(env):
    # The warp kernel of the per-substep state update against its torch reference, on a state with
    # touchdowns, lift-offs, running stance timers and failure contacts.
    assert env.fused_state  # the default
    for _ in range(3):
        env.step(torch.randn(2, 12))
    g = torch.Generator().manual_seed(4)
    env.foot_contact.copy_(torch.rand(2, 4, generator=g) < 0.5)
    env.undesired_contact.copy_(torch.rand(env.undesired_contact.shape, generator=g) < 0.3)
    env.stance_time.copy_(torch.where(torch.rand(2, 4, generator=g) < 0.5, 0.0, 0.1))
    env.sim.root_lin_vel_w.copy_(torch.randn(2, 3, generator=g))
    env.sim.root_ang_vel_w.copy_(torch.randn(2, 3, generator=g))
    names = ("stance_time", "touchdown", "touchdown_pos_w", "failure_contact", "forward_travel")
    names += ("base_lin_vel_b", "base_ang_vel_b", "projected_gravity")
    start = {k: getattr(env, k).clone() for k in names}
    env.touchdown_pos_w.copy_(torch.randn(2, 4, 3, generator=g))
    start["touchdown_pos_w"] = env.touchdown_pos_w.clone()
    env._substep_state()
    fused = {k: getattr(env, k).clone() for k in names}
    for k in names:
        getattr(env, k).copy_(start[k])
    env._substep_state_torch()
    for k in names:
        torch.testing.assert_close(fused[k], getattr(env, k), atol=1e-6, rtol=0, msg=k)
    assert bool((fused["touchdown"] & ~start["touchdown"]).any()) and bool(fused["failure_contact"].any())
