"""Hypothesis strategies: random, degenerate and hostile track tables."""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st


@st.composite
def agent_rows(draw):
    """One agent: a run of samples, regular or not, standing or moving, near or far out."""
    n = draw(st.integers(1, 40))
    interval = draw(st.sampled_from([0.04, 0.1, 0.25, 0.4, 0.41, 0.8]))
    irregular = draw(st.sampled_from([0.0, 0.3, 1.5]))  # relative jitter of each interval
    start = draw(st.sampled_from([0.0, -3.3, 7.05, 1.7e9]))  # incl. UNIX-epoch seconds
    origin = draw(st.sampled_from([0.0, 5e5, 4.5e6, -1e12, 1e15]))
    speed = draw(st.sampled_from([0.0, 1e-4, 1.0, 30.0, 1e4]))
    noise = draw(st.sampled_from([0.0, 0.05, 1e300]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    steps = interval * np.maximum(1.0 + irregular * rng.uniform(-1, 1, n), 0.0)
    t = start + np.cumsum(steps)
    heading = rng.uniform(0, 2 * np.pi)
    xy = origin + speed * (t - t[0])[:, None] * [np.cos(heading), np.sin(heading)]
    return t, xy + noise * rng.standard_normal((n, 2))


@st.composite
def track_tables(draw):
    agents = draw(st.lists(agent_rows(), min_size=1, max_size=4))
    t = np.concatenate([a[0] for a in agents])
    xy = np.concatenate([a[1] for a in agents])
    ids = np.concatenate([[f"a{i}"] * len(a[0]) for i, a in enumerate(agents)])
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    hostile = draw(st.sets(st.sampled_from(["exact-duplicates", "conflict", "nan", "inf",
                                            "shuffle", "same-times"])))
    if "same-times" in hostile:  # several agents and samples sharing one timestamp
        t = np.round(t, 0)
    if "exact-duplicates" in hostile:
        extra = rng.integers(0, len(t), 3)
        t, xy, ids = np.concatenate([t, t[extra]]), np.concatenate([xy, xy[extra]]), \
            np.concatenate([ids, ids[extra]])
    if "conflict" in hostile:
        i = int(rng.integers(0, len(t)))
        t, xy, ids = np.append(t, t[i]), np.vstack([xy, xy[i] + 1.0]), np.append(ids, ids[i])
    for bad in ("nan", "inf"):
        if bad in hostile:
            xy[rng.integers(0, len(t)), rng.integers(0, 2)] = float(bad)
    if "shuffle" in hostile:
        order = rng.permutation(len(t))
        t, xy, ids = t[order], xy[order], ids[order]
    return t, ids, xy
