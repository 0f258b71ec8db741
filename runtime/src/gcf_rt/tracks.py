"""Track tables: the validated raw rows every reader builds, and the checks they pass.

A *track table* holds raw rows (time, agent, x, y): `table_from_arrays` builds one from arrays,
`gcf_rt.track_csv` from a file, and `gcf_rt.grid` resamples it onto the model's time grid.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from gcf_rt.errors import GcfError


@dataclass(frozen=True)
class ColumnMap:
    """Names of the four columns a track CSV must have."""

    time: str = "t"
    agent: str = "agent_id"
    x: str = "x"
    y: str = "y"

    def as_tuple(self) -> tuple[str, str, str, str]:
        return (self.time, self.agent, self.x, self.y)

    @classmethod
    def positions(cls) -> ColumnMap:
        """The columns of a file without a header: t, id, x, y in that order."""
        return cls("0", "1", "2", "3")


# Times (seconds) must lie within this of 0: grid steps stay exact integers in float64 for any
# model step down to 1 ms (2**52 ms is 4.5e12 s), in both runtimes.
MAX_TIME_S = 1e12
_LISTED_IDS = 8  # agent ids named in a "not in the tracks" message before "..."


@dataclass(frozen=True)
class TrackTable:
    """Validated raw rows. ``time`` in seconds, ``xy`` in metres, both float64.

    ``agent`` (integer codes) indexes ``agent_names`` (the ids exactly as written in the source,
    sorted; an object array, so that one long id costs its length once); ``line`` is each row's
    line number in the source, for messages.
    """

    time: np.ndarray
    agent: np.ndarray
    xy: np.ndarray
    agent_names: np.ndarray
    line: np.ndarray
    source: str
    dropped_duplicates: int = 0

    def __len__(self) -> int:
        return int(self.time.shape[0])

    @cached_property
    def order(self) -> np.ndarray:
        """Row indices by agent, then time (ties in row order): sorted once, shared by duplicate
        detection, the median interval and resampling."""
        return np.lexsort((self.time, self.agent))

    def agent_code(self, agent_id: str) -> int:
        """The code of the agent written ``agent_id`` in the source, else GcfError."""
        codes = np.flatnonzero(self.agent_names == agent_id)
        if codes.size == 0:
            names = [str(name) for name in self.agent_names]
            shown = ", ".join(names[:_LISTED_IDS]) + (", ..." if len(names) > _LISTED_IDS else "")
            raise GcfError(f"agent {agent_id!r} is not in {self.source} ({len(names)} agents: "
                           f"{shown})")
        return int(codes[0])

    def median_interval(self) -> float | None:
        """The median positive sampling interval within agents, in seconds (None if unknowable)."""
        steps, count = np.empty(max(len(self) - 1, 0)), 0
        for d, same in _consecutive(self):
            d = d[(d > 0) & same]
            steps[count:count + len(d)] = d
            count += len(d)
        return float(np.median(steps[:count], overwrite_input=True)) if count else None


def table_from_arrays(time: np.ndarray, agent: np.ndarray, xy: np.ndarray, *,
                      source: str = "<arrays>", lines: np.ndarray | None = None) -> TrackTable:
    """Validate raw rows given as arrays (time in seconds) and build a `TrackTable`.

    Rejects NaN/inf, times beyond `MAX_TIME_S` and duplicate (time, agent) rows with different
    positions; drops exact duplicates and counts them.
    """
    time = np.asarray(time, dtype=np.float64).reshape(-1)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    agent_raw = np.asarray(agent).reshape(-1)
    if not (time.shape[0] == xy.shape[0] == agent_raw.shape[0]):
        raise GcfError(f"time, agent and xy have different lengths "
                       f"({time.shape[0]}, {agent_raw.shape[0]}, {xy.shape[0]})", path=source)
    line = np.arange(1, time.shape[0] + 1) if lines is None else np.asarray(lines)
    bad = _first_bad_value(time, xy[:, 0], xy[:, 1])
    if bad is not None:
        row, name, reason = bad
        raise GcfError(reason, path=source, line=int(line[row]), field=name)
    codes, names = _intern(str(a) for a in agent_raw.tolist())
    return _table(time, codes, xy, names, line, source)


def _first_bad_value(time: np.ndarray, x: np.ndarray, y: np.ndarray
                     ) -> tuple[int, str, str] | None:
    """(row, field, reason) of the first bad row; fields in the order time, x, y within a row."""
    found = [(bad[0], order, name, bad[1]) for order, (name, bad) in enumerate(
        (("time", _bad_time(time)), ("x", _bad_number(x)), ("y", _bad_number(y)))) if bad]
    if not found:
        return None
    row, _, name, reason = min(found)
    return row, name, reason


def _bad_number(values: np.ndarray) -> tuple[int, str] | None:
    rows = np.flatnonzero(~np.isfinite(values))
    return (int(rows[0]), f"not a finite number ({float(values[rows[0]])!r})") if rows.size else None


def _bad_time(seconds: np.ndarray) -> tuple[int, str] | None:
    """The first time that is not finite or beyond `MAX_TIME_S` (a grid step would overflow)."""
    with np.errstate(invalid="ignore"):
        rows = np.flatnonzero(~(np.abs(seconds) <= MAX_TIME_S))
    if not rows.size:
        return None
    value = float(seconds[rows[0]])
    if not math.isfinite(value):
        return int(rows[0]), f"not a finite number ({value!r})"
    return int(rows[0]), f"time {value:g} s is more than {MAX_TIME_S:g} s from 0"


def _intern(ids: Iterable[str]) -> tuple[np.ndarray, np.ndarray]:
    """Integer codes for ids in sorted-id order, and the sorted ids: rows hold codes, never one
    fixed-width string each (whose width the longest id would set)."""
    table: dict[str, int] = {}
    first_seen = np.fromiter((table.setdefault(i, len(table)) for i in ids), dtype=np.int64)
    return _ranked(table, first_seen)


def _ranked(table: dict[str, int], first_seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Codes numbered in first-seen order, renumbered in sorted-id order (np.unique's). The ids
    are Python strings (an object array): a fixed-width array would make every id as long as the
    longest."""
    names = sorted(table)
    rank = np.empty(len(names), dtype=first_seen.dtype)
    rank[[table[n] for n in names]] = np.arange(len(names))
    ids = np.empty(len(names), dtype=object)
    ids[:] = names
    return rank[first_seen], ids


