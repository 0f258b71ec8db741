"""Track tables: loading, validation and resampling onto the model's time grid.

A *track table* holds raw rows (time, agent, x, y). Resampling turns it into `GridTracks`: per agent,
one or more contiguous segments sampled at ``n * dt`` for integer ``n``. The grid is anchored at
time zero, not at the first row, so that a streaming consumer that never sees the whole table
lands on the same grid.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcf_rt.contract import ColumnMap
from gcf_rt.errors import GcfError

# A sample interval may exceed the model step by this fraction (timestamp jitter) and still be
# interpolated; anything longer is a gap that splits the track.
GAP_TOLERANCE = 0.01
# Grid snapping slack, in grid units, for times that are a rounding error off a grid point.
_GRID_EPS = 1e-6


@dataclass(frozen=True)
class TrackTable:
    """Validated raw rows. ``time`` in seconds, ``xy`` in metres, both float64.

    ``agent`` indexes ``agent_names`` (the ids exactly as written in the source); ``line`` is each
    row's line number in the source, for messages.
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

    def median_interval(self) -> float | None:
        """The median positive sampling interval within agents, in seconds (None if unknowable)."""
        order = np.lexsort((self.time, self.agent))
        t, a = self.time[order], self.agent[order]
        steps = np.diff(t)[np.diff(a) == 0]
        steps = steps[steps > 0]
        return float(np.median(steps)) if steps.size else None


@dataclass(frozen=True)
class GridTracks:
    """Tracks on the grid ``t = n * dt``: contiguous segments, possibly several per agent.

    Segment ``s`` covers grid steps ``start[s] .. start[s] + length[s] - 1``; its points are
    ``xy[offset[s] : offset[s] + length[s]]`` (float64, metres).
    """

    dt: float
    agent: np.ndarray
    start: np.ndarray
    length: np.ndarray
    offset: np.ndarray
    xy: np.ndarray
    agent_names: np.ndarray

    @property
    def end(self) -> np.ndarray:
        """Last grid step of each segment (inclusive)."""
        return self.start + self.length - 1

    def window(self, segments: np.ndarray, first_step: int | np.ndarray, steps: int) -> np.ndarray:
        """Points of ``segments`` over ``steps`` grid steps from ``first_step``: [S, steps, 2]."""
        rows = self.offset[segments] + (first_step - self.start[segments])
        return self.xy[rows[:, None] + np.arange(steps)]


def table_from_arrays(time: np.ndarray, agent: np.ndarray, xy: np.ndarray, *,
                      source: str = "<arrays>", lines: np.ndarray | None = None) -> TrackTable:
    """Validate raw rows given as arrays (time in seconds) and build a `TrackTable`.

    Rejects NaN/inf and duplicate (time, agent) rows with different positions; drops exact
    duplicates and counts them.
    """
    time = np.asarray(time, dtype=np.float64).reshape(-1)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    agent_raw = np.asarray(agent).reshape(-1)
    if not (time.shape[0] == xy.shape[0] == agent_raw.shape[0]):
        raise GcfError(f"time, agent and xy have different lengths "
                       f"({time.shape[0]}, {agent_raw.shape[0]}, {xy.shape[0]})", path=source)
    line = np.arange(1, time.shape[0] + 1) if lines is None else np.asarray(lines)
    for name, values in (("time", time), ("x", xy[:, 0]), ("y", xy[:, 1])):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise GcfError(f"not a finite number ({values[bad[0]]})", path=source,
                           line=int(line[bad[0]]), field=name)
    names, codes = np.unique(agent_raw.astype(str), return_inverse=True)
    return _drop_duplicates(TrackTable(time, codes.astype(np.int64), xy, names, line, source))


def _drop_duplicates(table: TrackTable) -> TrackTable:
    order = np.lexsort((table.time, table.agent))
    t, a, p = table.time[order], table.agent[order], table.xy[order]
    same_key = (np.diff(t) == 0) & (np.diff(a) == 0)
    if not same_key.any():
        return table
    clash = same_key & np.any(np.diff(p, axis=0) != 0, axis=1)
    if clash.any():
        i = int(np.flatnonzero(clash)[0])
        first, second = table.line[order[i]], table.line[order[i + 1]]
        name = str(table.agent_names[a[i]])  # not numpy's repr, np.str_('7')
        raise GcfError(f"agent {name!r} has two different positions at time "
                       f"{t[i]:g} (also line {first})", path=table.source, line=int(second),
                       field="time")
    keep = np.concatenate([[True], ~same_key])
    rows = order[keep]
    return TrackTable(table.time[rows], table.agent[rows], table.xy[rows], table.agent_names,
                      table.line[rows], table.source, int((~keep).sum()))


