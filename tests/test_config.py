"""Config presets and --set overrides."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from gcf_rt.errors import GcfError
from gcf_rt.tracks import ColumnMap
from gcf_train.config import (PRESETS, RunConfig, from_dict, load_config, parse_override,
                              upgrade_saved)

CONFIGS = Path(str(PRESETS))


@pytest.mark.parametrize("preset", sorted(p.stem for p in CONFIGS.glob("*.toml")))
def test_every_preset_loads(preset):
    config = load_config(CONFIGS / f"{preset}.toml")
    assert config.model.variant == ("base" if preset == "highway-base" else "gcf")


def test_overrides_are_typed_toml_literals():
    config = load_config(CONFIGS / "zara1.toml", ["train.epochs=3", "model.encoder=standard",
                                                  "scene.radius=1.5", "data.train_seeds=[4, 5]"])
    assert config.train.epochs == 3 and config.model.encoder == "standard"
    assert config.scene.radius == 1.5 and config.data.train_seeds == [4, 5]
    assert config.model.variant == "g-hid"


def test_variant_switch_sets_encoder_and_decoder():
    assert load_config(CONFIGS / "highway-large.toml", variant="base").model.variant == "base"


@pytest.mark.parametrize("override, hint", [("train.epoch=3", "did you mean 'epochs'"),
                                            ("modle.encoder=mae", "did you mean 'model'"),
                                            ("model.encoder=transformer", "not one of")])
def test_unknown_keys_and_values_fail_with_a_hint(override, hint):
    with pytest.raises(GcfError, match=hint):
        load_config(CONFIGS / "highway-large.toml", [override])


def test_bad_override_syntax():
    with pytest.raises(GcfError, match="section.key=value"):
        parse_override("epochs=3")


def test_top_k_above_k_is_rejected():
    with pytest.raises(GcfError, match="top_k"):
        load_config(CONFIGS / "highway-large.toml", ["model.top_k=200"])


@pytest.mark.parametrize("preset, overrides, agent_type", [
    ("highway", [], "vehicle"), ("zara1", [], "pedestrian"),
    ("highway", ["data.source=csv"], "unknown"),
    ("highway", ["data.source=csv", "data.agent_type=cyclist"], "cyclist"),
    ("pedestrian", ["data.agent_type=wheelchair"], "wheelchair")])
def test_agent_type_defaults_to_the_source_and_can_be_set(preset, overrides, agent_type):
    assert load_config(CONFIGS / f"{preset}.toml", overrides).data.resolved_agent_type == agent_type


@pytest.mark.parametrize("value", ['""', "3"])
def test_agent_type_must_be_a_word(value):
    with pytest.raises(GcfError, match="data.agent_type=.* must be a non-empty string"):
        load_config(None, [f"data.agent_type={value}"])


def test_track_columns_are_one_table():
    config = load_config("highway-large", ["data.columns.time=frame", "data.columns.x=px"])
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


def test_a_preset_builds_on_its_base_table_by_table(tmp_path):
    (tmp_path / "recipe.toml").write_text('[train]\nepochs = 40\nlr = 5e-4\n[model]\nk_modes = 9\ntop_k = 5\n')
    (tmp_path / "mine.toml").write_text('base = "recipe.toml"\n[train]\nepochs = 3\n')
    config = load_config(tmp_path / "mine.toml", ["train.lr=1e-4"])
    assert (config.train.epochs, config.train.lr, config.model.k_modes) == (3, 1e-4, 9)


def test_the_scene_presets_share_the_pedestrian_recipes():
    """<scene>.toml is `pedestrian-large`'s recipe with one scene held out, <scene>-edge.toml
    the shipped `pedestrian`'s: the same but for the scene and K."""
    for suffix, shipped in (("", "pedestrian-large"), ("-edge", "pedestrian")):
        recipe = load_config(CONFIGS / f"{shipped}.toml")
        assert recipe.data.held_out_scene == "all"  # on its own: the shipped model
        for scene, k in (("eth", 50), ("hotel", 90), ("univ", 50), ("zara1", 70), ("zara2", 50)):
            config = load_config(CONFIGS / f"{scene}{suffix}.toml")
            assert config.data.held_out_scene == scene and config.model.k_modes == k
            assert config.scene == recipe.scene
            assert replace(config.model, k_modes=recipe.model.k_modes) == recipe.model
            bank = {"mode_bank": "plain", "mode_segments": []} if scene == "eth" else {}
            assert config.train == replace(recipe.train, **bank)  # eth.toml: TUTR's eth bank
    # the bank chosen on validation (studies/fidelity.md): the paper's, with raw ends; the d = 128
    # recipe keeps the bank that trained pedestrian-large
    chosen, large = load_config("pedestrian").train, load_config("pedestrian-large").train
    assert (chosen.mode_bank, chosen.mode_smoothing_ends, chosen.mode_segments) == \
        ("plain", "raw", [])
    assert (large.mode_bank, large.mode_smoothing_ends, large.mode_segments) == \
        ("stretched", "padded", [0.5, 0.75])


