"""The measured parts of ``python -m deltaloco.bench train-step``: the algorithm built as rsl-rl's runner
builds it, its storage filled with plausible observations, and each part timed (encoder, minibatch,
update, profile, iteration)."""

from __future__ import annotations

import contextlib
import gc
import io
import math
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from deltaloco.bench.train_step_variants import Variant, variant_config
from deltaloco.obs_layout import MapSpec

# ---------------------------------------------------------------- building and filling the algorithm


@dataclass(frozen=True)
class RolloutShape:
    """What rsl-rl's ``construct_algorithm`` reads from the env: the storage's env count and action size."""

    num_envs: int
    num_actions: int = 12


def build_algorithm(cfg: DictConfig, *, num_envs: int, steps: int, device: str):
    """rsl-rl's ``construct_algorithm`` (as ``OnPolicyRunner`` calls it) with the run config of ``cfg``,
    storage ``steps`` x ``num_envs``; not yet compiled (see :func:`compile_for`)."""
    from rsl_rl.utils import resolve_callable

    from deltaloco.train import rsl_rl_config

    run = rsl_rl_config(cfg)
    run["num_steps_per_env"] = int(steps)
    run["multi_gpu"] = None
    obs = observations(MapSpec.from_config(cfg.map), num_envs, torch.Generator().manual_seed(0), device)
    alg_class = resolve_callable(run["algorithm"]["class_name"])
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints both models
        return alg_class.construct_algorithm(obs, RolloutShape(num_envs), run, device)


def compile_for(alg: Any, cfg: DictConfig, backend: str) -> None:
    """``train.compile`` / ``train.compile_scope`` as :class:`~deltaloco.rl.runner.DeltaRunner` applies them."""
    from deltaloco.models.terrain_model import compile_models

    mode = cfg.train.get("compile")
    if mode is not None:
        compile_models(
            alg.actor,
            alg.critic,
            mode=mode,
            scope=cfg.train.get("compile_scope") or "encoder",
            backend=backend,
        )


def observations(spec: MapSpec, n: int, gen: torch.Generator, device: str) -> Any:
    """``{"policy", "critic"}`` of ``n`` plausible robots: proprioception in the documented layout
    (gravity near -z, velocities, joint offsets, commands) and elevation maps ``(x, y, z)`` [m] of the
    base-frame grid over terrain of hills, a step and a tilt, the base 0.30-0.45 m above it; ``policy``
    adds noise (0.05 on proprioception, 0.02 m on heights)."""
    from tensordict import TensorDict

    def u(lo: float, hi: float, *shape: int) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(*shape, generator=gen)

    r = lambda *shape: torch.randn(*shape, generator=gen)  # noqa: E731
    gravity = torch.tensor([0.0, 0.0, -1.0]) + 0.05 * r(n, 3)
    command = torch.stack([u(-1.0, 1.0, n), u(-0.5, 0.5, n), u(-1.0, 1.0, n)], dim=-1)
    proprio = torch.cat(
        [gravity, 0.3 * r(n, 3), 0.3 * r(n, 3), 0.2 * r(n, 12), 1.5 * r(n, 12), 0.2 * r(n, 12), command], -1
    )
    xs = torch.linspace(-spec.length_x / 2, spec.length_x / 2, spec.rows)
    ys = torch.linspace(-spec.length_y / 2, spec.length_y / 2, spec.cols)
    gx, gy = (g.expand(n, -1, -1) for g in torch.meshgrid(xs, ys, indexing="ij"))
    k = lambda: u(1.0, 6.0, n, 1, 1)  # noqa: E731 - wave numbers [1/m]
    hills = (
        u(0.0, 0.1, n, 1, 1)
        * torch.sin(k() * gx + u(0, 6.3, n, 1, 1))
        * torch.cos(k() * gy + u(0, 6.3, n, 1, 1))
    )
    step = u(-0.15, 0.15, n, 1, 1) * (gx > u(-0.8, 0.8, n, 1, 1)).float()
    tilt = u(-0.1, 0.1, n, 1, 1) * gx + u(-0.1, 0.1, n, 1, 1) * gy
    z = -u(0.30, 0.45, n, 1, 1) + hills + step + tilt + 0.01 * r(n, spec.rows, spec.cols)
    clean = torch.stack([gx, gy, z], dim=-1).reshape(n, -1)
    noisy = torch.stack([gx, gy, z + 0.02 * r(n, spec.rows, spec.cols)], dim=-1).reshape(n, -1)
    critic = torch.cat([proprio, clean], -1)
    policy = torch.cat([proprio + 0.05 * r(n, proprio.shape[1]), noisy], -1)
    return TensorDict({"policy": policy, "critic": critic}, batch_size=[n]).to(device)