def read_tracks_csv(path: str | Path, columns: ColumnMap = ColumnMap(), *, time_unit: float = 1.0,
                    header: bool = True, delimiter: str | None = None) -> TrackTable:
    """Read a track file: CSV, TSV or whitespace-separated, with or without a header row.

    ``time_unit`` is seconds per unit of the time column (0.1 for 10 Hz frame numbers). Without a
    header, ``columns`` name the fields by position ("0", "1", ...).
    """
    path = Path(path)
    source = str(path)
    if not (time_unit > 0 and math.isfinite(time_unit)):
        raise GcfError(f"time unit must be a positive number of seconds, got {time_unit}")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise GcfError("no such file", path=source) from None
    except (OSError, UnicodeDecodeError) as err:
        raise GcfError(f"cannot read: {err}", path=source) from None
    rows = _split_rows(text, delimiter)
    if header:
        if not rows:
            raise GcfError("empty file, expected a header row", path=source, line=1)
        (_, names), rows = rows[0], rows[1:]
        names = [n.strip() for n in names]
    else:
        names = [str(i) for i in range(max((len(r) for _, r in rows), default=0))]
    index = {}
    for field in columns.as_tuple():
        if field not in names:
            raise GcfError(f"missing column (have {names})", path=source, line=1 if header else None,
                           field=field)
        index[field] = names.index(field)
    width = len(names)
    for line, cells in rows:
        if len(cells) != width:
            raise GcfError(f"expected {width} fields, found {len(cells)}", path=source, line=line)
    lines = np.array([line for line, _ in rows], dtype=np.int64)
    values = {}
    for field in (columns.time, columns.x, columns.y):
        values[field] = _parse_floats([cells[index[field]] for _, cells in rows], lines, source,
                                      field)
    agent = np.array([cells[index[columns.agent]].strip() for _, cells in rows], dtype=str)
    empty = np.flatnonzero(agent == "")
    if empty.size:
        raise GcfError("empty agent id", path=source, line=int(lines[empty[0]]),
                       field=columns.agent)
    xy = np.stack([values[columns.x], values[columns.y]], axis=1)
    try:
        return table_from_arrays(values[columns.time] * time_unit, agent, xy, source=source,
                                 lines=lines)
    except GcfError as err:
        # Re-label internal field names with the file's own column names.
        field = {"time": columns.time, "x": columns.x, "y": columns.y}.get(err.field, err.field)
        raise GcfError(err.reason, path=err.path, line=err.line, field=field) from None


def _split_rows(text: str, delimiter: str | None) -> list[tuple[int, list[str]]]:
    lines = text.splitlines()
    first = next((ln for ln in lines if ln.strip()), "")
    if delimiter is None:
        delimiter = "," if "," in first else ("\t" if "\t" in first else " ")
    out = []
    if delimiter == " ":
        for number, raw in enumerate(lines, start=1):
            if raw.strip():
                out.append((number, raw.split()))
        return out
    reader = csv.reader(io.StringIO("\n".join(lines)), delimiter=delimiter)
    for number, cells in enumerate(reader, start=1):
        if any(c.strip() for c in cells):
            out.append((number, cells))
    return out


def _parse_floats(cells: list[str], lines: np.ndarray, source: str, field: str) -> np.ndarray:
    try:
        values = np.array(cells, dtype=np.float64)
    except ValueError:
        for cell, line in zip(cells, lines):
            try:
                float(cell)
            except ValueError:
                raise GcfError(f"not a number ({cell.strip()!r})", path=source, line=int(line),
                               field=field) from None
        raise
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise GcfError(f"not a finite number ({cells[bad[0]].strip()})", path=source,
                       line=int(lines[bad[0]]), field=field)
    return values


def grid_steps(t_first: float, t_last: float, dt: float) -> range:
    """Grid steps ``n`` with ``t_first <= n * dt <= t_last`` (up to rounding slack)."""
    return range(math.ceil(t_first / dt - _GRID_EPS), math.floor(t_last / dt + _GRID_EPS) + 1)


