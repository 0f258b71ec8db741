"""Two fidelity studies started side by side train different runs: a run another process holds is
skipped, and its lock is gone as soon as its holder is."""
from __future__ import annotations

import subprocess
import sys

from studies import fidelity, runner


def test_a_held_lock_is_refused_until_its_holder_ends(tmp_path):
    lock = tmp_path / "run.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, sys, time; f = open(sys.argv[1], 'a'); "
         "fcntl.flock(f, fcntl.LOCK_EX); print('held', flush=True); time.sleep(60)", str(lock)],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with runner.claimed(lock) as mine:
            assert not mine
    finally:
        holder.kill()
        holder.wait()
    with runner.claimed(lock) as mine:  # killed, not cleaned up: the kernel freed it
        assert mine


def test_the_study_trains_the_first_point_no_other_process_holds(tmp_path, monkeypatch):
    monkeypatch.setattr(fidelity, "ROOT", tmp_path)
    monkeypatch.setattr(fidelity, "RECORDS", tmp_path / "records")
    points = [fidelity.Point("zara1-edge", "base", f"plain-raw-s{seed}", []) for seed in (1, 2)]
    trained = []

    def train_point(point):
        trained.append(point.name)
        runner.write_record(fidelity.record_path(point.name), {})
        return f"done {point.name}"

    monkeypatch.setattr(fidelity, "train_point", train_point)
    with runner.claimed(tmp_path / fidelity.RUNS / f"{points[0].name}.lock") as mine:
        assert mine
        fidelity.run(lambda: points, deadline=None)
    assert trained == [points[1].name]
    fidelity.run(lambda: points, deadline=None)  # released: the held one now trains
    assert trained == [points[1].name, points[0].name]
