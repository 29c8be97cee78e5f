"""Table specs and builders: which runs feed which cell, and how each cell is computed.

All builders take a :class:`~deltaloco.analysis.runs.RunSet` and return a
:class:`~deltaloco.analysis.render.Table`. Success rates are computed as fractions and shown in
percent. Which runs fill a table (its arms: encoder x map, and its curriculum) is not decided here but
in ``sweeps/tables/paper.yaml`` and the sweeps it names (:func:`deltaloco.analysis.catalog.table_spec`;
docs/tables.md); the builders compute the paper's columns for whatever arms that gives. An arm the
paper does not report gets "—" in the ``[paper]`` column.
"""

from __future__ import annotations

import importlib
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np
from omegaconf import DictConfig

from deltaloco.analysis import aggregate as agg
from deltaloco.analysis import paper, settings
from deltaloco.analysis.catalog import Arm, TableSpec, encoder_labels, table_spec
from deltaloco.analysis.paper import PaperValue
from deltaloco.analysis.render import Cell, Column, Table
from deltaloco.analysis.runs import EVAL_SR_PREFIX, Run, RunSet, describe_differences
from deltaloco.obs_layout import MapSpec
from deltaloco.terrain.catalog import HELDOUT_SEED_OFFSET

# (value or None, note or None) for one run.
PerRun = Callable[[Run], tuple[float | None, str | None]]
# (encoder label, map tag, a run's config or None) -> encoder FLOPs per forward pass, or None.
FlopsFn = Callable[[str, str, "DictConfig | None"], "float | None"]


# ---------------------------------------------------------------- per-run values


def _suite_rows(run: Run, suite: str, item: str):
    ev = run.latest_evals
    return ev[(ev["suite"] == suite) & (ev["item"] == item)]


def eval_value(run: Run, suites: Sequence[str], item: str, column: str = "success_rate"):
    """Episode-weighted ``column`` of ``item`` from the first suite that has it; for success rates,
    falls back to the last in-training evaluation in metrics.csv (with a note saying so)."""
    for suite in suites:
        rows = _suite_rows(run, suite, item)
        if not rows.empty and rows[column].notna().any():
            return agg.episode_weighted(rows, column), layouts_note(rows) if suite != "courses" else None
    col = EVAL_SR_PREFIX + item
    if column == "success_rate" and col in run.metrics.columns:
        ev = run.metrics.loc[run.metrics["evaluated"].astype(bool), ["iteration", col]].dropna()
        if not ev.empty:
            last = ev.iloc[-1]
            return float(last[col]), (
                "from the last in-training evaluation in metrics.csv (not a deltaloco.evaluate "
                f"run, on the run's own training tiles), e.g. {run.name} after "
                f"{int(agg.trained(last['iteration']))} iterations"
            )
    return None, None


LAYOUTS_RULE = (
    f"on held-out terrain layouts (layout seed {HELDOUT_SEED_OFFSET} + eval seed, never trained on) unless a "
    "footnote says otherwise"
)


def layouts_note(rows) -> str | None:  # noqa: ANN001 - a frame of evals rows
    """None for evals ``rows`` measured on held-out layouts (the tables' rule, said in each table's note),
    else which layouts they were measured on (docs/evaluation.md "Layouts and fields")."""
    kinds = rows["layouts"].astype(object).where(rows["layouts"].notna(), "old")
    if set(kinds) == {"heldout"}:
        return None
    if set(kinds) == {"training"}:
        return "evaluated on the run's own training tiles (deltaloco.evaluate evaluate.layouts=training)"
    return (
        "evaluated (in part) on the run's own training tiles: an evals CSV written before held-out "
        "layouts (no layouts column), or layouts=training"
    )


def sr(item: str, suites: Sequence[str] = ("training",)) -> PerRun:
    return lambda run: eval_value(run, suites, item)


def course_value(course: str, column: str) -> PerRun:
    return lambda run: eval_value(run, ("courses",), course, column)


