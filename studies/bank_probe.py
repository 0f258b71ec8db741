"""How close each motion-mode bank comes to the held-out futures, before any training.

For a preset (by default the scene's own, ``zara1`` for ``--scene zara1``), each bank is built
from the training windows exactly as training builds it (`gcf_train.train.motion_modes`: the
same K, target frame, smoothing and k-means seed), with only the bank switches changed
(``train.mode_bank``, ``train.mode_smoothing_ends``, optionally ``train.mode_smoothing``). On the
validation split, and on the test split (reported, never to choose on), in metres in the target
frame:

- ``closest_fde`` / ``closest_ade``: the final and the average displacement of the closest mode,
  the one nearest the whole future (`mode_distances`, the mode training teaches the classifier
  to pick and the decoder to refine);
- ``min_fde`` / ``min_ade``: the oracle over all K modes, the smallest final displacement
  (the mode closest by endpoint) and the smallest average one.

A bank spec is ``BANK+ENDS`` or ``BANK+ENDS:SMOOTHING``, e.g. ``tutr-shifted+raw:7``; a
"stretched" bank keeps the preset's ``mode_segments``, the others have none.

    python -m studies.bank_probe --scene zara1 --scene univ [--banks stretched+padded,plain+raw]
    python -m studies.bank_probe --config pedestrian   # every scene: no test split
"""
from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from gcf_rt.errors import GcfError
from gcf_train.config import MODE_BANKS, SMOOTHING_ENDS, RunConfig, load_config, with_updates
from gcf_train.data.sources import load_split
from gcf_train.losses.soft_label import mode_distances
from gcf_train.train import motion_modes, normalized_futures
from studies import runner

DEFAULT_BANKS = ("stretched+padded", "plain+padded", "plain+raw", "tutr-shifted+raw",
                 "tutr-shifted+padded")
SPLITS = ("val", "test")
TEST_NOTE = "test: never choose on it"
RESULTS = runner.RESULTS / "bank_probe"
CHUNK = 4096  # futures scored at a time: [CHUNK, K, T] displacements stay small


def parse_bank(spec: str) -> dict:
    """``BANK+ENDS[:SMOOTHING]`` as train-section updates (``mode_segments`` not included)."""
    head, _, window = spec.partition(":")
    bank, plus, ends = head.partition("+")
    if not plus or bank not in MODE_BANKS or ends not in SMOOTHING_ENDS:
        raise GcfError(f"bank {spec!r} is not BANK+ENDS[:SMOOTHING] with BANK in "
                       f"{list(MODE_BANKS)} and ENDS in {list(SMOOTHING_ENDS)}")
    updates = {"mode_bank": bank, "mode_smoothing_ends": ends}
    if window:
        try:
            updates["mode_smoothing"] = int(window)
        except ValueError:
            raise GcfError(f"bank {spec!r}: the smoothing window {window!r} is not an integer")
    return updates


def bank_config(config: RunConfig, spec: str) -> RunConfig:
    """``config`` with the bank of ``spec``; a stretched bank keeps its segments (validated)."""
    updates = parse_bank(spec)
    if updates["mode_bank"] != "stretched":
        updates["mode_segments"] = []
    return with_updates(config, train=updates)


def reach(modes: np.ndarray, futures: np.ndarray) -> dict[str, float]:
    """Mean over futures [N, T, 2] of how close the bank [K, T, 2] comes (see the module)."""
    sums = dict.fromkeys(("closest_fde", "closest_ade", "min_fde", "min_ade"), 0.0)
    bank = modes.astype(np.float64)
    for lo in range(0, len(futures), CHUNK):
        part = futures[lo:lo + CHUNK].astype(np.float64)
        step = np.linalg.norm(bank[None] - part[:, None], axis=-1)  # [n, K, T]
        fde, ade = step[..., -1], step.mean(-1)
        closest = mode_distances(torch.from_numpy(part), torch.from_numpy(bank)).argmin(-1)
        rows = np.arange(len(part))
        sums["closest_fde"] += fde[rows, closest.numpy()].sum()
        sums["closest_ade"] += ade[rows, closest.numpy()].sum()
        sums["min_fde"] += fde.min(-1).sum()
        sums["min_ade"] += ade.min(-1).sum()
    return {key: float(total / max(len(futures), 1)) for key, total in sums.items()}


