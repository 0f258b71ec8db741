"""Running the studies' command lines: relative to the repository root, so that a committed record
names no machine's paths, with "python" meaning the interpreter that runs the study."""
from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterable, Iterator, TypeVar

from gcf_rt.atomic import AtomicFile

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "studies" / "results"
Job = TypeVar("Job")


def say(line: str) -> None:
    """Print one line from a worker thread: in one write, so two workers' lines never interleave
    (print writes the text and its newline separately)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def write_record(path: Path, record: object) -> Path:
    """A study's JSON record, renamed into place whole (the runtime's AtomicFile): a record's
    existence marks its run finished, so a write cut off must leave no record, not half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with AtomicFile(path) as stream:
        json.dump(record, stream, indent=1)
        stream.write("\n")
    return path


@contextmanager
def claimed(lock_path: Path) -> Iterator[bool]:
    """Whether this process now holds ``lock_path``'s lock, held until the block ends: two studies
    started side by side each train a different run. The commands `run_logged` starts meanwhile
    share it, so a training whose study was killed still holds its run. The kernel drops the lock
    when the last of them dies, so a run cut off is free to resume, with no stale file to clean
    up."""
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with lock_path.open("a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        os.set_inheritable(lock.fileno(), True)
        yield True


def print_rows(rows: list[dict], json_path: Path | None) -> None:
    """A diagnostic's rows, one JSON line each, and written whole to ``json_path`` if given."""
    for row in rows:
        print(json.dumps(row))
    if json_path is not None:
        write_record(json_path, rows)


def run_logged(commands: Iterable[list[str]], log_path: Path) -> float:
    """Run each command in turn from ROOT, all appending to one log (parallel runs must not
    interleave); raises CalledProcessError on the first failure. Returns the wall seconds."""
    log_path.parent.mkdir(parents=True, exist_ok=True)
    tic = time.time()
    with log_path.open("a") as log:
        for command in commands:
            interpreter = [sys.executable] if command[0] == "python" else [command[0]]
            # close_fds=False passes only descriptors marked inheritable: a `claimed` lock
            subprocess.run(interpreter + command[1:], check=True, cwd=ROOT, stdout=log,
                           stderr=subprocess.STDOUT, close_fds=False)
    return time.time() - tic


def run_all(jobs: list[Job], run: Callable[[Job], str], workers: int,
            after_each: Callable[[], object] = lambda: None) -> None:
    """``run`` every job, ``workers`` at a time (threads only wait on subprocesses), printing
    each one's line and calling ``after_each`` as it finishes."""
    with ThreadPoolExecutor(workers) as pool:
        for future in as_completed([pool.submit(run, job) for job in jobs]):
            print(future.result(), flush=True)
            after_each()
