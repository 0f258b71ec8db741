"""DistributedDataParallel: 2 gloo processes on CPU against one process on the same global batch."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from gcf_train.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
# Tiny data, no dropout (its random streams differ per rank), small batches for several steps.
OVERRIDES = ["data.duration_s=40.0", "model.dropout=0.0", "train.batch_size=32",
             "train.threads=1"]


def gcf_train(out: Path, epochs: int, nproc: int = 1, resume: bool = False,
              extra: tuple[str, ...] = ()) -> list[dict]:
    args = [sys.executable, "-m", "gcf_cli", "train", "--config",
            "smoke", "--out", str(out), "--no-progress",
            "--nproc", str(nproc), "--dist-backend", "gloo"]
    for o in OVERRIDES + [f"train.epochs={epochs}", *extra]:
        args += ["--set", o]
    if resume:
        args.append("--resume")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]


def test_two_gloo_ranks_match_one_process_and_resume_across_world_sizes(tmp_path):
    single = gcf_train(tmp_path / "single", epochs=1)
    ddp = gcf_train(tmp_path / "ddp", epochs=1, nproc=2)
    assert ddp[0]["world_size"] == 2 and ddp[0]["replica_max_abs_diff"] == 0.0
    assert ddp[0]["train_loss"] == pytest.approx(single[0]["train_loss"], rel=1e-4)
    assert ddp[0]["val_minFDE"] == pytest.approx(single[0]["val_minFDE"], rel=1e-4)
    one = load_checkpoint(tmp_path / "single" / "last.pt").model.state_dict()
    two = load_checkpoint(tmp_path / "ddp" / "last.pt").model.state_dict()
    # Adam divides by sqrt(v), so reduction-order noise in near-zero gradients moves single
    # entries (a scalar like lambda_raw) by ~1e-3; the whole parameter vector must agree.
    flat = lambda sd: torch.cat([t.reshape(-1).double() for t in sd.values()])  # noqa: E731
    assert float((flat(two) - flat(one)).norm() / flat(one).norm()) < 1e-4
    # Passes of 5 scenes per rank: gradients all-reduced once per step, on the last pass.
    micro = gcf_train(tmp_path / "micro", epochs=1, nproc=2, extra=("train.micro_batch=5",))
    assert micro[0]["replica_max_abs_diff"] == 0.0
    assert micro[0]["train_loss"] == pytest.approx(single[0]["train_loss"], rel=1e-4)
    three = load_checkpoint(tmp_path / "micro" / "last.pt").model.state_dict()
    assert float((flat(three) - flat(one)).norm() / flat(one).norm()) < 1e-4
    # Continue both for a second epoch, the DDP run now in one process.
    single = gcf_train(tmp_path / "single", epochs=2, resume=True)
    resumed = gcf_train(tmp_path / "ddp", epochs=2, nproc=1, resume=True)
    assert [r["world_size"] for r in resumed] == [2, 1]
    assert resumed[1]["val_minFDE"] == pytest.approx(single[1]["val_minFDE"], rel=1e-3)


def test_user_mistakes_are_gcf_errors(monkeypatch):
    from gcf_rt.errors import GcfError
    from gcf_train import distributed

    with pytest.raises(GcfError, match="smaller than the world size 4") as err:
        distributed.EpochSampler(100, 2, 0, distributed.World(rank=0, size=4))
    assert err.value.field == "train.batch_size"
    monkeypatch.setenv("WORLD_SIZE", "2")
    with pytest.raises(GcfError, match="backend 'mpi' is not one of"):
        distributed.init_world("mpi")
