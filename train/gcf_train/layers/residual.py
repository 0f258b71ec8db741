"""The post-norm residual join of every layer, and where its dropout goes
(``model.dropout_placement``)."""
from __future__ import annotations

import torch
from torch import nn

from gcf_train.layers.dropout import Dropout

# "update": LayerNorm(x + dropout(f(x))), the transformer's own placement (every shipped model);
# "stream": dropout(LayerNorm(x + f(x))), TUTR's: the whole residual stream after the norm, and no
# dropout inside the feed-forward block.
DROPOUT_PLACEMENTS = ("update", "stream")


def add_and_norm(norm: nn.LayerNorm, dropout: Dropout, x: torch.Tensor, update: torch.Tensor,
                 on_stream: bool) -> torch.Tensor:
    """``x`` joined with its sublayer's ``update``, dropout placed per ``on_stream``. Dropout is
    the identity in eval mode, so the two placements export the same graph."""
    return dropout(norm(x + update)) if on_stream else norm(x + dropout(update))
