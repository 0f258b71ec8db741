"""Motion-aware encoder layer (paper section 2.2, eqs. 6-10)."""
from __future__ import annotations

import math

import torch
from torch import nn

from gcf_rt.contract import ALPHA, CONTEXT_ATTENTION, CONTEXT_WEIGHT
from gcf_train.layers.additive import additive_scores, pairwise_additive_scores
from gcf_train.layers.dropout import Dropout
from gcf_train.layers.attention import merge_heads, split_heads
from gcf_train.layers.feedforward import FeedForward
from gcf_train.layers.residual import add_and_norm

# Readings of eqs. (9)-(10) (see the README's "Choices where the paper is ambiguous"):
#   literal  - one score per mode, softmax over K, c_k = w_k (v_k + G): eqs. (9)-(10) as printed;
#   pairwise - eq. (9)'s additive score for every pair (k, j), softmax over j,
#              c_k = sum_j a_kj v_j + G: every mode sees the others and gets the same G (2.2.2);
#   dot      - the pairwise reading with a dot product of the context-shifted q and k (eq. 8)
#              instead of the additive score: the same intent at the cost of standard attention.
MAE_ATTENTION_FORMS = ("literal", "pairwise", "dot")


class MotionAwareEncoderLayer(nn.Module):
    """One MAE layer over the K mode tokens.

    Global context (eqs. 6-7): ``alpha = softmax_k(sum tanh(q^g_k + k^g_k) / sqrt(d_k))`` and
    ``G = sum_k alpha_k v^g_k``, per head. Context-aware transformation (eq. 8):
    ``q^ctx = q + G``, ``k^ctx = k + G``, then eqs. (9)-(10) in the reading ``attention`` names
    (`MAE_ATTENTION_FORMS`). Heads are concatenated and projected, then residual + LayerNorm and a
    feed-forward block (``stream_dropout``: ``model.dropout_placement``).
    """

    def __init__(self, d_model: int, heads: int, ffn_mult: int, dropout: float,
                 attention: str = "literal", stream_dropout: bool = False) -> None:
        super().__init__()
        self.heads, self.attention = heads, attention
        self.global_query = nn.Linear(d_model, d_model)
        self.global_key = nn.Linear(d_model, d_model)
        self.global_value = nn.Linear(d_model, d_model)
        self.query = nn.Linear(d_model, d_model)
        self.key = nn.Linear(d_model, d_model)
        self.value = nn.Linear(d_model, d_model)
        self.out = nn.Linear(d_model, d_model)
        self.norm = nn.LayerNorm(d_model)
        self.dropout = Dropout(dropout)
        self.ffn = FeedForward(d_model, ffn_mult, dropout, stream_dropout)
        self.stream_dropout = stream_dropout

    def forward(self, tokens: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """tokens [B, K, d] -> ([B, K, d], maps): ``alpha`` [B, h, K] and, for the literal form,
        ``context_weight`` [B, h, K], else ``context_attention`` [B, h, K, K] (rows sum to 1)."""
        h = self.heads
        alpha = torch.softmax(additive_scores(split_heads(self.global_query(tokens), h),
                                              split_heads(self.global_key(tokens), h)), dim=-1)
        context = (alpha.unsqueeze(-1) * split_heads(self.global_value(tokens), h)).sum(
            2, keepdim=True)  # eq. (6): [B, h, 1, d_k]
        q = split_heads(self.query(tokens), h)
        k = split_heads(self.key(tokens), h)
        v = split_heads(self.value(tokens), h)
        if self.attention == "literal":
            weight = torch.softmax(additive_scores(q + context, k + context, weight=q), dim=-1)
            mixed = weight.unsqueeze(-1) * (v + context)  # eq. (10)
            maps = {CONTEXT_WEIGHT: weight}
        else:
            if self.attention == "pairwise":
                scores = pairwise_additive_scores(q + context, k + context, weight=q)
            else:  # "dot"
                scores = (q + context) @ (k + context).transpose(-1, -2) / math.sqrt(q.shape[-1])
            weight = torch.softmax(scores, dim=-1)  # [B, h, K, K]
            mixed = weight @ v + context  # sum_j a_kj (v_j + G), as rows sum to 1
            maps = {CONTEXT_ATTENTION: weight}
        x = add_and_norm(self.norm, self.dropout, tokens, self.out(merge_heads(mixed)),
                         self.stream_dropout)
        return self.ffn(x), {ALPHA: alpha, **maps}
