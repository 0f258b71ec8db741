"""Latency on 2 pinned cores: torch eager, raw onnxruntime, gcf_rt end to end, C++ end to end,
int8, the arena settings, against the FLOP bound, and the edge budget: the share of one core that
N agents predicted at 10 Hz take. One run measures everything, so that ratios compare like with
like.

    python -m bench.latency            # writes bench/results/latency-<date>.json and prints tables
    python -m bench.latency --quick    # fewer iterations per figure (medians of fewer calls)
    python -m bench.latency --edge     # only the edge budget of every shipped model (minutes)

Models: every shipped model (`gcf_rt.registry`) as its fp32 export and its shipped (static)
int8 twin, each beside the checkpoint it was exported from.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from gcf_rt.atomic import AtomicFile
from gcf_rt.contract import model_feed
from gcf_rt.predictor import Predictor
from gcf_rt.scene import normalize
from gcf_rt.registry import REGISTRY, Twin
from gcf_rt.session import Arena
from gcf_train.shipped import checkpoint_path

from bench.scenes import synthetic_world_scenes
from bench.timing import (ROOT, THREADS, flops_per_scene, gemm_rates, machine_info, ort_session,
                          pin_to_two_cores, run_cpp, time_calls)

RESULTS = ROOT / "bench" / "results"
CPP_ARENA_RSS = ROOT / "cpp" / "build" / "bench" / "gcf_arena_rss"
BATCHES = (1, 16, 64, 256)
PRECISIONS = ("fp32", "int8")
# The edge budget: a vehicle predicts every tracked agent at this rate, in one batch per cycle.
RATE_HZ, FLEETS = 10.0, (10, 50, 100)
RSS_BATCHES = (1, 64, 256)


def settings_sweep(path: Path, feeds_by_batch: dict[int, dict], budget_s: float) -> list[dict]:
    """The onnxruntime CPU settings that matter: optimisation level, threads, spinning, mode."""
    levels = {"disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
              "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
              "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
              "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}
    modes = {"sequential": ort.ExecutionMode.ORT_SEQUENTIAL,
             "parallel": ort.ExecutionMode.ORT_PARALLEL}
    rows = []
    for level_name, level in levels.items():
        for threads in THREADS:
            for spinning in (True, False):
                for mode_name, mode in modes.items():
                    session = ort_session(path, threads, level=level, spinning=spinning,
                                          mode=mode)
                    for batch, feeds in feeds_by_batch.items():
                        stats = time_calls(lambda: session.run(None, feeds), budget_s, 30)
                        rows.append({"opt_level": level_name, "threads": threads,
                                     "spinning": spinning, "mode": mode_name, "batch": batch,
                                     **stats})
    return rows


def profile_ops(path: Path, feeds: dict, threads: int) -> list[dict]:
    """Share of kernel time per operator type, from onnxruntime's own profiler."""
    with tempfile.TemporaryDirectory() as tmp:
        session = ort_session(path, threads, profile=str(Path(tmp) / "prof"))
        for _ in range(30):
            session.run(None, feeds)
        events = json.loads(Path(session.end_profiling()).read_text())
    totals: dict[str, float] = {}
    for e in events:
        if e.get("cat") == "Node" and e.get("name", "").endswith("_kernel_time"):
            op = e.get("args", {}).get("op_name", "?")
            totals[op] = totals.get(op, 0.0) + e["dur"]
    whole = sum(totals.values()) or 1.0
    return [{"op": op, "share": t / whole} for op, t in
            sorted(totals.items(), key=lambda kv: -kv[1])[:8]]


def runtime_rss(path: Path, batch: int, arena: Arena) -> dict[str, float]:
    """Peak RSS and RSS between calls (MiB) of a fresh process that only imports gcf_rt and
    predicts one batch five times with the given arena.

    VmHWM, not ru_maxrss: a forked child inherits the parent's ru_maxrss high-water mark."""
    code = ("import sys\n"
            "from bench.scenes import synthetic_world_scenes\n"
            "from gcf_rt.predictor import Predictor\n"
            "p = Predictor(sys.argv[1], threads=2, arena=sys.argv[3])\n"
            "t, c = synthetic_world_scenes(int(sys.argv[2]), p.metadata.t_obs, 24)\n"
            "for _ in range(5):\n"
            "    p.predict(t, c)\n"
            "assert 'torch' not in sys.modules\n"
            "mb = {l.split(':')[0]: int(l.split()[1]) / 1024 for l in open('/proc/self/status')\n"
            "      if l.startswith(('VmHWM', 'VmRSS'))}\n"
            "print(mb['VmHWM'], mb['VmRSS'])\n")
    # run from ROOT, where `python -c` finds the bench package
    out = subprocess.run([sys.executable, "-c", code, str(path), str(batch), arena.value],
                         capture_output=True, text=True, check=True, cwd=ROOT)
    peak, after = map(float, out.stdout.split())
    return {"peak_rss_mb": peak, "rss_after_mb": after}


