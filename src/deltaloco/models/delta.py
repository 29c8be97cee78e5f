"""DELTA: Deformable Elevation-based Local Terrain Attention (paper, Method section).

A proprioceptive query ``q_0`` is refined through ``L`` deformable terrain-attention layers. In each
layer every head ``h`` places ``K`` sampling points: query-conditioned offsets move the carried raw
references ``r_l`` to ``r~_l``, a bounded scout patch at ``s0 = b(r~_l)`` proposes a geometry-aware
refinement ``r_{l+1} = r~_l + dr``, tokens are encoded from patches at ``s_l = b(r_{l+1})`` (an adaptive
centre/context patch in the last layer), and single-query multi-head cross-attention with head-specific
keys/values updates the query. ``q_L`` is the terrain embedding. Design choices the paper leaves open
are listed, with reasons, in docs/encoders.md.

How the map is sampled is chosen by ``sampler`` from :data:`SAMPLERS`: ``reference`` (``grid_sample``,
:mod:`deltaloco.models.patch_sampling`) or ``fused`` (one warp kernel per sampling call,
:mod:`deltaloco.models.fused_sampling`, plus fewer kernels around it), or ``auto`` (the default: fused
for a map on cuda, the reference elsewhere, decided per call). Both compute the same function with the
same parameters and buffers; only the reference exports (:meth:`DeltaEncoder.for_export`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from deltaloco.config import resolve_execution
from deltaloco.models.common import RMS_EPS, check_hidden, check_positive_int, choose, mlp, rms_norm
from deltaloco.models.fused_sampling import fused_patch_inputs
from deltaloco.models.map_norm import normalize_map
from deltaloco.models.patch_sampling import (
    centre_relative,
    channels_first,
    patch_offsets,
    sample_patch_inputs,
)
from deltaloco.obs_layout import PROPRIO_DIM as _PROPRIO_DIM
from deltaloco.obs_layout import MapSpec

KV_ROW_BLOCKS = 64
"""At most this many row blocks per head in :meth:`DeformableAttentionLayer.attend_fused`'s keys/values
product (a power of two; :func:`kv_row_blocks`)."""


def kv_row_blocks(rows: int) -> int:
    """The largest power-of-two divisor of ``rows`` up to :data:`KV_ROW_BLOCKS`, found by halving: with
    ``rows`` symbolic (``torch.compile`` with dynamic shapes) each test becomes a guard on its
    divisibility, where ``math.gcd`` broke the graph (and a compiled step into many)."""
    blocks = KV_ROW_BLOCKS
    while rows % blocks != 0:
        blocks //= 2
    return blocks


def base_grid_shape(num_points: int, aspect: float) -> tuple[int, int]:
    """``(n_x, n_y)`` with ``n_x * n_y == num_points`` whose ratio ``n_x / n_y`` is closest (in log) to
    ``aspect`` (the x/y ratio of the valid centre region), e.g. ``(8, 4)`` for 32 points, aspect 2.4."""
    best = (num_points, 1)
    for n_y in range(1, num_points + 1):
        if num_points % n_y == 0:
            n_x = num_points // n_y
            if abs(math.log(n_x / n_y / aspect)) < abs(math.log(best[0] / best[1] / aspect)):
                best = (n_x, n_y)
    return best


def initial_references(
    num_heads: int, num_points: int, bound: torch.Tensor, jitter: float, seed: int
) -> torch.Tensor:
    """Fixed raw references ``r_0`` ``(N_h, K, 2)`` [m]: a regular grid over the valid centre region,
    jittered by ``U(-jitter, jitter)`` grid spacings, dealt to heads by a seeded random permutation,
    then mapped to raw space with ``b^-1(p) = l * atanh(p / l)`` so that ``b(r_0)`` is the grid."""
    total = num_heads * num_points
    lx, ly = float(bound[0]), float(bound[1])
    n_x, n_y = base_grid_shape(total, lx / ly)
    gen = torch.Generator().manual_seed(seed)
    ax = torch.linspace(-lx, lx, 2 * n_x + 1, dtype=torch.float64)[1::2]
    ay = torch.linspace(-ly, ly, 2 * n_y + 1, dtype=torch.float64)[1::2]
    gx, gy = torch.meshgrid(ax, ay, indexing="ij")
    grid = torch.stack((gx.reshape(-1), gy.reshape(-1)), dim=-1)
    spacing = torch.tensor([2 * lx / n_x, 2 * ly / n_y], dtype=torch.float64)
    grid = grid + (torch.rand(total, 2, generator=gen, dtype=torch.float64) * 2 - 1) * jitter * spacing
    grid = grid[torch.randperm(total, generator=gen)]
    lim = bound.to(torch.float64)
    raw = lim * torch.atanh((grid / lim).clamp(-0.95, 0.95))
    return raw.reshape(num_heads, num_points, 2).to(torch.float32)


class _PatchEncoder(nn.Module):
    """A patch token ``[features(centre-relative z) ; centre xyz]`` -> ``(B, N, D)``; subclasses give the
    features and :attr:`block_order`, the order of patch points they would rather read."""

    block_order: torch.Tensor

    def forward(
        self,
        patch_z: torch.Tensor,
        centre_xyz: torch.Tensor,
        *,
        relative: bool = False,
        blocked: bool = False,
    ) -> torch.Tensor:
        """``patch_z (B, N, P*P)`` and ``centre_xyz (B, N, 3)``, normalised -> token ``(B, N, D)``.

        ``relative``: ``patch_z`` is already centre-relative. ``blocked``: its points are in
        :attr:`block_order` rather than row-major."""
        rel = patch_z if relative else centre_relative(patch_z)
        return torch.cat((self.features(rel, blocked), centre_xyz), dim=-1)

    def features(self, relative_z: torch.Tensor, blocked: bool) -> torch.Tensor:
        raise NotImplementedError


class PatchTokenEncoder(_PatchEncoder):
    """Terrain token from a ``P x P`` patch: ``[MLP(centre-relative z) ; centre xyz]`` -> ``(..., D)``
    (inputs from :func:`~deltaloco.models.patch_sampling.sample_patch_inputs`).

    Used with the shared scout MLP (scout patches and the token patches of layers ``0..L-2``) and, with
    a ``9 x 9`` patch, as the final layer's plain encoder when adaptive patch encoding is off."""

    def __init__(self, *, patch: int, embed_dim: int, hidden: Sequence[int], activation: str) -> None:
        super().__init__()
        self.net = mlp(patch * patch, hidden, embed_dim - 3, activation)
        self.register_buffer("block_order", torch.arange(patch * patch), persistent=False)  # row-major

    def features(self, relative_z: torch.Tensor, blocked: bool) -> torch.Tensor:
        return self.net(relative_z)