def mean_of(per_runs: Sequence[PerRun]) -> PerRun:
    """Per run, the mean of several per-run values (None unless all are present)."""

    def f(run: Run):
        vals, notes = zip(*(p(run) for p in per_runs))
        if any(v is None for v in vals):
            return None, None
        return float(np.mean(vals)), next((n for n in notes if n), None)

    return f


# ---------------------------------------------------------------- cells


def mixed_config_note(table: Table, runs: Sequence[Run], *cells: Cell) -> None:
    """Footnote on ``cells`` when ``runs`` (pooled as seeds) differ in more than their seed."""
    text = describe_differences(list(runs))
    if text:
        number = table.note(text)
        for cell in cells:
            cell.notes.append(number)


def seed_cell(
    table: Table,
    runs: Sequence[Run],
    per_run: PerRun,
    *,
    what: str,
    paper_value: PaperValue | None,
    scale: float = 100.0,
    decimals: int = 1,
) -> Cell:
    """Mean ± sample std over the runs' per-run values; "—" + footnote when there are none."""
    cell = Cell(paper=paper_value, decimals=decimals)
    if not runs:
        cell.notes.append(table.note(f"no finished run for {what}"))
        return cell
    vals, notes = [], set()
    for run in runs:
        v, n = per_run(run)
        if v is not None and np.isfinite(v):
            vals.append(v * scale)
        if n:
            notes.add(n)
    if not vals:
        cell.notes.append(table.note(f"{what}: runs found but none has the data for this cell"))
        return cell
    st = agg.seed_stats(vals)
    cell.mean, cell.std, cell.n = st.mean, st.std, st.n
    cell.notes += [table.note(n) for n in sorted(notes)]
    mixed_config_note(table, runs, cell)
    return cell


def _describe(arm: Arm, curriculum: str | None) -> str:
    parts = [arm.label, arm.map_tag]
    if curriculum:
        parts.append(f"curriculum={curriculum}")
    return " ".join(parts)


def _arm_runs(runset: RunSet, arm: Arm, spec: TableSpec) -> list[Run]:
    return runset.select(encoder=arm.label, map_tag=arm.map_tag, curriculum=spec.curriculum)


def _paper(values: dict, key) -> dict:
    """The paper's values of one row (``{}`` for a row the paper does not have)."""
    return values.get(key, {})


# ---------------------------------------------------------------- tab:sim


def build_sim(runset: RunSet, spec: TableSpec | None = None) -> Table:
    cols = [
        Column("continuous_avg", "Continuous avg. SR", "%"),
        Column("stepping_stones", "Stepping Stones SR", "%"),
        Column("gaps", "Gaps SR", "%"),
        Column("grid_stones", "Grid Stones SR", "%"),
        Column("overall_avg", "Overall avg. SR", "%"),
        Column("iters_to_90", "Iterations to 90% SR"),
        Column("steps_to_90", "Env steps to 90% SR", "M"),
        Column("paper_iters_to_90", "Paper-iteration equivalent to 90% SR"),
        Column("hours_to_90", "Training time to 90% SR", "h"),
    ]
    t = Table("sim", "Simulation traversal performance and learning efficiency", "Policy", [], cols)
    per: dict[str, PerRun] = {
        "continuous_avg": mean_of([sr(x) for x in paper.CONTINUOUS_TERRAINS]),
        "stepping_stones": sr("stepping_stones"),
        "gaps": sr("gaps"),
        "grid_stones": sr("grid_stones"),
        "overall_avg": mean_of([sr(x) for x in paper.TRAINING_TERRAINS]),
    }
    spec = spec or table_spec("sim")
    for arm in spec.arms:
        row, pv = arm.name, _paper(paper.SIM, arm.label)
        t.rows.append(row)
        runs = _arm_runs(runset, arm, spec)
        what = _describe(arm, spec.curriculum)
        for key, fn in per.items():
            t.cells[(row, key)] = seed_cell(t, runs, fn, what=what, paper_value=pv.get(key))
        cells = iterations_cells(t, runs, what=what)
        cells["iters_to_90"].paper = pv.get("iters_to_90")
        cells["steps_to_90"].paper = paper.SIM_STEPS_TO_90.get(arm.label)
        cells["paper_iters_to_90"].paper = pv.get("iters_to_90")
        cells["hours_to_90"].paper = paper.SIM_HOURS_TO_90.get(arm.label)
        for key, cell in cells.items():
            t.cells[(row, key)] = cell
    t.note(
        f"SR: stage-10 success rate per training terrain, {LAYOUTS_RULE}, mean ± sample std over training seeds; "
        "continuous avg. over hills/slope/stairs/steps/rough, overall avg. over all 8 terrains. "
        f"Iterations to 90%: first evaluation completing {paper.SR_WINDOW} consecutive evaluations "
        f"with mean stage-10 SR >= {paper.SR_THRESHOLD:.0%}; N/C: never reached within the logged iterations. "
        "Env steps to 90%: the env steps collected until then (our runs differ from the paper's in env count "
        "and rollout length, so iterations alone do not compare); paper-iteration equivalent: those env steps / "
        f"{paper.PAPER_ENV_STEPS_PER_ITERATION:,}, ASSUMING each of the paper's iterations is one 400-step "
        "episode of its 200 envs (the paper does not state its rollout length); the paper's env steps are its "
        "iterations x that number."
    )
    return t


