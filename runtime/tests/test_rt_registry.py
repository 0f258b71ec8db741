"""Model names: the registry, `gcf-rt models`, and a name wherever a model path is taken."""
from __future__ import annotations

from pathlib import Path

import pytest

import gcf_rt.registry as registry
from gcf_rt import GcfError, OnlinePredictor, Predictor, read_tracks_csv
from gcf_rt.registry import (DEFAULT_MODEL, INT8_SUFFIX, REGISTRY, RegisteredModel, Twin,
                             list_models, model_names, registered, resolve_model)
from gcf_rt.session import read_metadata

from rt_helpers import invoke_cli, read_prediction_csv, run_cli

HIGHWAY = registered("highway")


@pytest.fixture
def ghost(monkeypatch) -> RegisteredModel:
    """A registered name whose package is not installed (as `pedestrian` is without
    gcf-rt-research)."""
    entry = RegisteredModel("ghost", "highway", "gcf_rt_ghost_not_installed")
    monkeypatch.setattr(registry, "REGISTRY", (*registry.REGISTRY, entry))
    return entry


def test_names_are_each_registered_model_and_its_int8_twin():
    assert DEFAULT_MODEL == "highway"
    assert model_names() == ("highway", "highway-int8", "pedestrian", "pedestrian-int8",
                             "highway-base", "highway-base-int8", "highway-large",
                             "highway-large-int8", "pedestrian-large", "pedestrian-large-int8")
    assert registered("pedestrian").path().name == "pedestrian.onnx"
    assert {twin: HIGHWAY.path(twin).name for twin in Twin} == {
        Twin.FP32: "highway.onnx", Twin.INT8: "highway.int8.onnx",
        Twin.ATTENTION: "highway.attn.onnx"}
    with pytest.raises(GcfError, match="'highway-int8' is not a registered model name"):
        registered("highway-int8")


def test_a_name_resolves_to_its_twin():
    assert resolve_model(None) == resolve_model("highway") == HIGHWAY.path(Twin.FP32)
    assert resolve_model("highway-int8") == HIGHWAY.path(Twin.INT8)
    assert resolve_model("highway", attention=True) == HIGHWAY.path(Twin.ATTENTION)
    assert resolve_model(None, attention=True) == HIGHWAY.path(Twin.ATTENTION)
    with pytest.raises(GcfError, match="'highway-int8' has no attention twin"):
        resolve_model("highway-int8", attention=True)


def test_a_file_is_a_path_before_it_is_a_name(tmp_path, monkeypatch):
    local = tmp_path / "highway"
    local.write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    assert resolve_model("highway") == Path("highway")
    # A missing path stays a path, so that the loader's "no such model file" names it.
    assert resolve_model("gone/model") == Path("gone/model")
    assert resolve_model("model.onnx") == Path("model.onnx")


def test_unknown_name_is_refused_with_the_known_names():
    with pytest.raises(GcfError) as caught:
        resolve_model("motorway")
    assert caught.value.field == "model"
    assert "'motorway' is neither a file nor a registered model name" in str(caught.value)
    for name in model_names():
        assert name in str(caught.value)


def test_listing_reads_each_installed_file_metadata():
    listed = {row.name: row for row in list_models()}
    assert tuple(listed) == model_names()
    for name, twin, precision in (("highway", Twin.FP32, "fp32"),
                                  ("highway" + INT8_SUFFIX, Twin.INT8, "int8-static")):
        assert listed[name].path == HIGHWAY.path(twin)
        assert listed[name].metadata == read_metadata(HIGHWAY.path(twin))
        assert listed[name].metadata.precision == precision


def test_a_name_not_installed_lists_and_is_refused_by_name(ghost):
    listed = {row.name: row for row in list_models()}
    assert listed["ghost"].metadata is None and listed["ghost-int8"].metadata is None
    with pytest.raises(GcfError, match="'ghost' is registered but not installed: it ships in "
                                       "gcf-rt-research .* pip install ./runtime/research"):
        Predictor("ghost")
    done = invoke_cli("models")
    assert done.returncode == 0, done.stderr
    rows = {line.split()[0]: line for line in done.stdout.splitlines()}
    assert "not installed (gcf-rt-research; from a checkout of this project: pip install " \
        "./runtime/research)" in rows["ghost"]
    assert "not installed" not in rows["highway"]
    paths = invoke_cli("models", "--paths").stdout
    assert "ghost" not in paths