class AdaptivePatchEncoder(_PatchEncoder):
    """Final-layer centre/context token: ``c = f_c(centre)``, ``u = f_ctx(context)``,
    ``eta = sigmoid(f_g([c; u]))``, ``phi = c + eta * P_ctx(u)``, token ``[phi; centre xyz]``."""

    def __init__(
        self,
        *,
        patch: int,
        centre: int,
        embed_dim: int,
        centre_hidden: Sequence[int],
        context_hidden: Sequence[int],
        activation: str,
    ) -> None:
        super().__init__()
        feat = embed_dim - 3
        lo = (patch - centre) // 2
        rows = torch.arange(patch).reshape(-1, 1).expand(patch, patch)
        cols = torch.arange(patch).reshape(1, -1).expand(patch, patch)
        inner = ((rows >= lo) & (rows < lo + centre) & (cols >= lo) & (cols < lo + centre)).reshape(-1)
        self.register_buffer("centre_index", torch.nonzero(inner).reshape(-1), persistent=False)
        self.register_buffer("context_index", torch.nonzero(~inner).reshape(-1), persistent=False)
        # Centre block first: a patch sampled in this order splits into views, without gathers.
        self.register_buffer(
            "block_order", torch.cat((self.centre_index, self.context_index)), persistent=False
        )
        self.f_c = mlp(centre * centre, centre_hidden, feat, activation)
        # u feeds both the gate and P_ctx; the activation keeps P_ctx(u) from collapsing into f_ctx.
        self.f_ctx = mlp(
            patch * patch - centre * centre, context_hidden, feat, activation, final_activation=True
        )
        self.f_g = nn.Linear(2 * feat, 1)
        self.p_ctx = nn.Linear(feat, feat)

    def features(self, relative_z: torch.Tensor, blocked: bool) -> torch.Tensor:
        """``phi (B, N, D-3)``; the centre and context are views of a blocked patch, gathers otherwise."""
        if blocked:
            centre, context = relative_z.split(
                [self.centre_index.numel(), self.context_index.numel()], dim=-1
            )
        else:
            centre = relative_z.index_select(-1, self.centre_index)
            context = relative_z.index_select(-1, self.context_index)
        c = self.f_c(centre)
        u = self.f_ctx(context)
        eta = torch.sigmoid(self.f_g(torch.cat((c, u), dim=-1)))
        return c + eta * self.p_ctx(u)