def iterations_cells(table: Table, runs: Sequence[Run], *, what: str) -> dict[str, Cell]:
    """Over seeds, with N/C handling: ``iters_to_90`` (iterations to 90% SR), ``steps_to_90`` (env steps
    to it [M]), ``paper_iters_to_90`` (those env steps / :data:`paper.PAPER_ENV_STEPS_PER_ITERATION`) and
    ``hours_to_90`` (training hours to it).

    All seeds converged: mean ± std. None converged: "N/C". Some: mean ± std over the converged
    ones with "[k/n N/C]" appended (every cell covers only the converged seeds).
    """
    cells = {
        "iters_to_90": Cell(decimals=0),
        "steps_to_90": Cell(decimals=1),
        "paper_iters_to_90": Cell(decimals=0),
        "hours_to_90": Cell(decimals=2),
    }
    if not runs:
        note = table.note(f"no finished run for {what}")
        for cell in cells.values():
            cell.notes.append(note)
        return cells
    mixed_config_note(table, runs, *cells.values())
    values: dict[str, list[float]] = {key: [] for key in cells}
    for run in runs:
        it = agg.run_iterations_to_threshold(
            run.metrics, threshold=paper.SR_THRESHOLD, window=paper.SR_WINDOW
        )
        if it is not None:
            steps = agg.env_steps_until(run.metrics, it)
            values["iters_to_90"].append(it)
            values["steps_to_90"].append(steps / 1e6)
            values["paper_iters_to_90"].append(steps / paper.PAPER_ENV_STEPS_PER_ITERATION)
            values["hours_to_90"].append(agg.training_time_until(run.metrics, it) / 3600.0)
    converged = len(values["iters_to_90"])
    n_nc = len(runs) - converged
    max_it = max(agg.trained(r.last_iteration) for r in runs if r.last_iteration is not None)
    if not converged:
        note = table.note(f"{what}: N/C, criterion not reached within {max_it:,} iterations")
        for cell in cells.values():
            cell.text, cell.extra = "N/C", f" (n={len(runs)})"
            cell.notes.append(note)
        return cells
    for key, cell in cells.items():
        st = agg.seed_stats(values[key])
        cell.mean, cell.std, cell.n = st.mean, st.std, st.n
        if n_nc:
            cell.extra = f" [{n_nc}/{len(runs)} N/C]"
    return cells


# ---------------------------------------------------------------- tab:fine


def build_fine(runset: RunSet, spec: TableSpec | None = None) -> Table:
    cols = [Column("standard", "Stepping-stone SR, standard", "%"), Column("fine", "Fine-grained", "%")]
    t = Table("fine", "Stepping-stone SR under the fine-grained curriculum", "Policy / map", [], cols)
    per = {
        "standard": sr("stepping_stones", ("fine", "training")),
        "fine": sr(paper.FINE_STEPPING_STONES, ("fine", "training")),
    }
    spec = spec or table_spec("fine")
    for arm in spec.arms:
        t.rows.append(arm.name)
        runs = _arm_runs(runset, arm, spec)
        what = _describe(arm, spec.curriculum)
        pv = _paper(paper.FINE, (arm.label, arm.map_tag))
        for key, fn in per.items():
            t.cells[(arm.name, key)] = seed_cell(t, runs, fn, what=what, paper_value=pv.get(key))
    t.note(f"Stage-10 SR {LAYOUTS_RULE}.")
    return t


