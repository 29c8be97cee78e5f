"""Evaluation of trained checkpoints: the paper's protocol, suites, attention metrics and figures.

``python -m deltaloco.evaluate`` is the entry point (docs/evaluation.md); the pieces:

- :mod:`deltaloco.evaluation.protocol`: checkpoint loading, seeding, episode layout and loop, the
  attention recorder;
- :mod:`deltaloco.evaluation.suites`: ``training``, ``fine``, ``courses``, ``attention``;
- :mod:`deltaloco.evaluation.attention`: GT steppable-surface ratio and FT attention ratio (pure torch);
- :mod:`deltaloco.evaluation.figures`: the attention figure and the terrain gallery.
"""

from deltaloco.evaluation.attention import (
    attention_at,
    gt_steppable_ratio,
    head_averaged_attention,
    map_to_world,
    read_bilinear,
    splat_bilinear,
    world_to_map,
)
from deltaloco.evaluation.protocol import (
    AttentionRecorder,
    CheckpointRef,
    EpisodeResults,
    episode_layout,
    load_actor,
    resolve_checkpoint,
    run_first_episodes,
    seed_everything,
)

__all__ = [
    "AttentionRecorder",
    "CheckpointRef",
    "EpisodeResults",
    "attention_at",
    "episode_layout",
    "gt_steppable_ratio",
    "head_averaged_attention",
    "load_actor",
    "map_to_world",
    "read_bilinear",
    "resolve_checkpoint",
    "run_first_episodes",
    "seed_everything",
    "splat_bilinear",
    "world_to_map",
]
