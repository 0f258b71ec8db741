"""The one way every writer of the project puts a file in place: written beside its final path
under a temporary name and renamed over it only on success, so that a write cut off (an
exception, a full disk, a killed process) leaves the old file or none, never half of one.
Predictions, plots, explanations, exports, checkpoints, scene caches and study records use it.
"""
from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from gcf_rt.errors import GcfError


def _temp_beside(path: Path) -> Path:
    # hidden, and named by the process, so that two writers of one path never share a temp
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def _discard(temp: Path) -> None:
    if temp.is_dir() and not temp.is_symlink():
        shutil.rmtree(temp, ignore_errors=True)
    else:
        temp.unlink(missing_ok=True)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` for the caller to write (a file, or a folder it
    makes); rename it over ``path`` when the block ends without an exception, and remove it
    otherwise. A failed rename is a `GcfError` naming ``path``."""
    path = Path(path)
    temp = _temp_beside(path)
    try:
        yield temp
        os.replace(temp, path)
    except OSError as err:
        raise GcfError(f"cannot write: {err.strerror or err}", path=str(path)) from None
    finally:
        if temp.exists() or temp.is_symlink():
            _discard(temp)


class AtomicFile:
    """A text file written through `atomic_path`; a path that exists and is not a regular file
    (a FIFO, a device) is written in place. Use as a context manager, or `open` then
    ``close(commit=...)`` for a writer whose lifetime spans calls."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        in_place = self.path.exists() and not self.path.is_file()
        self.temp = self.path if in_place else _temp_beside(self.path)
        self._stream: IO[str] | None = None

    def open(self) -> IO[str]:
        try:
            self._stream = self.temp.open("w", newline="", encoding="utf-8")
        except OSError as err:
            raise GcfError(f"cannot write: {err.strerror}", path=str(self.path)) from None
        return self._stream

    def __enter__(self) -> IO[str]:
        return self.open()

    def __exit__(self, kind, error, trace) -> None:
        self.close(commit=kind is None)  # an exception part way leaves the old file as it was

    def close(self, commit: bool) -> None:
        try:
            if self._stream is not None:
                self._stream.close()
            if commit and self.temp != self.path:
                os.replace(self.temp, self.path)
        except OSError as err:
            commit = False
            raise GcfError(f"cannot write: {err.strerror}", path=str(self.path)) from None
        finally:
            if not commit and self.temp != self.path:
                self.temp.unlink(missing_ok=True)