def fill(alg: Any, spec: MapSpec, seed: int = 0) -> None:
    """One rollout through the algorithm's own ``act`` / ``process_env_step`` and ``compute_returns``
    (under inference mode, as rsl-rl's runner does): rewards ~ N(0.1, 0.3), an episode end every ~400 steps."""
    gen = torch.Generator().manual_seed(seed)
    s = alg.storage
    n, device = s.num_envs, s.device
    with torch.inference_mode():
        obs = observations(spec, n, gen, device)
        for _ in range(s.num_transitions_per_env):
            alg.act(obs)
            obs = observations(spec, n, gen, device)
            rewards = (0.1 + 0.3 * torch.randn(n, generator=gen)).to(device)
            dones = (torch.rand(n, generator=gen) < 1 / 400).float().to(device)
            alg.process_env_step(obs, rewards, dones, {"time_outs": torch.zeros(n, device=device)})
        alg.compute_returns(obs)


# ---------------------------------------------------------------- timing


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def timed(fn: Callable[[], Any], *, device: str, warmup: int, repeats: int) -> list[float]:
    """Seconds of each of ``repeats`` calls after ``warmup`` untimed ones, each bracketed by device syncs."""
    for _ in range(warmup):
        fn()
    _sync(device)
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        _sync(device)
        out.append(time.perf_counter() - start)
    return out


def encoder_step(alg: Any, batch: int) -> Callable[[], None]:
    """Forward + backward of the actor's encoder on the first ``batch`` stored policy observations."""
    actor = alg.actor
    x = alg.storage.observations[actor.obs_groups[0]].reshape(-1, actor.input_dim)
    if x.shape[0] < batch:
        x = x.repeat(math.ceil(batch / x.shape[0]), 1)
    with torch.no_grad():
        proprio, elevation_map = actor.split(x[:batch].clone())
        proprio = actor.obs_normalizer(proprio)
    # A compiled encoder then gets one graph for every batch size, as it ends up with in training (the
    # rollout, the returns and the mini-batches call it at three sizes); no effect on an eager one.
    torch._dynamo.maybe_mark_dynamic(proprio, 0)
    torch._dynamo.maybe_mark_dynamic(elevation_map, 0)
    encoder = actor.encoder
    device_type = torch.device(alg.device).type

    def step() -> None:
        encoder.zero_grad(set_to_none=True)
        with torch.autocast(device_type=device_type, dtype=torch.bfloat16, enabled=alg.use_mixed_precision):
            out = encoder(proprio, elevation_map)
        out.float().square().mean().backward()

    return step


def update_step(alg: Any, epochs: int) -> Callable[[], None]:
    def step() -> None:
        alg.num_learning_epochs = epochs
        alg.update()

    return step


# ---------------------------------------------------------------- the run


@dataclass
class Settings:
    encoders: list[str]
    maps: list[str]
    variants: list[Variant]
    parts: list[str]
    device: str
    batch: int = 24_576
    envs: int = 4096
    steps: int = 24
    update_encoders: list[str] = field(default_factory=lambda: ["delta"])
    update_maps: list[str] = field(default_factory=lambda: ["26x16"])
    warmup: int = 3
    repeats: int = 10
    update_repeats: int = 3
    iterations: int = 3
    warmup_iterations: int = 2
    backend: str = "inductor"
    max_s: float | None = None
    out: Path = Path("runs/bench")
    argv: list[str] = field(default_factory=list)
    merge: list[Path] = field(default_factory=list)
    measured: dict[str, dict] = field(default_factory=dict)


def _cell(part: str, enc: str, spec: MapSpec, variant: Variant, cfg: DictConfig | None) -> dict[str, Any]:
    return {
        "part": part,
        "encoder": enc,
        "map": spec.tag,
        "variant": variant.label,
        "overrides": list(variant.overrides),
    }


def _encoder_key(cfg: DictConfig, spec: MapSpec) -> str:
    """What the encoder part depends on: two variants with the same key time the same thing."""
    algorithm = cfg.train.runner.algorithm
    keys = (cfg.encoder, spec.tag, cfg.train.get("compile"), cfg.train.get("compile_scope"), cfg.train.matmul_precision,
            algorithm.get("use_mixed_precision", False))  # fmt: skip
    return repr([OmegaConf.to_container(k) if isinstance(k, DictConfig) else k for k in keys])


def _release() -> None:
    gc.collect()
    if torch.cuda.is_available():
        torch.cuda.empty_cache()
    torch._dynamo.reset()


