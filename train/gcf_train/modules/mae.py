"""Motion-aware encoder layer (paper section 2.2, eqs. 6-10)."""
from __future__ import annotations

import torch
from torch import nn

from gcf_rt.contract import ALPHA, CONTEXT_WEIGHT
from gcf_train.layers.additive import additive_scores
from gcf_train.layers.attention import merge_heads, split_heads
from gcf_train.layers.feedforward import FeedForward


class MotionAwareEncoderLayer(nn.Module):
    """One MAE layer over the K mode tokens.

    Global context (eqs. 6-7): ``alpha = softmax_k(sum tanh(q^g_k + k^g_k) / sqrt(d_k))`` and
    ``G = sum_k alpha_k v^g_k``, per head. Context-aware transformation (eqs. 8-10), read
    literally with one weight per mode per head as in Fig. 8: ``q^ctx = q + G``, ``k^ctx = k + G``,
    ``s_k = sum tanh(q^ctx_k + k^ctx_k) * q_k / sqrt(d_k)``, ``c_k = softmax_k(s)_k (v_k + G)``.
    Heads are concatenated and projected, then residual + LayerNorm and a feed-forward block.
    """

    def __init__(self, d_model: int, heads: int, ffn_mult: int, dropout: float) -> None:
        super().__init__()
        self.heads = heads
        self.global_query = nn.Linear(d_model, d_model)
        self.global_key = nn.Linear(d_model, d_model)
        self.global_value = nn.Linear(d_model, d_model)
        self.query = nn.Linear(d_model, d_model)
        self.key = nn.Linear(d_model, d_model)
        self.value = nn.Linear(d_model, d_model)
        self.out = nn.Linear(d_model, d_model)
        self.norm = nn.LayerNorm(d_model)
        self.dropout = nn.Dropout(dropout)
        self.ffn = FeedForward(d_model, ffn_mult, dropout)

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """tokens [B, K, d] -> ([B, K, d], {"alpha": [B, h, K], "context_weight": [B, h, K]})."""
        h = self.heads
        alpha = torch.softmax(additive_scores(split_heads(self.global_query(tokens), h),
                                              split_heads(self.global_key(tokens), h)), dim=-1)
        context = (alpha.unsqueeze(-1) * split_heads(self.global_value(tokens), h)).sum(
            2, keepdim=True)  # eq. (6): [B, h, 1, d_k]
        q = split_heads(self.query(tokens), h)
        k = split_heads(self.key(tokens), h)
        v = split_heads(self.value(tokens), h)
        weight = torch.softmax(additive_scores(q + context, k + context, weight=q), dim=-1)
        mixed = weight.unsqueeze(-1) * (v + context)  # eq. (10)
        x = self.norm(tokens + self.dropout(self.out(merge_heads(mixed))))
        return self.ffn(x), {ALPHA: alpha, CONTEXT_WEIGHT: weight}
