"""Stream goldens: gcf_rt's OnlinePredictor fed the sample frame by frame, for online_test.cpp.

Each stream (STREAMS) feeds every frame of the sample track file from its start, optionally with
a frame budget (max_agents) and a fixed ego position, and records the predictions of the frames
in its window: per frame, agent and mode, the source ("model" or "constant-velocity"), the
probability, and the last predicted point and its heading. The C++ OnlinePredictor fed the same
frames must give the same rows (tests/online_test.cpp, `stream_matches_python_goldens`, which
tests/golden_check.cmake runs when the goldens' model is the test model).

Writes DEST/stream_cases.txt (one line per stream: name|from_s|to_s|top_k|max_agents|ego_x|ego_y,
empty fields for none) and DEST/<name>.expected.csv. Run by `parity.py --write-golden`.
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from gcf_rt import OnlinePredictor, Predictor
from gcf_rt.online import FrameBudget
from gcf_rt.output import format_number
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import TrackTable

# name, window (seconds, inclusive), top_k, max_agents, ego (x, y): the first answers of a
# plain stream (agents reaching a full history), and a capped one in the sample's busy part.
STREAMS = (("stream", 2.5, 6.0, 2, None, None),
           ("stream_budget", 20.0, 22.0, 1, 8, (260.0, -5.0)))
HEADER = ("t0", "agent_id", "source", "mode", "probability", "x", "y", "heading")


def frames(table: TrackTable):
    """The table as time-ordered frames (t, ids, xy)."""
    order = np.argsort(table.time, kind="stable")
    t, names, xy = table.time[order], table.agent_names[table.agent[order]], table.xy[order]
    for rows in np.split(np.arange(len(t)), np.flatnonzero(np.diff(t)) + 1):
        yield float(t[rows[0]]), names[rows], xy[rows]


def write_stream(path: Path, predictor: Predictor, table: TrackTable, start: float, end: float,
                 top_k: int, max_agents: int | None, ego: tuple[float, float] | None) -> int:
    online = OnlinePredictor(predictor, top_k=top_k, budget=FrameBudget(max_agents=max_agents))
    rows = 0
    with path.open("w", newline="") as stream:
        out = csv.writer(stream, lineterminator="\n")
        out.writerow(HEADER)
        for t, ids, xy in frames(table):
            if t > end:
                break
            made = online.update(t, ids, xy, ego=ego)
            if made is None or t < start:
                continue
            for row, agent in enumerate(made.agent_ids):
                for mode in range(made.trajectories.shape[1]):
                    x, y = made.trajectories[row, mode, -1]
                    out.writerow((format_number(t), agent, made.source_names[row], mode,
                                  format_number(made.probabilities[row, mode]), format_number(x),
                                  format_number(y), format_number(made.headings[row, mode, -1])))
                    rows += 1
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--sample", required=True, help="the shipped sample track CSV")
    ap.add_argument("--dest", required=True, help="the goldens folder")
    opts = ap.parse_args()
    predictor, table = Predictor(opts.model), read_tracks_csv(opts.sample)
    dest = Path(opts.dest)
    lines = []
    for name, start, end, top_k, max_agents, ego in STREAMS:
        rows = write_stream(dest / f"{name}.expected.csv", predictor, table, start, end, top_k,
                            max_agents, ego)
        blank = lambda value: "" if value is None else format_number(value)  # noqa: E731
        lines.append("|".join([name, format_number(start), format_number(end), str(top_k),
                               blank(max_agents), *(blank(v) for v in (ego or (None, None)))]))
        print(f"wrote {rows} rows of stream {name}")
    (dest / "stream_cases.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