def cpp_rss(path: Path, batch: int, arena: Arena) -> dict[str, float] | None:
    """The same for `gcf::Predictor` (gcf_arena_rss, one intra-op thread); None when unbuilt."""
    if not CPP_ARENA_RSS.is_file():
        return None
    out = subprocess.run([str(CPP_ARENA_RSS), "--model", str(path), "--batch", str(batch),
                          "--arena", arena.value, "--runs", "5"], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout)


def arena_rss(path: Path) -> list[dict]:
    """Memory per arena setting, batch size and runtime."""
    rows = []
    for arena in Arena:
        for batch in RSS_BATCHES:
            for runtime, measure in (("gcf_rt", runtime_rss), ("cpp", cpp_rss)):
                mb = measure(path, batch, arena)
                if mb is not None:
                    rows.append({"runtime": runtime, "arena": arena.value, "batch": batch, **mb})
    return rows


def build_models() -> dict[str, dict]:
    """Every installed shipped model: its fp32 file, its int8 twin, its checkpoint's torch model
    (for eager timing and FLOPs) and its metadata."""
    from gcf_rt.session import read_metadata
    from gcf_train.checkpoint import load_checkpoint

    models = {}
    for entry in REGISTRY:
        if not entry.path().is_file():
            continue
        meta = read_metadata(str(entry.path()))
        torch_model = load_checkpoint(checkpoint_path(entry.name)).model.eval()
        torch_model.set_temperature(meta.temperature)  # as shipped
        models[entry.name] = {"torch": torch_model, "fp32": entry.path(),
                              "int8": entry.path(Twin.INT8), "meta": meta}
    return models


def measure_model(name: str, m: dict, budget_s: float, rows: list[dict]) -> None:
    meta = m["meta"]
    for threads in THREADS:
        torch.set_num_threads(threads)
        predictors = {p: Predictor(m[p], threads=threads) for p in PRECISIONS}
        sessions = {p: ort_session(m[p], threads) for p in PRECISIONS}
        # The arena settings other than the default, on the fp32 model end to end.
        arenas = {a: Predictor(m["fp32"], threads=threads, arena=a) for a in Arena
                  if a is not Arena.ON}
        for batch in BATCHES:
            targets, candidates = synthetic_world_scenes(batch, meta.t_obs, 24, seed=batch)
            norm = normalize(predictors["fp32"].scenes_from_arrays(targets, candidates))
            feeds = model_feed(norm)
            tensors = tuple(torch.from_numpy(feeds[k]) for k in feeds)
            min_iters = 50 if batch <= 64 else 25  # batch 256 runs take 0.1-0.8 s each

            def record(path: str, stats: dict | None) -> None:
                if stats is None:
                    return
                rows.append({"model": name, "path": path, "threads": threads, "batch": batch,
                             **stats, "p50_ms_per_scene": stats["p50_ms"] / batch})
                print(f"{name:17s} t={threads} B={batch:<4d} {path:30s} p50 {stats['p50_ms']:8.3f}"
                      f" ms  p99 {stats['p99_ms']:8.3f} ms", flush=True)

            with torch.inference_mode():
                record("torch eager", time_calls(lambda: m["torch"].predict(*tensors,
                                                                            meta.top_k),
                                                 budget_s, min_iters))
            for arena, predictor in arenas.items():
                record(f"gcf_rt e2e fp32 arena={arena.value}",
                       time_calls(lambda: predictor.predict(targets, candidates), budget_s,
                                  min_iters))
                cpp = run_cpp(m["fp32"], batch, threads, arena)
                if cpp is not None:
                    record(f"cpp e2e fp32 arena={arena.value}", cpp["predict"])
            for precision in PRECISIONS:
                session, predictor = sessions[precision], predictors[precision]
                record(f"ort run {precision}", time_calls(lambda: session.run(None, feeds),
                                                          budget_s, min_iters))
                record(f"gcf_rt e2e {precision}",
                       time_calls(lambda: predictor.predict(targets, candidates), budget_s,
                                  min_iters))
                cpp = run_cpp(m[precision], batch, threads)
                if cpp is not None:
                    record(f"cpp e2e {precision}", cpp["predict"])
                    record(f"cpp run {precision}", cpp["run"])


