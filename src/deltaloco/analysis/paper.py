"""The DELTA paper's reported values, typed in from the tables of ``delta-paper.tex``.

These are the ONLY literal result numbers in deltaloco's analysis code. They are shown beside our
own numbers, never mixed into them. Success rates and ratios are in percent as printed in the
paper; iteration times in seconds; FLOPs in millions (M); hours in hours.

Table numbering: the brief that specifies ``deltaloco.tables`` numbers the result tables I-V
(sim, fine, efficiency, generalization, ablation) and names the settings table separately; in the
typeset IEEE paper the settings table comes first, so there they are II-VI and the settings table
is I. Files are therefore named by the paper's LaTeX label (``tab:sim`` -> ``table_sim.*``).
"""

from __future__ import annotations

from dataclasses import dataclass

# The eight training terrains (names used in metrics.csv ``eval_sr/<terrain>`` columns and in the
# ``item`` column of evals/*.csv, suite ``training``). The first five are the continuous ones.
CONTINUOUS_TERRAINS: tuple[str, ...] = ("hills", "slope", "stairs", "steps", "rough")
DISCRETE_TERRAINS: tuple[str, ...] = ("gaps", "stepping_stones", "grid_stones")
TRAINING_TERRAINS: tuple[str, ...] = CONTINUOUS_TERRAINS + DISCRETE_TERRAINS
# The fine-grained stepping-stone variant (half the stone radius), suite ``fine``.
FINE_STEPPING_STONES = "fine_stepping_stones"
# The four unseen mixed evaluation courses, suite ``courses``.
COURSES: tuple[str, ...] = ("course_1", "course_2", "course_3", "course_4")

# Evaluation protocol constants stated in the paper's text (Sec. IV-A/B).
EVAL_INTERVAL_ITERATIONS = 50
SR_THRESHOLD = 0.90
SR_WINDOW = 3
TRAIN_ITERATIONS = 30_000


@dataclass(frozen=True)
class PaperValue:
    """One value as printed in the paper: ``mean`` (± ``std`` where printed) or a ``text`` like N/C."""

    mean: float | None = None
    std: float | None = None
    text: str | None = None

    def display(self, decimals: int) -> str:
        if self.text is not None:
            return self.text
        if self.mean is None:
            return "—"
        s = f"{self.mean:,.{decimals}f}"
        if self.std is not None:
            s += f" ± {self.std:,.{decimals}f}"
        return s


def _v(mean: float, std: float | None = None) -> PaperValue:
    return PaperValue(mean=mean, std=std)


NC = PaperValue(text="N/C")

# tab:sim — Simulation traversal performance and learning efficiency (26x16, standard curriculum).
# Columns: continuous_avg, stepping_stones, gaps, grid_stones, overall_avg [%], iters_to_90.
SIM: dict[str, dict[str, PaperValue]] = {
    "MLP": {
        "continuous_avg": _v(80.8),
        "stepping_stones": _v(79.9),
        "gaps": _v(85.4),
        "grid_stones": _v(81.2),
        "overall_avg": _v(81.3),
        "iters_to_90": NC,
    },
    "AME": {
        "continuous_avg": _v(95.4),
        "stepping_stones": _v(98.1),
        "gaps": _v(99.8),
        "grid_stones": _v(95.7),
        "overall_avg": _v(96.3),
        "iters_to_90": _v(8890, 1475),
    },
    "DELTA": {
        "continuous_avg": _v(94.6),
        "stepping_stones": _v(99.5),
        "gaps": _v(99.7),
        "grid_stones": _v(98.5),
        "overall_avg": _v(96.4),
        "iters_to_90": _v(2210, 160),
    },
}
# From the text of Sec. IV-C: DELTA's training time to the sustained 90% criterion [h]
# (excluding evaluation and checkpointing). AME's is not printed (only the 9.9x ratio).
SIM_HOURS_TO_90: dict[str, PaperValue] = {"DELTA": _v(5.06, 0.33)}

PAPER_ENV_STEPS_PER_ITERATION = 200 * 400
"""Env steps of one of the paper's PPO iterations, ASSUMED: its 200 envs x one 4-s episode at 100 Hz. The
paper states the env count and episode length but not its rollout length, so iteration counts of runs
with other rollouts are compared through env steps / this number (the tables say so)."""


def _per_iteration(value: PaperValue, factor: float) -> PaperValue:
    if value.mean is None:
        return value
    return _v(value.mean * factor, None if value.std is None else value.std * factor)


# The paper's iterations to 90% as env steps [M] under PAPER_ENV_STEPS_PER_ITERATION (derived, not printed).
SIM_STEPS_TO_90: dict[str, PaperValue] = {
    label: _per_iteration(v["iters_to_90"], PAPER_ENV_STEPS_PER_ITERATION / 1e6) for label, v in SIM.items()
}

