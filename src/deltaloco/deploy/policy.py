"""The deployable actor: raw proprioception + raw elevation map -> the 12 action means.

:class:`DeployablePolicy` is what gets exported (ONNX, TorchScript) and what ``deltaloco.play`` runs. It
holds copies of a trained :class:`~deltaloco.models.terrain_model.TerrainModel` actor's parts: the
proprio normaliser (rsl-rl ``EmpiricalNormalization``), the terrain encoder (which normalises the map
itself, ``deltaloco.models.map_norm``), the MLP head and the distribution's deterministic output (the
Gaussian's mean). The forward pass is exactly ``TerrainModel.forward(obs)`` with
``obs = cat([p, M.flatten()])``, without the stochastic part.

The trained actor itself comes from :func:`deltaloco.rundir.load_policy` (the one checkpoint loader; it
builds the actor the way ``deltaloco.train`` does with :func:`deltaloco.rundir.build_actor`, no env needed).
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from deltaloco.models.terrain_model import TerrainModel, export_copy
from deltaloco.obs_layout import MAP_CHANNELS, PROPRIO_DIM
from deltaloco.rundir import NUM_ACTIONS, Policy, build_actor, load_policy

__all__ = ["NUM_ACTIONS", "DeployablePolicy", "Policy", "build_actor", "load_policy"]


class DeployablePolicy(nn.Module):
    """Deterministic actor ``(proprio (B, 48), elevation_map (B, H, W, 3) [m]) -> action means (B, 12)``.

    Both inputs are raw (un-normalised) observations in the layout of docs/architecture.md; the
    normalisation of both lives inside. Build it with :meth:`from_actor`.
    """

    def __init__(
        self,
        *,
        normalizer: nn.Module,
        encoder: nn.Module,
        head: nn.Module,
        output: nn.Module,
        map_rows: int,
        map_cols: int,
        map_length_x: float,
        map_length_y: float,
    ) -> None:
        super().__init__()
        self.normalizer, self.encoder, self.head, self.output = normalizer, encoder, head, output
        self.map_rows, self.map_cols = int(map_rows), int(map_cols)
        self.map_length_x, self.map_length_y = float(map_length_x), float(map_length_y)

    @classmethod
    def from_actor(cls, actor: TerrainModel) -> DeployablePolicy:
        """A CPU, eval-mode copy of ``actor``'s inference path (the actor itself is left untouched)."""
        if not isinstance(actor, TerrainModel):
            raise ValueError(f"expected a deltaloco TerrainModel actor, got {type(actor).__name__}")
        if actor.distribution is not None:
            output = actor.distribution.as_deterministic_output_module()
        else:
            output = nn.Identity()
        policy = cls(
            normalizer=copy.deepcopy(actor.obs_normalizer),
            encoder=export_copy(actor.encoder),  # the exportable reference path
            head=copy.deepcopy(actor.mlp),
            output=output,
            map_rows=actor.map_rows,
            map_cols=actor.map_cols,
            map_length_x=actor.map_length_x,
            map_length_y=actor.map_length_y,
        )
        return policy.cpu().eval().requires_grad_(False)

    @property
    def map_shape(self) -> tuple[int, int, int]:
        """``(H, W, 3)``."""
        return self.map_rows, self.map_cols, MAP_CHANNELS

    def forward(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> torch.Tensor:
        """``proprio (B, 48)``, ``elevation_map (B, H, W, 3)`` [m, base frame] -> action means ``(B, 12)``."""
        p = self.normalizer(proprio)
        latent = torch.cat([p, self.encoder(p, elevation_map)], dim=-1)
        return self.output(self.head(latent))

    def act_flat(self, obs: torch.Tensor) -> torch.Tensor:
        """Same as :meth:`forward` for a flat observation ``(B, 48 + H*W*3)`` (the env's layout)."""
        proprio = obs[:, :PROPRIO_DIM]
        return self(proprio, obs[:, PROPRIO_DIM:].reshape(-1, self.map_rows, self.map_cols, MAP_CHANNELS))
