"""The ``gcf`` command line: data, train, eval and export."""
from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path
from typing import Callable, List, Optional

import typer

from gcf_rt.contract import VARIANTS
from gcf_rt.errors import GcfError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="GContextFormer: train, evaluate and export trajectory predictors.")
data_app = typer.Typer(add_completion=False, no_args_is_help=True, help="Data tools.")
app.add_typer(data_app, name="data")


def clean_errors(command: Callable) -> Callable:
    """Bad input ends in one line on stderr and exit code 2, never a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except GcfError as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(2) from None

    return wrapper


@app.command()
@clean_errors
def train(config: Path = typer.Option(..., "--config", "-c", help="TOML preset (configs/)."),
          out: Path = typer.Option(..., "--out", "-o", help="Run directory for checkpoints."),
          overrides: List[str] = typer.Option([], "--set", help="Override: section.key=value."),
          variant: Optional[str] = typer.Option(None, help=f"{' | '.join(VARIANTS)}."),
          resume: bool = typer.Option(False, help="Continue from OUT/last.pt."),
          init: Optional[Path] = typer.Option(None, help="Warm start: a new run from this "
                                              "checkpoint's weights and motion modes."),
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
    cfg = load_config(config, overrides, variant)
    if nproc > 1:
        raise typer.Exit(_torchrun(nproc))
    best = run_training(cfg, out, resume=resume, init=init, show_progress=progress,
                        backend=dist_backend)
    if os.environ.get("RANK", "0") == "0":
            typer.echo(f"best validation: minADE {best['minADE']:.4f}  minFDE "
                   f"{best['minFDE']:.4f}  -> {out / 'best.pt'}")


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
           f"--nproc-per-node={nproc}", "-m", "gcf_train", *args]
    return subprocess.run(cmd).returncode


@app.command("eval")
@clean_errors
def evaluate(ckpt: Path = typer.Option(..., help="Checkpoint (best.pt)."),
             data: Optional[str] = typer.Option(None, help="ETH/UCY scene, 'synth', or a CSV "
                                                "path; default: the checkpoint's own data."),
             split: str = typer.Option("test", help="train | val | test."),
             top_k: Optional[int] = typer.Option(None, help="Modes to score (default: model)."),
             json_out: Optional[Path] = typer.Option(None, "--json", help="Write metrics here."),
             temperature: float = typer.Option(1.0, help="Softmax temperature of the "
                                               "probabilities; an export's is in its "
                                               "metadata (gcf.temperature).")
             ) -> None:
    """World-frame minADE/minFDE@k, MR-2/3, CVaR-20 % and brier-minFDE, beside constant velocity,
    and the model's closest-mode NLL and top-mode ECE."""
    from gcf_train.checkpoint import load_checkpoint
    from gcf_train.data.sources import SPLITS
    from gcf_train.evaluate import evaluate as run_eval

    if split not in SPLITS:
        raise GcfError(f"--split {split!r} is not train, val or test")
    checkpoint = load_checkpoint(ckpt)
    checkpoint.model.set_temperature(temperature)
    result = run_eval(checkpoint, data, split, top_k)
    names = [k for k, v in result.items() if isinstance(v, dict)]
    metrics = list(result[names[0]])
    typer.echo(f"{result['data']} {result['split']}: {result['samples']} samples, "
               f"k={result['top_k']} (metres)")
    typer.echo(f"{'':8s}" + "".join(f"{m:>14s}" for m in metrics))
    for name in names:
        typer.echo(f"{name:8s}" + "".join(f"{result[name][m]:14.4f}" if m in result[name]
                                          else f"{'-':>14s}" for m in metrics))
    if json_out is not None:
        json_out.write_text(json.dumps(result, indent=2) + "\n")


@data_app.command("synth")
@clean_errors
def synth(scenario: str = typer.Option("mixed", help="diverge | merge | mixed."),
          seed: int = typer.Option(0), duration: float = typer.Option(600.0, help="Seconds."),
          out: Path = typer.Option(..., help="CSV to write (t,agent_id,x,y; 10 Hz, metres).")
          ) -> None:
    """Simulate highway-ramp traffic (IDM car-following, lane changes, ramp decisions)."""
    from gcf_train.data import synth as simulator

    if scenario not in simulator.SCENARIOS:
        raise GcfError(f"--scenario {scenario!r} is not one of {list(simulator.SCENARIOS)}")
    table = simulator.simulate(scenario, seed, duration)
    simulator.write_tracks_csv(table, out)
    typer.echo(f"{out}: {len(table)} rows, {len(table.agent_names)} vehicles", err=True)


def _register_export() -> None:
    from gcf_export.cli import calibration_command, export_command

    app.command("export")(clean_errors(export_command))
    app.command("calibration")(clean_errors(calibration_command))


_register_export()
