"""Model blocks: shapes, masking edge cases, and that each ablation switch changes the maths."""
from __future__ import annotations

import pytest
import torch

from gcf_rt.contract import ENCODER, attention_map_key
from gcf_rt.spec import SceneSpec
from gcf_train.config import VARIANTS, ModelConfig
from gcf_train.layers.additive import additive_scores, pairwise_additive_scores
from gcf_train.layers.attention import masked_softmax
from gcf_train.model import GContextFormer
from gcf_train.modules.hid import HID_CONTEXT_NORMS, HierarchicalInteractionLayer
from gcf_train.modules.mae import MAE_ATTENTION_FORMS, MotionAwareEncoderLayer

SPEC = SceneSpec(n_max=6)
B, K, D, H = 3, 12, 32, 4


def make_model(variant: str, seed: int = 0, **overrides) -> GContextFormer:
    torch.manual_seed(seed)
    encoder, decoder = VARIANTS[variant]
    config = ModelConfig(encoder=encoder, decoder=decoder, d_model=D, heads=H, k_modes=K,
                         top_k=5, dropout=0.0, **overrides)
    return GContextFormer(config, SPEC, torch.randn(K, SPEC.t_pred, 2)).eval()


def inputs(mask_valid: int = 3):
    torch.manual_seed(1)
    mask = torch.zeros(B, SPEC.n_max, dtype=torch.bool)
    mask[:, :mask_valid] = True
    return torch.randn(B, SPEC.t_obs, 2), torch.randn(B, SPEC.n_max, SPEC.t_obs, 2), mask


def test_mae_layer_shapes_and_normalised_weights():
    layer = MotionAwareEncoderLayer(D, H, 2, 0.0)
    out, maps = layer(torch.randn(B, K, D))
    assert out.shape == (B, K, D)
    for name in ("alpha", "context_weight"):  # one weight per mode per head (eqs. 7, 9-10)
        assert maps[name].shape == (B, H, K)
        torch.testing.assert_close(maps[name].sum(-1), torch.ones(B, H))


@pytest.mark.parametrize("form", ["pairwise", "dot"])
def test_pairwise_mae_forms_give_a_row_normalised_k_by_k_map(form):
    layer = MotionAwareEncoderLayer(D, H, 2, 0.0, form)
    out, maps = layer(torch.randn(B, K, D))
    assert out.shape == (B, K, D) and "context_weight" not in maps
    weight = maps["context_attention"]
    assert weight.shape == (B, H, K, K) and bool((weight >= 0).all())
    torch.testing.assert_close(weight.sum(-1), torch.ones(B, H, K))
    assert maps["alpha"].shape == (B, H, K)


def test_pairwise_additive_scores_are_eq9_for_every_pair():
    q, k, w = (torch.randn(2, H, 5, 8) for _ in range(3))
    scores = pairwise_additive_scores(q, k, w)
    for i in range(5):
        for j in range(5):  # the literal eq. (9) score of mode i against key j
            expected = additive_scores(q[:, :, i:i + 1], k[:, :, j:j + 1], w[:, :, i:i + 1])
            torch.testing.assert_close(scores[:, :, i, j], expected[:, :, 0])


@pytest.mark.parametrize("form", ["pairwise", "dot"])
def test_pairwise_forms_give_every_mode_the_same_global_context(form):
    """c_k = sum_j a_kj v_j + G (section 2.2.2: identical guidance): with the value projection
    zeroed, every mode's attention output is G, whatever its weights."""
    layer = MotionAwareEncoderLayer(D, H, 2, 0.0, form)
    captured = {}
    layer.out.register_forward_hook(lambda _m, args, _o: captured.update(x=args[0]))
    with torch.no_grad():
        layer.value.weight.zero_()
        layer.value.bias.zero_()
        layer(torch.randn(B, K, D))
    mixed = captured["x"]  # [B, K, d]: heads merged, before the output projection
    torch.testing.assert_close(mixed, mixed[:, :1].expand_as(mixed))
    assert mixed.abs().max() > 0


def test_mae_forms_change_the_computation_not_the_parameters():
    tokens = torch.randn(B, K, D)
    outs, names = {}, {}
    for form in MAE_ATTENTION_FORMS:
        torch.manual_seed(0)
        layer = MotionAwareEncoderLayer(D, H, 2, 0.0, form)
        outs[form] = layer(tokens)[0]
        names[form] = [n for n, _ in layer.named_parameters()]
    assert names["literal"] == names["pairwise"] == names["dot"]
    assert not torch.allclose(outs["literal"], outs["pairwise"])
    assert not torch.allclose(outs["pairwise"], outs["dot"])


