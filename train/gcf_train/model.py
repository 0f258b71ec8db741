"""GContextFormer: one model class whose encoder and decoder are config switches.

Base = standard/standard (TUTR-style), G-MAE = mae/standard, G-HID = standard/hid, GCF = mae/hid.

Mode pre-selection (``model.preselect = M``, a cost switch beyond the paper): a cheap scorer on the
mode tokens of eq. (4) ranks all K modes and the encoder layers run on the best M only; the
encoder's class score refines the cheap one. ``preselect = 0`` (M = K) is the paper's model.

Regression head (``model.regression_head``): "absolute" is eq. (22) as written, the trajectory
itself; "residual" (the default, every shipped model) adds the decoded mode to it (`decode`).
"""
from __future__ import annotations

import math

import torch
from torch import nn

from gcf_rt.contract import DECODER, ENCODER, attention_map_key
from gcf_rt.errors import GcfError
from gcf_rt.spec import SceneSpec
from gcf_train.config import ModelConfig
from gcf_train.modules.hid import HierarchicalInteractionLayer
from gcf_train.modules.mae import MotionAwareEncoderLayer
from gcf_train.modules.transformer import CrossAttentionDecoderLayer, SelfAttentionEncoderLayer


class GContextFormer(nn.Module):
    """Map-free multimodal trajectory predictor (paper Fig. 1).

    Inputs are in the normalised target frame: ``target_obs`` [B, T_obs, 2], ``neighbor_obs``
    [B, N, T_obs, 2], ``neighbor_mask`` [B, N]. The K motion modes [K, T_pred, 2] are a buffer
    (saved with the weights and constant in an export).
    """

    def __init__(self, config: ModelConfig, spec: SceneSpec, modes: torch.Tensor) -> None:
        super().__init__()
        if modes.shape != (config.k_modes, spec.t_pred, 2):
            raise GcfError(f"motion modes of shape {tuple(modes.shape)} do not fit the model: "
                           f"expected (model.k_modes={config.k_modes}, scene.t_pred="
                           f"{spec.t_pred}, 2)")
        self.config, self.spec = config, spec
        d, h, f, p = config.d_model, config.heads, config.ffn_mult, config.dropout
        stream, query_key = config.dropout_placement == "stream", config.decoder_query_key
        self.register_buffer("modes", modes.float())
        # Softmax temperature of the inference probabilities (section 2.4.1), fitted after
        # training by `gcf export`; not saved with the weights, so every checkpoint loads at 1.
        self.register_buffer("temperature", torch.ones(()), persistent=False)
        self.mode_embedding = nn.Linear(2 * (spec.t_obs + spec.t_pred), d)  # eq. (5)
        self.kept_modes = config.preselect or config.k_modes
        # The pre-selection scorer: one hidden layer on each mode token, K x d^2 multiply-adds,
        # against the encoder's ~8 K d^2 per layer.
        self.prescorer = (nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, 1))
                          if self.kept_modes < config.k_modes else None)
        if config.encoder == "mae":
            layers = [MotionAwareEncoderLayer(d, h, f, p, config.mae_attention, stream)
                      for _ in range(config.encoder_layers)]
        else:
            layers = [SelfAttentionEncoderLayer(d, h, f, p, stream)
                      for _ in range(config.encoder_layers)]
        self.encoder = nn.ModuleList(layers)
        self.neighbor_embedding = nn.Linear(2 * spec.t_obs, d)  # eq. (11)
        if config.decoder == "hid":
            layers = [HierarchicalInteractionLayer(d, h, f, p, config.lambda_min,
                                                   config.lambda_max, config.gate,
                                                   config.hid_context_norm, stream, query_key)
                      for _ in range(config.decoder_layers)]
        else:
            layers = [CrossAttentionDecoderLayer(d, h, f, p, stream, query_key)
                      for _ in range(config.decoder_layers)]
        self.decoder = nn.ModuleList(layers)
        self.classifier = nn.Linear(d, 1)  # eq. (20)
        # eq. (22): the trajectory itself ("absolute"), or offsets from the mode ("residual")
        self.regressor = nn.Linear(d, 2 * spec.t_pred)
        self.residual_head = config.regression_head == "residual"

    def encode(self, target_obs: torch.Tensor, required: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, list[dict]]:
        """Mode tokens (eq. 4) -> encoded features C_en of the kept modes [B, M, d], class scores
        over all K modes [B, K] and the kept modes' indices [B, M] (None: all K, in order).

        With pre-selection a kept mode's score is the cheap score plus the encoder's (eq. 20) and
        a mode left out keeps its cheap score, so the soft-label loss over all K trains both;
        ``required`` [B] (training: the mode closest to the ground truth) is always kept."""
        b, k = target_obs.shape[0], self.modes.shape[0]
        history = target_obs.reshape(b, 1, -1).expand(b, k, -1)
        modes = self.modes.reshape(1, k, -1).expand(b, k, -1)
        x = self.mode_embedding(torch.cat([history, modes], dim=-1))
        kept = None
        if self.prescorer is not None:
            prior = self.prescorer(x).squeeze(-1)
            kept = torch.topk(prior, self.kept_modes, dim=-1).indices
            if required is not None:  # in place of the lowest kept one, where it is missing
                present = (kept == required.unsqueeze(-1)).any(-1)
                kept = torch.cat([kept[:, :-1], torch.where(present, kept[:, -1], required)
                                  .unsqueeze(-1)], dim=-1)
            x = _take(x, kept)
        maps = []
        for layer in self.encoder:
            x, layer_maps = layer(x)
            maps.append(layer_maps)
        scores = self.classifier(x).squeeze(-1)
        if kept is not None:
            scores = prior.scatter_add(1, kept, scores)
        return x, scores, kept, maps

    def decode(self, features: torch.Tensor, mode_index: torch.Tensor, neighbor_obs: torch.Tensor,
               neighbor_mask: torch.Tensor) -> tuple[torch.Tensor, list[dict]]:
        """Selected mode features [B, M, d] with their indices [B, M] -> trajectories
        [B, M, T_pred, 2] (eqs. 21-22).

        ``model.regression_head``: "absolute" is eq. (22) as written, y = Linear_reg(c_dec), the
        trajectory itself (as in TUTR), where the mode M_k^motion reaches the output only through
        its token (eq. 4); "residual" (the default) adds the mode's path to that output,
        y = M_k^motion + Linear_reg(c_dec), so that the head regresses an offset from the mode
        and an untrained head already predicts the mode (it also inherits the bank's bias)."""
        b, n = neighbor_obs.shape[:2]
        neighbors = self.neighbor_embedding(neighbor_obs.reshape(b, n, -1))
        x, maps = features, []
        for layer in self.decoder:
            x, layer_maps = layer(x, neighbors, neighbor_mask)
            maps.append(layer_maps)
        output = self.regressor(x).reshape(b, x.shape[1], self.spec.t_pred, 2)
        if self.residual_head:
            output = self.modes[mode_index] + output
        return output, maps

    def forward(self, target_obs: torch.Tensor, neighbor_obs: torch.Tensor,
                neighbor_mask: torch.Tensor, mode_index: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Training pass: decode the given mode per scene (the one closest to the ground truth).

        Returns the trajectory [B, T_pred, 2] and the scores over all K modes [B, K].
        """
        features, scores, kept, _ = self.encode(target_obs, required=mode_index)
        index = mode_index.reshape(-1, 1)
        position = index if kept is None else (kept == index).float().argmax(-1, keepdim=True)
        trajectory, _ = self.decode(_take(features, position), index, neighbor_obs,
                                    neighbor_mask)
        return trajectory[:, 0], scores

    def predict(self, target_obs: torch.Tensor, neighbor_obs: torch.Tensor,
                neighbor_mask: torch.Tensor, top_k: int
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
        """Inference: the top-k modes by score, decoded in parallel (section 2.4.1); with
        pre-selection, the top-k among the kept modes.

        Returns trajectories [B, k, T_pred, 2] sorted by probability, probabilities [B, k]
        (softmax over the kept eq. (20) scores divided by ``temperature``), mode indices [B, k],
        and the attention maps (encoder maps over all K modes by mode id, as without
        pre-selection; a mode the encoder did not see weighs zero).
        """
        features, scores, kept, encoder_maps = self.encode(target_obs)
        if kept is not None:
            scores = torch.gather(scores, 1, kept)
            encoder_maps = [{name: _over_all_modes(m, kept, self.modes.shape[0])
                             for name, m in layer.items()} for layer in encoder_maps]
        top_scores, position = torch.topk(scores, top_k, dim=-1)
        index = position if kept is None else torch.gather(kept, 1, position)
        trajectories, decoder_maps = self.decode(_take(features, position), index, neighbor_obs,
                                                 neighbor_mask)
        maps = {attention_map_key(stack, i, name): m
                for stack, layers in ((ENCODER, encoder_maps), (DECODER, decoder_maps))
                for i, layer in enumerate(layers) for name, m in layer.items()}
        return trajectories, torch.softmax(top_scores / self.temperature, dim=-1), index, maps

    def set_temperature(self, temperature: float) -> None:
        """Scale the inference scores by 1 / ``temperature`` (> 0) before their softmax; the
        ranking, and so the kept modes, do not change."""
        if not (math.isfinite(temperature) and temperature > 0):
            raise GcfError(f"temperature {temperature} must be a positive number")
        self.temperature.fill_(temperature)


def _take(tokens: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """The tokens [B, K, d] at ``index`` [B, M]: [B, M, d]."""
    return torch.gather(tokens, 1, index.unsqueeze(-1).expand(-1, -1, tokens.shape[-1]))


def _over_all_modes(weights: torch.Tensor, kept: torch.Tensor, k: int) -> torch.Tensor:
    """Encoder weights over the kept modes, [B, h, M] or [B, h, M, M], placed at their mode ids
    among all ``k``: [B, h, K] or [B, h, K, K], zero for the modes left out."""
    b, h, m = weights.shape[:3]
    columns = kept.reshape(b, 1, *([1] * (weights.dim() - 3)), m).expand(*weights.shape)
    spread = weights.new_zeros(*weights.shape[:-1], k).scatter(-1, columns, weights)
    if weights.dim() == 3:
        return spread
    rows = kept.reshape(b, 1, m, 1).expand(b, h, m, k)
    return spread.new_zeros(b, h, k, k).scatter(2, rows, spread)
