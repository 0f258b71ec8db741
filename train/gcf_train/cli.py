"""The training commands of the ``gcf`` command line (`gcf_cli` assembles it): train, eval and
data synth. Each is a plain function whose parameters are its options."""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from gcf_rt.atomic import AtomicFile
from gcf_rt.contract import VARIANTS
from gcf_rt.errors import GcfError
from gcf_rt.tracks import ColumnMap
from gcf_train.data.synth import SCENARIOS

_COLUMNS = ColumnMap()  # the column options' defaults, as gcf-rt predict's


def train(config: str = typer.Option(..., "--config", "-c", help="A shipped preset's name "
                                     "(synth, pedestrian, ...) or a TOML file."),
          out: Path = typer.Option(..., "--out", "-o", help="Run directory for checkpoints."),
          overrides: List[str] = typer.Option([], "--set", help="Override: section.key=value."),
          variant: Optional[str] = typer.Option(None, help=f"{' | '.join(VARIANTS)}."),
          resume: bool = typer.Option(False, help="Continue from OUT/last.pt."),
          init: Optional[str] = typer.Option(None, help="Warm start: a new run from the "
                                             "weights and motion modes of this checkpoint, or "
                                             "of a shipped model by name (highway, "
                                             "pedestrian)."),
          progress: bool = typer.Option(True, help="Show the progress bar."),
          nproc: int = typer.Option(1, help="Processes on this machine (wraps torchrun)."),
          dist_backend: str = typer.Option("auto", help="auto (nccl on GPU, else gloo) | gloo "
                                           "| nccl.")) -> None:
    """Train a model; writes OUT/best.pt (best validation minFDE), last.pt and metrics.jsonl."""
    from gcf_train.config import load_config
    from gcf_train.distributed import BACKENDS
    from gcf_train.train import train as run_training

    if dist_backend not in BACKENDS:
        raise GcfError(f"--dist-backend {dist_backend!r} is not one of {list(BACKENDS)}")
    init_path = _checkpoint(init)  # refused now, before any data is built
    cfg = load_config(config, overrides, variant)
    if nproc > 1:
        raise typer.Exit(_torchrun(nproc))
    best = run_training(cfg, out, resume=resume, init=init_path,
                        show_progress=progress,
                        backend=dist_backend)
    if os.environ.get("RANK", "0") == "0":
        typer.echo(f"best validation: minADE {best['minADE']:.4f}  minFDE "
                   f"{best['minFDE']:.4f}  -> {out / 'best.pt'}")
        if init is not None:
            typer.echo(_against_pretrained(out, best, init))


def _against_pretrained(out: Path, best: dict[str, float], init: str) -> str:
    """Whether fine-tuning beat the pretrained model on validation minFDE, and which to keep."""
    from gcf_train.train import PRETRAINED_SCORE

    score = out / PRETRAINED_SCORE
    if not score.is_file():  # a run warm-started before gcf scored the pretrained model
        return f"no {score}: the pretrained model was not scored on this run's validation split"
    ours, theirs = best["minFDE"], json.loads(score.read_text())["val"]["minFDE"]
    change = f"{(ours - theirs) / theirs * 100:+.1f} %"
    if ours < theirs:  # a gain where the validation files come from, and only there
        return (f"fine-tuning beat the pretrained model: validation minFDE {ours:.3f} against "
                f"{theirs:.3f} ({change}); that holds for data like the validation files: "
                "where the model will run elsewhere (another area, sensor or scenario), score "
                "both on tracks from there before keeping it")
    return (f"fine-tuning did not beat the pretrained model (validation minFDE {ours:.3f} "
            f"against {theirs:.3f}, {change}): keep {init}, not {out / 'best.pt'}")


def _checkpoint(value: str | None) -> Path | None:
    """A checkpoint file, or a shipped model's name for its checkpoint; GcfError when neither."""
    from gcf_train.shipped import existing_checkpoint

    return None if value is None else existing_checkpoint(value)


