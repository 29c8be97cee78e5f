"""Aggregation rules of the paper's evaluation protocol (pure functions on pandas/numpy).

- Iterations are counted as iterations trained: metrics.csv logs rsl-rl's 0-based iteration index,
  so the evaluation logged at ``iteration = 49`` happened after 50 iterations (:func:`trained`).
- Seed statistics: mean and *sample* standard deviation (``ddof=1``) over training seeds.
- Iterations to 90% SR: the first evaluation iteration at which a run of ``window`` consecutive
  evaluations, each with mean stage-10 SR (mean over the training terrains) >= ``threshold``, is
  completed; ``None`` (N/C) when never reached.
- Mean iteration time: the mean of ``time_iter_s`` over iterations that neither evaluated nor
  checkpointed.
- Episode statistics pooled over groups (the ablation's "episode mean ± std"): exact pooling of
  per-group means, sample stds and counts.
- Two arms over seeds: Welch's unequal-variance t-test (:func:`welch`, scipy's), two-sided p.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from deltaloco.analysis.runs import EVAL_SR_PREFIX


def trained(logged_iteration):
    """Iterations trained after the logged 0-based ``iteration`` index (scalar or array)."""
    return logged_iteration + 1


@dataclass(frozen=True)
class SeedStats:
    """Mean and sample std over ``n`` values (std is NaN for n < 2, mean NaN for n == 0)."""

    mean: float
    std: float
    n: int


def seed_stats(values: Iterable[float]) -> SeedStats:
    arr = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    n = int(arr.size)
    if n == 0:
        return SeedStats(float("nan"), float("nan"), 0)
    std = float(arr.std(ddof=1)) if n >= 2 else float("nan")
    return SeedStats(float(arr.mean()), std, n)


def pooled_stats(means: Sequence[float], stds: Sequence[float], counts: Sequence[float]) -> SeedStats:
    """Mean and sample std of the union of groups given each group's mean, sample std and size.

    Total sum of squares ``sum_i (n_i - 1) s_i^2 + n_i (m_i - M)^2`` over ``N - 1``; a group with
    ``n_i == 1`` (std NaN) contributes no within-group spread.
    """
    m = np.asarray(means, dtype=float)
    s = np.nan_to_num(np.asarray(stds, dtype=float), nan=0.0)
    c = np.asarray(counts, dtype=float)
    keep = np.isfinite(m) & (c > 0)
    m, s, c = m[keep], s[keep], c[keep]
    total = float(c.sum())
    if total == 0:
        return SeedStats(float("nan"), float("nan"), 0)
    mean = float((c * m).sum() / total)
    if total < 2:
        return SeedStats(mean, float("nan"), int(total))
    ss = float(((c - 1) * s**2).sum() + (c * (m - mean) ** 2).sum())
    return SeedStats(mean, float(np.sqrt(ss / (total - 1))), int(total))


@dataclass(frozen=True)
class Welch:
    """Welch's t statistic of ``mean(a) - mean(b)``, its Welch-Satterthwaite degrees of freedom and the
    two-sided p-value (all NaN when either arm has fewer than 2 values or both have zero spread)."""

    t: float
    df: float
    p: float


def welch(a: Iterable[float], b: Iterable[float]) -> Welch:
    """Welch's t-test of two arms' per-seed values (non-finite values dropped):
    ``scipy.stats.ttest_ind(a, b, equal_var=False)``."""
    from scipy import stats

    xa, xb = (np.asarray([v for v in x if np.isfinite(v)], dtype=float) for x in (a, b))
    if len(xa) < 2 or len(xb) < 2 or (xa.var() == 0 and xb.var() == 0):
        return Welch(float("nan"), float("nan"), float("nan"))
    res = stats.ttest_ind(xa, xb, equal_var=False)
    return Welch(float(res.statistic), float(res.df), float(res.pvalue))


def eval_curve(metrics: pd.DataFrame, terrains: Sequence[str] | None = None) -> pd.DataFrame:
    """Evaluation rows of a metrics table: ``iteration`` (iterations trained) and ``mean_sr``
    (fraction), the mean over the finite ``eval_sr/<terrain>`` values (all such columns, or
    ``terrains``). Every evaluation row is kept, so "consecutive" means consecutive evaluations; one
    with no finite value has ``mean_sr`` NaN, which fails any threshold."""
    if terrains is None:
        cols = [c for c in metrics.columns if c.startswith(EVAL_SR_PREFIX)]
    else:
        cols = [EVAL_SR_PREFIX + t for t in terrains]
        missing = [c for c in cols if c not in metrics.columns]
        if missing:
            raise ValueError(f"metrics lack columns {missing}")
    ev = metrics.loc[metrics["evaluated"].astype(bool)]
    if not cols or ev.empty:
        return pd.DataFrame({"iteration": pd.Series(dtype=int), "mean_sr": pd.Series(dtype=float)})
    vals = ev[cols].to_numpy(dtype=float)
    finite = np.isfinite(vals)
    count = finite.sum(axis=1)
    total = np.where(finite, vals, 0.0).sum(axis=1)
    mean = np.divide(total, count, out=np.full(len(ev), np.nan), where=count > 0)
    return pd.DataFrame({"iteration": trained(ev["iteration"].to_numpy()), "mean_sr": mean})


def iterations_to_threshold(
    iterations: Sequence[int], mean_sr: Sequence[float], *, threshold: float = 0.9, window: int = 3
) -> int | None:
    """First iteration completing ``window`` consecutive evaluations with ``mean_sr >= threshold``.

    ``iterations``/``mean_sr``: one entry per evaluation, in any order (sorted here); ``mean_sr`` as
    fractions. Returns ``None`` when the criterion is never met (N/C).
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    it = np.asarray(iterations)
    sr = np.asarray(mean_sr, dtype=float)
    if it.shape != sr.shape:
        raise ValueError(f"iterations {it.shape} and mean_sr {sr.shape} differ in shape")
    order = np.argsort(it, kind="stable")
    it, ok = it[order], sr[order] >= threshold
    if ok.size < window:
        return None
    # Length of the run of passing evaluations ending at each index.
    csum = np.concatenate([[0], np.cumsum(ok)])
    passing = (csum[window:] - csum[:-window]) == window
    hits = np.flatnonzero(passing)
    return None if hits.size == 0 else int(it[hits[0] + window - 1])