@contextlib.contextmanager
def _precision(cfg: DictConfig):
    before = torch.get_float32_matmul_precision()
    torch.set_float32_matmul_precision(str(cfg.train.matmul_precision))
    try:
        yield
    finally:
        torch.set_float32_matmul_precision(before)


def _error(err: BaseException) -> str:
    return f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"[:300]


def measure_cell(
    st: Settings,
    enc: str,
    spec: MapSpec,
    variant: Variant,
    *,
    emit: Callable[[dict], None],
    left: Callable[[], bool],
) -> None:
    """Every requested model part (encoder, minibatch, update, profile) of one encoder x map x variant."""
    cfg, why = variant_config(enc, spec, st.device, variant)
    parts = [p for p in st.parts if p in ("encoder", "minibatch", "update", "profile")]
    in_update = enc in st.update_encoders and spec.tag in st.update_maps
    if not in_update:
        parts = [p for p in parts if p not in ("update", "profile")]
    if not parts:
        return
    if cfg is None:
        for part in parts:
            emit({**_cell(part, enc, spec, variant, cfg), "skipped": why})
        return
    if not left():
        for part in parts:
            emit({**_cell(part, enc, spec, variant, cfg), "skipped": "time budget (--max-s) spent"})
        return
    steps = st.steps
    envs = st.envs if in_update else max(1, math.ceil(st.batch / steps))
    mini_batches = int(cfg.train.runner.algorithm.num_mini_batches) if in_update else 1
    cfg.train.runner.algorithm.num_mini_batches = mini_batches
    epochs = int(cfg.train.runner.algorithm.num_learning_epochs)
    alg = None
    try:
        with _precision(cfg):
            torch.manual_seed(0)
            alg = build_algorithm(cfg, num_envs=envs, steps=steps, device=st.device)
            fill(alg, spec)  # eager: compiling the inference graphs too is not what is timed here
            mb_samples = steps * max(1, envs // mini_batches)
            compile_for(alg, cfg, st.backend)
            if "encoder" in parts:
                row = _cell("encoder", enc, spec, variant, cfg)
                same = _encoder_key(cfg, spec)
                if same in st.measured:  # e.g. reference and lean run the same encoder
                    kept = ("batch", "seconds", "samples_per_s")
                    row.update({k: v for k, v in st.measured[same].items() if k in kept})
                    row["same_as"] = st.measured[same]["variant"]
                else:
                    _measure(row, encoder_step(alg, st.batch), st, st.warmup, st.repeats,
                             lambda t: {"batch": st.batch, "seconds": t, "samples_per_s": st.batch / t})  # fmt: skip
                    if "error" not in row:
                        st.measured[same] = row
                emit(row)
            if "minibatch" in parts:
                row = _cell("minibatch", enc, spec, variant, cfg)
                per = mini_batches  # one epoch of update(): its mini-batches
                _measure(row, update_step(alg, 1), st, 1, max(3, st.repeats // 2),
                         lambda t: {"batch": mb_samples, "seconds": t / per, "samples_per_s": mb_samples * per / t})  # fmt: skip
                emit(row)
            if "update" in parts:
                row = _cell("update", enc, spec, variant, cfg)
                sizes = {"envs": envs, "steps": steps, "epochs": epochs, "mini_batches": mini_batches}
                _measure(
                    row, update_step(alg, epochs), st, 1, st.update_repeats, lambda t: {**sizes, "seconds": t}
                )
                emit(row)
            if "profile" in parts:
                alg.num_learning_epochs = epochs
                warm = "minibatch" in parts or "update" in parts
                emit(profile_cell(st, alg, cfg, _cell("profile", enc, spec, variant, cfg), warm=warm))
    except Exception as err:  # noqa: BLE001 - e.g. out of memory building the storage
        for part in parts:
            emit({**_cell(part, enc, spec, variant, cfg), "error": _error(err)})
    finally:
        del alg
        _release()


def _measure(
    row: dict,
    step: Callable[[], Any],
    st: Settings,
    warmup: int,
    repeats: int,
    values: Callable[[float], dict],
) -> dict:
    """``row`` updated with ``values(median seconds of step)``, or with the error that stopped it."""
    try:
        row.update(values(statistics.median(timed(step, device=st.device, warmup=warmup, repeats=repeats))))
    except Exception as err:  # noqa: BLE001 - one failing variant must not end the run
        row["error"] = _error(err)
    return row


def profile_cell(st: Settings, alg: Any, cfg: DictConfig, row: dict, *, warm: bool) -> dict:
    """Per mini-batch counts of one update: aten ops, allocations and syncs of an eager model
    (:func:`~deltaloco.bench.update_profile.count_update`), CUDA kernels and syncs on a GPU."""
    from deltaloco.bench.update_profile import count_update, cuda_kernels

    compiled = cfg.train.get("compile") is not None
    try:
        if not warm:
            alg.update()  # steady state: buffers allocated, graphs compiled and recorded
        if not compiled:
            row.update(count_update(alg))
        if st.device.startswith("cuda"):  # one epoch: the profiler's own cost grows with the kernels
            row.update(cuda_kernels(update_step(alg, 1), alg.num_mini_batches))
            alg.num_learning_epochs = int(cfg.train.runner.algorithm.num_learning_epochs)
        elif compiled:
            row["skipped"] = "compiled: its kernels are not aten ops (on CUDA: kernel counts)"
    except Exception as err:  # noqa: BLE001
        row["error"] = _error(err)
    return row


def _graphs_per_iteration(runner: Any) -> list[int]:
    """The number of graphs torch.compile has made so far, now and then at the end of every iteration of
    ``runner`` (its logger's ``log`` wrapped; the list fills while ``runner.learn`` runs)."""
    from torch._dynamo.utils import counters

    graphs = [int(counters["stats"]["unique_graphs"])]
    log = runner.logger.log

    def counted(*args: Any, **kwargs: Any) -> Any:
        graphs.append(int(counters["stats"]["unique_graphs"]))
        return log(*args, **kwargs)

    runner.logger.log = counted
    return graphs


def measure_iterations(
    st: Settings,
    enc: str,
    spec: MapSpec,
    variants: Sequence[Variant],
    *,
    emit: Callable[[dict], None],
    left: Callable[[], bool],
) -> None:
    """Collect and learn seconds of rsl-rl's training loop with the real environment, per variant (one
    environment per map and environment config, reused by the variants that share it)."""
    from deltaloco.rl.runner import DeltaRunner
    from deltaloco.rundir import MetricsTable
    from deltaloco.train import build_env, rsl_rl_config

    envs: dict[str, Any] = {}
    for variant in variants:
        cfg, why = variant_config(enc, spec, st.device, variant)
        row = _cell("iteration", enc, spec, variant, cfg)
        if cfg is None or not left():
            emit({**row, "skipped": why or "time budget (--max-s) spent"})
            continue
        cfg.env.num_envs = st.envs
        cfg.train.runner.num_steps_per_env = st.steps
        cfg.train.evaluator = None
        key = OmegaConf.to_yaml(cfg.env) + OmegaConf.to_yaml(cfg.terrain) + OmegaConf.to_yaml(cfg.map)
        runner = None
        try:
            with _precision(cfg), tempfile.TemporaryDirectory() as tmp:
                torch.manual_seed(0)
                if key not in envs:
                    envs.clear()
                    _release()
                    start = time.perf_counter()
                    envs[key] = build_env(cfg, st.device)
                    print(f"  env of {st.envs} envs built in {time.perf_counter() - start:.0f} s", flush=True)
                metrics = MetricsTable(Path(tmp) / "metrics.csv")
                run_cfg = rsl_rl_config(cfg)
                run_cfg["save_interval"] = 10**9
                with contextlib.redirect_stdout(io.StringIO()):
                    runner = DeltaRunner(
                        envs[key], run_cfg, run_dir=Path(tmp), device=st.device,
                        print_every=10**9, compile_mode=cfg.train.get("compile"),
                        compile_scope=cfg.train.get("compile_scope") or "encoder",
                    )  # fmt: skip
                    runner.open_records(status={}, metrics=metrics)
                    graphs = _graphs_per_iteration(runner)
                    runner.learn(st.warmup_iterations + st.iterations)
                rows = metrics.rows[st.warmup_iterations :]
                # graphs torch.compile made after the warm-up: their compilation is in the timed iterations
                new = graphs[-1] - graphs[st.warmup_iterations]
                if new > 0:
                    row["note"] = (
                        f"torch.compile made {new} graph(s) during the timed iterations (timed with them)"
                    )
                collect = statistics.median(float(r["time_collect_s"]) for r in rows)
                learn = statistics.median(float(r["time_learn_s"]) for r in rows)
                row.update(
                    envs=st.envs,
                    steps=st.steps,
                    iterations=len(rows),
                    collect_s=collect,
                    learn_s=learn,
                    seconds=collect + learn,
                )
        except Exception as err:  # noqa: BLE001
            row["error"] = _error(err)
        finally:
            del runner
            _release()
        emit(row)