# ---------------------------------------------------------------- tab:efficiency


def default_flops_fn(encoder: str, map_tag: str, config: DictConfig | None) -> float | None:
    """Encoder FLOPs per forward pass, counted by ``deltaloco.flops`` (its API, used read-only).

    With a run's ``config``: that run's own encoder and map. Without: the ``conf/encoder`` option of
    the label ``encoder`` at map ``map_tag``. None (cell "—") while deltaloco.flops is not importable.
    """
    try:
        flops = importlib.import_module("deltaloco.flops")
    except ModuleNotFoundError:
        return None
    if config is None:
        option = {label: name for name, label in encoder_labels().items()}[encoder]
        spec = MapSpec.parse(map_tag)
        return float(flops.count_flops(flops.build_encoder(option, spec), spec))
    spec = MapSpec.from_config(config.map)
    return float(flops.count_flops(flops.instantiate_encoder(config.encoder, spec), spec))


def timing_env_count(runs: Sequence[Run]) -> int | None:
    """The env count iteration times are compared at: the one most runs trained with (ties: the larger).
    Iteration time grows with the number of envs, so pooling or dividing times of different counts
    would compare set-ups, not encoders."""
    counts = Counter(r.num_envs for r in runs if r.num_envs is not None)
    return max(counts, key=lambda n: (counts[n], n)) if counts else None


def _timing_runs(table: Table, runs: Sequence[Run], envs: int | None) -> tuple[list[Run], list[int]]:
    """``(runs at envs envs or of unknown count, footnote numbers)``; the footnote names the rest."""
    kept = [r for r in runs if r.num_envs is None or r.num_envs == envs]
    left = [f"{r.name} ({r.num_envs} envs)" for r in runs if r not in kept]
    if not left:
        return kept, []
    text = f"iteration times compared at {envs} envs (the count most runs used); left out: " + ", ".join(left)
    return kept, [table.note(text)]


def _times_by_machine(runs: Sequence[Run]) -> dict[str, list[float]]:
    """Mean iteration time [s] of each run, grouped by the machine it was timed on (runs whose
    machine is not recorded are left out: their times cannot be divided by another run's)."""
    out: dict[str, list[float]] = {}
    for r in runs:
        t = agg.mean_iteration_time(r.timed.rows)
        if r.timed.machine and np.isfinite(t):
            out.setdefault(r.timed.machine, []).append(t)
    return out


def relative_speed(base: Sequence[Run], runs: Sequence[Run]) -> tuple[agg.SeedStats, int]:
    """``(speed, runs used)``: on each machine that timed runs of both sets, the ratio of the seed means
    of ``base``'s and ``runs``' mean iteration times; mean ± sample std of that ratio over machines.

    Times of one card in two leases differ by 1.5x for the same run, so a ratio is only taken
    between runs timed on one machine (:attr:`Run.timed` ``machine``), never across machines.
    """
    b, r = _times_by_machine(base), _times_by_machine(runs)
    both = sorted(set(b) & set(r))
    ratios = [float(np.mean(b[m]) / np.mean(r[m])) for m in both]
    return agg.seed_stats(ratios), sum(len(r[m]) for m in both)


