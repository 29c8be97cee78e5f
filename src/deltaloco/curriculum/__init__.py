"""Per-env stage curriculum and adaptive terrain-type sampling (torch, vectorised over envs).

The env builds the curriculum with
``hydra.utils.instantiate(cfg.curriculum, num_envs=N, terrain_types=names, device=device)``, calls
:meth:`StageCurriculum.end_episodes` on every step with the done mask, and places reset envs on the
tile of ``(curriculum.terrain_type, curriculum.stage)``.
"""

from deltaloco.curriculum.sampling import AdaptiveTerrainSampler
from deltaloco.curriculum.stages import StageCurriculum

__all__ = ["AdaptiveTerrainSampler", "StageCurriculum"]