@pytest.mark.parametrize("norm", HID_CONTEXT_NORMS)
def test_hid_context_norm_keeps_masked_slots_at_zero(norm):
    layer = HierarchicalInteractionLayer(D, H, 2, 0.0, 0.0, 1.0, "scalar", norm)
    _, _, mask = inputs(mask_valid=2)
    out, maps = layer(torch.randn(B, 5, D), torch.randn(B, SPEC.n_max, D), mask)
    assert torch.isfinite(out).all()
    for name in ("beta", "cross_standard", "cross_enhanced"):
        assert torch.all(maps[name][..., 2:] == 0)


def test_hid_layernorm_context_is_on_the_mode_scale():
    """G^neig through a LayerNorm no longer grows with the neighbour embeddings' magnitude.
    Embeddings 100x larger, with the context query/key weights 100x smaller (so beta is the
    same), give the same normalised context; without the norm it would be 100x larger."""
    torch.manual_seed(0)
    layer = HierarchicalInteractionLayer(D, H, 2, 0.0, 0.0, 1.0, "scalar", "layernorm")
    _, _, mask = inputs()
    neighbors, modes = torch.randn(B, SPEC.n_max, D), torch.randn(B, 5, D)
    shifts = []
    layer.context_norm.register_forward_hook(lambda _m, _a, out: shifts.append(out))
    with torch.no_grad():
        layer(modes, neighbors, mask)
        layer.context_query.weight.div_(100.0)
        layer.context_key.weight.div_(100.0)
        layer(modes, neighbors * 100.0, mask)
    torch.testing.assert_close(shifts[0], shifts[1], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(shifts[0].pow(2).mean(-1), torch.ones(B, 1), atol=1e-3, rtol=0)


def test_hid_layer_shapes_gate_and_bounded_lambda():
    layer = HierarchicalInteractionLayer(D, H, 2, 0.0, 0.2, 0.7, "scalar")
    _, _, mask = inputs()
    out, maps = layer(torch.randn(B, 5, D), torch.randn(B, SPEC.n_max, D), mask)
    assert out.shape == (B, 5, D)
    assert maps["beta"].shape == (B, H, SPEC.n_max)
    assert maps["gate"].shape == (B, 5, 1) and bool(((maps["gate"] > 0) & (maps["gate"] < 1)).all())
    assert maps["cross_standard"].shape == maps["cross_enhanced"].shape == (B, H, 5, SPEC.n_max)
    assert 0.2 <= layer.fusion_weight.item() <= 0.7


def test_masked_neighbours_get_exactly_zero_weight():
    layer = HierarchicalInteractionLayer(D, H, 2, 0.0, 0.0, 1.0, "scalar")
    _, _, mask = inputs(mask_valid=2)
    _, maps = layer(torch.randn(B, 5, D), torch.randn(B, SPEC.n_max, D), mask)
    for name in ("beta", "cross_standard", "cross_enhanced"):
        assert torch.all(maps[name][..., 2:] == 0)
        torch.testing.assert_close(maps[name].sum(-1), torch.ones_like(maps[name].sum(-1)))


def test_all_masked_row_is_finite_zero():
    weights = masked_softmax(torch.randn(2, 4), torch.zeros(2, 4, dtype=torch.bool))
    assert torch.all(weights == 0)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_predict_shapes_and_zero_neighbour_scene_is_finite(variant):
    model = make_model(variant)
    obs, nbr, _ = inputs()
    no_neighbours = torch.zeros(B, SPEC.n_max, dtype=torch.bool)
    traj, prob, idx, maps = model.predict(obs, nbr, no_neighbours, 5)
    assert traj.shape == (B, 5, SPEC.t_pred, 2) and prob.shape == idx.shape == (B, 5)
    assert torch.isfinite(traj).all() and torch.isfinite(prob).all()
    torch.testing.assert_close(prob.sum(-1), torch.ones(B))
    assert torch.all(prob[:, :-1] >= prob[:, 1:])  # sorted by probability
    assert all(torch.isfinite(m).all() for m in maps.values())


def test_padded_neighbour_values_do_not_matter():
    model = make_model("gcf")
    obs, nbr, mask = inputs()
    noisy = nbr.clone()
    noisy[~mask] = 1e3
    a = model.predict(obs, nbr, mask, 5)[0]
    b = model.predict(obs, noisy, mask, 5)[0]
    torch.testing.assert_close(a, b)


def test_training_forward_decodes_the_given_mode():
    model = make_model("gcf")
    obs, nbr, mask = inputs()
    traj, scores = model(obs, nbr, mask, torch.tensor([0, 3, 7]))
    assert traj.shape == (B, SPEC.t_pred, 2) and scores.shape == (B, K)


def test_each_switch_changes_the_computation():
    """Same seed, same inputs: flipping the encoder or decoder switch changes the outputs and the
    parameter set (so the ablations are not silently the same model)."""
    obs, nbr, mask = inputs()
    outs, names = {}, {}
    for variant in VARIANTS:
        model = make_model(variant)
        outs[variant] = model.predict(obs, nbr, mask, 5)[0]
        names[variant] = {n for n, _ in model.named_parameters()}
    for a, b in (("base", "g-mae"), ("base", "g-hid"), ("g-mae", "gcf"), ("g-hid", "gcf")):
        assert names[a] != names[b]
        assert not torch.allclose(outs[a], outs[b])
    assert any("global_query" in n for n in names["g-mae"])
    assert any("lambda_raw" in n for n in names["g-hid"])


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_preselection_runs_the_encoder_on_the_best_m_modes_only(variant):
    """``model.preselect = M``: the cheap scorer's top M are encoded, the outputs are among them
    and ranked by the refined score; the encoder's maps, M wide inside, come out over all K by
    mode id (as `gcf_rt.explain` reads them), zero for the modes left out."""
    model = make_model(variant, preselect=7)
    obs, nbr, mask = inputs()
    with torch.no_grad():
        x = model.mode_embedding(torch.cat([obs.reshape(B, 1, -1).expand(B, K, -1),
                                            model.modes.reshape(1, K, -1).expand(B, K, -1)], -1))
        best_m = torch.topk(model.prescorer(x).squeeze(-1), 7, dim=-1).indices
        trajectories, probabilities, index, maps = model.predict(obs, nbr, mask, top_k=5)
    assert trajectories.shape == (B, 5, SPEC.t_pred, 2)
    assert all(set(index[b].tolist()) <= set(best_m[b].tolist()) for b in range(B))
    assert bool((probabilities[:, :-1] >= probabilities[:, 1:]).all())
    with torch.no_grad():
        _, _, kept, inner = model.encode(obs)
    inner = {attention_map_key(ENCODER, i, name): m
             for i, layer in enumerate(inner) for name, m in layer.items()}
    assert inner and {n for n in maps if n.startswith(ENCODER)} == set(inner)
    for name, m in inner.items():
        assert m.shape[2] == 7 and maps[name].shape[2:] == (K,) * (m.dim() - 2)
        for b in range(B):
            ids = kept[b]
            placed = maps[name][b][:, ids] if m.dim() == 3 else maps[name][b][:, ids][:, :, ids]
            torch.testing.assert_close(placed, m[b], rtol=0, atol=0)
            assert float(maps[name][b].sum()) == pytest.approx(float(m[b].sum()), rel=1e-6)


def test_preselection_always_keeps_the_mode_training_decodes_and_trains_the_scorer():
    model = make_model("gcf", preselect=6).train()
    obs, nbr, mask = inputs()
    with torch.no_grad():
        _, _, kept, _ = model.encode(obs)
    outside = torch.tensor([next(k for k in range(K) if k not in kept[b].tolist())
                            for b in range(B)])
    trajectory, scores = model(obs, nbr, mask, outside)
    _, _, kept_for_training, _ = model.encode(obs, required=outside)
    assert all(int(outside[b]) in kept_for_training[b].tolist() for b in range(B))
    assert scores.shape == (B, K) and trajectory.shape == (B, SPEC.t_pred, 2)
    (scores.logsumexp(-1).sum() + trajectory.sum()).backward()
    assert all(p.grad is not None and bool(p.grad.abs().sum() > 0)
               for p in model.prescorer.parameters())


def test_without_preselection_there_is_no_scorer_and_the_model_is_the_papers():
    model = make_model("gcf")
    assert model.prescorer is None and model.kept_modes == K
    with pytest.raises(Exception, match="preselect=30 must be 0"):
        from gcf_train.config import load_config

        load_config(None, ["model.preselect=30", "model.k_modes=20"])
