"""Hierarchical interaction decoder layer (paper section 2.3, eqs. 12-19)."""
from __future__ import annotations

import torch
from torch import nn

from gcf_rt.contract import BETA, CROSS_ENHANCED, CROSS_STANDARD, GATE
from gcf_train.layers.additive import additive_scores
from gcf_train.layers.dropout import Dropout
from gcf_train.layers.attention import MultiHeadAttention, masked_softmax, merge_heads, split_heads
from gcf_train.layers.feedforward import FeedForward
from gcf_train.layers.residual import add_and_norm

# G^neig as eq. (13) writes it ("none"), or through a LayerNorm onto c_k's scale ("layernorm").
HID_CONTEXT_NORMS = ("none", "layernorm")


class HierarchicalInteractionLayer(nn.Module):
    """Dual-path cross-attention from mode features to neighbour embeddings.

    Neighbour context (eqs. 13-14): ``beta = masked softmax_i(sum tanh(q_i + k_i) / sqrt(d_k))``
    per head, ``G^neig = sum_i beta_i N_i``. Enhancement (eq. 15): ``c^enh = c + lambda G^neig``,
    ``lambda = l_min + (l_max - l_min) sigmoid(l_raw)``. ``context_norm="layernorm"`` puts G^neig
    through a LayerNorm first: G^neig is a convex mix of raw neighbour embeddings while c_k comes
    out of a LayerNorm, so without it the shared context can swamp the mode. Both paths use the same cross-attention
    parameters (eqs. 12, 16). Gate (eq. 17) ``g = sigmoid(Linear(c))``, fusion (eq. 18), residual +
    LayerNorm (eq. 19), then the feed-forward block (expansion x2, section 3.1.3).
    ``stream_dropout`` and ``query_key`` (of the shared cross-attention): as in
    `CrossAttentionDecoderLayer`.
    """

    def __init__(self, d_model: int, heads: int, ffn_mult: int, dropout: float,
                 lambda_min: float, lambda_max: float, gate: str,
                 context_norm: str = "none", stream_dropout: bool = False,
                 query_key: str = "linear") -> None:
        super().__init__()
        self.heads = heads
        self.cross = MultiHeadAttention(d_model, heads, dropout, query_key)
        self.context_query = nn.Linear(d_model, d_model)
        self.context_key = nn.Linear(d_model, d_model)
        self.context_norm = nn.LayerNorm(d_model) if context_norm == "layernorm" else nn.Identity()
        self.lambda_raw = nn.Parameter(torch.zeros(()))
        self.lambda_min, self.lambda_max = lambda_min, lambda_max
        self.gate = nn.Linear(d_model, 1 if gate == "scalar" else d_model)
        self.norm = nn.LayerNorm(d_model)
        self.dropout = Dropout(dropout)
        self.ffn = FeedForward(d_model, ffn_mult, dropout, stream_dropout)
        self.stream_dropout = stream_dropout

    @property
    def fusion_weight(self) -> torch.Tensor:
        """Bounded lambda of eq. (15)."""
        return self.lambda_min + (self.lambda_max - self.lambda_min) * torch.sigmoid(
            self.lambda_raw)

    def forward(self, modes: torch.Tensor, neighbors: torch.Tensor,
                mask: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """modes [B, M, d], neighbors [B, N, d], mask [B, N] -> [B, M, d] and attention maps."""
        h = self.heads
        scores = additive_scores(split_heads(self.context_query(neighbors), h),
                                 split_heads(self.context_key(neighbors), h))
        beta = masked_softmax(scores, mask[:, None, :])  # [B, h, N]
        context = self.context_norm(merge_heads((beta.unsqueeze(-1) * split_heads(
            neighbors, h)).sum(2, keepdim=True)))  # eq. (13): [B, 1, d]
        standard, standard_map = self.cross(modes, neighbors, mask)
        enhanced, enhanced_map = self.cross(modes + self.fusion_weight * context, neighbors, mask)
        gate = torch.sigmoid(self.gate(modes))
        fused = gate * standard + (1.0 - gate) * enhanced
        x = add_and_norm(self.norm, self.dropout, modes, fused, self.stream_dropout)
        return self.ffn(x), {BETA: beta, GATE: gate, CROSS_STANDARD: standard_map,
                             CROSS_ENHANCED: enhanced_map}
