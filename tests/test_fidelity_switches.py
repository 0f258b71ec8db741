"""The fidelity switches (studies/fidelity.md): what the regression head of eq. (22) outputs, TUTR's
dropout placement and query/key MLPs, and TUTR's optimisation as a preset."""
from __future__ import annotations

import math

import pytest
import torch

from gcf_rt.errors import GcfError
from gcf_rt.spec import SceneSpec
from gcf_train.checkpoint import load_checkpoint
from gcf_train.config import REGRESSION_HEADS, ModelConfig, from_dict, load_config, upgrade_saved
from gcf_train.layers.dropout import Dropout
from gcf_train.layers.feedforward import FeedForward
from gcf_train.layers.residual import DROPOUT_PLACEMENTS
from gcf_train.model import GContextFormer
from gcf_train.schedule import learning_rate
from gcf_train.train import WEIGHT_FIELDS

SPEC = SceneSpec(n_max=6)
B, K, D = 3, 12, 32


def make_model(head: str, modes: torch.Tensor | None = None, **overrides) -> GContextFormer:
    torch.manual_seed(0)
    config = ModelConfig(**{"d_model": D, "heads": 4, "k_modes": K, "top_k": 5, "dropout": 0.0,
                            "regression_head": head, **overrides})
    if modes is None:
        modes = torch.randn(K, SPEC.t_pred, 2)
    return GContextFormer(config, SPEC, modes).eval()


def inputs():
    torch.manual_seed(1)
    mask = torch.zeros(B, SPEC.n_max, dtype=torch.bool)
    mask[:, :3] = True
    return torch.randn(B, SPEC.t_obs, 2), torch.randn(B, SPEC.n_max, SPEC.t_obs, 2), mask