# tab:fine — Stepping-stone SR [%] under the fine-grained curriculum; keys (encoder, map tag).
FINE: dict[tuple[str, str], dict[str, PaperValue]] = {
    ("AME", "26x16"): {"standard": _v(97.9), "fine": _v(65.7)},
    ("DELTA", "26x16"): {"standard": _v(98.4), "fine": _v(84.0)},
    ("AME", "41x25"): {"standard": _v(92.5), "fine": _v(68.0)},
    ("DELTA", "41x25"): {"standard": _v(99.1), "fine": _v(95.9)},
}

# tab:efficiency — Encoder FLOPs [M], mean iteration time [s], relative training speed [x].
EFFICIENCY: dict[tuple[str, str], dict[str, PaperValue]] = {
    ("AME", "26x16"): {"flops_m": _v(27.570), "iter_time_s": _v(20.262), "relative_speed": _v(1.00)},
    ("DELTA", "26x16"): {"flops_m": _v(4.496), "iter_time_s": _v(8.239), "relative_speed": _v(2.46)},
    ("AME", "41x25"): {"flops_m": _v(67.910), "iter_time_s": _v(46.558), "relative_speed": _v(0.44)},
    ("DELTA", "41x25"): {"flops_m": _v(4.496), "iter_time_s": _v(10.541), "relative_speed": _v(1.92)},
}

# tab:generalization — Mixed courses: SR [%] and mean progress [%] per encoder (26x16, standard).
GENERALIZATION: dict[str, dict[str, dict[str, PaperValue]]] = {
    "MLP": {
        "course_1": {"sr": _v(0.0), "progress": _v(75.3)},
        "course_2": {"sr": _v(12.6), "progress": _v(65.4)},
        "course_3": {"sr": _v(0.0), "progress": _v(47.5)},
        "course_4": {"sr": _v(1.4), "progress": _v(57.2)},
        "average": {"sr": _v(3.5), "progress": _v(61.4)},
    },
    "AME": {
        "course_1": {"sr": _v(41.8), "progress": _v(62.9)},
        "course_2": {"sr": _v(53.8), "progress": _v(69.0)},
        "course_3": {"sr": _v(6.2), "progress": _v(59.9)},
        "course_4": {"sr": _v(2.2), "progress": _v(58.9)},
        "average": {"sr": _v(26.0), "progress": _v(62.7)},
    },
    "DELTA": {
        "course_1": {"sr": _v(97.6), "progress": _v(98.5)},
        "course_2": {"sr": _v(99.3), "progress": _v(99.6)},
        "course_3": {"sr": _v(97.4), "progress": _v(98.0)},
        "course_4": {"sr": _v(92.0), "progress": _v(97.5)},
        "average": {"sr": _v(96.6), "progress": _v(98.4)},
    },
}

# tab:ablation — stepping-stone SR [%], mixed-course avg SR [%], GT steppable-surface ratio [%]
# (episode mean ± std), FT attention ratio [x uniform] (episode mean ± std).
ABLATION: dict[str, dict[str, PaperValue]] = {
    "DELTA": {
        "stepping_stones": _v(99.5),
        "courses_avg": _v(96.6),
        "gt_steppable": _v(85.4, 1.0),
        "ft_attention": _v(2.11, 0.16),
    },
    "w/o Scout": {
        "stepping_stones": _v(95.2),
        "courses_avg": _v(75.0),
        "gt_steppable": _v(68.7, 1.8),
        "ft_attention": _v(1.33, 0.07),
    },
    "w/o Adapt. Patch": {
        "stepping_stones": _v(97.3),
        "courses_avg": _v(56.1),
        "gt_steppable": _v(75.4, 2.8),
        "ft_attention": _v(1.84, 0.10),
    },
    "Fixed Sampling": {
        "stepping_stones": _v(96.0),
        "courses_avg": _v(28.2),
        "gt_steppable": _v(31.6, 6.2),
        "ft_attention": _v(1.18, 0.24),
    },
}

# tab:training_settings — as printed (strings), plus settings stated in the text (Sec. II-C, IV-A).
SETTINGS: dict[str, str] = {
    "d_p / n_j": "48 / 12",
    "(H×W×C) std / high": "26×16×3 / 41×25×3",
    "Map extent (m)": "2.0×1.2",
    "L / D": "3 / 64",
    "N_h / K": "4 / 8",
    "Patch size P_s / P / center": "3×3 / 9×9 / 3×3",
    "Patch step (m) / γ": "0.08 / 0.25",
    "MLP_q / scout MLP / MLP_r / FFN hidden": "[64] / [64] / [64] / [256]",
    "Actor / critic MLP hidden": "[256, 128] / [512, 256, 128]",
    "α_a / (K_p, K_d) / τ_max (N·m)": "0.1 / (100, 1) / 71.5",
    "Parallel envs (text)": "200",
    "Episode length (s) (text)": "4.0",
    "Simulation / control rate (Hz) (text)": "400 / 100",
    "Training iterations (text)": "30000",
}
