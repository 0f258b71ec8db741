"""Built-in verification of an export: onnxruntime against the torch model it came from, and the
checks an int8 twin answers to (a scene alone against inside a batch, top mode against fp32's)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from gcf_rt.contract import INPUT_NAMES, MODE_INDICES, OUTPUT_NAMES, TRAJECTORIES, model_feed
from gcf_rt.scene import NormalizedScenes
from gcf_train.metrics.base import displacement
from gcf_train.model import GContextFormer

TOLERANCE = 1e-4
# Two modes whose probabilities differ by less than this may swap places around the top-k cut.
TIE = 1e-5
# A scene predicted alone and inside a batch may differ by float noise only (metres): kernels
# may block a batch differently; per-batch quantization scales move it by metres.
BATCH_TOLERANCE = 1e-3
# Each scene of one batch of this many validation scenes is also predicted alone.
BATCH_SCENES = 64


@dataclass
class CaseReport:
    name: str
    batch: int
    max_traj_diff: float
    max_prob_diff: float
    topk_agree: float  # share of scenes with the same top-k index set (ties excused)

    @property
    def ok(self) -> bool:
        return (self.max_traj_diff <= TOLERANCE and self.max_prob_diff <= TOLERANCE
                and self.topk_agree == 1.0)


@dataclass
class VerifyReport:
    cases: list[CaseReport] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.cases)

    def lines(self) -> list[str]:
        return [f"{'ok  ' if c.ok else 'FAIL'} {c.name:28s} B={c.batch:<4d} "
                f"max|dtraj|={c.max_traj_diff:.2e}  max|dprob|={c.max_prob_diff:.2e}  "
                f"top-k sets agree {c.topk_agree:.0%}" for c in self.cases]


def edge_cases(val: NormalizedScenes, n_max: int, limit: int = 256) -> dict[str, tuple]:
    """Real validation scenes plus the edge cases an export must survive."""
    obs, nbr, mask = val.target_obs[:limit], val.neighbor_obs[:limit, :n_max], \
        val.neighbor_mask[:limit, :n_max]
    rng = np.random.default_rng(0)
    full_mask = np.ones_like(mask)
    full_nbr = nbr + rng.normal(0, 5, nbr.shape).astype(np.float32) * (~mask[..., None, None])
    only_target = np.zeros_like(mask)
    only_target[:, 0] = mask[:, 0]
    cases = {
        "validation scenes": (obs, nbr, mask),
        "validation scene, batch 1": (obs[:1], nbr[:1], mask[:1]),
        "all N_max neighbours": (obs, full_nbr.astype(np.float32), full_mask),
        "no other neighbour": (obs, nbr * only_target[..., None, None], only_target),
        "zero valid slots": (obs, np.zeros_like(nbr), np.zeros_like(mask)),
        "stationary target": (np.zeros_like(obs[:8]), nbr[:8], mask[:8]),
    }
    return cases


def _compare(name: str, torch_out, ort_out, k: int) -> CaseReport:
    t_traj, t_prob, t_idx = torch_out
    o_traj, o_prob, o_idx = ort_out
    traj_diff = prob_diff = 0.0
    agree = 0
    for b in range(t_idx.shape[0]):
        same = set(t_idx[b]) == set(o_idx[b])
        if not same:
            # Rank rule: a differing member is excused only if it ties the k-th probability.
            cut = min(t_prob[b].min(), o_prob[b].min())
            diff_t = [j for j in range(k) if t_idx[b, j] not in set(o_idx[b])]
            diff_o = [j for j in range(k) if o_idx[b, j] not in set(t_idx[b])]
            same = all(t_prob[b, j] - cut < TIE for j in diff_t) and \
                all(o_prob[b, j] - cut < TIE for j in diff_o)
        agree += same
        shared = [m for m in t_idx[b] if m in set(o_idx[b])]
        ti = [list(t_idx[b]).index(m) for m in shared]
        oi = [list(o_idx[b]).index(m) for m in shared]
        traj_diff = max(traj_diff, float(np.abs(t_traj[b, ti] - o_traj[b, oi]).max()))
        prob_diff = max(prob_diff, float(np.abs(t_prob[b, ti] - o_prob[b, oi]).max()))
    return CaseReport(name, int(t_idx.shape[0]), traj_diff, prob_diff, agree / t_idx.shape[0])


def verify(model: GContextFormer, session: ort.InferenceSession, val: NormalizedScenes,
           n_max: int, top_k: int) -> VerifyReport:
    """Max abs difference of trajectories and probabilities, and top-k agreement, per case."""
    report = VerifyReport()
    model.eval()
    for name, (obs, nbr, mask) in edge_cases(val, n_max).items():
        with torch.inference_mode():
            traj, prob, idx, _ = model.predict(torch.from_numpy(obs), torch.from_numpy(nbr),
                                               torch.from_numpy(mask), top_k)
        ort_out = session.run(list(OUTPUT_NAMES), dict(zip(INPUT_NAMES, (obs, nbr, mask))))
        for out in ort_out:
            if not np.all(np.isfinite(out)):
                report.cases.append(CaseReport(name + " (non-finite)", len(obs), np.inf, np.inf,
                                               0.0))
                break
        else:
            report.cases.append(_compare(name, (traj.numpy(), prob.numpy(), idx.numpy()),
                                         ort_out, top_k))
    return report


def session(path: Path) -> ort.InferenceSession:
    """The file as the runtimes run it (every graph optimization), on one intra-op thread:
    comparable timings, and no oversubscribed cores."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


@dataclass
class BatchReport:
    """Each scene of one batch of validation scenes predicted alone (batch 1) against inside it."""
    scenes: int
    moved: int  # scenes whose trajectories differ by more than BATCH_TOLERANCE
    max_traj_diff: float  # metres, over every scene, output mode and step
    top_mode_changes: int  # scenes whose top mode alone is another one

    @property
    def ok(self) -> bool:
        return self.moved == 0 and self.top_mode_changes == 0


def batch_independence(model: ort.InferenceSession, val: NormalizedScenes) -> BatchReport:
    feed = model_feed(val)
    size = min(BATCH_SCENES, len(val.target_obs))
    batch = {name: array[:size] for name, array in feed.items()}
    together, together_modes = model.run([TRAJECTORIES, MODE_INDICES], batch)
    diffs, changes = np.zeros(size), 0
    for row in range(size):
        alone, modes = model.run([TRAJECTORIES, MODE_INDICES],
                                   {name: array[row:row + 1] for name, array in batch.items()})
        diffs[row] = np.abs(alone[0] - together[row]).max()
        changes += int(modes[0, 0] != together_modes[row, 0])
    return BatchReport(size, int((diffs > BATCH_TOLERANCE).sum()), float(diffs.max()), changes)


def top_mode_distance(reference: np.ndarray, trajectories: np.ndarray) -> np.ndarray:
    """Per scene [B], metres between the end points of the top modes (the first: the outputs are
    sorted by probability) of two models' trajectories [B, k, T, 2]."""
    return displacement(trajectories[:, :1, -1:], reference[:, 0, -1:])[:, 0, 0]
