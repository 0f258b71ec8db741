"""Track files into a `TrackTable`: CSV, TSV or whitespace-separated, read in chunks, with the
messages (file, line, field) and column hints both CLIs give."""
from __future__ import annotations

import difflib
import itertools
import math
import re
from pathlib import Path

import numpy as np

from gcf_rt.errors import GcfError
from gcf_rt.text_rows import SPACE, row_chunks
from gcf_rt.tracks import ColumnMap, TrackTable, _bad_time, _ranked, _table

# The command-line option that names each `ColumnMap` field, in both CLIs (hints in messages),
# and the names trackers and data sets commonly give that column, for the hint.
COLUMN_OPTIONS = ("--time-col", "--id-col", "--x-col", "--y-col")
COLUMN_SYNONYMS = (("t", "time", "timestamp", "stamp", "frame", "frame_id"),
                   ("agent_id", "id", "agent", "track_id", "object_id", "ped_id", "vehicle_id"),
                   ("x", "pos_x", "position_x", "x_m"), ("y", "pos_y", "position_y", "y_m"))

# What no number cell holds: anything but printable ASCII (its whitespace is stripped first).
_NOT_NUMERIC = re.compile("[^\x20-\x7e]")


def read_tracks_csv(path: str | Path, columns: ColumnMap = ColumnMap(),  # noqa: B008 - frozen
                    *, time_unit: float = 1.0, header: bool = True,
                    delimiter: str | None = None) -> TrackTable:
    """Read a track file: CSV, TSV or whitespace-separated, with or without a header row
    (`gcf_rt.text_rows` gives the rules).

    ``time_unit`` is seconds per unit of the time column (0.1 for 10 Hz frame numbers). Without a
    header, ``columns`` name the fields by position ("0", "1", ...). The file is read in chunks
    into compact arrays (ids as integer codes); the first bad row in file order is refused.
    """
    source = str(path)
    if not (time_unit > 0 and math.isfinite(time_unit)):
        raise GcfError(f"time unit must be a positive number of seconds, got {time_unit}")
    chunks = row_chunks(path, delimiter)
    first = next(chunks, [])
    if header:
        if not first:
            raise GcfError("empty file, expected a header row", path=source, line=1)
        names = [n.strip(SPACE) for n in first[0][1]]
        first = first[1:]
    else:
        # Without a header the width is the widest row's, so every row is needed first.
        first = [row for chunk in itertools.chain([first], chunks) for row in chunk]
        names = [str(i) for i in range(max((len(r) for _, r in first), default=0))]
    _require_columns(columns, names, source, header)
    index = {field: names.index(field) for field in columns.as_tuple()}
    parser = _ChunkParser(columns, index, len(names), time_unit, source,
                          _expected_rows(Path(path), first))
    for chunk in itertools.chain([first], chunks):
        parser.add(chunk)
    return parser.table()


def _require_columns(columns: ColumnMap, names: list[str], source: str, header: bool) -> None:
    """Refuse a file without every column of ``columns``, naming all that are missing, what the
    file has, and the option that would pick the closest name it has for each."""
    fields = list(zip(columns.as_tuple(), COLUMN_OPTIONS, COLUMN_SYNONYMS))
    missing = [(field, option, synonyms) for field, option, synonyms in fields
               if field not in names]
    if not missing:
        return
    listed = ", ".join(repr(field) for field, _, _ in missing)
    unused = [name for name in names if name not in columns.as_tuple()]
    hints = [f"{option} {close}" for field, option, synonyms in missing
             if (close := _closest_name(field, synonyms, unused)) is not None]
    hint = f"; did you mean {', '.join(hints)}?" if header and hints else ""
    raise GcfError(f"missing column{'s' if len(missing) > 1 else ''} {listed} (have {names}"
                   f"{hint})", path=source, line=1 if header else None, field=missing[0][0])


def _closest_name(field: str, synonyms: tuple[str, ...], names: list[str]) -> str | None:
    """The file's column most likely meant for ``field``: the same name in other case, then a
    usual name of that column, then the shortest name containing it, then a close spelling."""
    lowered = {name.lower(): name for name in reversed(names)}  # the first of equals wins
    for wanted in (field.lower(), *synonyms):
        if wanted in lowered:
            return lowered[wanted]
    containing = sorted((name for name in names if field.lower() in name.lower()), key=len)
    if containing:
        return containing[0]
    close = difflib.get_close_matches(field, names, n=1, cutoff=0.6)
    return close[0] if close else None


def _expected_rows(path: Path, rows: list[tuple[int, list[str]]]) -> int:
    """About how many rows the file holds, from its size and its first rows' width in bytes."""
    sample = rows[:1000]
    if not sample:
        return 0
    width = sum(len(",".join(cells)) + 1 for _, cells in sample) / len(sample)
    return int(path.stat().st_size / max(width, 1.0) * 1.1) + len(rows)


