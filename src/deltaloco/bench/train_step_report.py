"""``train_step.{md,json,png}`` of ``python -m deltaloco.bench train-step`` (rows from :mod:`.train_step`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

TITLES = {
    "encoder": "Encoder forward + backward [samples/s]",
    "minibatch": "One PPO mini-batch update [ms]",
    "update": "Whole PPO update() [s]",
    "iteration": "Training iteration, collect + learn [s]",
}


def _keys(rows: Sequence[dict], part: str) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r["encoder"], r["map"]) for r in rows if r["part"] == part))


def _variants(rows: Sequence[dict], meta: dict) -> list[str]:
    return list(dict.fromkeys([*meta.get("variants", {}), *(r["variant"] for r in rows)]))


def _value(row: dict, part: str) -> float | None:
    if part == "encoder":
        return row.get("samples_per_s")
    if part == "minibatch":
        return None if row.get("seconds") is None else 1e3 * row["seconds"]
    return row.get("seconds")


def _speedup(row: dict, ref: dict | None, part: str) -> float | None:
    """How many times faster than the reference cell (same part, encoder and map)."""
    a, b = _value(row, part), None if ref is None else _value(ref, part)
    if not a or not b:
        return None
    return a / b if part == "encoder" else b / a


def _footnote(row: dict, text: str, notes: list[str]) -> str:
    """`` [k]``: the number of the footnote ``variant, encoder map: text`` in ``notes`` (added if new)."""
    note = f"{row['variant']}, {row['encoder']} {row['map']}: {text}"
    if note not in notes:
        notes.append(note)
    return f" [{notes.index(note) + 1}]"


def _text(row: dict | None, ref: dict | None, part: str, notes: list[str]) -> str:
    if row is None:
        return ""
    for key, mark in (("error", "error"), ("skipped", "n/a")):
        if row.get(key):
            return mark + _footnote(row, row[key], notes)
    value = _value(row, part)
    if value is None:
        return ""
    if part == "encoder":
        text = f"{value:,.0f}"
    elif part == "iteration":
        text = f"{row['collect_s']:.2f} + {row['learn_s']:.2f} = {value:.2f}"
    elif part == "minibatch":
        text = f"{value:.1f}"
    else:
        text = f"{value:.2f}"
    speed = _speedup(row, ref, part)
    if speed is not None and row is not ref:
        text += f" ({speed:.2f}x)"
    if row.get("same_as"):
        text += f" = {row['same_as']}"
    if row.get("note"):  # a measured value with a caveat (e.g. compiled while timed)
        text += _footnote(row, row["note"], notes)
    return text


def render_markdown(rows: Sequence[dict], meta: dict) -> str:
    variants = _variants(rows, meta)
    ref = variants[0] if variants else ""
    runs = meta.get("runs") or [meta]
    several = len(runs) > 1
    lines = ["# Training-step benchmark", ""]
    for i, run in enumerate(runs):
        tag = f"run {i}: " if several else ""
        lines += [
            f"- {tag}card: {run.get('card')} (`{run.get('device')}`); commit: {run.get('commit')}; "
            f"date: {run.get('date')}",
            f"- {tag}command: `{run.get('command')}`",
        ]
    lines += [
        f"- sizes: encoder and mini-batch parts {meta.get('batch'):,} samples; update and iteration "
        f"{meta.get('envs')} envs x {meta.get('steps')} steps (the config's epochs x mini-batches)",
        "- timing: warm-up excluded (compilation, CUDA-graph recording), device-synchronised, median of repeats;"
        f" (Nx) = N times as fast as `{ref}` in the same row, both measured in one run",
        "",
        "| variant | overrides |",
        "|---|---|",
    ]
    for label, v in meta.get("variants", {}).items():
        scope = [*(v.get("encoders") or []), *(v.get("maps") or [])]
        only = f" (only {', '.join(scope)})" if scope else ""
        lines.append(f"| {label} | {' '.join(f'`{o}`' for o in v['overrides']) or 'the defaults'}{only} |")
    notes: list[str] = []
    for part, title in TITLES.items():
        keys = _keys(rows, part)
        if not keys:
            continue
        cells = {(r["encoder"], r["map"], r["variant"]): r for r in rows if r["part"] == part}
        run_col = " run |" if several else ""
        lines += ["", f"## {title}", "", "| encoder | map |" + run_col + " " + " | ".join(variants) + " |"]
        lines.append("|---|---|" + ("---|" if several else "") + "---:|" * len(variants))
        for enc, m in keys:
            row_cells = [cells.get((enc, m, v)) for v in variants]
            base = cells.get((enc, m, ref))
            texts = [_text(c, base, part, notes) for c in row_cells]
            run = next((str(c.get("run", 0)) for c in row_cells if c), "")
            lines.append(
                f"| {enc} | {m} |" + (f" {run} |" if several else "") + " " + " | ".join(texts) + " |"
            )
        sizes = {
            (r.get("batch"), r.get("envs"), r.get("epochs"), r.get("mini_batches")) for r in cells.values()
        }
        if part == "minibatch":
            batch = sorted({s[0] for s in sizes if s[0]})
            lines += [
                "",
                f"Per mini-batch of {', '.join(f'{b:,}' for b in batch)} samples: one epoch of `update()` over its mini-batches.",
            ]
        if part == "update":
            got = sorted({f"{s[2]} epochs x {s[3]} mini-batches" for s in sizes if s[2]})
            lines += ["", f"{', '.join(got)}."]
    profile = [r for r in rows if r["part"] == "profile"]
    if profile:
        lines += [
            "",
            "## Per mini-batch of one update (profile)",
            "",
            "aten ops and allocations (count, MB) in the phases gather / model (forward, losses, backward, clipping)"
            " / optimizer; host syncs by the source that asked for them; CUDA kernels and synchronisations from "
            "torch.profiler over one epoch (CUDA only). Compiled variants have no aten counts (their kernels are not aten ops).",
            "",
            "| encoder | map | variant | encoder calls | ops | allocations | MB | syncs | CUDA kernels | CUDA syncs |",
            "|---|---|---|---:|---|---|---|---|---:|---:|",
        ]
        for r in profile:
            if r.get("error") or r.get("skipped"):
                lines.append(
                    f"| {r['encoder']} | {r['map']} | {r['variant']} | {r.get('error') or r.get('skipped')} ||||||"
                )
                continue

            def three(d: dict | None, fmt: str) -> str:
                return (
                    "" if not d else " / ".join(format(d[p], fmt) for p in ("gather", "model", "optimizer"))
                )

            syncs = ", ".join(f"{k} {v:g}" for k, v in (r.get("syncs") or {}).items()) if "syncs" in r else ""
            calls = "" if r.get("encoder_calls") is None else f"{r['encoder_calls']:g}"
            kernels = "" if r.get("cuda_kernels") is None else f"{r['cuda_kernels']:,.0f}"
            csyncs = "" if r.get("cuda_syncs") is None else f"{r['cuda_syncs']:g}"
            lines.append(
                f"| {r['encoder']} | {r['map']} | {r['variant']} | {calls} | {three(r.get('ops'), '.0f')} | "
                f"{three(r.get('allocations'), '.0f')} | {three(r.get('alloc_mb'), '.1f')} | {syncs} | {kernels} | {csyncs} |"
            )
    if notes:
        lines += ["", *[f"[{i + 1}] {n}" for i, n in enumerate(notes)]]
    return "\n".join(lines) + "\n"


def plot(rows: Sequence[dict], meta: dict, path: Path) -> Path:
    """One panel per timed part: grouped bars (encoder x map) per variant."""
    from deltaloco.plotting import pyplot, save

    plt = pyplot()

    parts = [p for p in TITLES if any(r["part"] == p and _value(r, p) for r in rows)]
    variants = _variants(rows, meta)
    # one colour per variant across the panels; a panel's legend names only the variants it draws
    colours = dict(zip(variants, plt.get_cmap("tab20" if len(variants) > 10 else "tab10").colors))
    fig, axes = plt.subplots(1, max(1, len(parts)), figsize=(4.5 * max(1, len(parts)), 4.2), squeeze=False)
    for ax, part in zip(axes[0], parts):
        keys = _keys(rows, part)
        cells = {(r["encoder"], r["map"], r["variant"]): r for r in rows if r["part"] == part}
        width = 0.8 / max(1, len(variants))
        for i, v in enumerate(variants):
            xs, ys = [], []
            for k, (enc, m) in enumerate(keys):
                value = _value(cells.get((enc, m, v), {}), part)
                if value:
                    xs.append(k + (i - (len(variants) - 1) / 2) * width)
                    ys.append(value)
            if ys:
                ax.bar(xs, ys, width=width, label=v, color=colours[v])
        ax.set_xticks(range(len(keys)), [f"{e}\n{m}" for e, m in keys], fontsize=7, rotation=45, ha="right")
        ax.set_yscale("log")
        ax.set_title(TITLES[part], fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    runs = meta.get("runs") or [meta]
    cards = ", ".join(sorted({str(r.get("card")) for r in runs}))
    commits = ", ".join(sorted({str(r.get("commit"))[:10] for r in runs}))
    dates = ", ".join(sorted({str(r.get("date")) for r in runs}))
    fig.suptitle(f"{cards} | commit {commits} | {dates}", fontsize=9)
    fig.tight_layout()
    return save(fig, path, dpi=110)


RUN_KEYS = ("command", "card", "device", "commit", "date")


def merge_rows(earlier: Sequence[dict], rows: Sequence[dict], meta: dict | None) -> tuple[list[dict], dict]:
    """This run's rows (``meta`` None: no run of its own) and, from ``earlier`` ``train_step.json``
    contents in order, the rows of every part x encoder x map that nothing before measured (so no table
    row mixes two runs). Each row gets ``run``: its index in the returned meta's ``runs``. A variant label
    that an earlier file defines with other overrides than a later one is renamed ``<label>-run<i>`` in
    the earlier file's rows (``i``: its first run's index), so a column never holds two definitions."""
    runs = [] if meta is None else [{k: meta.get(k) for k in RUN_KEYS}]
    variants = {} if meta is None else dict(meta.get("variants", {}))
    out = [{**r, "run": 0} for r in rows]
    taken = {(r["part"], r["encoder"], r["map"]) for r in rows}
    for data in earlier:
        old_meta, old_rows = data["meta"], data["rows"]
        if meta is None:
            meta = {k: v for k, v in old_meta.items() if k != "runs"}
        old_runs = old_meta.get("runs") or [{k: old_meta.get(k) for k in RUN_KEYS}]
        index = {}
        for i, run in enumerate(old_runs):
            if run not in runs:
                runs.append(run)
            index[i] = runs.index(run)
        # a label an earlier file defines otherwise (other overrides or scope) is renamed for its rows
        rename = {}
        for label, v in old_meta.get("variants", {}).items():
            if label in variants and variants[label] != v:
                j = min(index.values())
                while f"{label}-run{j}" in variants:
                    j += 1
                rename[label] = f"{label}-run{j}"
            variants.setdefault(rename.get(label, label), v)
        for r in old_rows:
            if (r["part"], r["encoder"], r["map"]) not in taken:
                out.append(
                    {**r, "variant": rename.get(r["variant"], r["variant"]), "run": index[r.get("run", 0)]}
                )
        taken |= {(r["part"], r["encoder"], r["map"]) for r in old_rows}
    return out, {**(meta or {}), "variants": variants, "runs": runs}


def write_outputs(rows: Sequence[dict], meta: dict[str, Any], out: Path, *, png: bool = True) -> None:
    """(Re)write ``train_step.md`` and ``.json`` in ``out``, and with ``png`` the plot."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "train_step.json").write_text(json.dumps({"meta": meta, "rows": list(rows)}, indent=1) + "\n")
    (out / "train_step.md").write_text(render_markdown(rows, meta))
    if png:
        plot(rows, meta, out / "train_step.png")