class DeformableAttentionLayer(nn.Module):
    """One layer's learned parts: offset head ``W_s``, refinement ``MLP_r``, head-specific K/V, ``W_o``,
    residual + LN + FFN + LN. Sampling and token encoding are driven by :class:`DeltaEncoder`."""

    def __init__(
        self,
        *,
        embed_dim: int,
        num_heads: int,
        num_points: int,
        refine_hidden: Sequence[int],
        ffn_hidden: Sequence[int],
        activation: str,
        query_offsets: bool,
        refinement: bool,
    ) -> None:
        super().__init__()
        self.num_heads, self.head_dim = num_heads, embed_dim // num_heads
        self.offset = nn.Linear(embed_dim, num_heads * num_points * 2) if query_offsets else None
        self.refine = mlp(2 * embed_dim, refine_hidden, 2, activation) if refinement else None
        # Zero-initialised offset heads: training starts from the base grid (tanh'(0) = 1 keeps gradients).
        for head in (self.offset, None if self.refine is None else self.refine[-1]):
            if head is not None:
                nn.init.zeros_(head.weight)
                nn.init.zeros_(head.bias)
        bound = 1.0 / math.sqrt(embed_dim)
        self.w_k = nn.Parameter(torch.empty(num_heads, embed_dim, self.head_dim).uniform_(-bound, bound))
        self.w_v = nn.Parameter(torch.empty(num_heads, embed_dim, self.head_dim).uniform_(-bound, bound))
        self.b_k = nn.Parameter(torch.zeros(num_heads, 1, self.head_dim))
        self.b_v = nn.Parameter(torch.zeros(num_heads, 1, self.head_dim))
        self.out = nn.Linear(embed_dim, embed_dim)
        self.norm1 = nn.LayerNorm(embed_dim)
        self.ffn = mlp(embed_dim, ffn_hidden, embed_dim, activation)
        self.norm2 = nn.LayerNorm(embed_dim)

    def attend(self, query: torch.Tensor, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``query (B, D)``, ``tokens (B, N_h, K, D)`` (head h's tokens only feed head h) ->
        (next query ``(B, D)``, attention ``(B, N_h, K)``)."""
        b = query.shape[0]
        keys = torch.einsum("bhkd,hde->bhke", tokens, self.w_k) + self.b_k
        values = rms_norm(torch.einsum("bhkd,hde->bhke", tokens, self.w_v) + self.b_v)
        q = query.reshape(b, self.num_heads, self.head_dim)
        logits = torch.einsum("bhe,bhke->bhk", q, keys) / math.sqrt(self.head_dim)
        attn = torch.softmax(logits, dim=-1)
        context = torch.einsum("bhk,bhke->bhe", attn, values).reshape(b, -1)
        return self._update(query, context), attn

    def attend_fused(self, query: torch.Tensor, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`attend` in fewer kernels, with the same products and sums: keys and values of every head
        in one batched product that adds the bias (row-blocked: :data:`KV_ROW_BLOCKS`), the RMS norm as one
        op, and the scores and the context as broadcast multiply-sums over the head dim / the K points.
        Those two are ``(N_h B)`` products of ``K x e`` by ``e`` (e = 16, K = 8): as batched matrix
        products they ran as tens of thousands of tiny GEMMs, the largest share of the encoder's GPU time;
        as elementwise work they are memory-bound and cheap. The FLOPs are the same
        (:func:`deltaloco.flops.count_flops` counts the architecture on the reference path; the profiler's
        matrix-product count sees fewer here)."""
        b, h, k, d = tokens.shape
        e = self.head_dim
        # Each head's B*K token rows in `blocks` row blocks, the head's weight repeated per block: the
        # weight gradient is then (N_h blocks) small products plus a sum over the blocks, instead of N_h
        # products with a B*K-long reduction (a few thread blocks each, on a GPU the slowest kernels of
        # the step).
        blocks = kv_row_blocks(b * k)
        weight = torch.cat((self.w_k, self.w_v), dim=-1).repeat_interleave(blocks, 0)  # (N_h s, D, 2e)
        bias = torch.cat((self.b_k, self.b_v), dim=-1).repeat_interleave(blocks, 0)  # (N_h s, 1, 2e)
        per_head = tokens.transpose(0, 1).reshape(h * blocks, b * k // blocks, d)
        keys, values = torch.baddbmm(bias, per_head, weight).view(h, b, k, 2 * e).split(e, dim=-1)
        values = F.rms_norm(values, (e,), eps=RMS_EPS)
        q = query.view(b, h, e).transpose(0, 1).unsqueeze(2)  # (N_h, B, 1, e)
        logits = (keys * q).sum(-1) / math.sqrt(e)  # (N_h, B, K)
        attn = torch.softmax(logits, dim=-1)
        context = (attn.unsqueeze(-1) * values).sum(2)  # (N_h, B, e)
        return self._update(query, context.transpose(0, 1).reshape(b, -1)), attn.transpose(0, 1)

    def _update(self, query: torch.Tensor, context: torch.Tensor) -> torch.Tensor:
        """Output projection, residual + LN, FFN, residual + LN: the next query ``(B, D)``."""
        q_hat = self.norm1(query + self.out(context))
        return self.norm2(q_hat + self.ffn(q_hat))


class ReferenceSampler:
    """DELTA's reference path: two ``grid_sample`` calls per sampling
    (:func:`~deltaloco.models.patch_sampling.sample_patch_inputs`) on the channels-first map, the
    centre-relative patch and the adaptive patch's centre/context split as separate ops, keys and
    values as two products. Exports to ONNX and TorchScript."""

    def read(self, normalised_map: torch.Tensor) -> torch.Tensor:
        """What :meth:`patch` samples, from the normalised map ``(B, H, W, 3)``."""
        return channels_first(normalised_map)

    def patch(
        self, grid: torch.Tensor, centres: torch.Tensor, offsets: torch.Tensor, geometry: MapSpec
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(centre-relative z (B, N, Q), centre xyz (B, N, 3))`` at ``centres (B, N, 2)`` [m]."""
        patch_z, centre_xyz = sample_patch_inputs(
            grid, centres, offsets, geometry.length_x, geometry.length_y
        )
        return centre_relative(patch_z), centre_xyz

    def final_offsets(self, encoder: DeltaEncoder) -> torch.Tensor:
        """The final layer's patch offsets, in the order :meth:`final_tokens` expects."""
        return encoder.final_offsets

    def final_tokens(
        self, final: nn.Module, relative_z: torch.Tensor, centre_xyz: torch.Tensor
    ) -> torch.Tensor:
        """The final layer's tokens from the patch sampled at :meth:`final_offsets`."""
        return final(relative_z, centre_xyz, relative=True)

    def attend(self, layer: DeformableAttentionLayer) -> Callable:
        """The layer's attention step ``(query, tokens) -> (query, attention)``."""
        return layer.attend


class FusedSampler(ReferenceSampler):
    """DELTA's fused path: each sampling call is one warp kernel
    (:func:`~deltaloco.models.fused_sampling.fused_patch_inputs`) reading the channels-last map in
    place and returning the patch already centre-relative; the final patch comes out centre block
    first (split by views, no gather); attention by :meth:`DeformableAttentionLayer.attend_fused`.
    Same arithmetic as :class:`ReferenceSampler`, fewer kernels; no gradient w.r.t. the map."""

    def read(self, normalised_map: torch.Tensor) -> torch.Tensor:
        return normalised_map

    def patch(
        self, grid: torch.Tensor, centres: torch.Tensor, offsets: torch.Tensor, geometry: MapSpec
    ) -> tuple[torch.Tensor, torch.Tensor]:
        return fused_patch_inputs(
            grid,
            centres,
            offsets,
            geometry.length_x,
            geometry.length_y,
            layout="channels_last",
            relative=True,
        )

    def final_offsets(self, encoder: DeltaEncoder) -> torch.Tensor:
        return encoder.final_offsets_blocked

    def final_tokens(
        self, final: nn.Module, relative_z: torch.Tensor, centre_xyz: torch.Tensor
    ) -> torch.Tensor:
        return final(relative_z, centre_xyz, relative=True, blocked=True)

    def attend(self, layer: DeformableAttentionLayer) -> Callable:
        return layer.attend_fused


SAMPLERS: dict[str, ReferenceSampler] = {"reference": ReferenceSampler(), "fused": FusedSampler()}
"""The computation paths of ``DeltaEncoder(sampler=...)``: how DELTA samples the map (the same function
either way)."""

SAMPLER_CHOICES = ("auto", *sorted(SAMPLERS))
"""Every ``sampler`` value: a :data:`SAMPLERS` path or ``auto`` (resolved per call on the map's device by
:func:`deltaloco.config.resolve_execution`)."""


class DeltaEncoder(nn.Module):
    """DELTA terrain encoder: ``forward(proprio (B, 48), elevation_map (B, H, W, 3) [m]) -> (B, D)``.

    Defaults are the paper's settings (L=3, D=64, N_h=4, K=8, P_s=3, P=9, centre 3x3, patch step
    0.08 m, gamma=0.25, scout/refinement MLPs [64], FFN [256]). Sampling locations are metres in the
    base frame. Ablations: ``scout_refinement=False`` (no scout patch or ``MLP_r``: ``s = b(r~)``),
    ``adaptive_patch=False`` (final layer: one MLP on the plain 9x9 centre-relative patch),
    ``deformable=False`` (fixed sampling at ``b(r_0)`` in every layer; requires
    ``scout_refinement=False``, since a scout refinement is itself a deformation).

    ``sampler`` (:data:`SAMPLERS` or ``auto``: fused on cuda, reference elsewhere); it changes how the
    forward pass is computed, not what (same parameters, buffers and ``state_dict``; switch it any time by
    assigning :attr:`sampler`). The fused sampler gives no gradient w.r.t. the elevation map.
    """

    def __init__(
        self,
        *,
        map_rows: int,
        map_cols: int,
        map_length_x: float,
        map_length_y: float,
        num_layers: int = 3,
        embed_dim: int = 64,
        num_heads: int = 4,
        num_points: int = 8,
        scout_patch: int = 3,
        final_patch: int = 9,
        centre_patch: int = 3,
        patch_step: float = 0.08,
        offset_scale: float = 0.25,
        query_hidden: Sequence[int] = (),
        scout_hidden: Sequence[int] = (64,),
        refine_hidden: Sequence[int] = (64,),
        centre_hidden: Sequence[int] = (64,),
        context_hidden: Sequence[int] = (),
        final_hidden: Sequence[int] = (64,),
        ffn_hidden: Sequence[int] = (256,),
        activation: str = "elu",
        reference_jitter: float = 0.1,
        reference_seed: int = 0,
        scout_refinement: bool = True,
        adaptive_patch: bool = True,
        deformable: bool = True,
        sampler: str = "auto",
    ) -> None:
        super().__init__()
        self.sampler = sampler
        self.geometry = MapSpec(map_rows, map_cols, float(map_length_x), float(map_length_y))
        for name, value in (("num_layers", num_layers), ("embed_dim", embed_dim), ("num_heads", num_heads)):
            check_positive_int(name, value)
        check_positive_int("num_points", num_points)
        if embed_dim % num_heads != 0 or embed_dim <= 3:
            raise ValueError(
                f"embed_dim must exceed 3 and be divisible by num_heads={num_heads}, got {embed_dim}"
            )
        if not 0 < centre_patch < final_patch or centre_patch % 2 == 0:
            raise ValueError(
                f"centre_patch must be odd and smaller than final_patch={final_patch}, got {centre_patch}"
            )
        if not offset_scale > 0 or not reference_jitter >= 0 or not reference_jitter < 0.5:
            raise ValueError(
                f"offset_scale must be > 0 [m] and reference_jitter in [0, 0.5) grid spacings, "
                f"got {offset_scale!r}, {reference_jitter!r}"
            )
        if not deformable and scout_refinement:
            raise ValueError(
                "deformable=False (fixed sampling) removes all offsets, so scout_refinement must be False; "
                "valid combinations: deformable=True with scout_refinement in {True, False}, or both False"
            )
        flags = (
            ("scout_refinement", scout_refinement),
            ("adaptive_patch", adaptive_patch),
            ("deformable", deformable),
        )
        for name, value in flags:
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be True or False, got {value!r}")
        hidden = {
            k: check_hidden(k, v)
            for k, v in dict(
                query_hidden=query_hidden,
                scout_hidden=scout_hidden,
                refine_hidden=refine_hidden,
                centre_hidden=centre_hidden,
                context_hidden=context_hidden,
                final_hidden=final_hidden,
                ffn_hidden=ffn_hidden,
            ).items()
        }
        self.num_layers, self.num_heads, self.num_points = num_layers, num_heads, num_points
        self.out_dim = embed_dim
        self.offset_scale = float(offset_scale)
        self.scout_refinement, self.adaptive_patch, self.deformable = (
            scout_refinement,
            adaptive_patch,
            deformable,
        )

        # Every patch centre s satisfies |s| < l, so the largest patch (half-width h) stays on the map.
        half_width = (max(scout_patch, final_patch) - 1) / 2 * patch_step
        bound = torch.tensor([map_length_x / 2 - half_width, map_length_y / 2 - half_width])
        if not bool((bound > 0).all()):
            raise ValueError(
                f"a {max(scout_patch, final_patch)}x{max(scout_patch, final_patch)} patch with step "
                f"{patch_step} m does not fit in a {map_length_x} x {map_length_y} m map; "
                f"valid: map lengths > {2 * half_width:.3f} m"
            )
        self.register_buffer("bound", bound)
        self.register_buffer("scout_offsets", patch_offsets(scout_patch, patch_step))
        self.register_buffer("final_offsets", patch_offsets(final_patch, patch_step))
        self.register_buffer(
            "reference", initial_references(num_heads, num_points, bound, reference_jitter, reference_seed)
        )

        self.query = nn.Sequential(
            mlp(_PROPRIO_DIM, hidden["query_hidden"], embed_dim, activation), nn.LayerNorm(embed_dim)
        )
        self.scout = PatchTokenEncoder(
            patch=scout_patch, embed_dim=embed_dim, hidden=hidden["scout_hidden"], activation=activation
        )
        if adaptive_patch:
            self.final = AdaptivePatchEncoder(
                patch=final_patch,
                centre=centre_patch,
                embed_dim=embed_dim,
                centre_hidden=hidden["centre_hidden"],
                context_hidden=hidden["context_hidden"],
                activation=activation,
            )
        else:
            self.final = PatchTokenEncoder(
                patch=final_patch, embed_dim=embed_dim, hidden=hidden["final_hidden"], activation=activation
            )
        # The final patch's offsets in the order of the final encoder's block_order (the fused sampler).
        self.register_buffer(
            "final_offsets_blocked", self.final_offsets[self.final.block_order].clone(), persistent=False
        )
        self.layers = nn.ModuleList(
            DeformableAttentionLayer(
                embed_dim=embed_dim,
                num_heads=num_heads,
                num_points=num_points,
                refine_hidden=hidden["refine_hidden"],
                ffn_hidden=hidden["ffn_hidden"],
                activation=activation,
                query_offsets=deformable,
                refinement=scout_refinement,
            )
            for _ in range(num_layers)
        )

    def bound_locations(self, raw: torch.Tensor) -> torch.Tensor:
        """``b(r) = l * tanh(r / l)`` per axis: raw references ``(..., 2)`` [m] -> patch centres [m]."""
        return self.bound * torch.tanh(raw / self.bound)

    @property
    def sampler(self) -> str:
        """The :data:`SAMPLERS` name in use, or ``auto``; assignable (validated)."""
        return self._sampler_name

    @sampler.setter
    def sampler(self, value: str) -> None:
        # None: "auto", resolved per call on the map's device
        self._path = choose("sampler", value, {name: SAMPLERS.get(name) for name in SAMPLER_CHOICES})
        self._sampler_name = value

    def for_export(self) -> DeltaEncoder:
        """A copy on the reference sampler (``grid_sample``, exportable to ONNX and TorchScript)."""
        clone = copy.deepcopy(self)
        clone.sampler = "reference"
        return clone

    def forward_with_info(
        self, proprio: torch.Tensor, elevation_map: torch.Tensor
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Embedding ``(B, D)`` and a dict of ``(B, L, N_h, K, 2)`` [m, base frame] tensors
        ``sampling_locations`` (s_l), ``scout_locations`` (s0_l), ``refined_references`` (r_{l+1}),
        plus ``attention (B, L, N_h, K)``. Without scouts, scout locations equal sampling locations."""
        steps: list[tuple[torch.Tensor, ...]] = []
        query = self._encode(proprio, elevation_map, steps)
        b = query.shape[0]
        shape = (b, self.num_layers, self.num_heads, self.num_points, 2)
        samples, scouts, refs, attns = zip(*steps)
        info = {
            "sampling_locations": torch.stack(samples, 1).reshape(shape),
            "scout_locations": torch.stack(scouts, 1).reshape(shape),
            "refined_references": torch.stack(refs, 1).reshape(shape),
            "attention": torch.stack(attns, 1),
        }
        return query, info

    def forward(self, proprio: torch.Tensor, elevation_map: torch.Tensor) -> torch.Tensor:
        """``proprio (B, 48)``, ``elevation_map (B, H, W, 3)`` [m, base frame] -> embedding ``(B, D)``."""
        return self._encode(proprio, elevation_map, None)

    def _encode(self, proprio: torch.Tensor, elevation_map: torch.Tensor, steps: list | None) -> torch.Tensor:
        """The embedding; appends ``(s_l, s0_l, r_{l+1}, attention_l)`` of every layer to ``steps``
        unless it is None (the training path builds no info)."""
        g = self.geometry
        g.check(proprio, elevation_map)
        path = self._path or SAMPLERS[resolve_execution("auto", elevation_map.device)]
        b, n = proprio.shape[0], self.num_heads * self.num_points
        grid = path.read(normalize_map(elevation_map))
        query = self.query(proprio)
        raw = self.reference.reshape(1, n, 2).expand(b, n, 2)
        for index, layer in enumerate(self.layers):
            if layer.offset is not None:
                raw = raw + self.offset_scale * torch.tanh(layer.offset(query)).reshape(b, n, 2)
            scout = self.bound_locations(raw)
            if layer.refine is not None:
                patch = path.patch(grid, scout, self.scout_offsets, g)
                pair = torch.cat(
                    (query.unsqueeze(1).expand(b, n, query.shape[1]), self.scout(*patch, relative=True)),
                    dim=-1,
                )
                raw = raw + self.offset_scale * torch.tanh(layer.refine(pair))
                centres = self.bound_locations(raw)
            else:
                centres = scout
            if index == self.num_layers - 1:
                patch = path.patch(grid, centres, path.final_offsets(self), g)
                tokens = path.final_tokens(self.final, *patch)
            else:
                patch = path.patch(grid, centres, self.scout_offsets, g)
                tokens = self.scout(*patch, relative=True)
            tokens = tokens.reshape(b, self.num_heads, self.num_points, -1)
            query, attn = path.attend(layer)(query, tokens)
            if steps is not None:
                steps.append((centres, scout, raw, attn))
        return query