def probe(config: RunConfig, banks: list[str], splits: dict[str, np.ndarray],
          train_scenes) -> list[dict]:
    """One row per bank: its settings, size, build time, and `reach` on each split's futures."""
    rows = []
    for spec in banks:
        run = bank_config(config, spec)
        tic = time.time()
        modes = motion_modes(train_scenes, run)
        row = {"bank": spec, "mode_bank": run.train.mode_bank,
               "mode_smoothing_ends": run.train.mode_smoothing_ends,
               "mode_smoothing": run.train.mode_smoothing,
               "mode_segments": list(run.train.mode_segments), "k_modes": len(modes),
               "seconds": round(time.time() - tic, 1)}
        for split, futures in splits.items():
            row[split] = {"scenes": len(futures), **reach(modes, futures)}
        rows.append(row)
    return rows


def probe_preset(preset: str, banks: list[str], overrides: list[str] = ()) -> dict:
    """The record of one preset: its data, and a row per bank."""
    config = load_config(preset, list(overrides))
    data, spec = config.data, config.scene
    train_scenes = load_split(data, spec, "train")
    splits = {}
    for split in SPLITS:
        try:
            splits[split] = normalized_futures(load_split(data, spec, split))
        except GcfError:
            if split != "test":  # held_out_scene = "all" has no test split
                raise
    return {"preset": preset, "data": data.name, "held_out_scene": data.held_out_scene,
            "overrides": list(overrides), "train_scenes": len(train_scenes),
            "frame": "target frame, metres", "test_note": TEST_NOTE,
            "rows": probe(config, banks, splits, train_scenes)}


COLUMNS = ("closest_fde", "closest_ade", "min_fde", "min_ade")


def table(record: dict) -> str:
    """The record as a Markdown table per split."""
    lines = []
    for split in SPLITS:
        if split not in record["rows"][0]:
            continue
        title = f"{record['preset']}, {split}" + (f" ({TEST_NOTE})" if split == "test" else "")
        n = record["rows"][0][split]["scenes"]
        lines += [f"{title}, {n} futures, K = {record['rows'][0]['k_modes']}", "",
                  "| bank | smoothing | " + " | ".join(COLUMNS) + " |",
                  "|---|---|" + "---|" * len(COLUMNS)]
        for row in record["rows"]:
            cells = " | ".join(f"{row[split][c]:.3f}" for c in COLUMNS)
            lines.append(f"| {row['bank']} | {row['mode_smoothing']} | {cells} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", action="append", default=[],
                        help="An ETH/UCY scene whose preset to probe (zara1, univ, ...).")
    parser.add_argument("--config", action="append", default=[],
                        help="A preset name or file to probe (its own data).")
    parser.add_argument("--banks", default=",".join(DEFAULT_BANKS),
                        help="Comma-separated BANK+ENDS[:SMOOTHING] specs.")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        help="A config override for every preset, section.key=value.")
    parser.add_argument("--out", type=Path, default=RESULTS,
                        help="Folder of the JSON records (<preset>.json).")
    args = parser.parse_args()
    presets = args.scene + args.config
    if not presets:
        parser.error("name at least one --scene or --config")
    banks = [b.strip() for b in args.banks.split(",") if b.strip()]
    for spec in banks:
        parse_bank(spec)  # refuse a bad spec before any data is read
    for preset in presets:
        record = probe_preset(preset, banks, args.overrides)
        record["command"] = shlex.join(["python", "-m", "studies.bank_probe", *sys.argv[1:]])
        print(table(record))
        path = runner.write_record(args.out / f"{Path(preset).name.removesuffix('.toml')}.json",
                                   record)
        print(f"wrote {path}\n")


if __name__ == "__main__":
    main()