def build_efficiency(
    runset: RunSet, flops_fn: FlopsFn = default_flops_fn, spec: TableSpec | None = None
) -> Table:
    cols = [
        Column("flops_m", "Encoder FLOPs", "M"),
        Column("iter_time_s", "Mean iter. time", "s"),
        Column("relative_speed", "Relative training speed", "×"),
    ]
    t = Table("efficiency", "Encoder FLOPs and wall-clock training efficiency", "Encoder / map", [], cols)
    spec = spec or table_spec("efficiency")
    ref = spec.reference or spec.arms[0]
    reference = f"{ref.label} {ref.map_tag}"
    envs = timing_env_count(runset.runs)
    base_runs, _ = _timing_runs(t, _arm_runs(runset, ref, spec), envs)
    devices = sorted({r.timed.card for r in runset.runs if r.timed.card})
    for arm in spec.arms:
        row, enc, map_tag = arm.name, arm.label, arm.map_tag
        t.rows.append(row)
        pv = _paper(paper.EFFICIENCY, (enc, map_tag))
        runs = _arm_runs(runset, arm, spec)
        what = _describe(arm, spec.curriculum)
        flops = flops_fn(enc, map_tag, runs[0].config if runs else None)
        fc = Cell(paper=pv.get("flops_m"), decimals=3, exact=True)
        if flops is None:
            fc.notes.append(t.note("encoder FLOPs need deltaloco.flops (not importable)"))
        else:
            fc.mean = flops / 1e6
        t.cells[(row, "flops_m")] = fc
        timing, left_out = _timing_runs(t, runs, envs)
        t.cells[(row, "iter_time_s")] = ic = seed_cell(
            t,
            timing,
            lambda r: (agg.mean_iteration_time(r.timed.rows), r.timed.note),
            what=what,
            paper_value=pv.get("iter_time_s"),
            scale=1.0,
            decimals=3,
        )
        ic.notes[:0] = left_out
        rc = Cell(paper=pv.get("relative_speed"), decimals=2, notes=list(left_out))
        speed, used = relative_speed(base_runs, timing)
        if speed.n:
            rc.mean, rc.std, rc.n = speed.mean, speed.std, used
            if speed.n > 1:
                rc.notes.append(t.note(f"{what}: mean ± std of the ratio over {speed.n} machines"))
        elif base_runs and timing:
            rc.notes.append(
                t.note(
                    f"relative speed needs {reference} (the reference) and {what} timed on one machine; "
                    "these runs were not (or predate machine ids in status.json)"
                )
            )
        else:
            rest = "" if arm == ref else f" and {what}"
            rc.notes.append(t.note(f"relative speed needs timed runs of {reference} (the reference){rest}"))
        t.cells[(row, "relative_speed")] = rc
    t.note(
        "Mean iteration time excludes iterations that evaluated or checkpointed and each process's first "
        f"(warm-up) iteration; relative speed is mean iteration time of {reference} over that of the row "
        "(ratio of seed means), taken only between runs timed on one machine (n: the row's runs). "
        + (
            "Runs of any curriculum are pooled"
            if spec.curriculum is None
            else f"Curriculum {spec.curriculum}"
        )
        + "; a run resumed on several cards or machines is timed on its last one "
        "only. Paper: RaiSim on an RTX 4060; ours on: " + (", ".join(devices) or "unknown")
    )
    return t


# ---------------------------------------------------------------- tab:generalization


def build_generalization(runset: RunSet, spec: TableSpec | None = None) -> Table:
    spec = spec or table_spec("generalization")
    cols = []
    for arm in spec.arms:
        cols += [
            Column(f"{arm.name}:sr", f"{arm.name} SR", "%"),
            Column(f"{arm.name}:progress", f"{arm.name} mean progress", "%"),
        ]
    rows = [f"Course {i}" for i in range(1, len(paper.COURSES) + 1)] + ["Average"]
    t = Table(
        "generalization", "Generalization on four unseen mixed evaluation courses", "Course", rows, cols
    )
    for arm in spec.arms:
        runs = _arm_runs(runset, arm, spec)
        what = _describe(arm, spec.curriculum)
        for metric, column in (("sr", "success_rate"), ("progress", "mean_progress")):
            per_course = [course_value(c, column) for c in paper.COURSES]
            for row, fn in zip(rows, [*per_course, mean_of(per_course)]):
                key = row.lower().replace(" ", "_")
                pv = _paper(paper.GENERALIZATION, arm.label).get(key, {}).get(metric)
                t.cells[(row, f"{arm.name}:{metric}")] = seed_cell(t, runs, fn, what=what, paper_value=pv)
    t.note("Average: per run, the mean over the four courses; then mean ± sample std over seeds.")
    return t


