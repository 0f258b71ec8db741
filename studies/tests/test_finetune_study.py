"""The fine-tuning study's bookkeeping: an arm made from an older pretrained checkpoint is rerun;
the arms' command lines; what a record keeps of its run folder, and the table and plot of it."""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from studies import finetune as study


@pytest.fixture
def finetune(tmp_path, monkeypatch):
    """The study module, its paths and sets pointed at a temporary folder."""
    monkeypatch.setattr(study, "ROOT", tmp_path)
    monkeypatch.setattr(study, "RESULTS", tmp_path / "results")
    small = study.SmallSet("tiny", "highway-large", "finetune-highway", "pretrained.pt", [])
    monkeypatch.setattr(study, "SETS", {"tiny": small})
    (tmp_path / "results").mkdir()
    (tmp_path / "pretrained.pt").write_bytes(b"v1")
    return study


def write_record(finetune, arm: str, **extra) -> None:
    record = {"set": "tiny", "arm": arm, **extra}
    finetune.record_path("tiny", arm).write_text(json.dumps(record))


@pytest.fixture
def fake_files(finetune, monkeypatch):
    """The study with its sets' data files named, not written, and a pretrained model of the
    presets' shape."""
    monkeypatch.setattr(finetune, "data_files", lambda small: {
        split: Path(f"{split}.csv") for split in ("train", "val", "test")})
    monkeypatch.setattr(finetune, "fit_pretrained", lambda preset, checkpoint: [])
    return finetune


def test_record_of_an_older_pretrained_checkpoint_is_stale(finetune, tmp_path):
    v1 = hashlib.sha256(b"v1").hexdigest()
    assert not finetune.is_current("tiny", "init")  # no record
    write_record(finetune, "init")  # recorded before checkpoints were hashed
    assert not finetune.is_current("tiny", "init")
    write_record(finetune, "init", pretrained_sha256=v1)
    write_record(finetune, "scratch")
    assert finetune.is_current("tiny", "init") and finetune.is_current("tiny", "scratch")
    (tmp_path / "pretrained.pt").write_bytes(b"v2")  # the pretrained model was remade
    assert not finetune.is_current("tiny", "init")
    assert finetune.is_current("tiny", "scratch")  # never saw the pretrained model


def test_stale_arm_restarts_from_an_empty_run_folder(fake_files, tmp_path, monkeypatch):
    finetune = fake_files
    run_dir = tmp_path / finetune.RUNS / "tiny-init"
    run_dir.mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"trained from v0")
    write_record(finetune, "init", pretrained_sha256="v0")

    def fake_run(commands, log_path):
        assert not (run_dir / "last.pt").exists()  # --resume must not continue the old start
        assert "--init" in commands[0]
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "test.json").write_text(json.dumps({"gcf": {}, "cv": {}}))
        return 1.0

    monkeypatch.setattr(finetune.runner, "run_logged", fake_run)
    finetune.run_arm(("tiny", "init"))
    record = json.loads(finetune.record_path("tiny", "init").read_text())
    assert record["pretrained_sha256"] == hashlib.sha256(b"v1").hexdigest()
    assert finetune.is_current("tiny", "init")


def test_a_checkpoint_remade_while_an_arm_runs_leaves_no_record(fake_files, tmp_path,
                                                                  monkeypatch):
    finetune = fake_files

    def remade_meanwhile(commands, log_path):
        (tmp_path / "pretrained.pt").write_bytes(b"v2")
        return 1.0

    monkeypatch.setattr(finetune.runner, "run_logged", remade_meanwhile)
    with pytest.raises(RuntimeError, match="changed while the arm ran"):
        finetune.run_arm(("tiny", "finetune"))
    assert not finetune.record_path("tiny", "finetune").exists()


def test_scratch_arms_differ_only_in_the_stopping_rule(fake_files):
    small = fake_files.SETS["tiny"]
    old, new = (fake_files.commands(small, arm)[0] for arm in ("scratch", "scratch-steps"))
    assert "train.patience_steps=0" in old and "train.patience_steps=0" not in new
    at = old.index("train.patience_steps=0")
    assert old[:at - 1] + old[at + 1:] == [a.replace("scratch-steps", "scratch") for a in new]
    assert "--init" not in new


