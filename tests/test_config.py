"""Config presets and --set overrides."""
from __future__ import annotations

from pathlib import Path

import pytest

from gcf_rt.errors import GcfError
from gcf_rt.contract import ColumnMap
from gcf_train.config import RunConfig, from_dict, load_config, parse_override, upgrade_saved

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


def test_track_columns_are_one_table():
    config = load_config(CONFIGS / "synth.toml", ["data.columns.time=frame", "data.columns.x=px"])
    assert config.data.columns == ColumnMap(time="frame", x="px")
    whole = load_config(None, ['data.columns={agent="id"}'])
    assert whole.data.columns == ColumnMap(agent="id") and whole.data.dt_in is None
    with pytest.raises(GcfError, match="unknown config key data.columns.tim .*'time'"):
        load_config(None, ["data.columns.tim=frame"])
    with pytest.raises(GcfError, match="data.columns must be a table"):
        load_config(None, ["data.columns=frame"])


def test_saved_configs_with_the_old_data_keys_still_load():
    saved = RunConfig().to_dict()
    saved["data"] = {k: v for k, v in saved["data"].items()
                     if k not in ("held_out_scene", "columns", "dt_in")}
    saved["data"].update(scene="hotel", time_col="frame", id_col="id", x_col="x", y_col="y",
                         dt_in=0.0)
    data = from_dict(upgrade_saved(saved)).data
    assert data.held_out_scene == "hotel" and data.dt_in is None
    assert data.columns == ColumnMap(time="frame", agent="id")
    assert from_dict(upgrade_saved(RunConfig().to_dict())) == RunConfig()


def test_csv_source_reads_with_the_configured_columns(tmp_path):
    from gcf_rt.spec import SceneSpec
    from gcf_train.data.sources import load_split

    rows = ["frame,id,px,py"] + [f"{f},{a},{0.5 * f},{3 * y}" for f in range(25)
                                  for y, a in enumerate("pq")]
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("\n".join(rows) + "\n")
    config = load_config(None, ["data.source=csv", f"data.train_files=['{tracks}']",
                                'data.columns={time="frame", agent="id", x="px", y="py"}',
                                "data.time_unit=0.4"])
    scenes = load_split(config.data, SceneSpec(n_max=4), "train")
    assert len(scenes) == 2 * (25 - 8 - 12 + 1)
