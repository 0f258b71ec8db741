"""Timing helpers shared by the product benchmarks (and the studies that time things): pinning to
two cores, timed calls and their percentiles, the machine's facts, FLOPs, GEMM rates, an
onnxruntime session with explicit settings, and the C++ gcf_bench end to end."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from torch.utils.flop_counter import FlopCounterMode

from gcf_rt.session import Arena

ROOT = Path(__file__).resolve().parents[1]
CPP_BENCH = ROOT / "cpp" / "build" / "tools" / "gcf_bench"
THREADS = (1, 2)
CORES = {0, 1}


def pin_to_two_cores() -> list[int]:
    """Pin this process (and the children it starts) to two cores."""
    available = sorted(os.sched_getaffinity(0))
    cores = set(available[:2]) if not CORES <= set(available) else CORES
    os.sched_setaffinity(0, cores)
    return sorted(cores)


def percentiles(times: list[float]) -> dict[str, float]:
    ms = np.asarray(times) * 1e3
    p50, p90, p99 = np.percentile(ms, [50, 90, 99])
    return {"p50_ms": float(p50), "p90_ms": float(p90), "p99_ms": float(p99),
            "iterations": len(ms), "p99_over_p50": float(p99 / p50)}


def time_calls(call, budget_s: float, min_iters: int, warmup: int = 10) -> dict[str, float]:
    """Warm up, then time ``call`` until both the time budget and the iteration floor are met."""
    for _ in range(warmup):
        call()
    times = []
    stop = time.perf_counter() + budget_s
    while time.perf_counter() < stop or len(times) < min_iters:
        tic = time.perf_counter()
        call()
        times.append(time.perf_counter() - tic)
    return percentiles(times)


def machine_info(cores: list[int]) -> dict:
    cpu = {}
    for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
        key, _, value = line.partition(":")
        cpu[key.strip()] = value.strip()
    flags = cpu.get("Flags", "").split()
    return {"cpu": cpu.get("Model name"), "cores_pinned": cores,
            "isa": sorted(f for f in flags if f.startswith(("avx", "amx", "fma", "vnni"))),
            "python": platform.python_version(), "torch": torch.__version__,
            "onnxruntime": ort.__version__, "numpy": np.__version__,
            "openblas_env": {k: os.environ.get(k) for k in ("OPENBLAS_CORETYPE",
                                                            "OPENBLAS_L2_SIZE")}}


def flops_per_scene(model, inputs, top_k: int) -> float:
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        model.predict(*inputs, top_k)
    return counter.get_total_flops() / inputs[0].shape[0]


def gemm_rates(d_model: int, k_modes: int, ffn_mult: int) -> dict:
    """numpy float32 GEMM GFLOP/s at the model's token-projection and FFN shapes, batch 64.

    OPENBLAS_CORETYPE/L2_SIZE are dropped for this child alone (they select older kernels)."""
    m, d, f = 64 * k_modes, d_model, ffn_mult * d_model
    shapes = {f"{m}x{d}x{d}": 7, f"{m}x{d}x{f}": 1, f"{m}x{f}x{d}": 1}  # FLOP share per token
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE",
                                                            "OPENBLAS_L2_SIZE")}
    out = {}
    for threads in THREADS:
        raw = subprocess.run([sys.executable, "-m", "bench.gemm_rate", *shapes,
                              "--threads", str(threads)], capture_output=True, text=True,
                             env=env, check=True, cwd=ROOT).stdout
        result = json.loads(raw)
        weights = np.array([shapes[s] * int(s.split("x")[2]) for s in shapes], dtype=float)
        rates = np.array([result["gflops"][s] for s in shapes])
        result["effective_gflops"] = float(weights.sum() / (weights / rates).sum())
        out[threads] = result
    return out


def ort_session(path: Path, threads: int, *, level=ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
                spinning: bool | None = None, mode=ort.ExecutionMode.ORT_SEQUENTIAL,
                profile: str | None = None) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = level
    opts.execution_mode = mode
    if spinning is not None:
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    if profile:
        opts.enable_profiling = True
        opts.profile_file_prefix = profile
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def run_cpp(model: Path, batch: int, threads: int, arena: Arena = Arena.ON) -> dict | None:
    """C++ `gcf::Predictor` end to end and its Run alone, from the CMake-built gcf_bench (as
    `make test-cpp` builds it); None when it has not been built. Spinning on, as in onnxruntime's
    Python default, so that both runtimes are measured alike."""
    if not CPP_BENCH.is_file():
        return None
    iterations = {1: 400, 16: 200, 64: 100, 256: 40}[batch]
    raw = subprocess.run([str(CPP_BENCH), "--model", str(model), "--batch", str(batch),
                          "--iterations", str(iterations), "--warmup", "10", "--agents", "25",
                          "--intra-threads", str(threads), "--spin", "--arena", arena.value],
                         capture_output=True, text=True, check=True).stdout
    result = json.loads(raw)
    as_stats = lambda p: {"p50_ms": p["p50"], "p90_ms": p["p90"], "p99_ms": p["p99"],  # noqa: E731
                          "iterations": iterations, "p99_over_p50": p["p99"] / p["p50"]}
    return {"predict": as_stats(result["predict_ms"]), "run": as_stats(result["run_ms"])}
