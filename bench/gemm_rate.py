"""float32 GEMM rate of numpy at given shapes, for the latency FLOP bound.

Run as a subprocess by bench/latency.py with OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE removed from
its environment (they pin older kernels and slow a current numpy); it reports the BLAS kernel it
actually ran with (threadpoolctl), so the figure can be trusted.

    python -m bench.gemm_rate 6400x128x128 6400x128x256 --threads 2
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits


def rate(m: int, k: int, n: int, seconds: float = 0.5) -> float:
    """Sustained GFLOP/s of an [m, k] @ [k, n] float32 product (median of repeated timings)."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((m, k), dtype=np.float32)
    b = rng.standard_normal((k, n), dtype=np.float32)
    out = np.empty((m, n), dtype=np.float32)
    for _ in range(3):
        np.matmul(a, b, out=out)
    times = []
    stop = time.perf_counter() + seconds
    while time.perf_counter() < stop or len(times) < 5:
        tic = time.perf_counter()
        np.matmul(a, b, out=out)
        times.append(time.perf_counter() - tic)
    return 2.0 * m * k * n / float(np.median(times)) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("shapes", nargs="+", help="MxKxN")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    with threadpool_limits(args.threads):
        rates = {s: rate(*map(int, s.split("x"))) for s in args.shapes}
        blas = [{k: i.get(k) for k in ("internal_api", "version", "architecture",
                                        "num_threads")} for i in threadpool_info()
                if i.get("user_api") == "blas"]
    print(json.dumps({"threads": args.threads, "gflops": rates, "blas": blas}))


if __name__ == "__main__":
    main()
