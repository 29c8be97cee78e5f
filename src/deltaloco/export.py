"""``python -m deltaloco.export run=<run dir | checkpoint> [out=DIR] [opset=N] [force=true | stamp=true] [latency=true]``

Exports the deterministic actor of a training run (terrain encoder, obs normaliser and map normalisation
inside) as ``policy.onnx`` and ``policy.pt`` (TorchScript) with two raw inputs, ``proprio (B, 48)`` and
``elevation_map (B, H, W, 3)``, output ``actions (B, 12)`` (action means), dynamic batch axis, and
``policy.json`` (names, shapes, dtypes, joint order, ``q_des = q_nom + action_scale * a``, control rate,
encoder, map, source checkpoint and commit). Both files are checked against the PyTorch actor
(max abs error < 1e-5 on random realistic observations) before anything is written. ``latency=true``
reports batch-1 CPU latency (median / p99) of both and writes ``latency.json``. See docs/export.md.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from deltaloco.cli import run_tool
from deltaloco.config import ENCODER_DISPLAY_KEYS, ENCODER_EXECUTION_KEYS, UsageError
from deltaloco.deploy.onnx_export import DEFAULT_OPSET, INPUT_NAMES, OUTPUT_NAMES, export_onnx
from deltaloco.deploy.parity import DEFAULT_TOLERANCE, ParityReport, check_parity
from deltaloco.deploy.policy import DeployablePolicy
from deltaloco.deploy.torchscript_export import export_torchscript
from deltaloco.obs_layout import JOINT_ORDER, MAP_CHANNELS, NUM_JOINTS, PROPRIO_DIM, PROPRIO_TERMS
from deltaloco.provenance import device_name, git_commit, utc_now
from deltaloco.rundir import Policy, RunDir, load_policy

FILES = ("policy.onnx", "policy.pt", "policy.json")
SIDECAR_VERSION = 1
# policy.json's name and unit of each term of deltaloco.obs_layout.PROPRIO_TERMS (the sidecar's own names).
_SIDECAR_TERMS = {
    "projected_gravity": ("projected_gravity", "1"),
    "base_ang_vel_b": ("base_ang_vel_b", "rad/s"),
    "base_lin_vel_b": ("base_lin_vel_b", "m/s"),
    "joint_pos_rel": ("joint_pos_minus_q_nom", "rad"),
    "joint_vel": ("joint_vel", "rad/s"),
    "prev_q_des_rel": ("prev_q_des_minus_q_nom", "rad"),
    "command": ("command_vx_vy_wz", "m/s, m/s, rad/s"),
}
PROPRIO_LAYOUT = tuple((_SIDECAR_TERMS[name][0], n, _SIDECAR_TERMS[name][1]) for name, n in PROPRIO_TERMS)


@dataclass(frozen=True)
class ExportResult:
    out_dir: Path
    onnx: Path
    torchscript: Path
    sidecar: Path
    parity: ParityReport


def encoder_option(cfg: DictConfig, run_dir: Path | None = None) -> str:
    """Name of the ``conf/encoder`` option the run used: Hydra's recorded choice if the run kept
    ``.hydra/hydra.yaml``, else the option whose composed config equals ``cfg.encoder`` (display keys such as
    ``label`` and execution options such as ``sampler`` aside), else the class name."""
    from deltaloco.analysis.catalog import option_configs

    choice = RunDir(run_dir).hydra_choice("encoder") if run_dir is not None else None
    if choice:
        return choice
    ignored = (*ENCODER_DISPLAY_KEYS, *ENCODER_EXECUTION_KEYS)
    mine = OmegaConf.to_container(cfg.encoder, resolve=True)
    mine = {k: v for k, v in mine.items() if k not in ignored}  # type: ignore[union-attr]
    for option, composed in option_configs().items():
        if {k: v for k, v in composed.items() if k not in ignored} == mine:
            return option
    return str(cfg.encoder._target_).rsplit(".", 1)[-1]


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _training_commit(run_dir: Path) -> str | None:
    try:
        return RunDir(run_dir).status().get("commit")
    except ValueError:  # a status.json that is not JSON says nothing about the commit
        return None


def sidecar(
    source: Policy,
    *,
    encoder: str,
    opset: int,
    torchscript_method: str,
    parity: ParityReport,
) -> dict[str, Any]:
    """The ``policy.json`` content (see docs/export.md for every field)."""
    cfg = source.cfg
    rows, cols = int(cfg.map.rows), int(cfg.map.cols)
    layout, start = [], 0
    for name, size, unit in PROPRIO_LAYOUT:
        layout.append({"name": name, "start": start, "size": size, "unit": unit})
        start += size
    robot = cfg.get("robot") or {}
    return {
        "format_version": SIDECAR_VERSION,
        "inputs": [
            {"name": INPUT_NAMES[0], "shape": ["batch", PROPRIO_DIM], "dtype": "float32", "layout": layout},
            {
                "name": INPUT_NAMES[1],
                "shape": ["batch", rows, cols, MAP_CHANNELS],
                "dtype": "float32",
                "description": "terrain points (x, y, z) [m] in the base frame, un-normalised; row i at "
                "x = -length_x/2 + i*length_x/(rows-1), column j at y = -length_y/2 + j*length_y/(cols-1)",
            },
        ],
        "outputs": [{"name": OUTPUT_NAMES[0], "shape": ["batch", NUM_JOINTS], "dtype": "float32"}],
        "normalisation": "inside the graph: proprio by the trained obs normaliser; map x/1.25, y/0.75, "
        "clamp(z, -0.8, 0.8)/0.6",
        "joint_order": list(JOINT_ORDER),
        "asset_joint_names": list(robot.get("joint_names", [])),
        "action_scale": float(cfg.env.action_scale),
        "action_clip": float(cfg.env.action_clip),
        "q_nom": [float(q) for q in robot.get("q_nom", [])],
        "q_des": "q_des = q_nom + action_scale * clip(actions, -action_clip, action_clip) [rad]",
        "pd_gains": {
            "kp": robot.get("kp"),
            "kd": robot.get("kd"),
            "torque_limit": robot.get("torque_limit"),
        },
        "control_rate_hz": round(1.0 / float(cfg.env.policy_dt), 6),
        "encoder": {"name": encoder, "target": str(cfg.encoder._target_)},
        "map": {
            "rows": rows,
            "cols": cols,
            "length_x": float(cfg.map.length_x),
            "length_y": float(cfg.map.length_y),
            "rows_along": "base x (forward)",
            "cols_along": "base y (left)",
        },
        "onnx_opset": opset,
        "torchscript_method": torchscript_method,
        "parity": parity.as_dict(),
        "source": {
            "run_dir": str(source.run_dir),
            "checkpoint": str(source.checkpoint),
            "iteration": source.iteration,
            "checkpoint_sha256": _sha256(source.checkpoint),
            "training_commit": _training_commit(source.run_dir),
            "export_commit": git_commit(),
        },
        "exported": utc_now(),
    }


def _target_dir(out: Path, *, force: bool, stamp: bool) -> Path:
    if not (out.exists() and any(out.iterdir())):
        return out
    if stamp:
        return out.with_name(f"{out.name}-{time.strftime('%Y%m%dT%H%M%S')}")
    if force:
        return out
    raise FileExistsError(
        f"{out} already holds an export; pass force=true to overwrite it or stamp=true to write a new "
        f"time-stamped folder beside it"
    )


def export_policy(
    path: str | Path,
    *,
    out: str | Path | None = None,
    opset: int = DEFAULT_OPSET,
    force: bool = False,
    stamp: bool = False,
    batch_sizes: Sequence[int] = (1, 16),
    tolerance: float = DEFAULT_TOLERANCE,
) -> ExportResult:
    """Export the run / checkpoint at ``path`` into ``out`` (default ``<run dir>/export``).

    The files are written to a temporary folder, checked for parity, and only then moved into place, so
    a failed export leaves nothing behind.

    Raises:
        FileExistsError: ``out`` holds files and neither ``force`` nor ``stamp`` is set.
        RuntimeError: parity above ``tolerance`` (the message holds the report).
    """
    source = load_policy(path)
    target = _target_dir(
        Path(out) if out is not None else source.run_dir / "export", force=force, stamp=stamp
    )
    actor = source.actor
    policy = DeployablePolicy.from_actor(actor)
    encoder = encoder_option(source.cfg, source.run_dir)
    with tempfile.TemporaryDirectory(prefix="deltaloco-export-") as tmp:
        staging = Path(tmp)
        onnx_path = export_onnx(policy, staging / FILES[0], opset=opset)
        ts_path, method = export_torchscript(policy, staging / FILES[1])
        report = check_parity(
            actor, onnx_path=onnx_path, torchscript_path=ts_path, batch_sizes=batch_sizes, tolerance=tolerance
        )
        if not report.passed:
            raise RuntimeError(
                "exported policy does not match the PyTorch actor:\n" + "\n".join(report.lines())
            )
        meta = sidecar(source, encoder=encoder, opset=opset, torchscript_method=method, parity=report)
        (staging / FILES[2]).write_text(json.dumps(meta, indent=2) + "\n")
        target.mkdir(parents=True, exist_ok=True)
        for name in FILES:
            shutil.copyfile(staging / name, target / name)
    return ExportResult(target, target / FILES[0], target / FILES[1], target / FILES[2], report)


def run_latency(export_dir: Path, *, runs: int, warmup: int, threads: int) -> dict[str, Any]:
    """Batch-1 CPU latency of the export in ``export_dir``; writes and returns ``latency.json``'s content."""
    from deltaloco.deploy.latency import measure_latency

    meta = json.loads((export_dir / FILES[2]).read_text())
    m = meta["map"]
    stats = measure_latency(
        onnx_path=export_dir / FILES[0],
        torchscript_path=export_dir / FILES[1],
        rows=m["rows"],
        cols=m["cols"],
        length_x=m["length_x"],
        length_y=m["length_y"],
        runs=runs,
        warmup=warmup,
        threads=threads,
    )
    result = {
        "batch": 1,
        "encoder": meta["encoder"]["name"],
        "map": f"{m['rows']}x{m['cols']}",
        "backends": stats,
        "device": device_name("cpu"),
        "commit": git_commit(),
        "date": utc_now(),
    }
    (export_dir / "latency.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


def _print_latency(result: Mapping[str, Any]) -> None:
    print(f"CPU latency, batch 1, {result['encoder']} {result['map']} on {result['device']}:")
    for backend, s in result["backends"].items():
        print(
            f"  {backend:12s} median {s['median_ms']:.3f} ms  p99 {s['p99_ms']:.3f} ms  "
            f"(mean {s['mean_ms']:.3f}, {s['runs']} runs, {s['threads']} thread(s))"
        )


PROG = "python -m deltaloco.export"


def _export(cfg: DictConfig) -> None:
    if cfg.force and cfg.stamp:
        raise UsageError("force=true and stamp=true exclude each other; give one")
    run, ckpt = RunDir.locate(cfg.run)
    out = Path(cfg.out) if cfg.out else run.path / "export"
    existing = out.exists() and all((out / f).is_file() for f in FILES)
    if cfg.latency and existing and not (cfg.force or cfg.stamp):
        print(f"[deltaloco.export] {out} already holds an export; timing it as it is (not re-exported)")
        export_dir = out
    else:
        try:
            result = export_policy(cfg.run, out=out, opset=int(cfg.opset), force=cfg.force, stamp=cfg.stamp)
        except FileExistsError as err:
            raise UsageError(str(err)) from None
        export_dir = result.out_dir
        print(f"[deltaloco.export] {ckpt.path} -> {export_dir}")
        for name in FILES:
            print(f"  {export_dir / name}")
        print("parity with the PyTorch actor (random realistic observations):")
        for line in result.parity.lines():
            print(f"  {line}")
    if cfg.latency:
        timing = run_latency(
            export_dir,
            runs=int(cfg.latency_runs),
            warmup=int(cfg.latency_warmup),
            threads=int(cfg.latency_threads),
        )
        _print_latency(timing)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m deltaloco.export run=... [key=value ...]`` (conf/export.yaml)."""
    return run_tool(PROG, "export", _export, argv, doc=__doc__)


if __name__ == "__main__":
    sys.exit(main())
