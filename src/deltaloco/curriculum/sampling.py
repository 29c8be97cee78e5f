"""Adaptive terrain-type sampling: draw underperforming terrain types more often (torch, no host sync).

Update rule (every call of :meth:`AdaptiveTerrainSampler.update`, i.e. every env step with finished
episodes):

- per type ``k`` the success EMA moves towards this step's success fraction of the ``n_k`` episodes of
  type ``k`` that ended, as if ``n_k`` sequential EMA steps with rate ``alpha`` had been taken:
  ``s_k <- (1 - alpha)^n_k s_k + (1 - (1 - alpha)^n_k) * successes_k / n_k`` (unchanged when ``n_k = 0``);
- the running stage progress ``g_k = (mean stage of type k over all envs - 1) / (num_stages - 1)`` in [0, 1];
- the underperformance score ``u_k = success_weight (1 - s_k) + stage_weight (1 - g_k)``;
- the probabilities ``p = min_prob + (1 - K min_prob) softmax(u / temperature)``: a floor keeps every type
  in the mix, a lower temperature concentrates the draws on the weakest types.
"""

from __future__ import annotations

import torch


class AdaptiveTerrainSampler:
    """Terrain-type probabilities ``probs (K,)`` and draws ``(n,)`` of type indices, on ``device``.

    Args:
        num_types: K, number of terrain types.
        num_stages: stages per type (maps the mean stage to a progress in [0, 1]).
        ema_alpha: per-episode EMA rate of the success statistics, in (0, 1].
        temperature: softmax temperature of the score, > 0 (large -> uniform).
        min_prob: probability floor per type, in [0, 1/K].
        success_weight, stage_weight: score weights, >= 0.
        initial_success: initial success EMA, in [0, 1].
        device: torch device of every tensor.
    """

    def __init__(
        self,
        *,
        num_types: int,
        num_stages: int = 10,
        ema_alpha: float = 0.02,
        temperature: float = 0.25,
        min_prob: float = 0.02,
        success_weight: float = 0.5,
        stage_weight: float = 0.5,
        initial_success: float = 0.0,
        device: str | torch.device = "cpu",
    ) -> None:
        if not isinstance(num_types, int) or num_types < 1:
            raise ValueError(f"num_types must be an int >= 1, got {num_types!r}")
        if not isinstance(num_stages, int) or num_stages < 2:
            raise ValueError(f"num_stages must be an int >= 2, got {num_stages!r}")
        if not 0.0 < ema_alpha <= 1.0:
            raise ValueError(f"ema_alpha must be in (0, 1], got {ema_alpha!r}")
        if not temperature > 0.0:
            raise ValueError(f"temperature must be > 0, got {temperature!r}")
        if not 0.0 <= min_prob <= 1.0 / num_types:
            raise ValueError(
                f"min_prob must be in [0, 1/num_types] = [0, {1.0 / num_types:.4g}], got {min_prob!r}"
            )
        if success_weight < 0.0 or stage_weight < 0.0:
            raise ValueError(
                f"success_weight and stage_weight must be >= 0, got {success_weight}, {stage_weight}"
            )
        if not 0.0 <= initial_success <= 1.0:
            raise ValueError(f"initial_success must be in [0, 1], got {initial_success!r}")
        self.num_types = num_types
        self.num_stages = num_stages
        self.ema_alpha = float(ema_alpha)
        self.temperature = float(temperature)
        self.min_prob = float(min_prob)
        self.success_weight = float(success_weight)
        self.stage_weight = float(stage_weight)
        self.device = torch.device(device)
        self.success_ema = torch.full((num_types,), float(initial_success), device=self.device)
        self.probs = torch.full((num_types,), 1.0 / num_types, device=self.device)

    def update(self, episodes: torch.Tensor, successes: torch.Tensor, mean_stage: torch.Tensor) -> None:
        """Fold in the episodes that just ended and recompute :attr:`probs`.

        Args:
            episodes: ``(K,)`` number of episodes of each type that ended (float or int).
            successes: ``(K,)`` how many of them succeeded.
            mean_stage: ``(K,)`` current mean stage of each type over all envs, in [1, num_stages].
        """
        n = episodes.to(self.success_ema.dtype)
        rate = successes.to(n.dtype) / n.clamp(min=1.0)
        keep = torch.pow(1.0 - self.ema_alpha, n)
        # In place: the env's whole-step CUDA graph keeps the addresses of every state tensor.
        self.success_ema.copy_(keep * self.success_ema + (1.0 - keep) * rate)
        progress = ((mean_stage.to(n.dtype) - 1.0) / (self.num_stages - 1)).clamp(0.0, 1.0)
        score = self.success_weight * (1.0 - self.success_ema) + self.stage_weight * (1.0 - progress)
        soft = torch.softmax(score / self.temperature, dim=0)
        self.probs.copy_(self.min_prob + (1.0 - self.num_types * self.min_prob) * soft)

    def sample(self, n: int) -> torch.Tensor:
        """``(n,)`` int64 type indices drawn from :attr:`probs` (inverse CDF: no host sync)."""
        cdf = torch.cumsum(self.probs, dim=0)
        u = torch.rand(n, device=self.device) * cdf[-1]
        return torch.searchsorted(cdf, u, right=True).clamp_(max=self.num_types - 1)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"success_ema": self.success_ema.clone(), "probs": self.probs.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        for key in ("success_ema", "probs"):
            value = state[key].to(self.device)
            if value.shape != (self.num_types,):
                raise ValueError(f"{key} has shape {tuple(value.shape)}, expected ({self.num_types},)")
            getattr(self, key).copy_(value)
