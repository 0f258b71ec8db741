"""Two fidelity studies started side by side train different runs: a run another process holds is
skipped, a training outlives its killed study with the lock, and the lock is gone as soon as the
last of them is."""
from __future__ import annotations

import datetime as dt
import os
import signal
import subprocess
import sys
import time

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


def test_a_training_keeps_its_runs_lock_when_its_study_is_killed(tmp_path):
    """The study holds the lock while `run_logged` runs its training; killing the study alone
    leaves the orphaned training holding it, so no second study starts the same run."""
    lock, pid_file = tmp_path / "run.lock", tmp_path / "child.pid"
    study = subprocess.Popen([sys.executable, "-c", (
        "import sys, pathlib; from studies import runner\n"
        "with runner.claimed(pathlib.Path(sys.argv[1])) as mine:\n"
        "    assert mine\n"
        "    runner.run_logged([['python', '-c', 'import os, sys, time; "
        "open(sys.argv[1], \"w\").write(str(os.getpid())); time.sleep(60)', sys.argv[2]]],"
        " pathlib.Path(sys.argv[3]))\n"), str(lock), str(pid_file), str(tmp_path / "log")],
        cwd=runner.ROOT)
    child = None
    try:
        for _ in range(200):
            if pid_file.is_file() and pid_file.read_text():
                break
            time.sleep(0.05)
        child = int(pid_file.read_text())
        study.kill()
        study.wait()
        with runner.claimed(lock) as mine:
            assert not mine  # the orphaned training holds it
    finally:
        study.kill()
        if child is not None:
            os.kill(child, signal.SIGKILL)
    for _ in range(100):  # free once the kernel has ended the child
        with runner.claimed(lock) as mine:
            if mine:
                break
        time.sleep(0.05)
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


def test_a_deadline_before_midnight_for_after_it_is_tomorrows():
    late = dt.datetime(2026, 12, 24, 23, 45, tzinfo=dt.timezone.utc)
    assert fidelity.next_utc("01:30", late) == dt.datetime(2026, 12, 25, 1, 30,
                                                          tzinfo=dt.timezone.utc)
    assert fidelity.next_utc("23:50", late) == late.replace(minute=50)
    assert fidelity.next_utc("23:45", late) == late + dt.timedelta(days=1)  # now: passed
