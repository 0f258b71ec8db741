"""A large generated track file, for the peak-memory table of the README (issue 17).

Pedestrians walk straight with a little noise, logged at ``--rate`` Hz in time order (as a
tracker writes), ``--agents`` at a time, each for 20-60 s. Seeded: the same arguments give the
same bytes. Example: ``python -m bench.big_tracks --mb 200 --out /tmp/big.csv``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=200.0, help="stop once the file is this big")
    ap.add_argument("--rate", type=float, default=250.0, help="samples per second per agent")
    ap.add_argument("--agents", type=int, default=8, help="agents present at a time")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--out", type=Path, required=True)
    opts = ap.parse_args()
    rng = np.random.default_rng(opts.seed)
    limit = int(opts.mb * 1e6)
    next_id, live = 0, []  # live: [id, t_end, x, y, vx, vy]
    written, frame = 0, 0
    with opts.out.open("w") as out:
        out.write("t,agent_id,x,y\n")
        while written < limit:
            t = frame / opts.rate
            live = [a for a in live if a[1] > t]
            while len(live) < opts.agents:
                live.append([next_id, t + rng.uniform(20, 60), *rng.uniform(-30, 30, 2),
                             *rng.uniform(-1.5, 1.5, 2)])
                next_id += 1
            lines = []
            for a in live:
                a[2] += a[4] / opts.rate
                a[3] += a[5] / opts.rate
                x, y = a[2] + rng.normal(0, 0.01), a[3] + rng.normal(0, 0.01)
                lines.append(f"{t:.4f},ped{a[0]},{x:.4f},{y:.4f}\n")
            block = "".join(lines)
            out.write(block)
            written += len(block)
            frame += 1


if __name__ == "__main__":
    main()
