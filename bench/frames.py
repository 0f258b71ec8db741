"""The vehicle loop's cost: every agent predicted at every 10 Hz tracker frame from that instant.

Feeds a four-lane traffic stream (`bench.scenes.traffic_frames`) of N = 10, 50 and 100 vehicles
frame by frame into `gcf_rt.OnlinePredictor`, and the same stream, written to a track file, into
the C++ `gcf::OnlinePredictor` (`gcf_bench --stream --csv`), and times each update once every
agent has a full history. Reports the p50 / p99 latency per frame and the edge budget computed
from these real per-frame calls: the share of one core the loop takes, mean frame time x 10 Hz
x threads (`cpu_share`; `core_share` is the wall-clock share alone). On the shipped sample it also counts the frames answered against the
frames due (those where the batch path, on the rows known then, has a scene). Nothing else may
run meanwhile: these are wall times.

    python -m bench.frames [--models highway highway-base] [--threads 1 2] [--seconds 20]
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from gcf_rt.atomic import AtomicFile
from gcf_rt.grid import to_grid
from gcf_rt.online import OnlinePredictor
from gcf_rt.predictor import Predictor
from gcf_rt.registry import registered
from gcf_rt.scene import build_scenes
from gcf_rt.track_csv import read_tracks_csv
from gcf_rt.tracks import table_from_arrays

from bench.scenes import traffic_frames
from bench.timing import CPP_BENCH, ROOT, machine_info, pin_to_two_cores

RESULTS = ROOT / "bench" / "results"
SAMPLE = ROOT / "runtime" / "src" / "gcf_rt" / "data" / "sample_tracks.csv"
RATE_HZ, FLEETS = 10.0, (10, 50, 100)
WARM_UP_FRAMES = 10


def time_stream(predictor: Predictor, agents: int, seconds: float, threads: int) -> dict:
    """Per-frame wall times of the loop on one stream, past the first full history."""
    meta = predictor.metadata
    online = OnlinePredictor(predictor)
    # Histories fill, then WARM_UP_FRAMES more frames are not timed.
    warm_up = (meta.t_obs - 1) * meta.dt + WARM_UP_FRAMES / RATE_HZ
    times, answered, due = [], 0, 0
    for t, ids, xy in traffic_frames(agents, seconds, RATE_HZ):
        tic = time.perf_counter()
        prediction = online.update(t, ids, xy)
        elapsed = time.perf_counter() - tic
        if t >= warm_up:
            times.append(elapsed)
            due += 1
            answered += prediction is not None and len(prediction) == agents
    ms = np.asarray(times) * 1e3
    p50, p99 = np.percentile(ms, [50, 99])
    return {"agents": agents, "frames": len(ms), "answered_frames": answered, "due_frames": due,
            "p50_ms": float(p50), "p99_ms": float(p99), "mean_ms": float(ms.mean()),
            "ms_per_agent": float(p50 / agents), **shares(float(ms.mean()), threads)}


def shares(mean_ms: float, threads: int) -> dict[str, float]:
    """The loop's wall-clock share of each 100 ms cycle, and the CPU it takes (x threads)."""
    wall = mean_ms / 1e3 * RATE_HZ
    return {"core_share": wall, "cpu_share": wall * threads}


def write_frames(frames: list[tuple[float, list[str], np.ndarray]], path: Path) -> None:
    """The stream as a track file (t, agent_id, x, y), full float64 precision."""
    with path.open("w") as stream:
        stream.write("t,agent_id,x,y\n")
        for t, ids, xy in frames:
            for name, (x, y) in zip(ids, xy):
                stream.write(f"{t!r},{name},{float(x)!r},{float(y)!r}\n")


def time_cpp_stream(predictor: Predictor, frames_csv: Path, frames: int, threads: int,
                    agents: int) -> dict | None:
    """The C++ loop on the same stream, the same frames timed (None when gcf_bench is not
    built)."""
    if not CPP_BENCH.is_file():
        return None
    meta = predictor.metadata
    history = round((meta.t_obs - 1) * meta.dt * RATE_HZ)
    iterations = frames - history - WARM_UP_FRAMES
    raw = subprocess.run([str(CPP_BENCH), "--model", predictor.model_path, "--stream", "--csv",
                          str(frames_csv), "--iterations", str(iterations), "--warmup", str(WARM_UP_FRAMES),
                          "--threads", str(threads)], capture_output=True, text=True,
                         check=True).stdout
    ms = json.loads(raw)["frame_ms"]
    return {"agents": agents, "frames": iterations, "p50_ms": ms["p50"], "p99_ms": ms["p99"],
            "mean_ms": ms["mean"], "ms_per_agent": ms["p50"] / agents,
            **shares(ms["mean"], threads)}


def sample_answers(predictor: Predictor) -> dict:
    """The shipped sample frame by frame: frames answered against frames due."""
    table = read_tracks_csv(SAMPLE)
    spec = predictor.metadata.spec
    online = OnlinePredictor(predictor)
    due = answered = 0
    for t in np.unique(table.time):
        rows = table.time == t
        made = online.update(float(t), table.agent_names[table.agent[rows]], table.xy[rows])
        known = table.time <= t
        past = table_from_arrays(table.time[known], table.agent_names[table.agent[known]],
                                 table.xy[known])
        due += len(build_scenes(to_grid(past, spec.dt, float(t)), spec, steps=np.array([0]))) > 0
        answered += made is not None
    return {"frames": int(np.unique(table.time).size), "due_frames": due,
            "answered_frames": answered}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", nargs="+", default=["highway"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args(argv)
    cores = pin_to_two_cores()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        streams = {}
        for agents in FLEETS:
            frames = traffic_frames(agents, args.seconds, RATE_HZ)
            streams[agents] = (frames, Path(folder) / f"traffic-{agents}.csv")
            write_frames(frames, streams[agents][1])
        for name in args.models:
            for threads in args.threads:
                predictor = Predictor(registered(name).path(), threads)
                for agents, (frames, path) in streams.items():
                    for runtime, row in (("python", time_stream(predictor, agents, args.seconds,
                                                                    threads)),
                                         ("cpp", time_cpp_stream(predictor, path, len(frames),
                                                                 threads, agents))):
                        if row is None:
                            continue
                        rows.append({"model": name, "runtime": runtime, "threads": threads,
                                     **row})
                        print(f"{name} {runtime} t{threads} N={agents}: p50 {row['p50_ms']:.2f} "
                              f"ms, p99 {row['p99_ms']:.2f} ms, "
                              f"{100 * row['cpu_share']:.1f} % of a core", flush=True)
    sample = sample_answers(Predictor(registered(args.models[0]).path()))
    print(f"sample, {args.models[0]}: answered {sample['answered_frames']} of "
          f"{sample['due_frames']} frames due ({sample['frames']} frames)")
    result = {"date": dt.datetime.now().isoformat(timespec="minutes"),
              "command": "python -m bench.frames " + " ".join(argv or []),
              "machine": machine_info(cores), "rate_hz": RATE_HZ, "rows": rows,
              "sample": sample}
    out = RESULTS / f"frames-{dt.date.today().isoformat()}.json"
    with AtomicFile(out) as stream:
        json.dump(result, stream, indent=1)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
