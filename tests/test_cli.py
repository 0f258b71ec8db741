"""The `gcf` command line end to end on the smoke preset, and its bad-input errors."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gcf_cli import app

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()


def test_train_resume_and_eval_json(tmp_path, smoke_run):
    out = tmp_path / "run"
    args = ["train", "--config", "smoke", "--out", str(out),
            "--no-progress"]
    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    assert {"best.pt", "last.pt", "metrics.jsonl", "config.json"} <= {p.name for p in
                                                                       out.iterdir()}
    resumed = runner.invoke(app, args + ["--resume", "--set", "train.lr=0.01"])
    assert resumed.exit_code == 2 and "different config" in resumed.output
    log = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [1] and log[0]["samples_per_s"] > 0
    # Deterministic on CPU: the same preset gives the same validation numbers as the fixture.
    fixture = json.loads((smoke_run / "metrics.jsonl").read_text().splitlines()[0])
    assert log[0]["val_minFDE"] == pytest.approx(fixture["val_minFDE"], rel=1e-6)

    result_path = tmp_path / "eval.json"
    ev = runner.invoke(app, ["eval", "--ckpt", str(out / "best.pt"), "--json", str(result_path)])
    assert ev.exit_code == 0, ev.output
    result = json.loads(result_path.read_text())
    standard = {"minADE", "minFDE", "MR-2", "MR-3", "CVaR-20", "brier-minFDE"}
    assert set(result["gcf"]) == standard | {"NLL", "ECE"} and set(result["cv"]) == standard
    assert 0.0 <= result["gcf"]["ECE"] <= 1.0 and result["gcf"]["NLL"] >= 0.0
    assert result["split"] == "test" and result["samples"] > 0 and "cv" in result
    assert "gcf" in ev.output and "cv" in ev.output


@pytest.mark.parametrize("recipe", [[], ["--set", "train.ema_decay=0.9"]],
                         ids=["trained-weights", "weight-average"])
def test_resume_to_more_epochs_matches_an_uninterrupted_run(tmp_path, recipe):
    """Also with a weight average: last.pt carries it, so the resumed run averages on."""
    def run(out: Path, epochs: int, *extra: str):
        result = runner.invoke(app, ["train", "--config", "smoke",
                                     "--out", str(out), "--no-progress", "--set",
                                     f"train.epochs={epochs}", "--set", "data.duration_s=40.0",
                                     *recipe, *extra])
        assert result.exit_code == 0, result.output
        return [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]

    straight = run(tmp_path / "straight", 2)
    first = run(tmp_path / "split", 1)
    # cut off after logging epoch 2 but before saving its last.pt, mid-way through a third line
    with open(tmp_path / "split" / "metrics.jsonl", "a") as log:
        log.write(json.dumps({**first[0], "epoch": 2}) + '\n{"epoch": 3, "tra')
    resumed = run(tmp_path / "split", 2, "--resume")
    assert [r["epoch"] for r in resumed] == [1, 2]
    assert resumed[1]["val_minFDE"] == pytest.approx(straight[1]["val_minFDE"], rel=1e-6)


def test_init_scores_the_pretrained_model_first_and_says_whether_tuning_beat_it(tmp_path,
                                                                               smoke_run):
    """The pretrained model is scored on the run's own validation split (the smoke run's own,
    so its number is the one that run logged), and a rate that wrecks the weights cannot beat
    it: the last line says to keep the pretrained checkpoint."""
    out, init = tmp_path / "ft", str(smoke_run / "best.pt")
    result = runner.invoke(app, ["train", "--config", "smoke", "--out", str(out),
                                 "--no-progress", "--init", init, "--set", "train.lr=1.0"])
    assert result.exit_code == 0, result.output
    fixture = json.loads((smoke_run / "metrics.jsonl").read_text().splitlines()[0])
    saved = json.loads((out / "pretrained.json").read_text())
    score = saved["val"]
    assert score["minFDE"] == pytest.approx(fixture["val_minFDE"], rel=1e-6)
    assert (f"pretrained model on this run's validation split ({saved['val_scenes']} scenes): "
            f"minADE {score['minADE']:.4f}  minFDE {score['minFDE']:.4f}") in result.output
    last = result.output.strip().splitlines()[-1]
    assert last.startswith("fine-tuning did not beat the pretrained model (validation minFDE ")
    assert f"against {score['minFDE']:.3f}, +" in last and f"keep {init}, not " in last


def test_the_verdict_names_the_gain_when_tuning_beats_the_pretrained_model(tmp_path):
    from gcf_train.cli import _against_pretrained

    (tmp_path / "pretrained.json").write_text(json.dumps({"val": {"minFDE": 1.21}}))
    assert _against_pretrained(tmp_path, {"minFDE": 1.09}, "highway") == (
        "fine-tuning beat the pretrained model: validation minFDE 1.090 against 1.210 (-9.9 %); "
        "that holds for data like the validation files: where the model will run elsewhere "
        "(another area, sensor or scenario), score both on tracks from there before keeping it")
    assert _against_pretrained(tmp_path, {"minFDE": 1.21}, "highway").startswith(
        "fine-tuning did not beat")  # a tie keeps the model one already has


def test_init_by_registry_name_reaches_the_shape_check(tmp_path):
    """``--init highway`` finds the shipped checkpoint; the smoke preset's model is smaller, so
    the warm start is refused naming the field, before any training."""
    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.shipped import checkpoint_path

    width = load_checkpoint(checkpoint_path("highway")).config.model.d_model
    result = runner.invoke(app, ["train", "--config", "smoke", "--out", str(tmp_path / "x"),
                                 "--no-progress", "--init", "highway"])
    assert result.exit_code == 2, result.output
    assert f"--init: the checkpoint has model.d_model={width}, the config 32" in result.output
    assert checkpoint_path("highway").name in result.output


def test_data_synth_help_names_every_scenario():
    from gcf_train.data.synth import SCENARIOS

    result = runner.invoke(app, ["data", "synth", "--help"], terminal_width=200)
    assert result.exit_code == 0 and " | ".join(SCENARIOS) in result.output, result.output


def test_data_synth_writes_a_track_csv(tmp_path):
    out = tmp_path / "ramp.csv"
    result = runner.invoke(app, ["data", "synth", "--scenario", "diverge", "--seed", "3",
                                 "--duration", "30", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_text().splitlines()[0] == "t,agent_id,x,y"


@pytest.mark.parametrize("args, message", [
    (["train", "--config", "nope.toml", "--out", "x"], "no such config file"),
    (["train", "--config", "smoke", "--out", "x", "--set",
      "train.epoch=1"], "did you mean 'epochs'"),
    (["train", "--config", "smoke", "--out", "x", "--variant",
      "gfc"], "did you mean 'gcf'"),
    (["eval", "--ckpt", "missing.pt"], "no such checkpoint"),
    (["export", "--ckpt", "nonsense", "--out", "x.onnx"], "nonsense: no such checkpoint"),
    (["train", "--config", "smoke", "--out", "x", "--init", "nonsense"],
     "nonsense: no such checkpoint, nor a shipped model's name (highway, pedestrian"),
    (["eval", "--ckpt", "missing.pt", "--split", "valid"], "is not train, val or test"),
    (["data", "synth", "--scenario", "roundabout", "--out", "x.csv"], "is not one of"),
])
def test_bad_input_is_one_line_and_exit_2(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output


def test_chunked_evaluation_equals_the_whole_split(smoke_run):
    """Scoring in chunks (memory bounded by the chunk) gives the metrics of one pass to the last
    digit, CVaR's tail included."""
    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.evaluate import evaluate

    ckpt = load_checkpoint(smoke_run / "best.pt")
    whole = evaluate(ckpt, chunk=512 * 1000)
    chunked = evaluate(ckpt, chunk=512)
    assert chunked["samples"] == whole["samples"] > 512
    assert chunked == whole


