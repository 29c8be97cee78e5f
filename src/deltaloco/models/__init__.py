"""Terrain encoders (DELTA and its ablations, AME, MLP), map normalisation and patch sampling.

Every encoder maps ``(proprio (B, 48), elevation_map (B, H, W, 3) [m])`` to ``(B, out_dim)`` and is
built by Hydra from ``conf/encoder/<name>.yaml`` with the map shape passed at instantiate time.
"""

from deltaloco.models.ame import AmeEncoder
from deltaloco.models.delta import DeltaEncoder
from deltaloco.models.mlp_encoder import MlpEncoder

__all__ = ["AmeEncoder", "DeltaEncoder", "MlpEncoder"]