class _ChunkParser:
    """Rows to compact columns, chunk by chunk, ids interned across chunks.

    Refuses the first bad row in file order; within a row the checks run: field count, time
    (number, finite, within `MAX_TIME_S` once in seconds), x, y, agent id (the C++ reader's order).
    """

    def __init__(self, columns: ColumnMap, index: dict[str, int], width: int, time_unit: float,
                 source: str, expected_rows: int) -> None:
        self.columns, self.index, self.width = columns, index, width
        self.time_unit, self.source = time_unit, source
        self.codes: dict[str, int] = {}
        # Columns reserved once for the whole file: pages never written cost no memory, and no
        # chunk list is left to fragment the heap.
        self.rows = 0
        self.time, self.xy = np.empty(expected_rows), np.empty((expected_rows, 2))
        self.agent = np.empty(expected_rows, np.int32)
        self.line = np.empty(expected_rows, np.int32)

    def _reserve(self, extra: int) -> None:
        if self.rows + extra <= len(self.time):
            return
        size = max(self.rows + extra, int(len(self.time) * 1.5))
        for name in ("time", "xy", "agent", "line"):
            old = getattr(self, name)
            new = np.empty((size, *old.shape[1:]), old.dtype)
            new[:self.rows] = old[:self.rows]
            setattr(self, name, new)

    def add(self, rows: list[tuple[int, list[str]]]) -> None:
        if not rows:
            return
        lines = np.fromiter((line for line, _ in rows), dtype=np.int32, count=len(rows))
        short = next((i for i, (_, cells) in enumerate(rows) if len(cells) != self.width), None)
        good = rows if short is None else rows[:short]
        cols = self.columns
        column = lambda name: [cells[self.index[name]] for _, cells in good]  # noqa: E731
        time, bad_time = _parse_floats(column(cols.time))
        checked = len(good) if bad_time is None else bad_time[0]
        with np.errstate(over="ignore"):  # inf is refused just below
            seconds = time * self.time_unit
        bad_time = _bad_time(seconds[:checked]) or bad_time
        x, bad_x = _parse_floats(column(cols.x))
        y, bad_y = _parse_floats(column(cols.y))
        ids = [name.strip(SPACE) for name in column(cols.agent)]
        empty = next((i for i, name in enumerate(ids) if not name), None)
        errors = [(bad[0], order, field, bad[1]) for order, (field, bad) in enumerate(
            ((cols.time, bad_time), (cols.x, bad_x), (cols.y, bad_y),
             (cols.agent, None if empty is None else (empty, "empty agent id")))) if bad]
        if errors:
            row, _, field, reason = min(errors)
            raise GcfError(reason, path=self.source, line=int(lines[row]), field=field)
        if short is not None:
            raise GcfError(f"expected {self.width} fields, found {len(rows[short][1])}",
                           path=self.source, line=int(lines[short]))
        codes = self.codes
        self._reserve(len(ids))
        rows = slice(self.rows, self.rows + len(ids))
        self.agent[rows] = np.fromiter((codes.setdefault(i, len(codes)) for i in ids),
                                       dtype=np.int32, count=len(ids))
        self.time[rows], self.xy[rows, 0], self.xy[rows, 1], self.line[rows] = seconds, x, y, lines
        self.rows += len(ids)

    def table(self) -> TrackTable:
        n = self.rows
        codes, names = _ranked(self.codes, self.agent[:n])
        self.agent = None  # the first-seen codes, replaced by `codes`
        try:
            return _table(self.time[:n], codes, self.xy[:n], names, self.line[:n], self.source)
        except GcfError as err:  # the internal field name, as the file names it
            field = self.columns.time if err.field == "time" else err.field
            raise GcfError(err.reason, path=err.path, line=err.line, field=field) from None


def _parse_floats(cells: list[str]) -> tuple[np.ndarray, tuple[int, str] | None]:
    """Numbers of one column and its first bad row as (row, reason), or None.

    A number is ASCII: Python's float() syntax (digits with single underscores between them,
    inf/nan) inside ASCII whitespace; fullwidth digits and Unicode spaces are not numbers.
    """
    cells = [c.strip(SPACE) for c in cells]
    if not _NOT_NUMERIC.search("".join(cells)):
        try:
            values = np.array(cells, dtype=np.float64)
        except ValueError:
            values = None
        if values is not None:
            finite = np.isfinite(values)
            if finite.all():
                return values, None
            row = int(np.flatnonzero(~finite)[0])
            return values, (row, f"not a finite number ({cells[row]})")
    values = np.zeros(len(cells))
    for row, cell in enumerate(cells):
        try:
            if _NOT_NUMERIC.search(cell):
                raise ValueError(cell)
            values[row] = float(cell)
        except ValueError:
            return values, (row, f"not a number ({cell!r})")
        if not math.isfinite(values[row]):
            return values, (row, f"not a finite number ({cell})")
    return values, None