# ---------------------------------------------------------------- tab:ablation


def pooled_episode_cell(
    table: Table,
    runs: Sequence[Run],
    metric: str,
    *,
    what: str,
    paper_value: PaperValue,
    scale: float,
    decimals: int,
) -> Cell:
    """Episode mean ± episode std pooled over eval seeds and training seeds (suite ``attention``,
    else ``training``, item stepping_stones); ``extra`` gives the seeds and episodes."""
    cell = Cell(paper=paper_value, decimals=decimals, exact=True)
    if not runs:
        cell.notes.append(table.note(f"no finished run for {what}"))
        return cell
    means, stds, counts, seeds = [], [], [], 0
    for run in runs:
        for suite in ("attention", "training"):
            rows = _suite_rows(run, suite, "stepping_stones").dropna(subset=[f"{metric}_mean"])
            if not rows.empty:
                means += list(rows[f"{metric}_mean"] * scale)
                stds += list(rows[f"{metric}_std"] * scale)
                counts += list(rows["episodes"])
                seeds += 1
                break
    if not counts:
        cell.notes.append(table.note(f"{what}: no {metric} evaluation found"))
        return cell
    st = agg.pooled_stats(means, stds, counts)
    cell.mean, cell.std, cell.n = st.mean, st.std, seeds
    mixed_config_note(table, runs, cell)
    std_txt = f" ± {st.std:.{decimals}f}" if np.isfinite(st.std) else ""
    cell.extra = f"{std_txt} (n={seeds}, {st.n} ep.)"
    return cell


def build_ablation(runset: RunSet, spec: TableSpec | None = None) -> Table:
    cols = [
        Column("stepping_stones", "Stepping-stone SR", "%"),
        Column("courses_avg", "Mixed-course avg. SR", "%"),
        Column("gt_steppable", "GT steppable-surface ratio", "%"),
        Column("ft_attention", "FT attention ratio", "×"),
    ]
    spec = spec or table_spec("ablation")
    t = Table("ablation", "Ablation of DELTA components", "Variant", [a.name for a in spec.arms], cols)
    courses = mean_of([sr(c, ("courses",)) for c in paper.COURSES])
    for arm in spec.arms:
        row, runs, what = arm.name, _arm_runs(runset, arm, spec), _describe(arm, spec.curriculum)
        pv = _paper(paper.ABLATION, arm.label)
        t.cells[(row, "stepping_stones")] = seed_cell(
            t, runs, sr("stepping_stones"), what=what, paper_value=pv.get("stepping_stones")
        )
        t.cells[(row, "courses_avg")] = seed_cell(
            t, runs, courses, what=what, paper_value=pv.get("courses_avg")
        )
        for key, metric, scale, decimals in (
            ("gt_steppable", "gt_steppable_ratio", 100.0, 1),
            ("ft_attention", "ft_attention_ratio", 1.0, 2),
        ):
            t.cells[(row, key)] = pooled_episode_cell(
                t, runs, metric, what=what, paper_value=pv.get(key), scale=scale, decimals=decimals
            )
    t.note(
        f"Stepping-stone SR {LAYOUTS_RULE}. SR columns: mean ± sample std over training seeds. GT "
        "steppable-surface ratio and FT attention "
        "ratio: episode mean ± episode std pooled over all episodes of all seeds (as in the paper)."
    )
    return t


def build_all(
    runset: RunSet, *, flops_fn: FlopsFn = default_flops_fn, timing: RunSet | None = None
) -> list[Table]:
    """Every table, in the paper's order of the result tables, settings last; the efficiency table
    from ``timing`` when given (runs trained to be timed side by side), else from ``runset``."""
    return [
        build_sim(runset),
        build_fine(runset),
        build_efficiency(runset if timing is None else timing, flops_fn=flops_fn),
        build_generalization(runset),
        build_ablation(runset),
        settings.build_settings(runset),
    ]
