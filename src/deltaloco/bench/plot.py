"""``python -m deltaloco.bench plot [--dir results/bench]``: PNGs of the benchmark JSONs in ``--dir``.

Reads ``encoders.json`` (``python -m deltaloco.bench encoders``) and ``env.json`` (``... env``) where
present and writes ``encoders.png`` (forward+backward samples/s per encoder vs map cells, log scale) and
``env.png`` (env-steps/s vs number of envs per card, map and mode, with the physics-only rates and the
targets of issue 42). The card and commit in each title come from the JSON rows, not from this
machine; rows without a measurement (an ``error``) are left out of the curves.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from deltaloco.obs_layout import MapSpec
from deltaloco.plotting import pyplot, save

ENV_TARGETS = {4096: 300_000, 8192: 500_000}  # env-steps/s at that many envs (issue 42, one H100 or H200)


def _cells(map_tag: str) -> int:
    return MapSpec.parse(map_tag).cells


def _provenance(rows: list[dict], device_key: str) -> str:
    devices = sorted({str(r.get(device_key)) for r in rows})
    commits = sorted({str(r.get("commit")) for r in rows})
    return f"{', '.join(devices)} | commit {', '.join(commits)}"


def _finish(fig: Any, ax: Any, path: Path) -> Path:
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path, dpi=120)


def plot_encoders(rows: list[dict], out: Path) -> Path:
    """samples/s vs map cells, one line per encoder (and variant, where the rows have several)."""
    fig, ax = pyplot().subplots(figsize=(7, 4.5))
    variants = list(dict.fromkeys(r.get("variant", "reference") for r in rows))
    encoders = sorted({r["encoder"] for r in rows})
    styles = ("-", "--", ":", "-.")
    for e, name in enumerate(encoders):
        for v, variant in enumerate(variants):
            pts = sorted(
                (_cells(r["map"]), r["samples_per_s"])
                for r in rows
                if r["encoder"] == name and r.get("variant", "reference") == variant and r["samples_per_s"]
            )
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", color=f"C{e % 10}",
                        ls=styles[v % len(styles)], label=name if len(variants) == 1 else f"{name} {variant}")  # fmt: skip
    maps = sorted({r["map"] for r in rows}, key=_cells)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([_cells(m) for m in maps], maps)
    ax.minorticks_off()
    ax.set_xlabel("elevation map (rows x cols)")
    ax.set_ylabel("forward + backward samples/s")
    batch = sorted({r.get("batch") for r in rows})
    ax.set_title(f"Encoder throughput, batch {batch[0] if len(batch) == 1 else batch}\n"
                 f"{_provenance(rows, 'device')}", fontsize=10)  # fmt: skip
    return _finish(fig, ax, out / "encoders.png")


def plot_env(rows: list[dict], out: Path, device_names: str | None = None) -> Path:
    """env-steps/s vs num_envs, one line per (card, map, mode, overrides, actions); ``physics-only`` rows and
    the eager physics of ``off`` rows dashed; the issue-42 targets (300k at 4096, 500k at 8192 envs) as
    crosses."""
    fig, ax = pyplot().subplots(figsize=(7.5, 5))
    cards = sorted({str(r.get("card", r.get("device"))) for r in rows})

    def key_of(r: dict) -> tuple[str, str, str, str]:
        actions = r.get("actions", "random")
        return (
            str(r.get("card", r.get("device"))),
            r["map"],
            r["cuda_graph"],
            " ".join([*r.get("overrides", []), *([] if actions == "random" else [f"[{actions}]"])]),
        )

    for key in sorted({key_of(r) for r in rows}):
        pts = sorted(((r["num_envs"], i, r) for i, r in enumerate(rows) if key_of(r) == key))
        pts = [(n, r) for n, _, r in pts if r.get("env_steps_per_s")]
        if not pts:
            continue
        card, extra = (f"{key[0]} " if len(cards) > 1 else ""), (f" {key[3]}" if key[3] else "")
        dashed = key[2] == "physics-only"
        line = ax.plot([n for n, _ in pts], [r["env_steps_per_s"] for _, r in pts], marker="o",
                       ls="--" if dashed else "-", label=f"{card}{key[1]} {key[2]}{extra}")  # fmt: skip
        phys = [(n, r["physics_steps_per_s"]) for n, r in pts if r.get("physics_steps_per_s")]
        if phys:
            ax.plot([n for n, _ in phys], [v for _, v in phys], ls=":", marker=".",
                    color=line[0].get_color(), label=f"{card}{key[1]} physics eager{extra}")  # fmt: skip
    targets = sorted(ENV_TARGETS.items())
    ax.plot(
        [n for n, _ in targets], [v for _, v in targets], "kx", ms=9, ls="none", label="targets (issue 42)"
    )
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("parallel envs")
    ax.set_ylabel("env-steps/s (policy steps, 4 substeps each)")
    names = device_names or ", ".join(cards)
    ax.set_title(f"Environment throughput\n{names} | commit "
                 f"{', '.join(sorted({str(r.get('commit')) for r in rows}))}", fontsize=10)  # fmt: skip
    return _finish(fig, ax, out / "env.png")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m deltaloco.bench plot", description=__doc__)
    ap.add_argument("--dir", default="results/bench", help="folder with encoders.json / env.json")
    ap.add_argument("--env-card", default=None, help="card name for env.png (env.json stores only 'cuda')")
    args = ap.parse_args(list(argv) if argv is not None else None)
    folder = Path(args.dir)
    if not folder.is_dir():
        raise SystemExit(f"--dir {folder} does not exist")
    written = []
    if (folder / "encoders.json").exists():
        written.append(plot_encoders(json.loads((folder / "encoders.json").read_text()), folder))
    if (folder / "env.json").exists():
        rows = json.loads((folder / "env.json").read_text())
        written.append(plot_env(rows, folder, args.env_card))
    if not written:
        raise SystemExit(f"no encoders.json or env.json in {folder}")
    for p in written:
        print(f"[bench plot] wrote {p}")


if __name__ == "__main__":
    main()