def test_init_is_checked_before_any_data_is_built(monkeypatch):
    import gcf_train.train

    def refuse(*args, **kwargs):
        raise AssertionError("training started")

    monkeypatch.setattr(gcf_train.train, "train", refuse)
    monkeypatch.setattr("gcf_train.config.load_config", refuse)
    result = runner.invoke(app, ["train", "--config", "highway", "--out", "x", "--init", "no.pt"])
    assert result.exit_code == 2 and "no such checkpoint" in result.output


def test_eval_reads_a_csv_with_its_own_columns_and_time_unit(smoke_run, tmp_path):
    from gcf_train.data.synth import simulate, write_tracks_csv

    table = simulate("merge", 5, 60.0)
    plain = tmp_path / "plain.csv"
    write_tracks_csv(table, plain)
    lines = plain.read_text().splitlines()
    # The same tracks as a tracker might log them: other names, 10 Hz frame numbers.
    renamed = ["frame,track,east,north"] + [
        ",".join([str(round(float(t) * 10)), a, x, y]) for t, a, x, y in
        (line.split(",") for line in lines[1:])]
    (tmp_path / "tracker.csv").write_text("\n".join(renamed) + "\n")
    base = ["eval", "--ckpt", str(smoke_run / "best.pt")]
    ours = runner.invoke(app, [*base, "--data", str(plain)])
    theirs = runner.invoke(app, [*base, "--data", str(tmp_path / "tracker.csv"), "--time-col",
                                 "frame", "--id-col", "track", "--x-col", "east", "--y-col",
                                 "north", "--time-unit", "0.1"])
    assert ours.exit_code == theirs.exit_code == 0, theirs.output
    table_of = lambda out: out.splitlines()[1:]  # noqa: E731 - the header names the file
    assert table_of(ours.output) == table_of(theirs.output)
    assert "probabilities at temperature 1" in ours.output


def test_eval_of_a_shipped_model_uses_its_fitted_temperature():
    from gcf_rt.registry import registered
    from gcf_rt.session import read_metadata
    from gcf_train.evaluate import shipped_temperature

    fitted = read_metadata(registered("highway").path()).temperature
    assert shipped_temperature("highway") == fitted != 1.0
    assert shipped_temperature("runs/mine/best.pt") == 1.0


def test_every_ckpt_option_takes_a_shipped_name():
    from gcf_train.shipped import checkpoint_path, existing_checkpoint

    assert existing_checkpoint("highway") == checkpoint_path("highway")
    for command in ("export", "eval", "calibration"):
        result = runner.invoke(app, [command, "--help"])
        flat = " ".join(result.output.replace("│", " ").split())  # the help box's lines joined
        assert "shipped model's name" in flat, command