def ratios(rows: list[dict], flops: dict[str, float], gemm: dict) -> list[dict]:
    """The ratios of the issue, each from figures of this one run; ``gemm`` per model (its own
    GEMM shapes) and thread count."""
    p50 = {(r["model"], r["path"], r["threads"], r["batch"]): r["p50_ms"] for r in rows}
    out = []
    for (model, path, threads, batch), value in p50.items():
        if path != "ort run fp32":
            continue
        key = lambda p: p50.get((model, p, threads, batch))  # noqa: E731
        bound_ms = flop_bound_ms(flops[model], batch, gemm[model][threads])
        row = {"model": model, "threads": threads, "batch": batch,
               "ort_vs_eager": key("torch eager") / value,
               "python_overhead": key("gcf_rt e2e fp32") / value - 1.0,
               "int8_speedup": value / key("ort run int8"),
               "flop_bound_ms": bound_ms, "ort_over_bound": value / bound_ms}
        if key("cpp e2e fp32") is not None:
            row["cpp_overhead_vs_python_run"] = key("cpp e2e fp32") / value - 1.0
            row["cpp_overhead_vs_cpp_run"] = key("cpp e2e fp32") / key("cpp run fp32") - 1.0
            row["cpp_over_bound"] = key("cpp e2e fp32") / bound_ms
        out.append(row)
    return out


def flop_bound_ms(flops_per_scene: float, batch: int, gemm: dict) -> float:
    """What a batch would take at numpy's GEMM rate for the model's shapes."""
    return flops_per_scene * batch / (gemm["effective_gflops"] * 1e9) * 1e3


def fleet_batch(agents: int) -> int:
    """The measured batch whose per-scene time stands for a cycle of ``agents`` (runs are at
    most 64 scenes, the runtimes' default max_batch)."""
    return next(b for b in BATCHES if b >= min(agents, 64))


def edge_budget(rows: list[dict], flops: dict[str, float], gemm: dict) -> list[dict]:
    """The share of one core that predicting N agents at 10 Hz takes: ``RATE_HZ * N * ms per
    agent * threads / 1000`` (a core-second per second is one whole core), from the C++ end to
    end of this run, fp32 and int8, beside the FLOP bound's share."""
    p50 = {(r["model"], r["path"], r["threads"], r["batch"]): r["p50_ms_per_scene"] for r in rows}
    out = []
    for model in dict.fromkeys(r["model"] for r in rows):
        for threads in THREADS:
            for agents in FLEETS:
                batch = fleet_batch(agents)
                share = lambda ms: RATE_HZ * agents * ms * threads / 1e3  # noqa: E731
                row = {"model": model, "threads": threads, "agents": agents, "batch": batch,
                       "bound": share(flop_bound_ms(flops[model], 1, gemm[model][threads]))}
                for precision in PRECISIONS:
                    ms = p50.get((model, f"cpp e2e {precision}", threads, batch))
                    if ms is not None:
                        row[precision] = share(ms)
                out.append(row)
    return out