def test_warm_starts_take_the_pretrained_models_shape(fake_files, monkeypatch):
    monkeypatch.setattr(fake_files, "fit_pretrained", lambda preset, checkpoint: (
        ["model.d_model=64"] if preset == "highway-large" else []))
    small = fake_files.SETS["tiny"]
    tuned, init, scratch = (fake_files.commands(small, arm)[0]
                            for arm in ("finetune", "init", "scratch"))
    assert tuned[tuned.index("--config") + 1] == "finetune-highway"
    assert tuned[-2:] == init[-2:] == ["--init", "pretrained.pt"]
    assert "model.d_model=64" in init and "model.d_model=64" not in tuned + scratch


def test_fit_pretrained_names_the_fields_that_differ(smoke_run, tmp_path):
    from gcf_train.config import PRESETS

    wider = tmp_path / "wider.toml"
    wider.write_text(f'base = "{Path(str(PRESETS)) / "smoke.toml"}"\n[model]\nd_model = 64\n'
                     'mae_attention = "dot"\n')
    assert study.fit_pretrained("smoke", smoke_run / "best.pt") == []
    # TOML literals, as --set reads them
    assert study.fit_pretrained(str(wider), smoke_run / "best.pt") == [
        "model.d_model=32", 'model.mae_attention="literal"']


def test_training_facts_and_the_summary_read_a_run_folder(finetune, tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    fde = [2.0, 1.5, 1.7, 1.6]
    (run_dir / "metrics.jsonl").write_text("".join(
        json.dumps({"epoch": i + 1, "val_minADE": f / 2, "val_minFDE": f}) + "\n"
        for i, f in enumerate(fde)))
    (run_dir / "config.json").write_text(json.dumps({"train": {"epochs": 30}}))
    (run_dir / "pretrained.json").write_text(json.dumps({"val": {"minADE": 0.6, "minFDE": 1.2}}))
    facts = finetune.training_facts(run_dir)
    assert (facts["epochs"], facts["budget"], facts["best_epoch"]) == (4, 30, 2)
    assert [c["minFDE"] for c in facts["curve"]] == fde and facts["pretrained_val"]["minFDE"] == 1.2
    assert finetune.training_facts(tmp_path / "never-trained") == {"epochs": 0}

    test = {"gcf": {"minADE": 0.5, "minFDE": 1.0}, "cv": {"minADE": 2.0, "minFDE": 5.0},
            "samples": 99}
    v1 = hashlib.sha256(b"v1").hexdigest()
    write_record(finetune, "finetune", test=test, pretrained_sha256=v1, **facts)
    write_record(finetune, "pretrained", test=test, epochs=0, pretrained_sha256=v1)
    rows = finetune.summary().splitlines()
    # the pretrained arm's validation score is the warm start's score of it
    assert rows[2].startswith("| tiny | pretrained | - | - | 1.200 | 0.500 | 1.000 |")
    assert rows[3].startswith("| tiny | finetune | 4 (early) | 2 | 1.500 | 0.500 | 1.000 |")
    plot = finetune.plot_curves("tiny")
    assert plot == finetune.RESULTS / "tiny-val.png" and plot.read_bytes()[:4] == b"\x89PNG"


def test_a_shifted_set_scores_the_shifted_validation_and_each_guard_differs_by_its_key(
        finetune, monkeypatch):
    monkeypatch.setattr(finetune, "data_files", lambda small: {
        split: Path(f"{split}.csv") for split in ("train", "val", "val-shifted", "test")})
    monkeypatch.setattr(finetune, "fit_pretrained", lambda preset, checkpoint: [])
    small = finetune.SmallSet("tiny", "highway-large", "finetune-highway", "pretrained.pt", [],
                              ("pretrained", "finetune", *finetune.GUARDS))
    scored = [c[c.index("--data") + 1] for c in finetune.commands(small, "pretrained")]
    assert scored == ["val-shifted.csv", "test.csv"]
    train = {arm: finetune.commands(small, arm)[0] for arm in small.arms if arm != "pretrained"}
    assert all(cmd[-2:] == ["--init", "pretrained.pt"] for cmd in train.values())
    sets = {arm: {cmd[i + 1] for i, a in enumerate(cmd) if a == "--set"}
            for arm, cmd in train.items()}
    extra = {arm: sets[arm] - sets["finetune"] for arm in finetune.GUARDS}
    assert extra == {"finetune-freeze": {finetune.FREEZE_ENCODING},
                     "finetune-l2sp-1": {"train.l2sp_weight=1.0"},
                     "finetune-l2sp-10": {"train.l2sp_weight=10.0"},
                     "finetune-rehearsal": {finetune.REHEARSAL}}
    assert finetune.NO_REHEARSAL in sets["finetune"]  # the preset as it was measured