def run_iterations_to_threshold(
    metrics: pd.DataFrame, *, threshold: float = 0.9, window: int = 3
) -> int | None:
    curve = eval_curve(metrics)
    return iterations_to_threshold(curve["iteration"], curve["mean_sr"], threshold=threshold, window=window)


def _plain_iterations(metrics: pd.DataFrame) -> pd.Series:
    return ~(metrics["evaluated"].astype(bool) | metrics["checkpointed"].astype(bool))


def mean_iteration_time(metrics: pd.DataFrame) -> float:
    """Mean ``time_iter_s`` [s] over iterations that neither evaluated nor checkpointed (NaN if none)."""
    t = metrics.loc[_plain_iterations(metrics), "time_iter_s"].dropna()
    return float(t.mean()) if len(t) else float("nan")


def training_time_until(metrics: pd.DataFrame, iteration: int) -> float:
    """Training time [s] of the first ``iteration`` iterations trained, excluding evaluation and checkpointing:
    the plain iterations' ``time_iter_s`` plus, for evaluating/checkpointing iterations,
    ``time_collect_s + time_learn_s`` when logged (their PPO work, without the evaluation)."""
    upto = metrics[trained(metrics["iteration"]) <= iteration]
    plain = _plain_iterations(upto)
    total = float(upto.loc[plain, "time_iter_s"].sum())
    if {"time_collect_s", "time_learn_s"} <= set(upto.columns):
        other = upto.loc[~plain, ["time_collect_s", "time_learn_s"]].fillna(0.0)
        total += float(other.to_numpy().sum())
    return total


def env_steps_by_iteration(metrics: pd.DataFrame) -> pd.Series:
    """The ``env_steps`` logged with each iteration, indexed by iterations trained (the last row of an
    iteration logged twice; empty without the column)."""
    if "env_steps" not in metrics.columns:
        return pd.Series(dtype=float)
    rows = metrics[["iteration", "env_steps"]].dropna()
    steps = pd.Series(rows["env_steps"].to_numpy(dtype=float), index=trained(rows["iteration"].to_numpy()))
    return steps[~steps.index.duplicated(keep="last")]


def env_steps_until(metrics: pd.DataFrame, iteration: int) -> float:
    """Env steps collected in the first ``iteration`` iterations trained (NaN where not logged)."""
    return float(env_steps_by_iteration(metrics).get(iteration, float("nan")))


def episode_weighted(rows: pd.DataFrame, column: str) -> float:
    """Mean of ``column`` over eval seeds weighted by ``episodes`` (= pooled over all episodes)."""
    r = rows[["episodes", column]].dropna()
    w = r["episodes"].to_numpy(dtype=float)
    if r.empty or w.sum() <= 0:
        return float("nan")
    return float((w * r[column].to_numpy(dtype=float)).sum() / w.sum())