def model_cost(m: dict) -> tuple[float, dict]:
    """FLOPs per scene of a built model (`build_models`) on 64 synthetic scenes, and the numpy
    GEMM rates of its layer shapes, its FLOP bound's denominator."""
    meta, cfg = m["meta"], m["torch"].config
    targets, candidates = synthetic_world_scenes(64, meta.t_obs, 24)
    norm = normalize(Predictor(m["fp32"]).scenes_from_arrays(targets, candidates))
    tensors = tuple(torch.from_numpy(a) for a in model_feed(norm).values())
    return (flops_per_scene(m["torch"], tensors, meta.top_k),
            gemm_rates(cfg.d_model, cfg.preselect or cfg.k_modes, cfg.ffn_mult))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short budgets per figure")
    parser.add_argument("--markdown", type=Path, help="only print bench/README.md's tables from "
                        "this result JSON (a full run's or an --edge run's)")
    parser.add_argument("--edge", action="store_true", help="only the edge budget: the C++ end "
                        "to end of every shipped model at the batches it needs (minutes)")
    args = parser.parse_args()
    if args.markdown:
        result = json.loads(args.markdown.read_text())
        print(markdown_tables(result) if "ratios" in result else edge_table(result))
        return
    if args.edge:
        edge_run()
        return
    budget = 0.3 if args.quick else 1.5
    cores = pin_to_two_cores()
    result: dict = {"date": dt.datetime.now().isoformat(timespec="seconds"),
                    "machine": machine_info(cores), "budget_s_per_measure": budget,
                    "command": " ".join(["python -m bench.latency", *sys.argv[1:]])}
    rows: list[dict] = []
    models = build_models()
    flops, gemm = {}, {}
    for name, m in models.items():
        flops[name], gemm[name] = model_cost(m)
        load = []
        for _ in range(5):
            tic = time.perf_counter()
            Predictor(m["fp32"], threads=2)
            load.append(time.perf_counter() - tic)
        result.setdefault("load_ms", {})[name] = float(np.median(load) * 1e3)
        measure_model(name, m, budget, rows)
    default = models["highway"]
    feeds_by_batch = {}
    for batch in (1, 64):
        t, c = synthetic_world_scenes(batch, default["meta"].t_obs, 24, seed=batch)
        feeds_by_batch[batch] = model_feed(normalize(
            Predictor(default["fp32"]).scenes_from_arrays(t, c)))
    result["settings_sweep"] = settings_sweep(default["fp32"], feeds_by_batch,
                                              0.2 if args.quick else 0.6)
    result["profile_batch64_2threads"] = profile_ops(default["fp32"], feeds_by_batch[64], 2)
    result["arena_rss_mib"] = arena_rss(default["fp32"])
    result["peak_rss_mib"] = {"bench_process": resource.getrusage(
        resource.RUSAGE_SELF).ru_maxrss / 1024}
    result["gemm"] = gemm
    result["flops_per_scene"] = flops
    result["measurements"] = rows
    result["ratios"] = ratios(rows, flops, gemm)
    result["edge_budget"] = edge_budget(rows, flops, gemm)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"latency-{dt.date.today().isoformat()}.json"
    with AtomicFile(out) as stream:
        stream.write(json.dumps(result, indent=1) + "\n")
    print_summary(result)
    print(f"wrote {out}")


def edge_run() -> None:
    """The edge budget alone, in one run: every shipped model's C++ end to end (fp32 and int8)
    at the batches `fleet_batch` picks, on 1 and 2 threads, beside its FLOP bound."""
    cores = pin_to_two_cores()
    rows, flops, gemm = [], {}, {}
    for name, m in build_models().items():
        flops[name], gemm[name] = model_cost(m)
        for threads in THREADS:
            for batch in sorted({fleet_batch(n) for n in FLEETS}):
                for precision in PRECISIONS:
                    timed = run_cpp(m[precision], batch, threads)
                    if timed is None:
                        raise SystemExit("cpp/build/tools/gcf_bench is missing: make test-cpp")
                    rows.append({"model": name, "path": f"cpp e2e {precision}",
                                 "threads": threads, "batch": batch, **timed["predict"],
                                 "p50_ms_per_scene": timed["predict"]["p50_ms"] / batch})
    result = {"date": dt.datetime.now().isoformat(timespec="seconds"),
              "machine": machine_info(cores), "command": "python -m bench.latency --edge",
              "flops_per_scene": flops, "gemm": gemm, "measurements": rows,
              "edge_budget": edge_budget(rows, flops, gemm)}
    out = RESULTS / f"edge-budget-{dt.date.today().isoformat()}.json"
    with AtomicFile(out) as stream:
        stream.write(json.dumps(result, indent=1) + "\n")
    print(edge_table(result))
    print(f"wrote {out.relative_to(ROOT)}")


def edge_table(result: dict) -> str:
    """The edge budget as markdown: one row per model, threads and fleet size."""
    lines = ["| model | MFLOP/agent | threads | N agents | C++ fp32 | C++ int8 | FLOP bound |",
             "|---|---|---|---|---|---|---|"]
    for r in result["edge_budget"]:
        lines.append(f"| {r['model']} | {result['flops_per_scene'][r['model']] / 1e6:.1f} | "
                     f"{r['threads']} | {r['agents']} | "
                     + " | ".join(f"{r[k]:.0%}" if k in r else "-"
                                  for k in ("fp32", "int8", "bound")) + " |")
    return "\n".join(lines)


TABLE_PATHS = ("torch eager", "ort run fp32", "gcf_rt e2e fp32", "cpp e2e fp32", "ort run int8",
               "cpp e2e int8")