def _table(time: np.ndarray, codes: np.ndarray, xy: np.ndarray, names: np.ndarray,
           line: np.ndarray, source: str) -> TrackTable:
    return _drop_duplicates(TrackTable(time, codes, xy, names, line, source))


def _consecutive(table: TrackTable, block: int = 1 << 20):
    """Over rows in `TrackTable.order`, block by block (bounded temporaries): the time from each
    row to the next, and whether the next is the same agent's."""
    order, n = table.order, len(table)
    for lo in range(0, n - 1, block):
        rows = order[lo:min(lo + block, n - 1) + 1]
        yield np.diff(table.time[rows]), np.diff(table.agent[rows]) == 0


def _drop_duplicates(table: TrackTable) -> TrackTable:
    order = table.order
    # Same (agent, time) as the row before in that order; positions compared only there.
    same_key = np.concatenate([np.zeros(0, bool)] + [(d == 0) & same
                                                     for d, same in _consecutive(table)])
    if not same_key.any():
        return table
    pairs = np.flatnonzero(same_key)
    clash = np.any(table.xy[order[pairs]] != table.xy[order[pairs + 1]], axis=1)
    if clash.any():
        i = int(pairs[np.flatnonzero(clash)[0]])
        first, second = table.line[order[i]], table.line[order[i + 1]]
        name = str(table.agent_names[table.agent[order[i]]])  # not numpy's repr, np.str_('7')
        raise GcfError(f"agent {name!r} has two different positions at time "
                       f"{table.time[order[i]]:g} (also line {first})", path=table.source,
                       line=int(second), field="time")
    keep = np.concatenate([[True], ~same_key])
    rows = order[keep]
    return TrackTable(table.time[rows], table.agent[rows], table.xy[rows], table.agent_names,
                      table.line[rows], table.source, int((~keep).sum()))
