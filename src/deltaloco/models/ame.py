"""AME: dense attention-based map encoding (the paper's baseline, after He et al.).

Every map cell is an attention candidate. A two-layer CNN over the normalised elevation channel gives
per-cell features, concatenated with the cell's normalised (x, y, z) to a ``D``-dim token; a linear query
from proprioception attends over all ``H*W`` tokens with multi-head attention; an output projection gives
the embedding. The sizes reproduce the paper's encoder FLOPs exactly (27.570 M at 26x16, 67.910 M at
41x25); docs/encoders.md has the breakdown.

``attention`` (:data:`ATTENTIONS`) picks how the training ``forward`` computes the attention, each the
same function of the same parameters (to rounding):

- ``reference``: keys and values per cell, scores and context as einsums; :meth:`AmeEncoder.forward_with_info`
  (it returns the weights) and exports (:meth:`AmeEncoder.for_export`) always use it.
- ``fused``: keys and values in one product, the attention as ``F.scaled_dot_product_attention``.
- ``folded``: no keys or values at all. Per head ``h``, ``q_h . (W_k,h t_n + b_k,h) = (W_k,h^T q_h) . t_n +
  q_h . b_k,h`` (the last term is the same for every cell), and since the weights sum to one,
  ``sum_n a_hn (W_v,h t_n + b_v,h) = W_v,h (sum_n a_hn t_n) + b_v,h``: the query is folded through ``W_k``
  into token space, the weights pool the tokens, and ``W_v`` maps each head's pooled token. Exact; of the
  ``(B, H*W, D)`` tensors autograd keeps only the tokens, and the attention needs ~4x fewer
  multiply-adds (docs/encoders.md).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from deltaloco.models.common import activation_factory, check_hidden, check_positive_int, choose
from deltaloco.models.map_norm import normalize_map
from deltaloco.obs_layout import PROPRIO_DIM, MapSpec

ATTENTIONS = ("reference", "fused", "folded")
"""``AmeEncoder(attention=...)`` values (module docstring)."""


class AmeEncoder(nn.Module):
    """Dense map attention: ``forward(proprio (B, 48), elevation_map (B, H, W, 3) [m]) -> (B, D)``.

    Defaults: CNN ``5x5 conv 1->16, ELU, 5x5 conv 16->(D-3)`` (zero padded, so one feature per cell),
    ``D = 64``, 16 heads of width 4, per-cell key/value projections ``D -> D``, query ``Linear(48, D)``.
    ``attention``: ``reference``, ``fused`` or ``folded`` (module docstring; assignable, validated).
    """

    def __init__(
        self,
        *,
        map_rows: int,
        map_cols: int,
        map_length_x: float,
        map_length_y: float,
        embed_dim: int = 64,
        num_heads: int = 16,
        cnn_channels: Sequence[int] = (16,),
        kernel_size: int = 5,
        activation: str = "elu",
        attention: str = "reference",
    ) -> None:
        super().__init__()
        self.attention = attention
        self.geometry = MapSpec(map_rows, map_cols, float(map_length_x), float(map_length_y))
        check_positive_int("embed_dim", embed_dim)
        check_positive_int("num_heads", num_heads)
        if embed_dim % num_heads != 0 or embed_dim <= 3:
            raise ValueError(
                f"embed_dim must exceed 3 and be divisible by num_heads={num_heads}, got {embed_dim}"
            )
        if (
            isinstance(kernel_size, bool)
            or not isinstance(kernel_size, int)
            or kernel_size < 1
            or kernel_size % 2 == 0
        ):
            raise ValueError(
                f"kernel_size must be an odd positive int (valid values: 1, 3, 5, ...), got {kernel_size!r}"
            )
        channels = [1, *check_hidden("cnn_channels", cnn_channels), embed_dim - 3]
        act = activation_factory(activation)
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(channels[:-1], channels[1:])):
            layers.append(nn.Conv2d(a, b, kernel_size, padding=kernel_size // 2))
            if i < len(channels) - 2:
                layers.append(act())
        self.cnn = nn.Sequential(*layers)
        self.num_heads, self.head_dim = num_heads, embed_dim // num_heads
        self.out_dim = embed_dim
        self.query = nn.Linear(PROPRIO_DIM, embed_dim)
        self.key = nn.Linear(embed_dim, embed_dim)
        self.value = nn.Linear(embed_dim, embed_dim)
        self.out = nn.Linear(embed_dim, embed_dim)

    @property
    def attention(self) -> str:
        """The :data:`ATTENTIONS` value in use; assignable (validated)."""
        return self._attention

    @attention.setter
    def attention(self, value: str) -> None:
        paths = (AmeEncoder._reference_embedding, AmeEncoder._fused_embedding, AmeEncoder._folded_embedding)
        self._path = choose("attention", value, dict(zip(ATTENTIONS, paths)))
        self._attention = value

    def for_export(self) -> AmeEncoder:
        """A copy on the reference attention (exportable to ONNX and TorchScript as before)."""
        clone = copy.deepcopy(self)
        clone.attention = "reference"
        return clone

    def _tokens(self, elevation_map: torch.Tensor) -> torch.Tensor:
        """Per-cell tokens ``(B, H*W, D)``: CNN features of the normalised z and the normalised xyz."""
        b = elevation_map.shape[0]
        m = normalize_map(elevation_map)
        features = self.cnn(m[..., 2].unsqueeze(1))  # (B, D-3, H, W)
        return torch.cat((features.flatten(2).transpose(1, 2), m.reshape(b, -1, 3)), dim=-1)

    def forward_with_info(
        self, proprio: torch.Tensor, elevation_map: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Embedding ``(B, D)`` and ``{"attention": (B, N_h, H*W)}`` (row-major cells, rows along x)."""
        self.geometry.check(proprio, elevation_map)
        b = proprio.shape[0]
        tokens = self._tokens(elevation_map)
        keys = self.key(tokens).reshape(b, -1, self.num_heads, self.head_dim)
        values = self.value(tokens).reshape(b, -1, self.num_heads, self.head_dim)
        q = self.query(proprio).reshape(b, self.num_heads, self.head_dim)
        logits = torch.einsum("bhe,bnhe->bhn", q, keys) / math.sqrt(self.head_dim)
        attn = torch.softmax(logits, dim=-1)
        context = torch.einsum("bhn,bnhe->bhe", attn, values).reshape(b, -1)
        return self.out(context), {"attention": attn}

    def forward(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> torch.Tensor:
        """``proprio (B, 48)``, ``elevation_map (B, H, W, 3)`` [m, base frame] -> embedding ``(B, D)``."""
        return self._path(self, proprio, elevation_map)

    def _reference_embedding(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> torch.Tensor:
        """``attention="reference"``: :meth:`forward_with_info`'s embedding ``(B, D)``."""
        return self.forward_with_info(proprio, elevation_map)[0]

    def _fused_embedding(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> torch.Tensor:
        """``attention="fused"``: keys and values ``(B, N_h, H*W, e)`` of one product, one attention op."""
        self.geometry.check(proprio, elevation_map)
        b, h, e = proprio.shape[0], self.num_heads, self.head_dim
        tokens = self._tokens(elevation_map)
        # Keys and values in one product (the same sums), attention as one fused op (no logits tensor).
        weight = torch.cat((self.key.weight, self.value.weight))
        bias = torch.cat((self.key.bias, self.value.bias))
        kv = F.linear(tokens, weight, bias).view(b, -1, 2, h, e)
        keys, values = kv[:, :, 0].transpose(1, 2), kv[:, :, 1].transpose(1, 2)  # (B, N_h, H*W, e)
        q = self.query(proprio).view(b, h, 1, e)
        context = F.scaled_dot_product_attention(q, keys, values)  # softmax(q k^T / sqrt(e)) v
        return self.out(context.reshape(b, -1))

    def _folded_embedding(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> torch.Tensor:
        """``attention="folded"``: scores and context from the tokens ``(B, H*W, D)`` themselves (module
        docstring), through ``(B, N_h, D)`` folded queries and pooled tokens; no keys or values."""
        self.geometry.check(proprio, elevation_map)
        b, h, e = proprio.shape[0], self.num_heads, self.head_dim
        tokens = self._tokens(elevation_map)  # (B, H*W, D)
        d = tokens.shape[-1]
        q = self.query(proprio).view(b, h, e)
        # The query through W_k into token space (B, N_h, D), and q_h . b_k,h (B, N_h, 1): the key bias's
        # share of every logit of a head. The softmax ignores it, but keeping it (one number per head)
        # gives the key bias the reference's gradient (zero up to rounding) rather than none.
        folded_query = torch.einsum("bhe,hed->bhd", q, self.key.weight.view(h, e, d))
        shift = (q * self.key.bias.view(h, e)).sum(-1, keepdim=True)
        scale = 1.0 / math.sqrt(e)
        logits = torch.baddbmm(shift, folded_query, tokens.transpose(1, 2), beta=scale, alpha=scale)
        attn = torch.softmax(logits, dim=-1)  # (B, N_h, H*W), the reference's weights
        pooled = torch.bmm(attn, tokens)  # (B, N_h, D): each head's weighted mean token
        context = torch.einsum("bhd,hed->bhe", pooled, self.value.weight.view(h, e, d))
        return self.out((context + self.value.bias.view(h, e)).reshape(b, -1))