def is_gap(interval, dt: float):
    """True when two consecutive samples are too far apart to interpolate between."""
    return interval > dt * (1.0 + GAP_TOLERANCE)


def resample(table: TrackTable, dt: float, *, dt_in: float | None = None) -> GridTracks:
    """Resample every agent onto the grid ``n * dt`` by linear interpolation.

    Gaps longer than one model step (`is_gap`) are never bridged: they split the agent into
    segments. ``dt_in`` (seconds), given or inferred, only serves to refuse input that is sampled
    more coarsely than the model step, which could never form a track.
    """
    dt_in = table.median_interval() if dt_in is None else dt_in
    if dt_in is not None and is_gap(dt_in, dt):
        raise GcfError(f"input is sampled every {dt_in:g} s, coarser than the model step {dt:g} s;"
                       " check --time-unit (seconds per time unit) and --dt-in", path=table.source)
    order = np.lexsort((table.time, table.agent))
    t_all, a_all, p_all = table.time[order], table.agent[order], table.xy[order]
    bounds = np.flatnonzero(np.diff(a_all)) + 1
    seg_agent, seg_start, seg_len, points = [], [], [], []
    for lo, hi in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [len(t_all)]])):
        if lo == hi:  # an empty table
            continue
        t, p = t_all[lo:hi], p_all[lo:hi]
        breaks = np.flatnonzero(is_gap(np.diff(t), dt)) + 1
        for s_lo, s_hi in zip(np.concatenate([[0], breaks]), np.concatenate([breaks, [len(t)]])):
            steps = grid_steps(t[s_lo], t[s_hi - 1], dt)
            if len(steps) == 0:
                continue
            grid_t = np.arange(steps.start, steps.stop) * dt
            seg_agent.append(a_all[lo])
            seg_start.append(steps.start)
            seg_len.append(len(steps))
            points.append(interpolate_at(t[s_lo:s_hi], p[s_lo:s_hi], grid_t))
    length = np.array(seg_len, dtype=np.int64)
    return GridTracks(
        dt=dt,
        agent=np.array(seg_agent, dtype=np.int64),
        start=np.array(seg_start, dtype=np.int64),
        length=length,
        offset=(np.cumsum(length) - length).astype(np.int64),
        xy=np.concatenate(points) if points else np.zeros((0, 2)),
        agent_names=table.agent_names,
    )


def interpolate_at(t: np.ndarray, p: np.ndarray, grid_t: np.ndarray) -> np.ndarray:
    """Linear interpolation of samples (t [n], p [n, 2]) at ``grid_t``, between bracketing samples.

    The one formula both the batch loader and `OnlinePredictor` use. A grid time that falls on a
    sample returns that sample exactly.
    """
    if len(t) == 1:
        return np.repeat(p[:1], len(grid_t), axis=0)
    hi = np.clip(np.searchsorted(t, grid_t, side="right"), 1, len(t) - 1)
    lo = hi - 1
    w = np.clip((grid_t - t[lo]) / (t[hi] - t[lo]), 0.0, 1.0)[:, None]
    out = p[lo] + w * (p[hi] - p[lo])
    return np.where(w == 1.0, p[hi], out)


# --- Grid steps of a time, and the steps that have scenes. ------------------------------------
def grid_step(at: float, dt: float) -> int:
    """The grid step of time ``at`` (seconds); refuse a time between grid points."""
    steps = grid_steps(at, at, dt) if np.isfinite(at) else range(0)
    if len(steps) != 1:
        raise GcfError(f"prediction time {at:g} s is not on the model grid (multiples of {dt:g} s)",
                       field="at")
    return steps[0]


def scene_steps(grid: GridTracks, t_obs: int, t_after: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The last-observation steps that have scenes, ascending, and the scene count of each.

    A segment gives one scene per step from its T_obs-th point to ``t_after`` steps before its
    end. Only covered steps are listed: tracks far apart in time (epoch timestamps, several
    recordings) leave no empty range to allocate and walk.
    """
    first, last = grid.start + t_obs - 1, grid.end - t_after
    ranges = [np.arange(lo, hi + 1) for lo, hi in zip(first, last) if hi >= lo]
    covered = np.concatenate(ranges) if ranges else np.zeros(0, dtype=np.int64)
    return np.unique(covered, return_counts=True)
