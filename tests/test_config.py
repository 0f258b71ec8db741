"""Config presets and --set overrides."""
from __future__ import annotations

from pathlib import Path

import pytest

from gcf_rt.errors import GcfError
from gcf_train.config import load_config, parse_override

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.mark.parametrize("preset", ["synth", "eth", "hotel", "univ", "zara1", "zara2", "smoke"])
def test_every_preset_loads(preset):
    config = load_config(CONFIGS / f"{preset}.toml")
    assert config.model.variant == "gcf"


def test_overrides_are_typed_toml_literals():
    config = load_config(CONFIGS / "zara1.toml", ["train.epochs=3", "model.encoder=standard",
                                                  "scene.radius=1.5", "data.train_seeds=[4, 5]"])
    assert config.train.epochs == 3 and config.model.encoder == "standard"
    assert config.scene.radius == 1.5 and config.data.train_seeds == [4, 5]
    assert config.model.variant == "g-hid"


def test_variant_switch_sets_encoder_and_decoder():
    assert load_config(CONFIGS / "synth.toml", variant="base").model.variant == "base"


@pytest.mark.parametrize("override, hint", [("train.epoch=3", "did you mean 'epochs'"),
                                            ("modle.encoder=mae", "did you mean 'model'"),
                                            ("model.encoder=transformer", "not one of")])
def test_unknown_keys_and_values_fail_with_a_hint(override, hint):
    with pytest.raises(GcfError, match=hint):
        load_config(CONFIGS / "synth.toml", [override])


def test_bad_override_syntax():
    with pytest.raises(GcfError, match="section.key=value"):
        parse_override("epochs=3")


def test_top_k_above_k_is_rejected():
    with pytest.raises(GcfError, match="top_k"):
        load_config(CONFIGS / "synth.toml", ["model.top_k=200"])