def markdown_tables(result: dict) -> str:
    """bench/README.md's tables: p50 per model (ms per call, per scene in brackets), the ratios,
    and the arena's memory, all from one result."""
    p50 = {(r["model"], r["path"], r["threads"], r["batch"]): r["p50_ms"]
           for r in result["measurements"]}
    out = []
    for model in dict.fromkeys(r["model"] for r in result["measurements"]):
        out += [f"**{model}**: p50 ms per call (ms per scene)", "",
                "| threads | batch | " + " | ".join(TABLE_PATHS) + " |",
                "|---|---|" + "---|" * len(TABLE_PATHS)]
        for threads in THREADS:
            for batch in BATCHES:
                cells = []
                for path in TABLE_PATHS:
                    v = p50.get((model, path, threads, batch))
                    cells.append("-" if v is None else f"{v:.2f}" if batch == 1
                                 else f"{v:.2f} ({v / batch:.3f})")
                out.append(f"| {threads} | {batch} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["**Ratios** (same run)", "",
            "| model | threads | batch | Python overhead | C++ overhead (vs its Run) | int8 "
            "speed-up | FLOP bound ms | ORT / bound | C++ / bound |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in result["ratios"]:
        cpp_overhead = r.get("cpp_overhead_vs_cpp_run", float("nan"))
        out.append(f"| {r['model']} | {r['threads']} | {r['batch']} | "
                   f"{r['python_overhead']:+.1%} | {cpp_overhead:+.1%} | "
                   f"{r['int8_speedup']:.2f}x | "
                   f"{r['flop_bound_ms']:.3f} | {r['ort_over_bound']:.2f}x | "
                   f"{r.get('cpp_over_bound', float('nan')):.2f}x |")
    out += ["", "**Edge budget**: share of one core for N agents predicted at 10 Hz (C++ end to "
            "end; FLOP bound beside it)", "", edge_table(result)]
    out += ["", "**Arena** (highway fp32, MB of RSS: peak / held between calls)", "",
            "| runtime | arena | " + " | ".join(f"batch {b}" for b in RSS_BATCHES) + " |",
            "|---|---|" + "---|" * len(RSS_BATCHES)]
    rss = {(r["runtime"], r["arena"], r["batch"]): r for r in result["arena_rss_mib"]}
    for runtime in dict.fromkeys(r["runtime"] for r in result["arena_rss_mib"]):
        for arena in Arena:
            cells = [f"{rss[runtime, arena.value, b]['peak_rss_mb']:.0f} / "
                     f"{rss[runtime, arena.value, b]['rss_after_mb']:.0f}"
                     if (runtime, arena.value, b) in rss else "-" for b in RSS_BATCHES]
            out.append(f"| {runtime} | {arena.value} | " + " | ".join(cells) + " |")
    tails = [r["p99_over_p50"] for r in result["measurements"]]
    out += ["", f"p99/p50 at most 1.5 for {np.mean(np.array(tails) <= 1.5):.0%} of the "
            f"{len(tails)} figures (median {np.median(tails):.2f}, worst {max(tails):.2f})."]
    return "\n".join(out)


def print_summary(result: dict) -> None:
    print("\nFLOPs/scene: " + ", ".join(f"{k} {v / 1e6:.1f} M" for k, v in
                                          result["flops_per_scene"].items()))
    for threads, g in result["gemm"].items():
        print(f"numpy GEMM, {threads} thread(s): {g['effective_gflops']:.0f} GFLOP/s "
              f"({g['blas'][0]['architecture'] if g['blas'] else '?'})")
    print("\nmodel             thr batch  ort/eager  py-overhead  int8-speedup  ort/bound  "
          "cpp/bound")
    for r in result["ratios"]:
        print(f"{r['model']:17s} {r['threads']:3d} {r['batch']:5d} {r['ort_vs_eager']:9.2f}x "
              f"{r['python_overhead']:+11.1%} {r['int8_speedup']:12.2f}x "
              f"{r['ort_over_bound']:9.2f}x {r.get('cpp_over_bound', float('nan')):9.2f}x")
    print("\nedge budget: share of one core for N agents at 10 Hz (C++ fp32 / int8 / bound)")
    for r in result["edge_budget"]:
        print(f"{r['model']:17s} t={r['threads']} N={r['agents']:3d}  "
              + " / ".join(f"{r[k]:.0%}" if k in r else "-" for k in ("fp32", "int8", "bound")))
    print("\narena   batch  runtime  peak RSS MB  RSS between calls MB")
    for r in result["arena_rss_mib"]:
        print(f"{r['arena']:7s} {r['batch']:5d}  {r['runtime']:7s} {r['peak_rss_mb']:11.1f} "
              f"{r['rss_after_mb']:21.1f}")
    best = min((r for r in result["settings_sweep"] if r["batch"] == 1),
               key=lambda r: r["p50_ms"])
    print(f"\nbest ORT settings at batch 1: {best}")
    print("profile (batch 64, 2 threads): " + ", ".join(
        f"{p['op']} {p['share']:.0%}" for p in result["profile_batch64_2threads"][:5]))


if __name__ == "__main__":
    main()
