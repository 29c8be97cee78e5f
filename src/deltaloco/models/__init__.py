"""Terrain encoders (DELTA and its ablations, AME, MLP), map normalisation and patch sampling.

Every encoder maps ``(proprio (B, 48), elevation_map (B, H, W, 3) [m])`` to ``(B, out_dim)`` and is
built by Hydra from ``conf/encoder/<name>.yaml`` with the map shape passed at instantiate time.
"""

from deltaloco.models.ame import ATTENTIONS, AmeEncoder
from deltaloco.models.delta import SAMPLERS, DeltaEncoder
from deltaloco.models.mlp_encoder import MlpEncoder

EXECUTION_OPTIONS: dict[str, tuple[str, ...]] = {"sampler": tuple(SAMPLERS), "attention": ATTENTIONS}
"""The computation paths of each :data:`deltaloco.config.ENCODER_EXECUTION_KEYS` key (DELTA's ``sampler``,
which also takes ``auto``: :func:`deltaloco.config.resolve_execution`; AME's ``attention``): how an encoder
computes, never what."""

__all__ = ["EXECUTION_OPTIONS", "AmeEncoder", "DeltaEncoder", "MlpEncoder"]