def test_an_old_preset_name_is_its_new_one_with_a_warning(capsys):
    for old, new in (("synth-edge", "highway"), ("synth-edge-base", "highway-base"),
                     ("synth", "highway-large"), ("pedestrian-edge", "pedestrian")):
        assert load_config(old) == load_config(new)
        assert f"the preset {old!r} is now called {new!r}" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [('base = "loop.toml"\n', "in a loop"),
                                           ("base = 3\n", "must be the file name"),
                                           ('base = "missing.toml"\n', "no such config file")])
def test_bad_bases_are_refused(tmp_path, text, message):
    (tmp_path / "loop.toml").write_text(text)
    with pytest.raises(GcfError, match=message):
        load_config(tmp_path / "loop.toml")


def test_the_defaults_are_the_chosen_recipe_of_the_default_data():
    """The dataclasses hold the recipe the synth preset chose, so a config that names no recipe
    key trains what the presets train, not an older recipe."""
    defaults, synth = load_config(None), load_config("highway-large")
    for section, keys in {"model": ("mae_attention", "hid_context_norm", "d_model", "k_modes"),
                          "train": ("lr_schedule", "warmup_epochs", "patience", "epochs", "lr",
                                    "scale_aug")}.items():
        assert {k: getattr(getattr(defaults, section), k) for k in keys} == \
            {k: getattr(getattr(synth, section), k) for k in keys}, section


def test_a_checkpoint_saved_before_a_default_changed_is_read_as_it_was_trained():
    saved = load_config("highway-large").to_dict()
    for section, key in (("model", "mae_attention"), ("model", "hid_context_norm"),
                         ("train", "lr_schedule"), ("train", "patience"),
                         ("train", "patience_steps")):
        del saved[section][key]
    old = from_dict(upgrade_saved(saved))
    assert (old.model.mae_attention, old.model.hid_context_norm) == ("literal", "none")
    assert (old.train.lr_schedule, old.train.patience) == ("constant", 0)
    assert old.train.patience_steps == 0  # epochs-only patience, as before the key existed
    assert from_dict(upgrade_saved(load_config("highway-large").to_dict())) == \
        load_config("highway-large")


def test_a_preset_is_found_by_name_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert load_config("highway").data.source == "synth"
    with pytest.raises(GcfError, match="not a preset name .*highway"):
        load_config("nonexistent")


def test_an_old_model_name_finds_its_checkpoint_with_a_warning(capsys):
    from gcf_train.shipped import checkpoint_path, existing_checkpoint

    assert existing_checkpoint("gcf_synth") == checkpoint_path("highway")
    assert existing_checkpoint("gcf_pedestrian_large") == checkpoint_path("pedestrian-large")
    assert "'gcf_synth' is now called 'highway'" in capsys.readouterr().err