def _torchrun(nproc: int) -> int:
    """Re-launch this very command under torchrun with ``nproc`` local processes."""
    import subprocess

    args, skip = [], False
    for arg in sys.argv[1:]:
        if skip or arg.startswith("--nproc="):
            skip = False
            continue
        skip = arg == "--nproc"
        if not skip:
            args.append(arg)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           f"--nproc-per-node={nproc}", "-m", "gcf_cli", *args]
    return subprocess.run(cmd).returncode


def evaluate(ckpt: str = typer.Option(..., help="Checkpoint (best.pt), or a shipped model's "
                                      "name (highway, pedestrian)."),
             data: Optional[str] = typer.Option(None, help="ETH/UCY scene, 'synth', or a CSV "
                                                "path; default: the checkpoint's own data."),
             split: str = typer.Option("test", help="train | val | test."),
             top_k: Optional[int] = typer.Option(None, help="Modes to score (default: model)."),
             json_out: Optional[Path] = typer.Option(None, "--json", help="Write metrics here."),
             temperature: Optional[float] = typer.Option(
                 None, help="Softmax temperature of the probabilities (NLL, ECE, brier); "
                            "default: a shipped model's fitted one (its ONNX's gcf.temperature, "
                            "what gcf-rt predicts with), else 1."),
             time_col: str = typer.Option(_COLUMNS.time, help="CSV --data: time column."),
             id_col: str = typer.Option(_COLUMNS.agent, help="CSV --data: agent id column."),
             x_col: str = typer.Option(_COLUMNS.x, help="CSV --data: x column (metres)."),
             y_col: str = typer.Option(_COLUMNS.y, help="CSV --data: y column (metres)."),
             time_unit: float = typer.Option(1.0, help="CSV --data: seconds per unit of the "
                                             "time column.")
             ) -> None:
    """World-frame minADE/minFDE@k, MR-2/3, CVaR-20 % and brier-minFDE, beside constant velocity,
    and the model's closest-mode NLL and top-mode ECE."""
    from gcf_rt.command_line import progress_bar
    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.data.sources import SPLITS
    from gcf_train.evaluate import evaluate as run_eval, shipped_temperature

    if split not in SPLITS:
        raise GcfError(f"--split {split!r} is not train, val or test")
    checkpoint = load_checkpoint(_checkpoint(ckpt))
    if temperature is None:
        temperature = shipped_temperature(ckpt)
    checkpoint.model.set_temperature(temperature)
    columns = ColumnMap(time_col, id_col, x_col, y_col)
    result = run_eval(checkpoint, data, split, top_k, columns=columns, time_unit=time_unit,
                      progress=progress_bar)
    names = [k for k, v in result.items() if isinstance(v, dict)]
    metrics = list(result[names[0]])
    typer.echo(f"{result['data']} {result['split']}: {result['samples']} samples, "
               f"k={result['top_k']} (metres); probabilities at temperature {temperature:g}")
    typer.echo(f"{'':8s}" + "".join(f"{m:>14s}" for m in metrics))
    for name in names:
        typer.echo(f"{name:8s}" + "".join(f"{result[name][m]:14.4f}" if m in result[name]
                                          else f"{'-':>14s}" for m in metrics))
    if json_out is not None:
        with AtomicFile(json_out) as stream:
            stream.write(json.dumps(result, indent=2) + "\n")


def synth(scenario: str = typer.Option("mixed", help=f"{' | '.join(SCENARIOS)}."),
          seed: int = typer.Option(0), duration: float = typer.Option(600.0, help="Seconds."),
          out: Path = typer.Option(..., help="CSV to write (t,agent_id,x,y; 10 Hz, metres).")
          ) -> None:
    """Simulate highway-ramp traffic (IDM car-following, lane changes, ramp decisions)."""
    from gcf_train.data import synth as simulator

    if scenario not in SCENARIOS:
        raise GcfError(f"--scenario {scenario!r} is not one of {list(SCENARIOS)}")
    table = simulator.simulate(scenario, seed, duration)
    simulator.write_tracks_csv(table, out)
    typer.echo(f"{out}: {len(table)} rows, {len(table.agent_names)} vehicles", err=True)

