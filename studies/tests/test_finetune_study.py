"""The fine-tuning study's bookkeeping: an arm made from an older pretrained checkpoint is rerun."""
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
    small = study.SmallSet("tiny", "synth", "pretrained.pt", [])
    monkeypatch.setattr(study, "SETS", {"tiny": small})
    (tmp_path / "results").mkdir()
    (tmp_path / "pretrained.pt").write_bytes(b"v1")
    return study


def write_record(finetune, arm: str, **extra) -> None:
    record = {"set": "tiny", "arm": arm, **extra}
    finetune.record_path("tiny", arm).write_text(json.dumps(record))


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


def test_stale_arm_restarts_from_an_empty_run_folder(finetune, tmp_path, monkeypatch):
    run_dir = tmp_path / finetune.RUNS / "tiny-init"
    run_dir.mkdir(parents=True)
    (run_dir / "last.pt").write_bytes(b"trained from v0")
    write_record(finetune, "init", pretrained_sha256="v0")
    monkeypatch.setattr(finetune, "data_files", lambda small: {
        split: Path(f"{split}.csv") for split in ("train", "val", "test")})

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