def decoded(model: GContextFormer, features: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    _, nbr, mask = inputs()
    with torch.no_grad():
        return model.decode(features, index, nbr, mask)[0]


@pytest.mark.parametrize("head", REGRESSION_HEADS)
def test_the_bank_reaches_the_output_only_through_a_residual_head(head):
    """Eq. (22) as written ("absolute"): the decoded features alone make the trajectory, so
    changing the mode paths that a residual head adds changes nothing; the residual head moves
    by exactly the change (the same features, the same weights)."""
    model = make_model(head)
    torch.manual_seed(2)
    features, index = torch.randn(B, 4, D), torch.randint(0, K, (B, 4))
    before = decoded(model, features, index)
    shift = torch.randn(K, SPEC.t_pred, 2)
    model.modes.add_(shift)
    after = decoded(model, features, index)
    if head == "absolute":
        torch.testing.assert_close(after, before, rtol=0, atol=0)
        # ... and it is Linear_reg(c_dec) itself
        with torch.no_grad():
            x = features
            _, nbr, mask = inputs()
            neighbors = model.neighbor_embedding(nbr.reshape(B, SPEC.n_max, -1))
            for layer in model.decoder:
                x, _ = layer(x, neighbors, mask)
            torch.testing.assert_close(
                after, model.regressor(x).reshape(B, 4, SPEC.t_pred, 2))
    else:
        torch.testing.assert_close(after - before, shift[index], rtol=1e-5, atol=1e-5)


def test_the_two_heads_differ_by_the_mode_on_the_same_weights():
    modes = torch.randn(K, SPEC.t_pred, 2)
    residual, absolute = make_model("residual", modes), make_model("absolute", modes)
    absolute.load_state_dict(residual.state_dict())
    torch.manual_seed(2)
    features, index = torch.randn(B, 4, D), torch.randint(0, K, (B, 4))
    torch.testing.assert_close(decoded(residual, features, index),
                               decoded(absolute, features, index) + modes[index])


@pytest.mark.parametrize("head", REGRESSION_HEADS)
@pytest.mark.parametrize("preselect", [0, 6])
def test_shapes_of_both_heads_in_training_and_inference(head, preselect):
    model = make_model(head, preselect=preselect)
    obs, nbr, mask = inputs()
    trajectory, scores = model(obs, nbr, mask, torch.randint(0, K, (B,)))
    assert trajectory.shape == (B, SPEC.t_pred, 2) and scores.shape == (B, K)
    traj, prob, index, _ = model.predict(obs, nbr, mask, 5)
    assert traj.shape == (B, 5, SPEC.t_pred, 2) and prob.shape == index.shape == (B, 5)
    assert bool(torch.isfinite(traj).all())


def test_an_unknown_head_is_refused_naming_the_key():
    with pytest.raises(GcfError, match=r"model.regression_head='offset' is not one of"):
        load_config("smoke", ["model.regression_head=offset"])


def test_the_default_is_todays_residual_head_also_for_old_checkpoints():
    assert load_config(None).model.regression_head == "residual"
    for preset in ("pedestrian", "pedestrian-large", "highway", "highway-large", "zara1-edge"):
        assert load_config(preset).model.regression_head == "residual"
    saved = load_config("smoke").to_dict()
    del saved["model"]["regression_head"]  # a checkpoint saved before the key existed
    assert from_dict(upgrade_saved(saved)).model.regression_head == "residual"
    # a warm start must keep the head: the same weights mean another trajectory under the other
    assert "regression_head" in WEIGHT_FIELDS


@pytest.mark.parametrize("switches", [
    {"regression_head": "absolute"},
    {"dropout_placement": "stream", "decoder_query_key": "mlp"},
])
def test_a_model_on_tutrs_switches_trains_saves_and_exports(tmp_path, switches):
    from gcf_export.export import export
    from gcf_train.train import train

    train(load_config("smoke", [f'model.{k}="{v}"' for k, v in switches.items()]),
          tmp_path / "run", show_progress=False)
    ckpt = load_checkpoint(tmp_path / "run" / "best.pt")
    assert {k: getattr(ckpt.config.model, k) for k in switches} == switches
    assert ckpt.model.residual_head == (ckpt.config.model.regression_head == "residual")
    result = export(ckpt, tmp_path / "model.onnx", top_k=5)
    assert result.report.ok, result.report.lines()


@pytest.mark.parametrize("variant", [("standard", "standard"), ("mae", "hid")])
def test_the_dropout_placements_differ_in_training_only(variant):
    """TUTR's placement drops the residual stream after each LayerNorm and nothing inside the
    feed-forward block; in eval mode dropout is the identity, so the same weights predict the
    same under either (the exported graph does not depend on it)."""
    encoder, decoder = variant
    update, stream = (make_model("residual", torch.randn(K, SPEC.t_pred, 2), encoder=encoder,
                                 decoder=decoder, dropout_placement=placement, dropout=0.3)
                      for placement in DROPOUT_PLACEMENTS)
    stream.load_state_dict(update.state_dict())  # the same parameters under both
    obs, nbr, mask = inputs()
    with torch.no_grad():
        torch.testing.assert_close(stream.predict(obs, nbr, mask, 5)[0],
                                   update.predict(obs, nbr, mask, 5)[0], rtol=0, atol=0)
        index = torch.randint(0, K, (B,))
        outputs = []
        for model in (update, stream):
            model.train()
            torch.manual_seed(3)
            outputs.append(model(obs, nbr, mask, index)[0])
        assert not torch.allclose(*outputs)
    hidden = [m.net[2] for m in stream.modules() if isinstance(m, FeedForward)]
    assert hidden and all(isinstance(h, torch.nn.Identity) for h in hidden)
    assert all(isinstance(m.net[2], Dropout) for m in update.modules()
               if isinstance(m, FeedForward))


def test_the_mlp_query_key_projections_are_the_social_decoders_only():
    """TUTR's social decoder projects queries and keys through Linear-ReLU-Linear; values, the
    output and the mode encoder keep one Linear."""
    model = make_model("residual", decoder_query_key="mlp")
    for layer in model.decoder:
        assert [type(m) for m in layer.cross.query] == [torch.nn.Linear, torch.nn.ReLU,
                                                        torch.nn.Linear]
        assert isinstance(layer.cross.key, torch.nn.Sequential)
        assert isinstance(layer.cross.value, torch.nn.Linear)
    linear = make_model("residual")
    assert not any(isinstance(m, torch.nn.Sequential)
                   for layer in linear.decoder for m in layer.cross.modules())
    extra = sum(p.numel() for p in model.parameters()) - sum(
        p.numel() for p in linear.parameters())
    assert extra == len(model.decoder) * 2 * (D * D + D)  # one more Linear for q and for k
    obs, nbr, mask = inputs()
    assert bool(torch.isfinite(model.predict(obs, nbr, mask, 5)[0]).all())
    assert "decoder_query_key" in WEIGHT_FIELDS  # a warm start must keep the weights' shape


@pytest.mark.parametrize("key, value", [("dropout_placement", "before"),
                                        ("decoder_query_key", "deep")])
def test_an_unknown_tutr_switch_is_refused_and_the_defaults_are_todays(key, value):
    with pytest.raises(GcfError, match=rf"model.{key}='{value}' is not one of"):
        load_config("smoke", [f"model.{key}={value}"])
    for preset in (None, "pedestrian", "highway", "zara1-edge"):
        model = load_config(preset).model
        assert (model.dropout_placement, model.decoder_query_key) == ("update", "linear")


def test_tutr_optimisation_preset_is_a_constant_3e_4_at_batch_128_for_9_4k_steps():
    """TUTR's zara1 optimisation: Adam at 3e-4 throughout (no warm-up, no decay), batch 128,
    about 9.4k steps on zara1's 28,577 training scenes, every epoch run."""
    config = load_config("zara1-edge-tutr-opt")
    train, edge = config.train, load_config("zara1-edge")
    assert (train.lr, train.lr_schedule, train.warmup_epochs, train.batch_size) == \
        (3e-4, "constant", 0.0, 128)
    assert train.patience == 0
    for epoch in (0.0, 0.001, 0.5, 1.0, 20.3, train.epochs - 1e-3):
        assert learning_rate(train, epoch) == 3e-4
    steps = train.epochs * math.ceil(28_577 / train.batch_size)
    assert abs(steps - 9_400) < 300, steps
    # everything else is the shipped-size zara1 preset's
    assert config.model == edge.model and config.data == edge.data and \
        config.scene == edge.scene


def test_the_studys_tutr_optimisation_keys_are_the_preset(tmp_path, monkeypatch):
    """The study's TUTR point on zara1 (--set keys on zara1-edge, epochs from the scene count)
    trains exactly the zara1-edge-tutr-opt preset; its later points are planned only once the
    points they choose among have finished, each chosen on validation minFDE."""
    from studies import fidelity

    assert fidelity.tutr_epochs(28_577) == 42
    keys = fidelity.TUTR_OPT + [f"train.epochs={fidelity.tutr_epochs(28_577)}"]
    assert load_config("zara1-edge", keys) == load_config("zara1-edge-tutr-opt")
    for tag, sets in fidelity.BANKS.items():  # each bank point is a valid config
        bank = load_config("zara1-edge", sets + fidelity.ABSOLUTE).train
        assert (bank.mode_bank, bank.mode_smoothing_ends) == \
            ({"plain-raw": "plain", "tutr-raw": "tutr-shifted"}[tag], "raw")

    monkeypatch.setattr(fidelity, "RECORDS", tmp_path / "records")
    monkeypatch.setattr(fidelity, "RUNS", tmp_path / "runs")
    # TUTR's layer details, bigger banks and the training details: always planned, last
    layers = ["plain-raw-stream", "plain-raw-mlp-qk", "plain-raw-k100", "plain-raw-k130",
              "plain-raw-aug15", "plain-raw-ep120", "plain-raw-ema", "plain-raw-aug15-s1",
              "plain-raw-aug15-s2"]
    tags = lambda: [p.tag for p in fidelity.plan("zara1")][:-len(layers)]  # noqa: E731
    assert [p.tag for p in fidelity.plan("zara1")][-len(layers):] == layers
    last = {p.tag: load_config("zara1-edge", p.overrides) for p in fidelity.plan("zara1")}
    assert last["plain-raw-mlp-qk"].model.decoder_query_key == "mlp"
    assert last["plain-raw-k130"].model.k_modes == 130
    assert last["plain-raw-aug15"].train.scale_aug == 0.15
    assert (last["plain-raw-ep120"].train.epochs, last["plain-raw-ep120"].train.patience) == \
        (120, 24)
    assert last["plain-raw-ema"].train.ema_decay == 0.999
    assert [last[f"plain-raw-aug15{s}"].train.seed for s in ("", "-s1", "-s2")] == [0, 1, 2]
    assert {last[f"plain-raw-aug15{s}"].train.scale_aug for s in ("", "-s1", "-s2")} == {0.15}
    assert all(c.train.mode_bank == "plain" for tag, c in last.items() if tag in layers)
    assert tags() == ["today", "plain-raw", "tutr-raw"]

    def finish(tag: str, fde: float) -> None:
        curve = [{"epoch": 1, "minADE": 0.3, "minFDE": fde + 0.1},
                 {"epoch": 2, "minADE": 0.2, "minFDE": fde}]
        fidelity.runner.write_record(fidelity.record_path(f"zara1-edge-gcf-{tag}"),
                                     {"val_curve": curve, "epochs": 2})

    finish("today", 0.39)
    finish("plain-raw", 0.37)
    assert tags() == ["today", "plain-raw", "plain-raw-abs", "tutr-raw"]
    assert fidelity.plan("zara1")[2].overrides == fidelity.BANKS["plain-raw"] + fidelity.ABSOLUTE
    finish("plain-raw-abs", 0.38)
    finish("tutr-raw", 0.36)  # the better bank: its absolute head too
    assert tags() == ["today", "plain-raw", "plain-raw-abs", "tutr-raw", "tutr-raw-abs"]
    finish("tutr-raw-abs", 0.35)
    assert len(tags()) == 5  # no TUTR point before the scene count is known
    log = tmp_path / "runs" / "zara1-edge-gcf-today" / "train.log"
    log.parent.mkdir(parents=True)
    log.write_text("28577 training and 5184 validation scenes; ...\n")
    last = fidelity.plan("zara1")[5]
    assert [p.tag for p in fidelity.plan("zara1")][6:] == layers
    assert last.tag == "tutr-raw-abs-tutr-opt" and "train.epochs=42" in last.overrides
    assert last.overrides[:4] == fidelity.BANKS["tutr-raw"] + fidelity.ABSOLUTE
    assert fidelity.chosen("zara1").tag == "tutr-raw-abs"


def test_tutrs_eth_stretch_is_measured_but_never_chosen(tmp_path, monkeypatch):
    """TUTR's eth-only target stretch is planned on eth alone and, being test-informed, is never
    the chosen point, even where validation would prefer it."""
    from studies import fidelity

    monkeypatch.setattr(fidelity, "RECORDS", tmp_path / "records")
    bank_only, chosen_point, informed = fidelity.plan("eth")
    assert bank_only == fidelity.final_point("eth", details=())
    assert chosen_point == fidelity.final_point("eth")
    assert informed.tag == "plain-raw-tutr-eth-stretch"
    assert load_config("eth-edge", informed.overrides).train.target_stretch == [1.9, 0.4]
    assert [p.tag for p in fidelity.plan("zara2")] == ["plain-raw", "plain-raw-aug15"]
    for point, fde in ((chosen_point, 0.33), (informed, 0.30)):
        fidelity.runner.write_record(fidelity.record_path(point.name), {
            "val_curve": [{"epoch": 1, "minADE": 0.2, "minFDE": fde}], "epochs": 1})
    assert fidelity.chosen("eth") == chosen_point
    assert "(test-informed: never chosen)" in fidelity.table("eth")


def test_a_point_is_chosen_over_the_recipe_only_beyond_its_seed_spread(tmp_path, monkeypatch):
    """The chosen recipe is the bank with its details (the wider scale augmentation). Once it has
    seeds, a point whose validation gain is inside their spread is not chosen over it (zara1's
    MLP q/k: 0.3411 against 0.3412, seeds 0.3399-0.3412); one beyond it is (univ's K = 70). A
    recipe seed other than 0 is never a candidate, however low: seeds compare as a mean, against
    the bank-only recipe's."""
    from studies import fidelity

    monkeypatch.setattr(fidelity, "RECORDS", tmp_path / "records")

    def finish(name: str, fde: float) -> None:
        fidelity.runner.write_record(fidelity.record_path(name), {
            "val_curve": [{"epoch": 1, "minADE": 0.2, "minFDE": fde}], "epochs": 1})

    assert fidelity.final_point("zara1").overrides[-1] == "train.scale_aug=0.15"
    assert fidelity.final_point("zara1", details=()).tag == "plain-raw"
    finish("zara1-edge-gcf-plain-raw", 0.3423)
    finish("zara1-edge-gcf-plain-raw-aug15", 0.3412)
    finish("zara1-edge-gcf-plain-raw-mlp-qk", 0.3405)
    assert fidelity.chosen("zara1").tag == "plain-raw-mlp-qk"  # no seeds yet: lowest wins
    finish("zara1-edge-gcf-plain-raw-aug15-s1", 0.3399)
    assert fidelity.seed_spread("zara1") == pytest.approx(0.0013)
    assert fidelity.chosen("zara1").tag == "plain-raw-aug15"  # seed 1 is lower, not a candidate
    finish("zara1-edge-gcf-plain-raw-s1", 0.3462)
    assert "Mean over 2 seed(s): 0.3443 against 0.3406 (-1.1 %)" in \
        fidelity.detail_seeds_table("zara1", "aug15")
    finish("univ-edge-gcf-plain-raw-aug15", 0.2992)
    finish("univ-edge-gcf-plain-raw-aug15-s1", 0.2999)
    finish("univ-edge-gcf-plain-raw-k70", 0.2970)
    assert fidelity.chosen("univ").tag == "plain-raw-k70"
    assert fidelity.zoo_point("univ").tag == "plain-raw-k70"
    assert fidelity.zoo_point("eth") == fidelity.final_point("eth")  # not chosen on: the recipe