def test_the_research_models_ship_apart_from_the_runtime():
    """Plain gcf-rt holds the MIT models only; the ETH/UCY ones are gcf-rt-research's."""
    import gcf_rt

    runtime = Path(gcf_rt.__file__).parent / "models"
    for entry in REGISTRY:
        research = "research use" in read_metadata(entry.path()).license
        assert (entry.package == "gcf_rt_research") == research, entry.name
        assert entry.path().parent.samefile(runtime) != research


def test_an_old_file_stem_is_its_new_name_with_a_warning(capsys):
    assert resolve_model("gcf_synth") == HIGHWAY.path()
    assert resolve_model("gcf_pedestrian_large-int8") == registered("pedestrian-large").path(
        Twin.INT8)
    assert registered("gcf_synth_base").name == "highway-base"
    warned = capsys.readouterr().err
    assert "the model 'gcf_synth' is now called 'highway'; the old name is accepted until 0.3.0" \
        in warned
    assert "'gcf_pedestrian_large-int8' is now called 'pedestrian-large-int8'" in warned


def test_models_command_shows_metadata_facts():
    done = invoke_cli("models")
    assert done.returncode == 0, done.stderr
    header, *rows = done.stdout.splitlines()
    assert header.split() == ["name", "agents", "data", "precision", "dt", "horizon", "validation",
                              "size", "licence"]
    highway = next(row for row in rows if row.split()[0] == "highway")
    meta = read_metadata(HIGHWAY.path())
    assert highway.split()[1:3] == [meta.agent_type, meta.data] == ["vehicle", "synth/mixed"]
    assert f"{meta.t_pred * meta.dt:g} s" in highway
    assert f"{HIGHWAY.path().stat().st_size / 1e6:.2f} MB" in highway
    for key, value in meta.val_metrics.items():
        assert f"{key} {value:.3f}" in highway


def test_models_paths_lists_installed_files_for_the_cpp_cli():
    done = invoke_cli("models", "--paths")
    assert done.returncode == 0, done.stderr
    rows = [line.split("\t") for line in done.stdout.splitlines()]
    assert ["highway", "fp32", str(HIGHWAY.path().resolve())] in rows
    assert ["highway", "attention", str(HIGHWAY.path(Twin.ATTENTION).resolve())] in rows
    assert all(Path(path).is_file() for _, _, path in rows)


def test_predictor_and_online_predictor_take_a_name():
    assert Predictor("highway").model_path == str(HIGHWAY.path())
    # the shipped twins are static int8: a scene's output does not depend on its batch-mates
    assert Predictor("highway-int8").metadata.precision == "int8-static"
    assert OnlinePredictor("highway").predictor.model_path == str(HIGHWAY.path())


def test_predict_by_name_equals_predict_by_path(sample_window_csv, model_path):
    if model_path != HIGHWAY.path():
        pytest.skip("GCF_RT_TEST_MODEL is not the shipped highway model")
    by_name = invoke_cli("predict", sample_window_csv, "--model", "highway", "--top-k", 2)
    by_path = invoke_cli("predict", sample_window_csv, "--model", model_path, "--top-k", 2)
    assert by_name.returncode == 0, by_name.stderr
    assert read_prediction_csv(by_name.stdout) == read_prediction_csv(by_path.stdout)


def test_info_and_explain_take_a_name(sample_window_csv, tmp_path):
    done = invoke_cli("info", "highway-int8")
    assert done.returncode == 0, done.stderr
    assert f"model: {HIGHWAY.path(Twin.INT8)}" in done.stdout
    assert 'precision: "int8-static"' in done.stdout
    if not HIGHWAY.path(Twin.ATTENTION).is_file():
        pytest.skip("the highway attention twin is not installed")
    first = Predictor("highway").predict_tracks(read_tracks_csv(sample_window_csv)).prediction
    agent, t0 = first.agent_ids[0], float(first.t0[0])
    done = invoke_cli("explain", sample_window_csv, "--model", "highway", "--agent", agent,
                      "--at", t0, "--out", tmp_path / "ex", "--top-k", 2)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "ex" / "explanation.json").is_file()


@pytest.mark.parametrize("command", ["predict", "explain", "info"])
def test_unknown_name_fails_with_one_line_in_every_command(command, sample_window_csv, tmp_path):
    args = {"predict": ["predict", sample_window_csv, "--model", "motorway"],
            "explain": ["explain", sample_window_csv, "--model", "motorway", "--agent", "0",
                        "--at", "2.8", "--out", tmp_path],
            "info": ["info", "motorway"]}[command]
    done = run_cli(*args)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr + done.stdout
    assert len(done.stderr.strip().splitlines()) == 1
    assert "field 'model': 'motorway' is neither a file nor a registered model name" in done.stderr
    assert all(name in done.stderr for name in model_names())
